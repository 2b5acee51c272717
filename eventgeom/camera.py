"""Pinhole camera with optional radial-tangential (OpenCV / ECD) distortion.

Coordinates
-----------
* pixels ``uv``: shape (..., 2), ``u`` to the right, ``v`` down, origin at the centre of the
  top-left pixel (OpenCV convention);
* normalised undistorted coordinates ``(x, y)`` and bearings ``h = (x, y, 1)``;
* distortion (``dist = (k1, k2, p1, p2, k3)``, OpenCV order) maps undistorted normalised
  ``(x, y)`` to distorted ``(xd, yd)``; pixels are ``K (xd, yd, 1)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._checks import as_array

__all__ = ["PinholeCamera"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PinholeCamera:
    """Pinhole intrinsics ``K``, optional distortion and image size.

    Attributes
    ----------
    K : ndarray, shape (3, 3)
        Upper-triangular intrinsic matrix ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]``.
    width, height : int or None
        Image size in pixels (``None``: unbounded).
    dist : ndarray, shape (5,)
        ``(k1, k2, p1, p2, k3)``; zeros for an ideal pinhole.
    """

    K: Array
    width: int | None = None
    height: int | None = None
    dist: Array = field(default_factory=lambda: np.zeros(5))

    def __post_init__(self) -> None:
        K = as_array(self.K, "K", (3, 3))
        if K[2, 0] != 0 or K[2, 1] != 0 or K[1, 0] != 0 or K[2, 2] != 1:
            raise ValueError("K must be upper triangular with K[2, 2] = 1")
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            raise ValueError(f"K must have positive focal lengths, found fx={K[0, 0]}, fy={K[1, 1]}")
        d = np.zeros(5)
        dist = as_array(self.dist, "dist", (None,))
        if dist.size > 5:
            raise ValueError(f"dist must have at most 5 entries (k1, k2, p1, p2, k3), found {dist.size}")
        d[: dist.size] = dist
        for name in ("width", "height"):
            val = getattr(self, name)
            if val is not None and (int(val) != val or val <= 0):
                raise ValueError(f"{name} must be a positive integer or None, found {val!r}")
            object.__setattr__(self, name, None if val is None else int(val))
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "dist", d)

    @classmethod
    def from_params(cls, fx: float, fy: float, cx: float, cy: float, width: int | None = None,
                    height: int | None = None, dist: Any = (0.0, 0.0, 0.0, 0.0, 0.0)) -> PinholeCamera:
        K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        return cls(K, width, height, np.asarray(dist, float))

    # ------------------------------------------------------------------ properties
    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    @property
    def has_distortion(self) -> bool:
        return bool(np.any(self.dist != 0))

    def without_distortion(self) -> PinholeCamera:
        """The same intrinsics and size with distortion removed (the undistorted image)."""
        return PinholeCamera(self.K, self.width, self.height)

    # ------------------------------------------------------------------ distortion
    def distort(self, xy: Any) -> Array:
        """Undistorted normalised ``(x, y)`` -> distorted normalised, shape (..., 2)."""
        xy = as_array(xy, "xy", (2,), batch=True)
        k1, k2, p1, p2, k3 = self.dist
        x, y = xy[..., 0], xy[..., 1]
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        return np.stack([xd, yd], axis=-1)

    def undistort(self, xy_d: Any, iterations: int = 20) -> Array:
        """Distorted normalised -> undistorted normalised ``(x, y)``, shape (..., 2).

        Gauss-Newton on ``distort(x) = xd`` with the analytic 2x2 Jacobian, vectorised; converges
        to machine precision in a few iterations over the image of a real lens.
        """
        xy_d = as_array(xy_d, "xy_d", (2,), batch=True)
        if not self.has_distortion:
            return xy_d.copy()
        k1, k2, p1, p2, k3 = self.dist
        xy = xy_d.copy()
        for _ in range(iterations):
            x, y = xy[..., 0], xy[..., 1]
            r2 = x * x + y * y
            radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d radial / d r2
            f = self.distort(xy) - xy_d
            j11 = radial + 2 * x * x * dradial + 2 * p1 * y + 6 * p2 * x
            j12 = 2 * x * y * dradial + 2 * p1 * x + 2 * p2 * y
            j21 = 2 * x * y * dradial + 2 * p1 * x + 2 * p2 * y
            j22 = radial + 2 * y * y * dradial + 6 * p1 * y + 2 * p2 * x
            det = j11 * j22 - j12 * j21
            dx = (j22 * f[..., 0] - j12 * f[..., 1]) / det
            dy = (-j21 * f[..., 0] + j11 * f[..., 1]) / det
            xy = xy - np.stack([dx, dy], axis=-1)
            if np.max(np.abs(f), initial=0.0) < 1e-15:
                break
        return xy

    # ------------------------------------------------------------------ pixels <-> bearings
    def pixels_to_normalized(self, uv: Any, undistort: bool = True) -> Array:
        """Pixels (..., 2) -> normalised undistorted coordinates (..., 2)."""
        uv = as_array(uv, "uv", (2,), batch=True)
        K = self.K
        y = (uv[..., 1] - K[1, 2]) / K[1, 1]
        x = (uv[..., 0] - K[0, 2] - K[0, 1] * y) / K[0, 0]
        xy = np.stack([x, y], axis=-1)
        return self.undistort(xy) if undistort else xy

    def pixels_to_bearings(self, uv: Any, undistort: bool = True) -> Array:
        """Pixels (..., 2) -> bearings ``h = (x, y, 1)`` (..., 3) in normalised coordinates."""
        xy = self.pixels_to_normalized(uv, undistort)
        return np.concatenate([xy, np.ones(xy.shape[:-1] + (1,))], axis=-1)

    def normalized_to_pixels(self, xy: Any, distort: bool = True) -> Array:
        """Normalised undistorted coordinates (..., 2) -> pixels (..., 2)."""
        xy = as_array(xy, "xy", (2,), batch=True)
        if distort and self.has_distortion:
            xy = self.distort(xy)
        K = self.K
        u = K[0, 0] * xy[..., 0] + K[0, 1] * xy[..., 1] + K[0, 2]
        v = K[1, 1] * xy[..., 1] + K[1, 2]
        return np.stack([u, v], axis=-1)

    def bearings_to_pixels(self, h: Any, distort: bool = True) -> Array:
        """Bearings or camera-frame points (..., 3) with positive depth -> pixels (..., 2)."""
        h = as_array(h, "h", (3,), batch=True)
        return self.normalized_to_pixels(h[..., :2] / h[..., 2:3], distort)

    def project(self, X_c: Any, distort: bool = True) -> Array:
        """Camera-frame points (..., 3) -> pixels (..., 2) (alias of :meth:`bearings_to_pixels`)."""
        return self.bearings_to_pixels(X_c, distort)

    def backproject(self, uv: Any, depth: Any, undistort: bool = True) -> Array:
        """Pixels (..., 2) at depths ``z`` (...,) -> camera-frame points (..., 3)."""
        h = self.pixels_to_bearings(uv, undistort)
        return h * np.asarray(depth, float)[..., None]

    def undistort_pixels(self, uv: Any) -> Array:
        """Distorted pixels -> pixels of the ideal pinhole camera with the same ``K``."""
        return self.normalized_to_pixels(self.pixels_to_normalized(uv, True), distort=False)

    def in_image(self, uv: Any) -> NDArray[np.bool_]:
        """Mask of pixels inside ``[-0.5, width - 0.5] x [-0.5, height - 0.5]`` (all True if unbounded)."""
        uv = as_array(uv, "uv", (2,), batch=True, finite=False)
        ok = np.all(np.isfinite(uv), axis=-1)
        if self.width is not None:
            ok &= (uv[..., 0] >= -0.5) & (uv[..., 0] <= self.width - 0.5)
        if self.height is not None:
            ok &= (uv[..., 1] >= -0.5) & (uv[..., 1] <= self.height - 0.5)
        return ok

    def normalized_line_to_pixel_line(self, l: Any) -> Array:
        """Image line ``l`` in normalised coordinates (``l . h = 0``) -> pixel line ``K^-T l``."""
        l = as_array(l, "l", (3,), batch=True)
        return l @ np.linalg.inv(self.K)
