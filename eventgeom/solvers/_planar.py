"""Planar line maps: detecting them, the mirror pose, and the planar linear pose (line homography).

When every line lies on one world plane ``N . X = c`` (a wall, a poster, floor markings), the camera
sees the plane through a homography: ``X_c = H (a, b, 1)`` for the plane point
``X = o + s (a u1 + b u2)``, with ``H = [s R u1, s R u2, R o + t]``. An event ``h`` of line ``i``
(2D line ``l_i`` in plane coordinates) satisfies ``l_i . (G h) = 0`` with ``G = H^-1``: one linear
equation in the 9 entries of ``G`` per event, two independent ones per line. ``G`` (8 d.o.f.) needs
**4 lines** with 2 events each, no three of them concurrent or parallel on the plane. ``H = G^-1``
gives ``R`` and ``t`` up to the sign of its scale: the two signs are ``R`` and its *mirror*
``R Rot_N(180 deg)`` (every in-plane direction reversed), whose camera sits mirrored through the plane
with every event behind it. Both are returned; cheirality ranks them.

The mirror is also why the orthogonality cost of ``abs_pol`` cannot tell the two apart when the line
*directions* are coplanar: the polynomial solvers carry both (``_kernels.direction_planes``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..lines import Lines3D
from ..observations import Observations

__all__ = ["PLANAR_TOL", "MIRROR_TOL", "Plane", "fit_plane", "mirrored", "planar_pose",
           "MIN_LINES_PLANAR", "PLANAR_SEED_TOL",
           "MIRROR_TOL_MINIMAL"]

Array = NDArray[np.float64]

#: A map is treated as planar when the RMS off-plane scatter of its lines (distances over the map's
#: in-plane extent, and direction sines) is below this; ``abs_lin`` then adds the planar method.
PLANAR_TOL = 0.02
#: Up to this planarity the planar method also seeds ``abs_lin`` (its candidates are ranked and refined
#: beside the 3D method's, whose system is ill-conditioned for nearly planar maps).
PLANAR_SEED_TOL = 0.3
#: Line directions within this RMS angle (radians) of one plane: the polynomial solvers add the mirror
#: ``R Rot_N(180 deg)`` of every candidate (the orthogonality cost cannot distinguish them).
MIRROR_TOL = 0.1
#: The same for ``abs_pol_minimal``, whose every candidate must satisfy its three constraints: its
#: mirrors are polished by Newton steps, which converge from this close.
MIRROR_TOL_MINIMAL = 0.01
#: Fewest lines of the planar linear method.
MIN_LINES_PLANAR = 4


@dataclass(frozen=True)
class Plane:
    """Best-fit plane of a set of lines: ``normal . X = offset`` (world frame).

    Attributes
    ----------
    normal : ndarray, shape (3,)
    offset : float
    center : ndarray, shape (3,)
        A point of the plane near the lines (their least-squares meeting point, projected).
    extent : float
        RMS distance of the lines from ``center`` (world units).
    planarity : float
        RMS of the lines' off-plane distances over ``extent`` and of their direction sines
        (0: exactly coplanar; resolved to about 1e-8, the square root of rounding).
    direction_planarity : float
        RMS sine of the directions off the plane of the directions alone (its own normal
        :attr:`direction_normal`; 0: all directions coplanar, e.g. lines on parallel planes).
    direction_normal : ndarray, shape (3,)
    """

    normal: Array
    offset: float
    center: Array
    extent: float
    planarity: float
    direction_planarity: float
    direction_normal: Array

    @property
    def is_planar(self) -> bool:
        return self.planarity <= PLANAR_TOL


def _closest_points(d: Array, m: Array, c: Array) -> Array:
    """Point of each line (unit ``d``) closest to ``c``."""
    p = np.cross(d, m)  # closest to the origin
    return p + np.sum((c - p) * d, axis=1, keepdims=True) * d


def fit_plane(lines: Lines3D, idx: NDArray[np.int64]) -> Plane:
    """Best-fit plane of the lines ``idx`` (see :class:`Plane`; compiled: ``_kernels.plane_fit``)."""
    from ._common import _kernels

    N, off, qc, s, pl, dpl, dn = _kernels.plane_fit(lines.d, lines.m, np.ascontiguousarray(idx, dtype=np.int64))
    return Plane(N, float(off), qc, float(s), float(pl), float(dpl), dn)


def mirrored(Rs: Array, N: Array) -> Array:
    """``R Rot_N(180 deg)`` for rotations ``Rs`` (K, 3, 3): ``Rot_N(pi) = 2 N N' - I``."""
    F = 2.0 * np.outer(N, N) - np.eye(3)
    return np.ascontiguousarray(Rs @ F)


