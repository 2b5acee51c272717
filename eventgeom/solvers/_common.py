"""Shared pieces of the solver wrappers: input checks, translation by least squares, the pose cost
used for ranking, and the Levenberg-Marquardt pose polish.

Candidates are ranked with most events in front of the camera first (cheirality,
:func:`front_fractions`), then by the pose cost of ``(R, t)`` on one instant's observations::

    cost = sum_e dist_e(R, t)^2 + w^2 sum_s (n_s . R d_s)^2

with ``dist_e`` the distance of event ``e`` to its projected line in normalised coordinates
(``h . l / |l_xy|``, ``l = R m + [t]x R d``) and ``w = orth_weight``. It is the solvers' own
residual: candidates are ranked by it, never by ground truth.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import DegenerateError
from ..geometry import Pose, cross3, so3_exp
from ..lines import Lines3D
from ..observations import Observations

__all__ = ["SolveInfo", "check_problem", "translation_lsq", "translations_lsq", "pose_cost", "pose_costs",
           "pose_residuals", "pose_condition", "front_fractions", "cheirality_order", "pose_scores", "MIN_FRONT",
           "refine_pose", "rank_poses", "ORTH_WEIGHT"]

Array = NDArray[np.float64]


class _LazyKernels:
    """Stand-in for :mod:`eventgeom.solvers._kernels`, imported on first attribute access through
    :func:`eventgeom.solvers._loader.kernels` (which sets up numba's cache): the compiled kernels pull
    in numba, which ``import eventgeom.solvers`` should not pay for until a solver runs (docs/architecture.md:
    numpy/scipy only at import time). Each attribute is fetched once, then read as a plain attribute."""

    def __getattr__(self, name: str) -> Any:
        from ._loader import kernels

        value = getattr(kernels(), name)
        setattr(self, name, value)
        return value


#: The compiled inner loops (:mod:`eventgeom.solvers._kernels`), imported on first use.
_kernels: Any = _LazyKernels()


def kernels_cached() -> bool:
    """Whether numba's on-disk cache of the solvers' kernels exists where this process caches them
    (beside the sources, or the per-user folder of a read-only install: :mod:`._loader`); else the
    first solve compiles them, about 30 s. Does not import numba."""
    from ._loader import kernels_cached as cached

    return cached()

#: Default weight of the orthogonality rows beside the per-event distances in the pose cost.
#: The normals are fitted from the same events, so the distances alone are the maximum-likelihood
#: cost under pixel noise; weight 1 double counts the events and costs accuracy (measured on the
#: reference protocol: 0.081 vs 0.054 degrees median), 0.1 keeps orthogonality as a weak
#: regulariser at no measurable cost (0.0546 vs 0.0542 degrees).
ORTH_WEIGHT = 0.1
#: Relative step / cost-decrease tolerance of the pose refinement (:func:`refine_pose`).
LM_TOL = 1e-13


@dataclass(frozen=True)
class SolveInfo:
    """Diagnostics returned with ``return_info=True``.

    Attributes
    ----------
    costs : ndarray, shape (K,)
        The solver's own cost of each returned solution (same order as the solutions).
    condition : float
        Condition number of the solver's key linear system (largest over smallest relevant
        singular value; ``inf`` when singular). Large values mean: distrust the result.
    n_candidates : int
        Candidates considered before ranking (e.g. real roots, rotation hypotheses).
    detail : dict
        Solver-specific extras.
    reliable : bool
        The verdict on the best solution: ``False`` when one of ``reasons`` holds (cheirality,
        implausible residual, covariance bound; see :mod:`eventgeom.solvers._verdict`). The rule to
        exclude results by.
    reasons : tuple of str
        Why the best solution is not reliable (empty when it is).
    """

    costs: Array
    condition: float
    n_candidates: int
    detail: dict[str, Any] = field(default_factory=dict)
    reliable: bool = True
    reasons: tuple[str, ...] = ()


def check_problem(lines: Any, obs: Any, *, solver: str, min_lines: int,
                  min_events_per_line: int = 2) -> None:
    """Type and size checks shared by the solvers; raise a clear error naming the solver.

    Raises
    ------
    TypeError
        If ``lines`` / ``obs`` are not :class:`Lines3D` / :class:`Observations`.
    DegenerateError
        Fewer than ``min_lines`` distinct lines with at least ``min_events_per_line`` events.
    """
    if not isinstance(lines, Lines3D):
        raise TypeError(f"{solver}: lines must be a Lines3D, found {type(lines).__name__}")
    if not isinstance(obs, Observations):
        raise TypeError(f"{solver}: obs must be an Observations, found {type(obs).__name__}")
    if obs.n_slices == 0:
        raise DegenerateError(f"{solver}: obs has no slices (an empty window?)")
    if obs.slice_line.max() >= len(lines):
        raise ValueError(f"{solver}: obs.slice_line refers to line {int(obs.slice_line.max())} but "
                         f"lines has only {len(lines)}")
    ev_per_line = np.bincount(obs.slice_line[obs.event_slice], minlength=len(lines))
    n_ok = int(np.count_nonzero(ev_per_line >= min_events_per_line))
    if n_ok < min_lines:
        raise DegenerateError(f"{solver} needs at least {min_lines} distinct lines with >= "
                              f"{min_events_per_line} events each; found {n_ok}")


#: A slice whose events spread along their line less than this many times across it does not
#: determine its event plane (all events at one pixel, a line through the camera centre).
MIN_ELONGATION = 2.0


def usable_slices(obs: Observations) -> NDArray[np.bool_]:
    """Slices whose events determine their event plane, mask (S,).

    With ``l1 <= l2 <= l3`` the eigenvalues of the slice's scatter ``sum h h'`` (unit bearings), the
    events spread along the line by ``sqrt(l2)`` and across it by ``sqrt(l1)``: a slice is usable when
    ``l2 > MIN_ELONGATION^2 l1`` and ``l2 > 1e-12 l3`` (not a point). Its normal is otherwise arbitrary.
    """
    w = _kernels.slice_spread(obs.event_slice, obs.event_bearing, obs.n_slices)
    return (w[:, 1] > MIN_ELONGATION**2 * np.maximum(w[:, 0], 0.0)) & (w[:, 1] > 1e-12 * w[:, 2])


def drop_unusable(obs: Observations, solver: str) -> tuple[Observations, int]:
    """``obs`` without the slices :func:`usable_slices` rejects, and how many were dropped."""
    ok = usable_slices(obs)
    n_bad = int(np.count_nonzero(~ok))
    if n_bad == 0:
        return obs, 0
    if n_bad == obs.n_slices:
        raise DegenerateError(f"{solver}: no slice's events determine an event plane (all events of each slice "
                              "at one point, or lines through the camera centre)")
    return obs.select(ok), n_bad


def _poses_array(x: Any, shape: tuple[int, ...], name: str) -> Array:
    """``x`` as a C-contiguous float array of shape (K, *shape) for the kernels."""
    x = np.ascontiguousarray(x, dtype=float)
    if x.shape[1:] != shape or x.ndim != len(shape) + 1:
        raise ValueError(f"{name} must have shape (K, {', '.join(map(str, shape))}), found {x.shape}")
    return x


def _event_geometry(lines: Lines3D, obs: Observations, R: Array) -> tuple[Array, Array]:
    d = lines.d[obs.slice_line]
    m = lines.m[obs.slice_line]
    return d @ R.T, m @ R.T


def translation_lsq(lines: Lines3D, obs: Observations, R: Any) -> tuple[Array, float]:
    """Translation from the collinearity rows given the rotation, by linear least squares.

    ``((R d) x h) . t = -h . (R m)`` for every event (all taken at one instant); the single-pose
    form of :func:`translations_lsq`.

    Returns
    -------
    t : ndarray, shape (3,)
    cost : float
        Sum of squared algebraic residuals.

    Raises
    ------
    DegenerateError
        If the rows do not determine ``t`` (rank < 3, e.g. all lines through one point with
        the camera centre, or fewer than two lines).
    """
    R = np.asarray(R, float)
    t = translations_lsq(lines, obs, R[None])[0]
    if not np.all(np.isfinite(t)):
        raise DegenerateError("the collinearity rows do not determine the translation (rank < 3): "
                              "too few lines, or all lines concurrent")
    a, b = _event_geometry(lines, obs, R)
    es, h = obs.event_slice, obs.event_bearing
    r = cross3(a[es], h) @ t + np.einsum("ei,ei->e", h, b[es])
    return t, float(r @ r)


def translations_lsq(lines: Lines3D, obs: Observations, Rs: Any) -> Array:
    """Batched :func:`translation_lsq` for candidate rotations ``Rs`` (K, 3, 3) -> ``t`` (K, 3).

    Normal equations plus one step of iterative refinement (as accurate as a QR solve here).
    Candidates whose rows do not determine ``t`` get NaN translations.
    """
    return _kernels.translations(lines.d, lines.m, obs.slice_line, obs.event_slice, obs.event_bearing,
                                 _poses_array(Rs, (3, 3), "Rs"))


def pose_scores(lines: Lines3D, obs: Observations, Rs: Any, ts: Any,
                orth_weight: float = ORTH_WEIGHT) -> tuple[Array, Array]:
    """Pose cost (K,) and front fraction (K,) of candidates ``Rs`` (K, 3, 3), ``ts`` (K, 3) in one
    compiled pass (:func:`pose_costs`, :func:`front_fractions`)."""
    Rs, ts = _poses_array(Rs, (3, 3), "Rs"), _poses_array(ts, (3,), "ts")
    return _kernels.pose_scores(lines.d, lines.m, obs.slice_line, obs.slice_normal, obs.event_slice,
                                obs.event_bearing, Rs, ts, float(orth_weight) ** 2)


def pose_costs(lines: Lines3D, obs: Observations, Rs: Any, ts: Any, orth_weight: float = ORTH_WEIGHT) -> Array:
    """Batched pose cost of candidates ``Rs`` (K, 3, 3), ``ts`` (K, 3) -> (K,) (NaN -> inf)."""
    return pose_scores(lines, obs, Rs, ts, orth_weight)[0]


def front_fractions(lines: Lines3D, obs: Observations, Rs: Any, ts: Any) -> Array:
    """Cheirality: fraction of events whose 3D point lies in front of the camera, per candidate.

    The point of line ``l = R m + [t]x R d`` seen along bearing ``h`` is ``lambda h`` with
    ``lambda = l . (h x a) / |h x a|^2``, ``a = R d``; it is in front when ``lambda > 0``.

    Parameters
    ----------
    Rs : array-like, shape (K, 3, 3)
    ts : array-like, shape (K, 3)

    Returns
    -------
    ndarray, shape (K,)
    """
    return pose_scores(lines, obs, Rs, ts, 0.0)[1]


#: Candidates with at least this fraction of events in front of the camera rank first.
MIN_FRONT = 0.99


def cheirality_order(costs: Any, front: Any) -> NDArray[np.int64]:
    """Ranking used by the pose solvers: candidates with (nearly) every event in front of the camera
    (fraction >= :data:`MIN_FRONT` = 0.99) first, then by cost. (With three lines, where several
    poses fit exactly, 0.99 picks better than a majority rule: 1.2 vs 1.6 degrees median at 1 px.)"""
    costs, front = np.asarray(costs, float), np.asarray(front, float)
    return np.lexsort((costs, front < MIN_FRONT))


def pose_residuals(lines: Lines3D, obs: Observations, R: Array, t: Array,
                   orth_weight: float = ORTH_WEIGHT) -> Array:
    """Residual vector ``[dist_e (E), w n_s . R d_s (S)]`` of the pose cost."""
    return _residuals_jacobian(lines, obs, R, t, orth_weight)[0]


def _residuals_jacobian(lines: Lines3D, obs: Observations, R0: Array, x: Array,
                        orth_weight: float) -> tuple[Array, Array]:
    """Residuals and their Jacobian in ``(phi, t)`` at ``R = exp([phi]x) R0`` (``x`` of length 6),
    or at ``(R0, t)`` itself when ``x`` is a translation (length 3): one compiled call."""
    x = np.asarray(x, dtype=float)
    if x.shape == (3,):
        x = np.concatenate([np.zeros(3), x])
    r, J, _ = _kernels.pose_residuals_jacobian(lines.d, lines.m, obs.slice_line, obs.slice_normal,
                                               obs.event_slice, obs.event_bearing,
                                               np.ascontiguousarray(R0, dtype=float), x, float(orth_weight))
    return r, J


def pose_cost(lines: Lines3D, obs: Observations, pose: Pose, orth_weight: float = ORTH_WEIGHT) -> float:
    """The pose cost (module docstring) of ``pose`` on one instant's observations."""
    return float(pose_costs(lines, obs, pose.R[None], pose.t[None], orth_weight)[0])


