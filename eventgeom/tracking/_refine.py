"""Fast joint pose-velocity refinement for tracking: Huber IRLS Gauss-Newton on the compiled residuals.

The same cost, parametrisation ``(delta, t, omega, v)`` about ``t0`` (left rotation perturbation),
residuals (every event's distance to its line's image at its own time) and covariance/verdict as
:func:`eventgeom.solvers.refine_pose_velocity` with ``loss="huber"``, solved by a few re-weighted
Gauss-Newton steps on 12 x 12 normal equations instead of scipy's trust region (which forms an SVD
of the whole Jacobian per step: ~40x slower on a window of 10k events). Entry point :func:`refine`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..errors import DegenerateError
from ..geometry import Pose, Velocity, so3_exp
from ..lines import Lines3D
from ..observations import Observations
from ..solvers import SolveInfo
from ..solvers._common import MIN_FRONT
from ..solvers._joint import _inv_psd, _jk
from ..solvers._vel_lin import velocity_verdict
from ..solvers._verdict import ROTATION_BOUND_DEG, TRANSLATION_BOUND_REL
from . import _kernels

__all__ = ["refine", "residuals", "log_rotation"]

Array = NDArray[np.float64]


def residuals(lines: Lines3D, obs: Observations, R0: Array, x: Array, t0: float) -> tuple[Array, Array]:
    """Residuals (E,) (normalised) and Jacobian (E, 12) at ``x = (delta, t, omega, v)`` about ``R0``."""
    r, J, _ = _jk().joint_residuals_jacobian(
        lines.d, lines.m, obs.slice_line, obs.slice_normal, obs.event_slice, obs.event_bearing,
        obs.event_time - t0, obs.slice_time - t0, np.zeros(obs.n_slices), np.ascontiguousarray(R0),
        np.ascontiguousarray(x), 0.0)
    return r, J


def _info(lines: Lines3D, obs: Observations, pose: Pose, vel: Velocity, t0: float, A: Array, Ip: Array,
          sw: float, swr2: float, focal: float) -> SolveInfo:
    """Covariance ``s^2 (A + Ip)^-1`` (``A = J'WJ``, ``Ip`` the prior's information in the same units,
    ``s^2 = sum w r^2 / (sum w - 12)``) and the joint refinement's verdict: cheirality, 3-sigma rotation
    and camera-centre bounds, the velocity's relative std."""
    s2 = swr2 / max(sw - 12.0, 1.0)
    inv = _inv_psd(A + Ip)
    reasons = []
    if inv is None:
        cov = np.full((12, 12), np.inf)
        reasons.append("singular Jacobian: the data do not determine the pose and velocity")
        rb = tb = rel = float("inf")
    else:
        cov = s2 * inv
        rb = float(np.degrees(3.0 * np.sqrt(max(np.linalg.eigvalsh(cov[:3, :3])[-1], 0.0))))
        Jc = -pose.R.T @ np.concatenate([np.cross(np.eye(3), pose.t), np.eye(3)], axis=1)
        tb = float(3.0 * np.sqrt(max(np.linalg.eigvalsh(Jc @ cov[:6, :6] @ Jc.T)[-1], 0.0)))
        std = np.sqrt(np.maximum(np.diag(cov), 0.0))
        rel = max(float(np.linalg.norm(std[6:9]) / max(np.linalg.norm(vel.omega), 1e-300)),
                  float(np.linalg.norm(std[9:12]) / max(np.linalg.norm(vel.v), 1e-300)))
    front, depth = _stats(lines, obs, pose, vel, t0)
    if not front >= MIN_FRONT:
        reasons.append(f"cheirality: {100 * (1 - front):.0f} % of the events are behind the camera")
    if inv is not None:
        if not rb <= ROTATION_BOUND_DEG:
            reasons.append(f"rotation bound: 3 sigma = {rb:.3g} deg > {ROTATION_BOUND_DEG} deg")
        if not tb <= TRANSLATION_BOUND_REL * max(depth, 1e-300):
            reasons.append(f"translation bound: 3 sigma = {tb:.3g} > {TRANSLATION_BOUND_REL} x the distance to the "
                           f"lines ({depth:.3g})")
        reasons.extend(velocity_verdict(rel)[1])
    detail = {"covariance": cov, "sigma": float(np.sqrt(s2)), "sigma_px": float(np.sqrt(s2)) * focal,
              "rotation_bound_deg": rb, "translation_bound": tb, "rel_std": rel, "front": front, "depth": depth}
    return SolveInfo(np.zeros(1), float("nan"), 1, detail, not reasons, tuple(reasons))


def log_rotation(R: Array) -> Array:
    """Rotation vector(s) of ``R`` (..., 3, 3) away from 180 deg (atan2 of the skew part and the trace): a
    fast :func:`~eventgeom.geometry.so3_log` for the small relative rotations of one tracking step."""
    w = 0.5 * np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    s = np.linalg.norm(w, axis=-1)
    c = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    th = np.arctan2(s, c)
    k = np.where(s > 1e-12, th / np.maximum(s, 1e-300), 1.0 + s * s / 6.0)
    return w * k[..., None]


