"""Baselines beside our solvers: PoseLib's line-based PnL and a Plücker DLT of our own.

At one window the pose problem is a Perspective-n-Line (PnL) problem. Every baseline takes the same
``(lines, obs)`` pair as our pose solvers (``obs`` one window, e.g. ``scene.obs.window(0)``) and returns a
list of :class:`~eventgeom.Pose` (world to camera, ``X_c = R X_w + t``), best first by its own residual,
never by ground truth.

* :func:`poselib_pnpl` — ``poselib.estimate_absolute_pose_pnpl`` (LO-RANSAC over P3L/P2P1L, then bundle
  refinement) on 2D segments made from each slice's events (:func:`event_segments`); inlier threshold
  ``max_epipolar_error`` in pixels (default 4 px);
* :func:`poselib_p3ll` — the minimal solver ``poselib.p3ll`` on three slices, its up to 8 candidates ranked
  by :func:`eventgeom.solvers.rank_poses` on every event of ``obs``;
* :func:`plucker_dlt` — the classical linear PnL on ``M = [R | [t]x R]`` (needs 9 slices of distinct lines).

:func:`poselib_available` says whether PoseLib is installed. Details and rationale: ``notes/baselines.md``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..camera import PinholeCamera
from ..errors import DegenerateError
from ..geometry import Pose, skew
from ..lines import Lines3D
from ..observations import Observations
from ..solvers import rank_poses

__all__ = ["event_segments", "poselib_pnpl", "poselib_p3ll",
           "plucker_dlt", "poselib_available"]

Array = NDArray[np.float64]


def poselib_available() -> bool:
    """True if the ``poselib`` package imports."""
    try:
        import poselib  # noqa: F401
    except ImportError:
        return False
    return True


def _check(lines: Lines3D, obs: Observations) -> None:
    if not isinstance(lines, Lines3D):
        raise ValueError(f"lines must be a Lines3D, found {type(lines).__name__}")
    if not isinstance(obs, Observations):
        raise ValueError(f"obs must be an Observations, found {type(obs).__name__}")
    if obs.n_slices and obs.slice_line.max() >= len(lines):
        raise ValueError(f"obs.slice_line refers to line {obs.slice_line.max()} but lines has {len(lines)}")


def event_segments(obs: Observations, camera: PinholeCamera) -> tuple[Array, Array]:
    """2D segments (pixels, undistorted) of each slice, on its fitted event-plane line.

    The image line of slice ``s`` is ``n_s . h = 0`` (normalised coordinates), ``K^-T n_s`` in
    pixels. Every event is moved orthogonally onto it; the segment runs between the two extreme
    projections along the line.

    Parameters
    ----------
    obs : Observations
        One window (or any slices); each slice needs at least one event.
    camera : PinholeCamera
        Intrinsics used to go to pixels (without distortion: bearings are undistorted).

    Returns
    -------
    a, b : ndarray, shape (S, 2)
        Segment endpoints in pixels.

    Raises
    ------
    DegenerateError
        If a slice has no event.
    """
    S = obs.n_slices
    cnt = obs.events_per_slice()
    if S == 0 or np.any(cnt == 0):
        raise DegenerateError(f"event_segments: slice(s) {np.flatnonzero(cnt == 0)[:10].tolist()} "
                              f"have no event (of {S} slices)")
    uv = camera.without_distortion().normalized_to_pixels(obs.event_bearing[:, :2], distort=False)
    lp = camera.normalized_line_to_pixel_line(obs.slice_normal)            # (S, 3)
    lp = lp / np.linalg.norm(lp[:, :2], axis=1)[:, None]                   # unit normal (a, b)
    normal = lp[:, :2]
    direc = np.stack([-normal[:, 1], normal[:, 0]], axis=1)                 # along the line
    origin = -lp[:, 2:3] * normal                                           # closest point to (0, 0)
    es = obs.event_slice
    s = np.einsum("ij,ij->i", uv - origin[es], direc[es])
    lo = np.full(S, np.inf)
    hi = np.full(S, -np.inf)
    np.minimum.at(lo, es, s)
    np.maximum.at(hi, es, s)
    return origin + lo[:, None] * direc, origin + hi[:, None] * direc


def _line_points(lines: Lines3D, idx: NDArray[np.int64]) -> tuple[Array, Array]:
    """Two points 1 m apart on each line ``idx`` (closest point to the origin and one along d)."""
    p = lines.closest_points()[idx]
    return p, p + lines.d[idx]


def _to_pose(cp: Any) -> Pose:
    R = np.asarray(cp.R, float)
    U, _, Vt = np.linalg.svd(R)  # PoseLib's quaternion is unit, but guard rounding
    return Pose(U @ Vt, np.asarray(cp.t, float))


def poselib_pnpl(lines: Lines3D, obs: Observations, camera: PinholeCamera, *,
                 max_epipolar_error: float = 4.0, ransac: dict[str, Any] | None = None,
                 bundle: dict[str, Any] | None = None, seed: int = 0,
                 return_info: bool = False) -> list[Pose] | tuple[list[Pose], dict[str, Any]]:
    """PoseLib's robust PnL with bundle refinement on segments made from the events.

    Parameters
    ----------
    lines : Lines3D
        World lines (``L``).
    obs : Observations
        One window; each slice becomes one 2D-3D line correspondence.
    camera : PinholeCamera
        Intrinsics (PoseLib gets a ``PINHOLE`` camera with the same ``fx, fy, cx, cy``).
    max_epipolar_error : float
        PoseLib's inlier threshold for lines (pixels; sum of both endpoint distances).
    ransac, bundle : dict, optional
        Extra PoseLib ``RansacOptions`` / ``BundleOptions`` entries.
    seed : int
        RANSAC seed (results are deterministic given it).

    Returns
    -------
    list of Pose
        One pose (PoseLib returns a single estimate); with ``return_info`` also PoseLib's info
        dict (``num_inliers``, ``iterations``, ...).

    Raises
    ------
    DegenerateError
        Fewer than 3 slices.
    """
    import poselib

    _check(lines, obs)
    if obs.n_slices < 3:
        raise DegenerateError(f"poselib_pnpl needs at least 3 slices, found {obs.n_slices}")
    a, b = event_segments(obs, camera)
    P, Q = _line_points(lines, obs.slice_line)
    cam = {"model": "PINHOLE", "width": int(camera.width or 0), "height": int(camera.height or 0),
           "params": [camera.fx, camera.fy, camera.cx, camera.cy]}
    ropt = {"max_epipolar_error": float(max_epipolar_error), "seed": int(seed)}
    ropt.update(ransac or {})
    pose, info = poselib.estimate_absolute_pose_pnpl(np.zeros((0, 2)), np.zeros((0, 3)), a, b, P, Q,
                                                     cam, ropt, dict(bundle or {}))
    out = [_to_pose(pose)]
    return (out, info) if return_info else out


def poselib_p3ll(lines: Lines3D, obs: Observations, slices: Any = None) -> list[Pose]:
    """PoseLib's minimal P3L solver on three slices, candidates ranked over every event of ``obs``.

    Parameters
    ----------
    lines : Lines3D
    obs : Observations
        One window.
    slices : array-like of 3 int, optional
        Which slices feed the minimal solver (default: the first three of distinct lines).

    Raises
    ------
    DegenerateError
        If fewer than three distinct lines are observed or the solver returns no solution.
    """
    import poselib

    _check(lines, obs)
    if slices is None:
        _, first = np.unique(obs.slice_line, return_index=True)
        slices = np.sort(first)[:3]
    slices = np.asarray(slices, dtype=np.int64)
    if slices.shape != (3,) or np.unique(obs.slice_line[slices]).size != 3:
        raise DegenerateError(f"poselib_p3ll needs 3 slices of distinct lines, found {slices.tolist()}")
    li = obs.slice_line[slices]
    X, _ = _line_points(lines, li)
    sols = poselib.p3ll(np.ascontiguousarray(obs.slice_normal[slices]), X, lines.d[li])
    poses = []
    for cp in sols:
        R = np.asarray(cp.R, float)
        if np.all(np.isfinite(R)) and np.all(np.isfinite(cp.t)):
            poses.append(_to_pose(cp))
    if not poses:
        raise DegenerateError("poselib.p3ll returned no real solution")
    return rank_poses(lines, obs, poses, orth_weight=0.0)[0]


def plucker_dlt(lines: Lines3D, obs: Observations, normalize: bool = True) -> list[Pose]:
    """Linear Plücker DLT PnL from the slices' event-plane normals (see the module docstring).

    Parameters
    ----------
    lines : Lines3D
    obs : Observations
        One window (slices treated as one instant).
    normalize : bool
        Translate the lines' closest points to their centroid and scale to unit mean distance
        before solving (undone afterwards); without it the DLT is badly conditioned.

    Returns
    -------
    list of Pose
        One pose.

    Raises
    ------
    DegenerateError
        Fewer than 9 distinct lines, or a rank-deficient system.
    """
    _check(lines, obs)
    li = obs.slice_line
    if np.unique(li).size < 9:
        raise DegenerateError(f"plucker_dlt needs slices of at least 9 distinct lines "
                              f"(18 unknowns, 2 equations per line), found {np.unique(li).size}")
    d, m = lines.d[li], lines.m[li]
    c, s = np.zeros(3), 1.0
    if normalize:
        used = np.unique(li)
        p = lines.closest_points()[used]
        c = p.mean(axis=0)
        s = float(np.mean(np.linalg.norm(p - c, axis=1))) or 1.0
        m = (m - np.cross(c, d)) / s            # moment about c, in units of s
    L = np.concatenate([m, d], axis=1)          # (S, 6): n ~ M L with M = [R | E]
    n = obs.slice_normal
    # M L = (L^T kron I3) vec_F(M); rows [n]x (L^T kron I3)
    K = np.einsum("sj,ik->sijk", L, np.eye(3)).reshape(len(L), 3, 18)   # K[s, i, 3j+k] = L_j delta_ik
    A = (skew(n) @ K).reshape(-1, 18)
    _, sv, Vt = np.linalg.svd(A, full_matrices=False)
    if sv[-2] <= 1e-12 * sv[0]:
        raise DegenerateError("plucker_dlt: the line system has a multi-dimensional null space")
    M = Vt[-1].reshape(6, 3).T                  # vec_F(M) -> (3, 6)
    Rh, Eh = M[:, :3], M[:, 3:]
    if np.linalg.det(Rh) < 0:
        Rh, Eh = -Rh, -Eh
    U, sig, Wt = np.linalg.svd(Rh)
    R = U @ Wt
    Eh = Eh / sig.mean()
    T = Eh @ R.T                                # [t]x
    t_n = 0.5 * np.array([T[2, 1] - T[1, 2], T[0, 2] - T[2, 0], T[1, 0] - T[0, 1]])
    t = s * t_n - R @ c
    return [Pose(R, t)]
