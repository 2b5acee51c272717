"""The wall map (:class:`WallMap`) and its file, a line map (:class:`~eventgeom.linemap.LineMap`).

World = motion-capture frame of ``groundtruth.txt`` (metres). A map built with a camera offset
must be projected with ``X_c = R X_w + t - camera_offset`` (``rec.with_camera_offset``). The
committed map is ``eventgeom/data/ecd_shapes_rotation_map.txt`` (:func:`default_map_path`). The
plane and offset are header fields of the line map, ``n_frames`` and ``support`` its columns
(:func:`to_linemap`, :func:`from_linemap`, :func:`save_map`, :func:`load_map`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._checks import as_array
from ...linemap import LineMap
from ...lines import Lines3D
from ._geom import Array

__all__ = ["WallMap", "save_map", "load_map", "default_map_path", "to_linemap", "from_linemap"]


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


_TITLE = "eventgeom wall map of ecd_shapes_rotation (straight edges of the planar wall)"
_FRAME = "world = motion-capture frame of groundtruth.txt (metres); poses world->camera X_c = R X_w + t"
_OFFSET_NOTE = ("(optical centre from the mocap pose, camera frame, m; project with\n"
                "X_c = R X_w + t - camera_offset; zero: the plain ground truth)")
_COLUMN_NOTES = (
    "(x0..z1: segment endpoints in the world frame; n_frames: frames that detected the merged edge;\n"
    "support: real events of the first 0.5 s within 2 px of the edge at the ground-truth pose, -1 unknown;\n"
    "edges with little support are white-sheet borders or tape, which trigger almost no events)")


def _numbers(text: str, n: int, what: str, where: Path) -> Array:
    try:
        vals = np.array([float(v) for v in text.split()[:n]])
    except ValueError:
        vals = np.zeros(0)
    if vals.shape != (n,) or not np.all(np.isfinite(vals)):
        raise ValueError(f"{where}: header '{what}' needs {n} numbers, found {text.split(chr(10))[0]!r}")
    return vals


def to_linemap(wmap: WallMap, source: str = "eventgeom.realdata.wallmap.build_map") -> LineMap:
    """``wmap`` as a :class:`~eventgeom.linemap.LineMap`: its segments (ids ``0 .. K-1``), columns
    ``n_frames`` and ``support``, and the plane and camera offset as header fields (``meta``)."""
    n, c = (" ".join(repr(float(x)) for x in v) for v in (wmap.plane_n, wmap.camera_offset))
    meta = {
        "title": _TITLE, "frame": _FRAME, "source": source,
        "plane": f"n . X_w = d with n = {n}  d = {float(wmap.plane_d)!r}  (n points towards the camera)",
        "camera_offset": f"{c}  {_OFFSET_NOTE}",
        "column_notes": _COLUMN_NOTES,
    }
    return LineMap(wmap.segments, meta=meta, columns={"n_frames": wmap.n_frames, "support": wmap.support})


def from_linemap(lm: LineMap, where: Any = "line map") -> WallMap:
    """The :class:`WallMap` held by a :class:`~eventgeom.linemap.LineMap` (see :func:`to_linemap`).

    Needs the header field ``plane`` (``n = nx ny nz  d = d``) and the column ``n_frames``;
    ``camera_offset`` (3 numbers) defaults to zero and ``support`` to unknown (-1).

    Raises
    ------
    ValueError
        A missing or malformed ``plane`` field, a missing ``n_frames`` column.
    """
    where = Path(where)
    plane = lm.meta.get("plane", "")
    if "n =" not in plane or "d =" not in plane:
        raise ValueError(f"{where}: no '# plane: n = ... d = ...' header line")
    n = _numbers(plane.split("n =")[1], 3, "plane", where)
    d = float(_numbers(plane.split("d =")[1], 1, "plane", where)[0])
    off = _numbers(lm.meta["camera_offset"], 3, "camera_offset", where) if "camera_offset" in lm.meta else np.zeros(3)
    if "n_frames" not in lm.columns:
        raise ValueError(f"{where}: no 'n_frames' column (columns found: {sorted(lm.columns)})")
    support = lm.columns.get("support", np.full(len(lm), -1))
    return WallMap(np.asarray(lm.segments, float), n / np.linalg.norm(n), d,
                   np.asarray(lm.columns["n_frames"]).astype(np.int64), np.asarray(support).astype(np.int64), off)


def save_map(path: Any, wmap: WallMap, source: str = "eventgeom.realdata.wallmap.build_map") -> None:
    """Write ``wmap`` as a line map text file (:meth:`eventgeom.linemap.LineMap.write`, exact
    round trip): header with the plane and camera offset, one segment per row."""
    to_linemap(wmap, source).write(Path(path))


def load_map(path: Any = None) -> WallMap:
    """Read a wall map (a line map file, :meth:`eventgeom.linemap.LineMap.read`); default the
    committed map (:func:`default_map_path`).

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        A malformed row (file and line named), no plane header line, no ``n_frames`` column.
    """
    path = default_map_path() if path is None else Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"wall map not found: {path}")
    return from_linemap(LineMap.read(path), path)