def _stats(lines: Lines3D, obs: Observations, pose: Pose, vel: Velocity, t0: float,
           max_events: int = 500) -> tuple[float, float]:
    """Fraction of events in front of the camera (at their slices' times) and the median event depth,
    on at most ``max_events`` evenly spaced events (as ``_front_fraction`` and ``event_depth``)."""
    E = obs.n_events
    idx = np.arange(0, E, max(1, E // max_events))
    es, h = obs.event_slice[idx], obs.event_bearing[idx]
    Rs, ts = pose.at_times(obs.slice_time, vel, t0)
    a = np.einsum("sij,sj->si", Rs, lines.d[obs.slice_line])
    l = np.einsum("sij,sj->si", Rs, lines.m[obs.slice_line]) + np.cross(ts, a)
    ha = np.cross(h, a[es])
    front = float(np.mean(np.einsum("ei,ei->e", l[es], ha) > 0)) if idx.size else float("nan")
    a0 = (lines.d[obs.slice_line] @ pose.R.T)[es]
    l0 = (lines.m[obs.slice_line] @ pose.R.T)[es] + np.cross(pose.t, a0)
    hxa = np.cross(h, a0)
    lam = np.einsum("ei,ei->e", l0, hxa) / np.maximum(np.einsum("ei,ei->e", hxa, hxa), 1e-300)
    depth = float(np.median(np.abs(lam) * np.linalg.norm(h, axis=1))) if idx.size else float("nan")
    return front, depth


def _prior_terms(R0: Array, x: Array, prior: tuple[Pose, Velocity, Array] | None) -> tuple[Array, Array, float]:
    """Information ``P^-1`` (12, 12), gradient ``P^-1 e`` and cost ``e' P^-1 e`` of the prior at ``(R0, x)``."""
    if prior is None:
        return np.zeros((12, 12)), np.zeros(12), 0.0
    pose_p, vel_p, info = prior
    e = np.zeros(12)
    if info[0, 0] != 0.0:  # a prior on the pose too (else only on the velocity)
        e[:3] = log_rotation(so3_exp(x[:3]) @ R0 @ pose_p.R.T)
        e[3:6] = x[3:6] - pose_p.t
    e[6:9], e[9:12] = x[6:9] - vel_p.omega, x[9:12] - vel_p.v
    ie = info @ e
    return info, ie, float(e @ ie)


def refine(lines: Lines3D, obs: Observations, pose: Pose, velocity: Velocity, t0: float, *, focal: float,
           loss_scale_px: float = 2.0, max_steps: int = 6, prior: tuple[Pose, Velocity, Array] | None = None,
           sigma_px: float = 1.0, prior_on: str = "state") -> tuple[Pose, Velocity, SolveInfo, Array]:
    """Refine the pose at ``t0`` (absolute s) and the velocity on ``obs``' events (Huber, ``loss_scale_px``).

    With ``prior = (pose_p, velocity_p, cov_p)`` (a prediction and its 12 x 12 covariance in
    ``(delta, t, omega, v)``) the cost is ``sum huber(r) / s^2 + e' cov_p^-1 e`` (``s`` = ``sigma_px`` /
    ``focal``, ``e`` the state's difference to the prediction): a maximum a posteriori update, whose
    covariance fuses both. ``prior_on="velocity"`` keeps only the prior's ``(omega, v)`` marginal.

    Returns
    -------
    pose, velocity, info, r
        ``info`` with :func:`~eventgeom.solvers.refine_pose_velocity`'s ``detail["covariance"]`` (12, 12)
        and verdict (``reliable`` / ``reasons``); ``r`` (E,) the final residuals (normalised
        coordinates). The start is kept when no step decreases the cost.

    Raises
    ------
    DegenerateError
        Fewer than 3 lines or fewer than 13 events.
    """
    if np.unique(obs.slice_line).size < 3 or obs.n_events < 13:
        raise DegenerateError(f"refine: {np.unique(obs.slice_line).size} lines and {obs.n_events} events "
                              "(the joint refinement needs >= 3 lines and >= 13 events)")
    k = float(loss_scale_px) / float(focal)
    s2 = (float(sigma_px) / float(focal)) ** 2
    pri = None
    if prior is not None:
        lo = 0 if prior_on == "state" else 6  # "velocity": the marginal of (omega, v) only
        inv = _inv_psd(prior[2][lo:, lo:])
        if inv is not None:
            info = np.zeros((12, 12))
            info[lo:, lo:] = inv * s2  # in units of the event cost
            pri = (prior[0], prior[1], info)
    R0 = np.ascontiguousarray(pose.R)
    x = np.concatenate([np.zeros(3), pose.t, velocity.omega, velocity.v])
    r, J = residuals(lines, obs, R0, x, t0)
    A, g, cost, sw, swr2 = _kernels.huber_normal_equations(J, r, k)
    Ip, gp, cp = _prior_terms(R0, x, pri)
    cost += cp
    eye = np.eye(12)
    for _ in range(int(max_steps)):
        H = A + Ip
        try:
            dx = -np.linalg.solve(H + 1e-9 * np.trace(H) / 12 * eye, g + gp)
        except np.linalg.LinAlgError:
            break
        accepted = False
        for _half in range(4):
            x1 = x + dx
            R1 = np.ascontiguousarray(so3_exp(x1[:3]) @ R0)
            x1[:3] = 0.0
            r1, J1 = residuals(lines, obs, R1, x1, t0)
            Ip1, gp1, cp1 = _prior_terms(R1, x1, pri)
            c1 = _kernels.huber_cost(r1, k) + cp1
            if c1 < cost:
                accepted = True
                break
            dx = 0.5 * dx
        if not accepted:
            break
        done = c1 > (1.0 - 1e-5) * cost
        R0, x, r, Ip, gp = R1, x1, r1, Ip1, gp1
        A, g, cost, sw, swr2 = _kernels.huber_normal_equations(J1, r1, k)
        cost += cp1
        if done:
            break
    pose_out, vel_out = Pose(R0, x[3:6].copy()), Velocity(x[6:9].copy(), x[9:12].copy())
    return pose_out, vel_out, _info(lines, obs, pose_out, vel_out, t0, A, Ip, sw, swr2, float(focal)), r
