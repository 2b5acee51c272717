"""Readers and writers of dataset files, and continuous-time ground truth.

* :mod:`.events` — :class:`EventArray`, the raw event container (sensor pixels, seconds).
* :mod:`.ecd` — Event-Camera Dataset text formats: :func:`read_events` / :func:`write_events`
  (``t x y p``), :func:`read_calib`, :func:`read_image_index`, :func:`read_frame`.
* :mod:`.recording` — :func:`load_ecd`: a whole sequence folder as an :class:`EcdRecording`.
* :mod:`.tum` — TUM trajectories (camera-to-world): :func:`read_tum`, :func:`write_tum`,
  :func:`write_tum_poses` (from this package's world-to-camera :class:`~eventgeom.Pose`).
* :mod:`.trajectory` — :class:`Trajectory`: interpolated ground truth, velocities, smoothing,
  camera offset.

Every malformed file raises :class:`FormatError` (a :class:`ValueError`, :mod:`._text`) naming the
file and the 1-based line. Only numpy and scipy are imported with this package; pyarrow (events)
and OpenCV (frames) are imported inside the functions that need them.
"""

from ._text import FormatError
from .ecd import (
    read_calib,
    read_events,
    read_frame,
    read_image_index,
    write_events,
)
from .events import EventArray
from .recording import EcdRecording, load_ecd
from .trajectory import DEFAULT_SMOOTHING, Trajectory
from .tum import poses_to_tum, read_tum, write_tum, write_tum_poses

__all__ = ["FormatError", "EventArray", "read_events", "write_events", "read_calib",
           "read_image_index", "read_frame", "EcdRecording", "load_ecd", "read_tum", "write_tum",
           "write_tum_poses", "poses_to_tum", "Trajectory", "DEFAULT_SMOOTHING"]
