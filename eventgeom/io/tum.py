"""TUM trajectory files (``t tx ty tz qx qy qz qw``), as read by ``evo`` and the TUM RGB-D tools.

Convention of the file (TUM, and the ECD's ``groundtruth.txt``): each row is the camera's pose in
the world (motion-capture) frame, camera-to-world,

    ``X_w = R(q) X_c + p``,   ``p = (tx, ty, tz)``,   ``q = (qx, qy, qz, qw)`` Hamilton, unit,

i.e. ``p`` is the camera centre in world coordinates and ``R(q) = R_wc``. This package's
:class:`~eventgeom.Pose` is world-to-camera (``X_c = R_cw X_w + t_cw``), so
``R_cw = R(q)'`` and ``t_cw = -R(q)' p`` (:meth:`eventgeom.Pose.from_camera_to_world`);
:func:`write_tum_poses` does the inverse conversion.

Grammar read by :func:`read_tum`: lines end with LF, CRLF or CR; blank lines and lines starting
with ``#`` are ignored; other lines hold exactly 8 finite decimal numbers separated by ASCII
whitespace; timestamps increase strictly; every quaternion has norm within ``QUAT_NORM_TOL`` of 1.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from .._checks import as_array
from ..geometry import Pose
from ._text import FormatError, parse_float
from ._text import text_lines as _text_lines

__all__ = ["read_tum", "write_tum", "write_tum_poses", "poses_to_tum", "QUAT_NORM_TOL"]

#: Largest accepted deviation of a stored quaternion's norm from 1 (reader and writer).
QUAT_NORM_TOL = 1e-3
_NAMES = ("t", "tx", "ty", "tz", "qx", "qy", "qz", "qw")
_HEADER = "# timestamp tx ty tz qx qy qz qw"


def read_tum(path: str | Path) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Read a TUM trajectory file.

    Parameters
    ----------
    path : str or Path
        Rows ``t tx ty tz qx qy qz qw`` (grammar in the module docstring).

    Returns
    -------
    times : ndarray, shape (N,)
        Seconds, strictly increasing.
    positions : ndarray, shape (N, 3)
        Camera centres ``p`` in the world frame (metres for the ECD).
    quats_xyzw : ndarray, shape (N, 4)
        Camera-to-world orientations ``R_wc`` as Hamilton quaternions, scalar last, exactly as
        stored (not renormalised; norms are within ``QUAT_NORM_TOL`` of 1).

    Raises
    ------
    FormatError
        Naming the file and 1-based line: wrong field count, a field that is not a finite
        number, a timestamp that does not increase, a quaternion that is not unit.
    """
    path = Path(path)
    rows = _text_lines(path)
    out = np.empty((len(rows), 8))
    prev = -np.inf
    for i, (line, fields) in enumerate(rows):
        if len(fields) != 8:
            raise FormatError(path, line, f"expected 8 values 't tx ty tz qx qy qz qw', "
                                          f"found {len(fields)}")
        vals = [parse_float(path, line, nm, f) for nm, f in zip(_NAMES, fields)]
        if vals[0] <= prev:
            raise FormatError(path, line, f"timestamps must increase strictly: {vals[0]!r} after "
                                          f"{prev!r}")
        norm = float(np.linalg.norm(vals[4:]))
        if abs(norm - 1.0) > QUAT_NORM_TOL:
            raise FormatError(path, line, f"quaternion must have unit norm (within "
                                          f"{QUAT_NORM_TOL}), found norm {norm:.6g}")
        prev = vals[0]
        out[i] = vals
    return out[:, 0].copy(), out[:, 1:4].copy(), out[:, 4:8].copy()


def write_tum(path: str | Path, times: Any, positions: Any, quats_xyzw: Any, *,
              header: bool = True) -> None:
    """Write a TUM trajectory file that :func:`read_tum` and ``evo`` read.

    Parameters
    ----------
    path : str or Path
        Output file (overwritten).
    times : array-like, shape (N,)
        Seconds, finite, strictly increasing.
    positions : array-like, shape (N, 3)
        Camera centres in the world frame.
    quats_xyzw : array-like, shape (N, 4)
        Camera-to-world Hamilton quaternions, scalar last, norm within ``QUAT_NORM_TOL`` of 1.
    header : bool
        Start with the comment line ``# timestamp tx ty tz qx qy qz qw``.

    Notes
    -----
    Values are written as the shortest decimal that reads back to the same float64 (Python
    ``repr``), so ``read_tum(write_tum(...))`` is exact.

    Raises
    ------
    ValueError
        Shapes, non-finite values, non-increasing times, non-unit quaternions.
    """
    times = as_array(times, "times", (None,))
    n = times.shape[0]
    positions = as_array(positions, "positions", (n, 3))
    quats = as_array(quats_xyzw, "quats_xyzw", (n, 4))
    if n > 1 and np.any(np.diff(times) <= 0):
        raise ValueError("times must increase strictly")
    norms = np.linalg.norm(quats, axis=1)
    if np.any(np.abs(norms - 1.0) > QUAT_NORM_TOL):
        raise ValueError(f"quats_xyzw must be unit quaternions (norm within {QUAT_NORM_TOL}), found "
                         f"norms in [{norms.min():.6g}, {norms.max():.6g}]")
    table = np.concatenate([times[:, None], positions, quats], axis=1).tolist()
    lines = [" ".join(map(repr, row)) for row in table]
    if header:
        lines.insert(0, _HEADER)
    Path(path).write_text("".join(s + "\n" for s in lines), encoding="ascii")


def poses_to_tum(poses: Sequence[Pose]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """World-to-camera poses to TUM camera-to-world ``(positions (N, 3), quats_xyzw (N, 4))``.

    ``p = -R_cw' t_cw`` (the camera centre), ``q = quat(R_cw')``; quaternion signs are chosen
    continuous along the sequence (first one with ``qw >= 0``).
    """
    if len(poses) == 0:
        return np.zeros((0, 3)), np.zeros((0, 4))
    R_cw = np.stack([np.asarray(P.R, float) for P in poses])
    t_cw = np.stack([np.asarray(P.t, float) for P in poses])
    R_wc = np.transpose(R_cw, (0, 2, 1))
    positions = -np.einsum("nij,nj->ni", R_wc, t_cw)
    q = Rotation.from_matrix(R_wc).as_quat()  # x y z w, Hamilton
    flips = np.ones(len(q))
    flips[0] = -1.0 if q[0, 3] < 0 else 1.0
    if len(q) > 1:
        flips[1:] = np.where(np.sum(q[1:] * q[:-1], axis=1) < 0, -1.0, 1.0)
    q = q * np.cumprod(flips)[:, None]
    return positions, q


def write_tum_poses(path: str | Path, times: Any, poses: Sequence[Pose], *, header: bool = True) -> None:
    """Write this package's world-to-camera poses as a TUM (camera-to-world) trajectory.

    Parameters
    ----------
    path : str or Path
    times : array-like, shape (N,)
        Strictly increasing seconds.
    poses : sequence of Pose, length N
        World-to-camera, ``X_c = R X_w + t``; written as ``X_w = R_wc X_c + p`` with
        ``R_wc = R'`` and ``p = -R' t`` (see :func:`poses_to_tum`).
    header : bool
        Start with a comment line naming the columns.
    """
    times = as_array(times, "times", (None,))
    if len(poses) != times.shape[0]:
        raise ValueError(f"poses must have one entry per time ({times.shape[0]}), found {len(poses)}")
    positions, quats = poses_to_tum(poses)
    write_tum(path, times, positions, quats, header=header)
