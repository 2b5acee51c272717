"""One Event-Camera Dataset sequence folder: :class:`EcdRecording` and :func:`load_ecd`."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..camera import PinholeCamera
from .ecd import read_calib, read_events, read_frame, read_image_index
from .events import EventArray
from .trajectory import Trajectory

__all__ = ["EcdRecording", "load_ecd"]


@dataclass(frozen=True)
class EcdRecording:
    """One ECD sequence: calibration, events, ground-truth trajectory and frame index.

    Attributes
    ----------
    folder : Path
    camera : PinholeCamera
        From ``calib.txt`` (240 x 180, distorted).
    events : EventArray
        All of ``events.txt`` (sensor pixels, checked inside the sensor).
    trajectory : Trajectory
        ``groundtruth.txt``: camera-to-world samples (TUM layout, ``X_w = R(q) X_c + p``,
        Hamilton ``qx qy qz qw``); ``trajectory.pose_at(t)`` gives this package's world-to-camera
        :class:`~eventgeom.Pose`.
    image_times : ndarray, shape (F,)
    image_paths : list of Path, length F
    """

    folder: Path
    camera: PinholeCamera
    events: EventArray
    trajectory: Trajectory
    image_times: NDArray[np.float64]
    image_paths: list[Path]

    def frame(self, i: int) -> NDArray[np.uint8]:
        """Frame ``i`` as uint8 (H, W)."""
        return read_frame(self.image_paths[i])

    def with_camera_offset(self, offset: Any) -> EcdRecording:
        """This recording with ``trajectory.with_camera_offset(offset)``: the optical centre at
        ``offset`` (camera frame, metres) from the motion-capture pose, ``X_c = R X_w + t - offset``.

        Parameters
        ----------
        offset : array-like, shape (3,)
            Replaces any offset the trajectory had; a zero offset gives the plain ground truth.
        """
        return dataclasses.replace(self, trajectory=self.trajectory.with_camera_offset(offset))


def load_ecd(folder: str | Path | None = None) -> EcdRecording:
    """Load an ECD sequence folder (default: ``dataset_dir("ecd_shapes_rotation")``).

    Reads ``calib.txt``, ``events.txt`` (validated against the camera size), ``groundtruth.txt``
    and ``images.txt``; frames are read on demand with :meth:`EcdRecording.frame`.

    Raises
    ------
    eventgeom.paths.DataNotFoundError
        If ``folder`` is None and the dataset is absent.
    FormatError
        If a file is malformed.
    """
    from ..paths import dataset_dir

    folder = dataset_dir("ecd_shapes_rotation") if folder is None else Path(folder)
    camera = read_calib(folder / "calib.txt")
    events = read_events(folder / "events.txt", width=camera.width, height=camera.height)
    traj = Trajectory.from_tum(folder / "groundtruth.txt")
    times, paths = read_image_index(folder / "images.txt")
    return EcdRecording(folder, camera, events, traj, times, paths)
