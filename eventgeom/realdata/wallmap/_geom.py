"""Projective helpers of the wall map: project, lift onto the plane, point-line distances.

Poses are world to camera (``X_c = R X_w + t``), batched as ``R`` (F, 3, 3), ``t`` (F, 3); pixels
are undistorted (the ideal pinhole camera with the calibration's ``K``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...camera import PinholeCamera

Array = NDArray[np.float64]


def project_points(K: Array, R: Array, t: Array, X: Any) -> Array:
    """World points ``X`` (F, ..., 3) -> undistorted pixels (F, ..., 2) with poses ``R`` (F, 3, 3),
    ``t`` (F, 3). Points behind the camera give NaN."""
    X = np.asarray(X, float)
    F = R.shape[0]
    Xf = X.reshape(F, -1, 3)
    Xc = np.einsum("fij,fnj->fni", R, Xf) + t[:, None, :]
    z = Xc[..., 2]
    z = np.where(z > 1e-9, z, np.nan)
    x, y = Xc[..., 0] / z, Xc[..., 1] / z
    u = K[0, 0] * x + K[0, 1] * y + K[0, 2]
    v = K[1, 1] * y + K[1, 2]
    return np.stack([u, v], axis=-1).reshape(X.shape[:-1] + (2,))


def rays(K: Array, R: Array, t: Array, uv: Array) -> tuple[Array, Array]:
    """Camera centres (F, 3) and world ray directions (F, ..., 3) of undistorted pixels (F, ..., 2)."""
    Kinv = np.linalg.inv(K)
    F = R.shape[0]
    uvf = uv.reshape(F, -1, 2)
    h = np.concatenate([uvf, np.ones(uvf.shape[:-1] + (1,))], axis=-1) @ Kinv.T
    dirs = np.einsum("fji,fnj->fni", R, h)  # R^T h
    C = -np.einsum("fji,fj->fi", R, t)
    return C, dirs.reshape(uv.shape[:-1] + (3,))


def lift(K: Array, R: Array, t: Array, uv: Array, n: Array, d: float) -> Array:
    """Intersect the rays of undistorted pixels ``uv`` (F, ..., 2) with the plane ``n . X = d``."""
    C, dirs = rays(K, R, t, uv)
    F = R.shape[0]
    dirs_f = dirs.reshape(F, -1, 3)
    s = (d - C @ n)[:, None] / (dirs_f @ n)
    X = C[:, None, :] + s[..., None] * dirs_f
    return X.reshape(uv.shape[:-1] + (3,))


def point_line_dist(p: Array, a: Array, b: Array) -> Array:
    """Signed distance of points ``p`` (..., 2) to the infinite lines through ``a``, ``b`` (..., 2)."""
    d = b - a
    L = np.linalg.norm(d, axis=-1)
    return ((p[..., 0] - a[..., 0]) * d[..., 1] - (p[..., 1] - a[..., 1]) * d[..., 0]) / np.maximum(L, 1e-12)


def point_segment_dist(p: Array, a: Array, b: Array) -> Array:
    """Distance of points ``p`` (..., 2) to the segments ``[a, b]`` (..., 2) (broadcast)."""
    ab = b - a
    ap = p - a
    den = np.maximum(np.sum(ab * ab, axis=-1), 1e-12)
    s = np.clip(np.sum(ap * ab, axis=-1) / den, 0.0, 1.0)
    q = a + s[..., None] * ab
    return np.linalg.norm(p - q, axis=-1)


def inside(cam: PinholeCamera, uv: Array, margin: float) -> NDArray[np.bool_]:
    ok = np.all(np.isfinite(uv), axis=-1)
    with np.errstate(invalid="ignore"):
        ok &= (uv[..., 0] >= margin - 0.5) & (uv[..., 0] <= cam.width - 0.5 - margin)
        ok &= (uv[..., 1] >= margin - 0.5) & (uv[..., 1] <= cam.height - 0.5 - margin)
    return ok


def plane_basis(n: Array) -> tuple[Array, Array]:
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(n, a)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(n, e1)


def in_plane_basis(n: Array, d: float) -> tuple[Array, Array, Array]:
    e1, e2 = plane_basis(n)
    return n * d, e1, e2


def lines_from_params(n: Array, d: float, theta: Array, rho: Array, c2: Array) -> tuple[Array, Array]:
    """In-plane lines through ``c2 + rho (cos th, sin th)`` (plane coordinates, ``c2`` (K, 2) a fixed
    centre per line) with direction ``(-sin th, cos th)`` -> world point (K, 3), unit direction (K, 3)."""
    o, e1, e2 = in_plane_basis(n, d)
    c, s = np.cos(theta), np.sin(theta)
    P = (o + c2[:, :1] * e1 + c2[:, 1:] * e2
         + rho[:, None] * (c[:, None] * e1 + s[:, None] * e2))
    D = -s[:, None] * e1 + c[:, None] * e2
    return P, D


def line_pixel_residuals(K: Array, R: Array, t: Array, P: Array, D: Array, uv: Array) -> Array:
    """Signed distances (px) of undistorted pixels ``uv`` (M, J, 2) to the projections of world lines
    (point ``P`` (M, 3), direction ``D`` (M, 3)) in frames ``R`` (M, 3, 3), ``t`` (M, 3)."""
    m = np.cross(P, D)
    d_c = np.einsum("mij,mj->mi", R, D)
    m_c = np.einsum("mij,mj->mi", R, m) + np.cross(t, d_c)
    l = m_c @ np.linalg.inv(K)  # pixel lines K^-T m_c
    l = l / np.linalg.norm(l[:, :2], axis=1, keepdims=True)
    return uv[..., 0] * l[:, None, 0] + uv[..., 1] * l[:, None, 1] + l[:, None, 2]
