"""vel_lin: linear angular and linear velocity given the pose at ``t0``.

Times are absolute seconds; with ``tau = t - t0`` (``t0``: keyword, default ``obs.t0``) the
constant-velocity model is ``R(tau) = exp([omega]x tau) R0``, ``t(tau) = exp([omega]x tau) t_0 + v tau``.

First-order orthogonality ``n.R0 d + tau omega.((R0 d) x n) = 0`` over every slice gives ``omega`` by
least squares; then the collinearity rows of every event at its own time, ``h.Q m_c0 + tau v.((Q R0 d) x h)
= 0`` with ``Q = exp([omega]x tau)``, give ``v`` by least squares. The only approximation is the first-order
rotation in the ``omega`` rows (bias ``O(|omega| tau)`` relative; see ``notes/velocity.md``).

Minimal data: **3 lines** seen in **2 windows** (one at ``t0``, one later; slices at ``tau = 0`` carry no
information on ``omega``, and the rows of one line at different times are nearly parallel, so a line counts
once); ``v`` then has 6 >= 3 rows; every slice needs >= 2 events. Entry point :func:`vel_lin`;
:func:`velocity_verdict` and :data:`REL_STD_MAX` give the ``reliable`` verdict.
"""

from __future__ import annotations

from typing import Any, Literal, overload

import numpy as np

from ..constraints import omega_rows, v_rows
from ..errors import DegenerateError
from ..geometry import Pose, Velocity
from ..lines import Lines3D
from ..observations import Observations
from ._common import SolveInfo, check_problem

__all__ = ["vel_lin", "MIN_LINES", "T0_FAR", "REL_STD_MAX", "velocity_verdict"]

MIN_LINES = 3

#: ``t0`` may lie at most this many times the slices' time span away from the nearest slice time
#: (an extrapolation over more windows than this is taken for a ``t0`` left unset on an absolute clock).
T0_FAR = 100.0

#: A velocity is reliable when its 1-sigma uncertainty is below this fraction of the estimate, for both
#: omega and v (``SolveInfo.detail["rel_std"]``; measured in ``notes/velocity.md``: no vel_opt result
#: under it was more than 10 % wrong on planar and 3D scenes at 1 px).
REL_STD_MAX = 0.1


def velocity_verdict(rel_std: float) -> tuple[bool, tuple[str, ...]]:
    """``(reliable, reasons)`` of a velocity from its relative uncertainty (see :data:`REL_STD_MAX`)."""
    if rel_std < REL_STD_MAX:
        return True, ()
    return False, (f"uncertainty: 1 sigma = {100 * rel_std:.3g} % of the velocity > {100 * REL_STD_MAX:g} % (the "
                   "data do not determine it: few lines, a plane seen head-on, or little motion for the noise)",)


def _lstsq_svd(A: np.ndarray, b: np.ndarray, what: str) -> tuple[np.ndarray, float]:
    x, _, rank, sv = np.linalg.lstsq(A, b, rcond=None)
    if rank < A.shape[1] or sv[-1] <= 1e-10 * sv[0]:
        raise DegenerateError(f"vel_lin: the {what} rows do not determine it (rank {rank} < "
                              f"{A.shape[1]}): need >= 3 lines seen in >= 2 windows")
    return x, float(sv[0] / sv[-1])


def _lstsq(A: np.ndarray, b: np.ndarray, what: str) -> tuple[np.ndarray, float]:
    """Least squares for 3 unknowns by the normal equations plus one refinement step (for the
    many well-conditioned event rows; the few, time-scaled omega rows use the SVD)."""
    G = A.T @ A
    ev = np.linalg.eigvalsh(G)
    cond = float(np.sqrt(ev[-1] / ev[0])) if ev[0] > 0 else float("inf")
    if not cond < 1e10:
        raise DegenerateError(f"vel_lin: the {what} rows do not determine it (condition {cond:.3g}): need "
                              ">= 3 lines seen in >= 2 windows")
    x = np.linalg.solve(G, A.T @ b)
    x = x + np.linalg.solve(G, A.T @ (b - A @ x))
    return x, cond


