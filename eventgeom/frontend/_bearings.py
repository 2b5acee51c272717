"""Raw events to bearings: a per-pixel table of undistorted coordinates, cached per camera.

The table of a camera with a sensor size holds, for every pixel ``(x, y)`` (linear index
``y * width + x``), the normalised undistorted coordinates and the undistorted (ideal pinhole)
pixel coordinates ``K (x_n, y_n, 1)``. Entry points: :func:`pixel_table`, :func:`event_bearings`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from ..camera import PinholeCamera
from ..io import EventArray
from ._kernels import check_pass

__all__ = ["PixelTable", "pixel_table", "event_bearings", "check_events"]

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class PixelTable:
    """Per-pixel undistortion of one camera (read-only arrays, ``W * H`` rows, index ``y * W + x``).

    Attributes
    ----------
    width, height : int
    xn, yn : ndarray, shape (W * H,)
        Normalised undistorted coordinates (bearing ``(xn, yn, 1)``).
    u, v : ndarray, shape (W * H,)
        Undistorted pixels of the ideal pinhole camera with the same ``K`` (where distances in
        pixels are measured).
    uv : ndarray, shape (W * H, 2)
        ``(u, v)`` interleaved (one memory access per event in compiled loops).
    bounds : tuple of float
        ``(u_min, v_min, u_max, v_max)`` over the sensor.
    """

    width: int
    height: int
    xn: Array
    yn: Array
    u: Array
    v: Array
    uv: Array
    bounds: tuple[float, float, float, float]


@lru_cache(maxsize=8)
def _table(K: bytes, dist: bytes, width: int, height: int) -> PixelTable:
    cam = PinholeCamera(np.frombuffer(K).reshape(3, 3), width, height, np.frombuffer(dist))
    yy, xx = np.divmod(np.arange(width * height), width)
    xy = cam.pixels_to_normalized(np.stack([xx, yy], axis=1).astype(np.float64))
    uv = cam.normalized_to_pixels(xy, distort=False)
    cols = [np.ascontiguousarray(a) for a in (xy[:, 0], xy[:, 1], uv[:, 0], uv[:, 1], uv)]
    for a in cols:
        a.setflags(write=False)
    bounds = (float(uv[:, 0].min()), float(uv[:, 1].min()), float(uv[:, 0].max()), float(uv[:, 1].max()))
    return PixelTable(width, height, *cols, bounds)


def pixel_table(camera: PinholeCamera) -> PixelTable:
    """The (cached) per-pixel undistortion table of ``camera``.

    Raises
    ------
    ValueError
        If ``camera`` has no ``width`` / ``height`` (the sensor's size).
    """
    if not isinstance(camera, PinholeCamera):
        raise ValueError(f"camera must be a PinholeCamera, found {type(camera).__name__}")
    if camera.width is None or camera.height is None:
        raise ValueError("camera must have a width and a height (the sensor's size) for raw events")
    return _table(np.ascontiguousarray(camera.K).tobytes(), np.ascontiguousarray(camera.dist).tobytes(),
                  camera.width, camera.height)


def check_events(events: EventArray, camera: PinholeCamera) -> None:
    """``ValueError`` unless ``events`` is an :class:`EventArray` with sorted, finite times and
    pixels inside the sensor of ``camera``."""
    if not isinstance(events, EventArray):
        raise ValueError(f"events must be an EventArray, found {type(events).__name__}")
    if len(events) == 0:
        return
    t = events.t
    W, H = camera.width, camera.height
    nf, nd, first, bx, by = check_pass(t, events.x, events.y, W, H)
    if nf:
        raise ValueError(f"events.t contains {nf} non-finite time(s)")
    if nd:
        raise ValueError(f"events.t must be sorted (non-decreasing): {nd} decrease(s), first at index "
                         f"{first} ({t[first - 1]!r} s then {t[first]!r} s)")
    for name, a, n, bad in (("events.x", events.x, W, bx), ("events.y", events.y, H, by)):
        if bad:
            raise ValueError(f"{name} must be in [0, {n}) (the sensor), found {bad} event(s) outside, range "
                             f"[{int(a.min())}, {int(a.max())}]")


def event_bearings(events: EventArray, camera: PinholeCamera) -> Array:
    """Bearings ``h = (x, y, 1)`` (normalised, undistorted, camera frame), shape (N, 3), of the events'
    pixels, looked up in :func:`pixel_table` (vectorised).

    Raises
    ------
    ValueError
        Events outside the sensor, unsorted or non-finite times, a camera without a size.
    """
    tab = pixel_table(camera)
    check_events(events, camera)
    return lookup_bearings(tab, events.x, events.y)


def lookup_bearings(tab: PixelTable, x: NDArray[np.int32], y: NDArray[np.int32]) -> Array:
    """Bearings (N, 3) of pixels ``(x, y)`` already checked to lie on the sensor."""
    idx = y.astype(np.int64) * tab.width + x
    h = np.ones((idx.shape[0], 3))
    h[:, 0] = tab.xn[idx]
    h[:, 1] = tab.yn[idx]
    return h