def planar_pose(lines: Lines3D, obs: Observations, plane: Plane) -> tuple[Array, Array, float]:
    """The planar linear method (module docstring): both signs of the homography's scale.

    Returns
    -------
    Rs : ndarray, shape (2, 3, 3)
        ``R`` and its mirror ``R Rot_N(180 deg)``.
    ts : ndarray, shape (2, 3)
        Their translations from the homography (the caller may redo them by least squares).
    cond : float
        Condition number of the event rows (largest over 8th singular value; ``inf``: degenerate).
    """
    N = plane.normal
    u1 = np.cross(N, [1.0, 0.0, 0.0] if abs(N[0]) < 0.9 else [0.0, 1.0, 0.0])
    u1 /= np.linalg.norm(u1)
    u2 = np.cross(N, u1)
    o = plane.center - (N @ plane.center - plane.offset) * N
    s = plane.extent
    d = lines.d[obs.slice_line]
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    q = _closest_points(d, lines.m[obs.slice_line] / np.linalg.norm(lines.d[obs.slice_line], axis=1,
                                                                     keepdims=True), o)
    a = np.stack([(q - o) @ u1, (q - o) @ u2], axis=1) / s  # a point of each slice's line, plane coords
    dl = np.stack([d @ u1, d @ u2], axis=1)
    dl /= np.linalg.norm(dl, axis=1, keepdims=True)
    ell = np.stack([-dl[:, 1], dl[:, 0], dl[:, 1] * a[:, 0] - dl[:, 0] * a[:, 1]], axis=1)  # (S, 3)
    h = obs.event_bearing
    xy = h[:, :2]
    mu = xy.mean(axis=0)
    sc = max(float(np.sqrt(np.mean(np.sum((xy - mu) ** 2, axis=1)))), 1e-300)
    T = np.array([[1 / sc, 0.0, -mu[0] / sc], [0.0, 1 / sc, -mu[1] / sc], [0.0, 0.0, 1.0]])
    hp = h @ T.T
    le = ell[obs.event_slice]
    A = (le[:, :, None] * hp[:, None, :]).reshape(-1, 9)  # row . G'.ravel() = l . (G' h')
    A /= np.linalg.norm(A, axis=1, keepdims=True)
    if A.shape[0] > 9:
        A = np.linalg.qr(A, mode="r")
    _, sv, Vt = np.linalg.svd(A)
    sv = np.concatenate([sv, np.zeros(9 - sv.shape[0])])
    cond = float(sv[0] / sv[7]) if sv[7] > 0 else float("inf")
    G = Vt[-1].reshape(3, 3) @ T  # a ~ G h
    try:
        H = np.linalg.inv(G)
    except np.linalg.LinAlgError:
        return np.tile(np.eye(3), (2, 1, 1)), np.zeros((2, 3)), float("inf")
    U, S2, V2t = np.linalg.svd(H[:, :2], full_matrices=False)
    r12 = U @ V2t  # nearest orthonormal pair to [h1 h2]
    k = float(S2.mean())
    r3 = np.cross(r12[:, 0], r12[:, 1])
    B = np.stack([u1, u2, N], axis=1)
    Rs = np.empty((2, 3, 3))
    ts = np.empty((2, 3))
    for i, sign in enumerate((1.0, -1.0)):
        Rc = np.stack([sign * r12[:, 0], sign * r12[:, 1], r3], axis=1)
        Rs[i] = Rc @ B.T
        ts[i] = sign * s * H[:, 2] / k - Rs[i] @ o
    return Rs, ts, cond
