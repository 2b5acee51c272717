"""The wall map (:class:`WallMap`) and its text file: :func:`save_map`, :func:`load_map`.

World = motion-capture frame of ``groundtruth.txt`` (metres). A map built with a camera offset
must be projected with ``X_c = R X_w + t - camera_offset`` (``rec.with_camera_offset``). The
committed map is ``eventgeom/data/ecd_shapes_rotation_map.txt`` (:func:`default_map_path`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._checks import as_array
from ...lines import Lines3D
from ._geom import Array

__all__ = ["WallMap", "save_map", "load_map", "default_map_path"]


DEFAULT_MAP_NAME = "ecd_shapes_rotation_map.txt"


@dataclass(frozen=True)
class WallMap:
    """Straight edges of the wall, in the world (motion-capture) frame.

    Attributes
    ----------
    segments : ndarray, shape (K, 2, 3)
        World endpoints of each edge (metres), on the plane.
    plane_n : ndarray, shape (3,)
        Unit normal of the wall plane ``plane_n . X_w = plane_d``, towards the camera side.
    plane_d : float
        Plane offset (metres).
    n_frames : ndarray, shape (K,)
        Number of frames in which the merged edge was detected.
    support : ndarray, shape (K,)
        Number of real events (first 0.5 s) within 2 px (undistorted) of the edge projected at the
        ground-truth pose; ``-1`` when unknown.
    camera_offset : ndarray, shape (3,)
        Position of the optical centre relative to the motion-capture pose, in the camera frame
        (metres), with which the map was built and must be projected: ``X_c = R X_w + t -
        camera_offset`` (see :meth:`eventgeom.io.EcdRecording.with_camera_offset`). Zero: the
        plain ground truth.
    """

    segments: Array
    plane_n: Array
    plane_d: float
    n_frames: NDArray[np.int64]
    support: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    camera_offset: Array = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        object.__setattr__(self, "camera_offset", as_array(self.camera_offset, "camera_offset", (3,)))
        seg = as_array(self.segments, "segments", (None, 2, 3))
        K = seg.shape[0]
        n = as_array(self.plane_n, "plane_n", (3,))
        if abs(np.linalg.norm(n) - 1.0) > 1e-6:
            raise ValueError(f"plane_n must be a unit vector, found norm {np.linalg.norm(n)}")
        nf = np.asarray(self.n_frames, dtype=np.int64).reshape(-1)
        if nf.shape != (K,):
            raise ValueError(f"n_frames must have shape ({K},), found {nf.shape}")
        sup = np.asarray(self.support, dtype=np.int64).reshape(-1)
        if sup.size == 0:
            sup = np.full(K, -1, dtype=np.int64)
        if sup.shape != (K,):
            raise ValueError(f"support must have shape ({K},), found {sup.shape}")
        object.__setattr__(self, "segments", seg)
        object.__setattr__(self, "plane_n", n)
        object.__setattr__(self, "plane_d", float(self.plane_d))
        object.__setattr__(self, "n_frames", nf)
        object.__setattr__(self, "support", sup)

    def __len__(self) -> int:
        return int(self.segments.shape[0])

    def lines(self) -> Lines3D:
        """The edges as infinite world lines (Plücker)."""
        return Lines3D.from_endpoints(self.segments[:, 0], self.segments[:, 1])

    def lengths(self) -> Array:
        return np.linalg.norm(self.segments[:, 1] - self.segments[:, 0], axis=1)

    def subset(self, mask: Any) -> WallMap:
        """The edges selected by a boolean mask or indices."""
        return WallMap(self.segments[mask], self.plane_n, self.plane_d, self.n_frames[mask],
                       self.support[mask], self.camera_offset)

    def event_supported(self, min_events: int = 20) -> WallMap:
        """The edges with at least ``min_events`` supporting real events (drops sheet borders, tape).

        Raises
        ------
        ValueError
            If the support is unknown (``-1``; compute it with :func:`label_support`).
        """
        if np.any(self.support < 0):
            raise ValueError("support is unknown for some segments; label the map with label_support()")
        return self.subset(self.support >= min_events)

    def with_support(self, support: Any) -> WallMap:
        return WallMap(self.segments, self.plane_n, self.plane_d, self.n_frames, support, self.camera_offset)


def default_map_path() -> Path:
    """The committed map, ``eventgeom/data/ecd_shapes_rotation_map.txt``."""
    return Path(__file__).resolve().parents[2] / "data" / DEFAULT_MAP_NAME


_HEADER = """\
eventgeom wall map of ecd_shapes_rotation (straight edges of the planar wall)
frame: world = motion-capture frame of groundtruth.txt (metres); poses world->camera X_c = R X_w + t
source: {source}
plane: n . X_w = d with n = {n0:.9f} {n1:.9f} {n2:.9f}  d = {d:.9f}  (n points towards the camera)
camera_offset: {c0:.6f} {c1:.6f} {c2:.6f}  (optical centre from the mocap pose, camera frame, m; project with
  X_c = R X_w + t - camera_offset; zero: the plain ground truth)
