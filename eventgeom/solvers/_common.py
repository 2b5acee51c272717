"""Shared pieces of the solver wrappers: input checks, translation by least squares, the pose cost
used for ranking, and the Levenberg-Marquardt pose polish.

The pose cost of ``(R, t)`` on one instant's observations is::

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
from scipy.optimize import least_squares

from ..errors import DegenerateError
from ..geometry import Pose, cross3, skew, so3_exp, so3_left_jacobian
from ..lines import Lines3D
from ..observations import Observations

__all__ = ["SolveInfo", "check_problem", "translation_lsq", "translations_lsq", "pose_cost", "pose_costs",
           "pose_residuals", "refine_pose", "rank_poses", "ORTH_WEIGHT"]

Array = NDArray[np.float64]

#: Default weight of the orthogonality rows beside the per-event distances in the pose cost.
#: The normals are fitted from the same events, so the distances alone are the maximum-likelihood
#: cost under pixel noise; weight 1 double counts the events and costs accuracy (measured on the
#: reference protocol: 0.081 vs 0.054 degrees median), 0.1 keeps orthogonality as a weak
#: regulariser at no measurable cost (0.0546 vs 0.0542 degrees).
ORTH_WEIGHT = 0.1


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
    """

    costs: Array
    condition: float
    n_candidates: int
    detail: dict[str, Any] = field(default_factory=dict)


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


def _event_geometry(lines: Lines3D, obs: Observations, R: Array) -> tuple[Array, Array]:
    d = lines.d[obs.slice_line]
    m = lines.m[obs.slice_line]
    return d @ R.T, m @ R.T


def translation_lsq(lines: Lines3D, obs: Observations, R: Any) -> tuple[Array, float]:
    """Translation from the collinearity rows given the rotation, by linear least squares.

    ``((R d) x h) . t = -h . (R m)`` for every event (all taken at one instant).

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
    a, b = _event_geometry(lines, obs, R)
    es, h = obs.event_slice, obs.event_bearing
    A = cross3(a[es], h)
    y = -np.einsum("ei,ei->e", h, b[es])
    # 3 unknowns: QR of the (E, 3) rows is as accurate as lstsq and cheaper
    Qf, Rf = np.linalg.qr(A)
    diag = np.abs(np.diag(Rf)) if Rf.shape[0] == 3 else np.zeros(3)
    if diag.min() <= 1e-10 * max(diag.max(), 1e-300):
        raise DegenerateError("the collinearity rows do not determine the translation (rank < 3): "
                              "too few lines, or all lines concurrent")
    t = np.linalg.solve(Rf, Qf.T @ y)
    r = A @ t - y
    return t, float(r @ r)


def translations_lsq(lines: Lines3D, obs: Observations, Rs: Any) -> Array:
    """Batched :func:`translation_lsq` for candidate rotations ``Rs`` (K, 3, 3) -> ``t`` (K, 3).

    Normal equations plus one step of iterative refinement (as accurate as a QR solve here).
    Candidates whose rows do not determine ``t`` get NaN translations.
    """
    Rs = np.asarray(Rs, float)
    es, h = obs.event_slice, obs.event_bearing
    sl = obs.slice_line[es]
    a = np.einsum("kij,ej->kei", Rs, lines.d[sl])
    b = np.einsum("kij,ej->kei", Rs, lines.m[sl])
    A = cross3(a, h[None])
    y = -np.einsum("ei,kei->ke", h, b)
    G = np.einsum("kei,kej->kij", A, A)
    ev = np.linalg.eigvalsh(G)
    ok = ev[:, 0] > 1e-20 * np.maximum(ev[:, 2], 1e-300)
    G[~ok] = np.eye(3)
    t = np.linalg.solve(G, np.einsum("kei,ke->ki", A, y)[..., None])[..., 0]
    r = y - np.einsum("kei,ki->ke", A, t)
    t = t + np.linalg.solve(G, np.einsum("kei,ke->ki", A, r)[..., None])[..., 0]
    t[~ok] = np.nan
    return t


def pose_costs(lines: Lines3D, obs: Observations, Rs: Any, ts: Any, orth_weight: float = ORTH_WEIGHT) -> Array:
    """Batched pose cost of candidates ``Rs`` (K, 3, 3), ``ts`` (K, 3) -> (K,) (NaN -> inf)."""
    Rs, ts = np.asarray(Rs, float), np.asarray(ts, float)
    d = lines.d[obs.slice_line]
    a = np.einsum("kij,sj->ksi", Rs, d)
    l = np.einsum("kij,sj->ksi", Rs, lines.m[obs.slice_line]) + cross3(ts[:, None, :], a)
    le = l[:, obs.event_slice]
    dist = np.einsum("ei,kei->ke", obs.event_bearing, le) / np.hypot(le[..., 0], le[..., 1])
    orth = np.einsum("si,ksi->ks", obs.slice_normal, a)
    c = np.einsum("ke,ke->k", dist, dist) + orth_weight**2 * np.einsum("ks,ks->k", orth, orth)
    return np.where(np.isfinite(c), c, np.inf)


def pose_residuals(lines: Lines3D, obs: Observations, R: Array, t: Array,
                   orth_weight: float = ORTH_WEIGHT) -> Array:
    """Residual vector ``[dist_e (E), w n_s . R d_s (S)]`` of the pose cost."""
    a, b = _event_geometry(lines, obs, R)
    l = (b + cross3(t[None, :], a))[obs.event_slice]
    dist = np.einsum("ei,ei->e", obs.event_bearing, l) / np.hypot(l[:, 0], l[:, 1])
    orth = np.einsum("si,si->s", obs.slice_normal, a)
    return np.concatenate([dist, orth_weight * orth])


def pose_cost(lines: Lines3D, obs: Observations, pose: Pose, orth_weight: float = ORTH_WEIGHT) -> float:
    """The pose cost (module docstring) of ``pose`` on one instant's observations."""
    r = pose_residuals(lines, obs, pose.R, pose.t, orth_weight)
    return float(r @ r)