def rank_poses(lines: Lines3D, obs: Observations, poses: list[Pose],
               orth_weight: float = ORTH_WEIGHT) -> tuple[list[Pose], Array]:
    """Sort ``poses`` as the solvers do (:func:`cheirality_order`: events in front of the camera
    first, then the pose cost); returns ``(poses, costs)``."""
    if not poses:
        return [], np.zeros(0)
    Rs = np.stack([p.R for p in poses])
    ts = np.stack([p.t for p in poses])
    costs, front = pose_scores(lines, obs, Rs, ts, orth_weight)
    order = cheirality_order(costs, front)
    return [poses[i] for i in order], costs[order]


def pose_condition(lines: Lines3D, obs: Observations, pose: Pose) -> float:
    """Sensitivity of the pose to the events: condition number of the distance Jacobian.

    Columns: rotation (radians, left perturbation) and translation divided by the depth of the
    lines' centroid (so both are dimensionless); rows: every event's point-to-line distance. A
    large value means some pose direction is barely constrained (parallel or concurrent lines,
    lines coplanar with the camera centre): distrust the result. ``inf`` when singular.
    """
    J = _residuals_jacobian(lines, obs, pose.R, pose.t, 0.0)[1][: obs.n_events]
    pts = pose.transform(lines.closest_points()[obs.lines_used])
    J[:, 3:] *= max(float(np.linalg.norm(pts.mean(axis=0))), 1e-12)
    sv = np.linalg.svd(J, compute_uv=False)
    return float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")