columns: x0 y0 z0 x1 y1 z1 n_frames support
  (x0..z1: segment endpoints in the world frame; n_frames: frames that detected the merged edge;
   support: real events of the first 0.5 s within 2 px of the edge at the ground-truth pose, -1 unknown;
   edges with little support are white-sheet borders or tape, which trigger almost no events)
"""


def save_map(path: Any, wmap: WallMap, source: str = "eventgeom.realdata.wallmap.build_map") -> None:
    """Write ``wmap`` as a small text file (header comment, one segment per line)."""
    path = Path(path)
    hdr = _HEADER.format(source=source, n0=wmap.plane_n[0], n1=wmap.plane_n[1], n2=wmap.plane_n[2],
                         d=wmap.plane_d, c0=wmap.camera_offset[0], c1=wmap.camera_offset[1],
                         c2=wmap.camera_offset[2])
    rows = np.concatenate([wmap.segments.reshape(-1, 6), wmap.n_frames[:, None], wmap.support[:, None]], 1)
    fmt = ["%.9f"] * 6 + ["%d", "%d"]
    np.savetxt(path, rows, fmt=fmt, header=hdr.rstrip("\n"), comments="# ")


def load_map(path: Any = None) -> WallMap:
    """Read a map written by :func:`save_map`; default the committed map (:func:`default_map_path`).

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        If the header has no plane line or a row does not have 8 columns (file and line named).
    """
    path = default_map_path() if path is None else Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"wall map not found: {path}")
    n = d = None
    off = np.zeros(3)
    rows = []
    for i, line in enumerate(path.read_text().splitlines(), 1):
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            if s[1:].strip().startswith("plane:"):
                tok = s.split("n =")[1].split()
                n = np.array([float(tok[0]), float(tok[1]), float(tok[2])])
                d = float(s.split("d =")[1].split()[0])
            elif s[1:].strip().startswith("camera_offset:"):
                tok = s[1:].strip().split(":", 1)[1].split()
                off = np.array([float(v) for v in tok[:3]])
            continue
        vals = s.split()
        if len(vals) != 8:
            raise ValueError(f"{path}:{i}: expected 8 columns, found {len(vals)}")
        try:
            rows.append([float(v) for v in vals])
        except ValueError as e:
            raise ValueError(f"{path}:{i}: {e}") from None
    if n is None or d is None:
        raise ValueError(f"{path}: no '# plane: n = ... d = ...' header line")
    a = np.array(rows, float).reshape(-1, 8)
    return WallMap(a[:, :6].reshape(-1, 2, 3), n / np.linalg.norm(n), d, a[:, 6].astype(np.int64),
                   a[:, 7].astype(np.int64), off)