def rank_poses(lines: Lines3D, obs: Observations, poses: list[Pose],
               orth_weight: float = ORTH_WEIGHT) -> tuple[list[Pose], Array]:
    """Sort ``poses`` by the pose cost, best first; returns ``(poses, costs)``."""
    costs = np.array([pose_cost(lines, obs, p, orth_weight) for p in poses])
    order = np.argsort(costs, kind="stable")
    return [poses[i] for i in order], costs[order]


def refine_pose(lines: Lines3D, obs: Observations, pose: Pose, orth_weight: float = ORTH_WEIGHT,
                max_nfev: int = 50) -> Pose:
    """Levenberg-Marquardt polish of ``pose`` on the pose cost (analytic Jacobian).

    Parameters ``x = (phi, t)`` with ``R = exp([phi]x) R_init``; the result is never worse than
    the start (the start is returned if the optimiser fails to decrease the cost).
    """
    R0 = pose.R
    d = lines.d[obs.slice_line]
    m = lines.m[obs.slice_line]
    es, h, n = obs.event_slice, obs.event_bearing, obs.slice_normal
    w = float(orth_weight)

    def unpack(x: Array) -> tuple[Array, Array]:
        return so3_exp(x[:3]) @ R0, x[3:]

    def fun(x: Array) -> Array:
        R, t = unpack(x)
        return pose_residuals(lines, obs, R, t, w)

    def jac(x: Array) -> Array:
        R, t = unpack(x)
        Jl = so3_left_jacobian(x[:3])
        a, b = d @ R.T, m @ R.T
        l = b + cross3(t[None, :], a)
        # dl/dphi = -([b]x + [t]x [a]x) Jl ; dl/dt = -[a]x   (per slice)
        dl_dphi = -(skew(b) + skew(t)[None] @ skew(a)) @ Jl
        dl_dt = -skew(a)
        le = l[es]
        s2 = le[:, 0] ** 2 + le[:, 1] ** 2
        s = np.sqrt(s2)
        hl = np.einsum("ei,ei->e", h, le)
        g = h / s[:, None]
        g[:, :2] -= (hl / (s2 * s))[:, None] * le[:, :2]  # d dist / d l
        J = np.empty((es.shape[0] + d.shape[0], 6))
        J[: es.shape[0], :3] = np.einsum("ei,eij->ej", g, dl_dphi[es])
        J[: es.shape[0], 3:] = np.einsum("ei,eij->ej", g, dl_dt[es])
        # d (n . a) / dphi = (a x n)' Jl
        J[es.shape[0]:, :3] = w * cross3(a, n) @ Jl
        J[es.shape[0]:, 3:] = 0.0
        return J

    x0 = np.concatenate([np.zeros(3), pose.t])
    r0 = fun(x0)
    try:
        sol = least_squares(fun, x0, jac=jac, method="lm", max_nfev=max_nfev, xtol=1e-15, ftol=1e-15,
                            gtol=1e-15)
    except (ValueError, np.linalg.LinAlgError):  # pragma: no cover - defensive
        return pose
    if not np.all(np.isfinite(sol.x)) or 2 * sol.cost > r0 @ r0:
        return pose
    R, t = unpack(sol.x)
    return Pose(R, t)