def refine_pose(lines: Lines3D, obs: Observations, pose: Pose, orth_weight: float = ORTH_WEIGHT,
                max_nfev: int = 30) -> Pose:
    """Levenberg-Marquardt polish of ``pose`` on the pose cost (analytic Jacobian).

    Parameters ``x = (phi, t)`` with ``R = exp([phi]x) R_init``; the result is never worse than
    the start (the start is returned if the optimiser fails to decrease the cost).

    Jacobian of event ``e`` (line ``l = b + t x a``, ``a = R d``, ``b = R m``, ``g = d dist / d l``):
    ``d dist / d phi = -J_l(phi)' (g x b + (g x t) x a)`` and ``d dist / d t = -(g x a)``; of the
    orthogonality residual ``n . a``: ``J_l(phi)' (a x n)`` and 0. Residuals and Jacobian come from
    one compiled call (:func:`eventgeom.solvers._kernels.pose_residuals_jacobian`); the optimiser is
    compiled too (:func:`eventgeom.solvers._kernels.pose_lm`, Marquardt scaling, Nielsen damping).
    """
    R0 = np.ascontiguousarray(pose.R, dtype=float)
    x, cost, cost0, _ = _kernels.pose_lm(lines.d, lines.m, obs.slice_line, obs.slice_normal, obs.event_slice,
                                         obs.event_bearing, R0, np.ascontiguousarray(pose.t, dtype=float),
                                         float(orth_weight), int(max_nfev), LM_TOL)
    if not np.all(np.isfinite(x)) or not cost <= cost0:
        return pose
    return Pose(so3_exp(x[:3]) @ R0, x[3:])
