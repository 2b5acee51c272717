"""vel_opt: nonlinear least-squares (omega, v) on the collinearity of every event at its own time.

Times are absolute seconds; ``tau = t - t0`` with ``t0`` a keyword (default ``obs.t0``), the time
of the given pose. Residual of event ``e`` at ``tau``: its distance to the line's image at ``tau``,
``r_e = h . l / |l_xy|`` with ``l = Q m_c0 + tau v x (Q a0)``, ``Q = exp([omega]x tau)``,
``a0 = R0 d``, ``m_c0 = R0 m + [t0]x R0 d`` (exact constant-velocity model, no linearisation).
Minimised by a compiled Levenberg-Marquardt (:func:`eventgeom.solvers._kernels.velocity_lm`) with the analytic
Jacobian ``dl/domega = -([Q m_c0]x + tau [v]x [Q a0]x) J_l(omega tau) tau``,
``dl/dv = -tau [Q a0]x``, both from one compiled call per evaluation
(:func:`eventgeom.solvers._kernels.velocity_residuals_jacobian`); initialised from
:func:`~eventgeom.solvers.vel_lin`.

Minimal data: six unknowns, two independent rows per line and window at ``tau != 0``: three lines in one
window besides ``t0`` for the optimisation; the start from ``vel_lin`` (or the check, when ``init`` is
given) needs 3 lines in 2 windows — the same. Entry point :func:`vel_opt`.
"""

from __future__ import annotations

from typing import Any, Literal, overload

import numpy as np

from ..errors import DegenerateError
from ..geometry import Pose, Velocity
from ..lines import Lines3D
from ..observations import Observations
from ._common import SolveInfo, _kernels  # compiled, imported on first use
from ._vel_lin import check_velocity_problem, vel_lin, velocity_verdict

#: Relative step / cost-decrease tolerance of the refinement.
LM_TOL = 1e-12

__all__ = ["vel_opt"]


@overload
def vel_opt(
    lines: Lines3D, obs: Observations, pose: Pose, init: Velocity | None = ...,
    return_info: Literal[False] = ..., *, max_nfev: int = ..., residual: str = ..., t0: float | None = ...,
) -> list[Velocity]: ...


@overload
def vel_opt(
    lines: Lines3D, obs: Observations, pose: Pose, init: Velocity | None = ..., *,
    return_info: Literal[True], max_nfev: int = ..., residual: str = ..., t0: float | None = ...,
) -> tuple[list[Velocity], SolveInfo]: ...


def vel_opt(lines: Lines3D, obs: Observations, pose: Pose, init: Velocity | None = None,
            return_info: bool = False, max_nfev: int = 100, residual: str = "distance", *,
            t0: float | None = None) -> list[Velocity] | tuple[list[Velocity], SolveInfo]:
    """Refine (omega, v) on every event's point-to-line distance at its own timestamp.

    Parameters
    ----------
    lines : Lines3D
    obs : Observations
        All windows; ``event_time`` (absolute seconds) is used per event.
    pose : Pose
        World-to-camera pose at ``t0``.
    init : Velocity, optional
        Start; default :func:`vel_lin`.
    return_info : bool
        Also return a :class:`~eventgeom.solvers.SolveInfo`: condition of the final Jacobian, and in
        ``detail`` the 1-sigma ``std_omega`` (rad/s, (3,)) and ``std_v`` (m/s, (3,)) from
        ``s^2 (J'J)^-1`` (``s^2`` the residual variance) and ``rel_std``, the larger of
        ``|std_omega|/|omega|`` and ``|std_v|/|v|``: a velocity not determined by the data (few lines
        of a plane seen head-on, little motion for the noise) shows as a large ``rel_std``;
        ``reliable`` is ``rel_std < REL_STD_MAX`` (:func:`~eventgeom.solvers.vel_lin.velocity_verdict`).
    residual : {"distance", "algebraic"}
        ``"distance"`` (default): each event's point-to-line distance, the maximum-likelihood
        residual under pixel noise. ``"algebraic"``: ``h . l`` as the reference does (its lines
        unnormalised, so each line weighs by its scale); less accurate, kept for fidelity.
    t0 : float, optional
        Reference time (absolute seconds) of ``pose``, ``init`` and the result; default ``obs.t0``.

    Returns
    -------
    list of Velocity
        The refined velocity (never worse than the start by the residual).

    Raises
    ------
    ValueError
        A non-finite ``t0`` or one far from every slice time.
    DegenerateError
        Below the minimal data (module docstring), or all times equal to ``t0``.
    """
    t0 = check_velocity_problem(lines, obs, pose, "vel_opt", t0)
    if residual not in ("distance", "algebraic"):
        raise ValueError(f"vel_opt: residual must be 'distance' or 'algebraic', found {residual!r}")
    geometric = residual == "distance"
    if init is None:
        init = vel_lin(lines, obs, pose, t0=t0)[0]
    elif not isinstance(init, Velocity):
        raise TypeError(f"vel_opt: init must be a Velocity or None, found {type(init).__name__}")
    d = lines.d[obs.slice_line]
    m = lines.m[obs.slice_line]
    a0 = d @ pose.R.T
    m0 = m @ pose.R.T + np.cross(pose.t, a0)

    tau = obs.event_time - t0  # absolute times minus t0, once, in float64, before any product
    args = (np.ascontiguousarray(a0), np.ascontiguousarray(m0), obs.event_slice, obs.event_bearing, tau)
    x0 = np.ascontiguousarray(np.concatenate([init.omega, init.v]), dtype=float)
    x, cost, cost0, nfev, converged = _kernels.velocity_lm(*args, x0, geometric, int(max_nfev), LM_TOL)
    if not (np.all(np.isfinite(x)) and cost <= cost0):
        x = x0
    out = [Velocity(x[:3], x[3:])]
    if return_info:
        r, J = _kernels.velocity_residuals_jacobian(*args, x, geometric)
        _, sv, Vt = np.linalg.svd(_kernels.qr_r(J))  # J's singular values, from its 6 x 6 triangular factor
        cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
        if not np.isfinite(cond):
            raise DegenerateError("vel_opt: singular Jacobian")
        dof = max(r.shape[0] - 6, 1)
        std = np.sqrt((r @ r) / dof * np.sum((Vt / sv[:, None]) ** 2, axis=0))  # sqrt diag(s^2 (J'J)^-1)
        detail = {"nfev": int(nfev), "converged": bool(converged), **_uncertainty(x, std)}
        ok, reasons = velocity_verdict(detail["rel_std"])
        return out, SolveInfo(np.array([float(r @ r)]), cond, 1, detail, reliable=ok, reasons=reasons)
    return out


def _uncertainty(x: np.ndarray, std: np.ndarray) -> dict[str, Any]:
    """Standard deviations of (omega, v) and their size relative to the estimate."""
    so, sv = std[:3], std[3:]
    rel = max(float(np.linalg.norm(so) / max(np.linalg.norm(x[:3]), 1e-300)),
              float(np.linalg.norm(sv) / max(np.linalg.norm(x[3:]), 1e-300)))
    return {"std_omega": so, "std_v": sv, "rel_std": rel}