def check_velocity_problem(lines: Any, obs: Any, pose: Any, solver: str, t0: Any = None) -> float:
    """Checks shared by the velocity solvers; returns the reference time ``t0`` (float, seconds).

    Raises
    ------
    TypeError
        Wrong argument types.
    ValueError
        A non-finite ``t0``, or ``t0`` farther than :data:`T0_FAR` slice-time spans from the data
        (times on an absolute clock with ``t0`` left at 0?).
    DegenerateError
        Too few lines, all times equal to ``t0``, or fewer than 3 lines seen at ``tau != 0``.
    """
    check_problem(lines, obs, solver=solver, min_lines=MIN_LINES)
    if not isinstance(pose, Pose):
        raise TypeError(f"{solver}: pose must be a Pose, found {type(pose).__name__}")
    if t0 is None:
        t0 = obs.t0
    try:
        t0 = float(t0)
    except (TypeError, ValueError):
        raise ValueError(f"{solver}: t0 must be a number (absolute seconds), found {t0!r}") from None
    if not np.isfinite(t0):
        raise ValueError(f"{solver}: t0 must be finite, found {t0!r}")
    tau = obs.slice_time - t0
    span = float(np.ptp(obs.slice_time))
    near = float(np.min(np.abs(tau)))
    if span > 0 and near > T0_FAR * span:
        raise ValueError(f"{solver}: t0 = {t0!r} s is {near:.6g} s from the nearest slice time but the slices span "
                         f"only {span:.3g} s; times are absolute: pass t0 (or Observations(..., t0=...)) = the "
                         "time of the given pose")
    moving = np.unique(obs.slice_line[tau != 0])
    if moving.size == 0 and np.all(obs.event_time == t0):
        raise DegenerateError(f"{solver}: every slice and event time equals t0 = {t0!r} s: no line observed "
                              "at a time other than t0, no motion to estimate (one window only?)")
    if moving.size < MIN_LINES:
        raise DegenerateError(f"{solver} needs >= {MIN_LINES} distinct lines observed at a time "
                              f"other than t0 = {t0!r} s; found {moving.size} (one window only?)")
    return t0


@overload
def vel_lin(
    lines: Lines3D, obs: Observations, pose: Pose, return_info: Literal[False] = ..., *,
    t0: float | None = ...,
) -> list[Velocity]: ...


@overload
def vel_lin(
    lines: Lines3D, obs: Observations, pose: Pose, *, return_info: Literal[True], t0: float | None = ...,
) -> tuple[list[Velocity], SolveInfo]: ...


def vel_lin(lines: Lines3D, obs: Observations, pose: Pose, return_info: bool = False, *,
            t0: float | None = None) -> list[Velocity] | tuple[list[Velocity], SolveInfo]:
    """Linear (omega, v) from all windows, given the pose at ``t0``.

    Parameters
    ----------
    lines : Lines3D
    obs : Observations
        All windows; slice and event times in absolute seconds.
    pose : Pose
        World-to-camera pose at ``t0``.
    return_info : bool
        Also return a :class:`~eventgeom.solvers.SolveInfo`: condition = the worse of the two
        least-squares condition numbers; ``detail`` adds the 1-sigma ``std_omega``, ``std_v`` of each
        least-squares step (from its residuals; the first-order bias is not included) and
        ``rel_std``, the larger of ``|std_omega|/|omega|`` and ``|std_v|/|v|`` (large: the data do not
        determine the velocity, e.g. few lines of a plane seen head-on); ``reliable`` is
        ``rel_std < REL_STD_MAX`` (:func:`velocity_verdict`).
    t0 : float, optional
        Reference time (absolute seconds) of ``pose`` and of the constant-velocity model;
        default ``obs.t0``. The solver works with ``tau = t - t0``.

    Returns
    -------
    list of Velocity
        One solution (a list for a uniform solver interface).

    Raises
    ------
    ValueError
        A non-finite ``t0`` or one far from every slice time (see :func:`check_velocity_problem`).
    DegenerateError
        Below the minimal data of the module docstring, or all times equal to ``t0``.
    """
    t0 = check_velocity_problem(lines, obs, pose, "vel_lin", t0)
    A, b = omega_rows(lines, obs, pose, t0)
    omega, c1 = _lstsq_svd(A, b, "angular-velocity")
    A, b = v_rows(lines, obs, pose, omega, t0)
    v, c2 = _lstsq(A, b, "linear-velocity")
    sol = [Velocity(omega, v)]
    if return_info:
        r = A @ v - b
        std_v = _std(A, r)
        Aw, bw = omega_rows(lines, obs, pose, t0)
        std_w = _std(Aw, Aw @ omega - bw)
        rel = max(float(np.linalg.norm(std_w) / max(np.linalg.norm(omega), 1e-300)),
                  float(np.linalg.norm(std_v) / max(np.linalg.norm(v), 1e-300)))
        ok, reasons = velocity_verdict(rel)
        return sol, SolveInfo(np.array([r @ r]), max(c1, c2), 1, {"cond_omega": c1, "cond_v": c2,
                                                                  "std_omega": std_w, "std_v": std_v, "rel_std": rel},
                              reliable=ok, reasons=reasons)
    return sol


def _std(A: np.ndarray, r: np.ndarray) -> np.ndarray:
    """1-sigma of a least-squares solution, ``sqrt(diag(s^2 (A'A)^-1))``, ``s^2 = r'r / (rows - 3)``."""
    _, sv, Vt = np.linalg.svd(A, full_matrices=False)
    s2 = (r @ r) / max(A.shape[0] - A.shape[1], 1)
    with np.errstate(divide="ignore"):
        return np.sqrt(s2 * np.sum((Vt / sv[:, None]) ** 2, axis=0))
