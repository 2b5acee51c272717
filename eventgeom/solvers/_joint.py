"""Joint refinement of the pose at ``t0`` and the constant velocity over all windows, and covariances.

Parametrisation (used by every covariance here): ``(delta, t, omega, v)`` with the left rotation
perturbation ``R <- exp([delta]x) R`` (radians), ``t`` (world units), ``omega`` (rad/s), ``v`` (units/s)
of the constant-velocity model about ``t0`` (:class:`eventgeom.Velocity`); every event is taken at its
own time ``tau = t - t0``. Residuals are the events' distances to their lines' images (normalised
coordinates; robust loss scales in pixels through ``focal``). Covariances are ``sigma^2 (J'J)^-1`` of
those distances at the optimum, ``sigma`` estimated from the residuals unless given.

Entry points: :func:`refine_pose_velocity`, :func:`pose_covariance`, :func:`velocity_covariance`,
:func:`nees`. Measurements: ``notes/joint.md``.
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from ..errors import DegenerateError
from ..geometry import Pose, Velocity, so3_exp, so3_log
from ..lines import Lines3D
from ..observations import Observations
from ._common import MIN_FRONT, SolveInfo, _kernels, _residuals_jacobian, check_problem
from ._vel_lin import check_velocity_problem, velocity_verdict
from ._verdict import ROTATION_BOUND_DEG, TRANSLATION_BOUND_REL, event_depth

__all__ = ["refine_pose_velocity", "pose_covariance", "velocity_covariance", "nees", "LOSSES"]

Array = NDArray[np.float64]

#: Losses accepted by :func:`refine_pose_velocity` (scipy's names).
LOSSES = ("linear", "huber", "soft_l1", "cauchy")


def _jk() -> ModuleType:
    """The compiled kernel module, loaded after the solvers' kernels (which set up numba's cache)."""
    from ._loader import kernels

    kernels()
    from . import _joint_kernels

    return _joint_kernels


def _inv_psd(JtJ: Array) -> Array | None:
    """``(J'J)^-1`` by eigen-decomposition, ``None`` when (numerically) singular."""
    w, V = np.linalg.eigh(JtJ)
    if not np.all(np.isfinite(w)) or w[0] <= 1e-13 * max(w[-1], 1e-300):
        return None
    return (V / w) @ V.T


def _offset_map(obs: Observations, t0: float) -> Array:
    """Per-slice time-offset map ``P`` (S, W-2): ``off_s = P[s] @ o`` for ``W - 2`` offset parameters.

    The windows' offsets ``u = B o`` (W,) span the complement of ``(1, tau_w)`` (``B`` orthonormal,
    ``tau_w`` each window's mean slice time minus ``t0``): a common shift of all times is a change of
    the pose at ``t0``, and a common scaling ``tau -> k tau`` with ``(omega, v) / k`` leaves every
    residual unchanged, so neither is observable; one offset per window but a reference one leaves
    the scaling nearly free (measured in ``notes/joint.md``)."""
    wins, inv = np.unique(obs.slice_window, return_inverse=True)
    W = len(wins)
    if W < 3:
        return np.zeros((obs.n_slices, 0))
    tw = np.bincount(inv, obs.slice_time - t0) / np.bincount(inv)
    A = np.stack([np.ones(W), tw - tw.mean()], axis=1)
    U = np.linalg.svd(A, full_matrices=True)[0]
    B = U[:, 2:]
    return B[inv]


def _robust_weights(r: Array, loss: str, scale: float) -> Array:
    """``rho'(z)``, ``z = (r / scale)^2``, of scipy's losses: the weight of each residual's square."""
    if loss == "linear":
        return np.ones_like(r)
    z = (r / scale) ** 2
    if loss == "huber":
        return np.where(z <= 1.0, 1.0, 1.0 / np.sqrt(np.maximum(z, 1.0)))
    if loss == "soft_l1":
        return 1.0 / np.sqrt(1.0 + z)
    return 1.0 / (1.0 + z)  # cauchy


def _check_positive(name: str, val: Any, allow_none: bool = True) -> float | None:
    if val is None and allow_none:
        return None
    try:
        f = float(val)
    except (TypeError, ValueError):
        raise ValueError(f"refine_pose_velocity: {name} must be a positive number, found {val!r}") from None
    if not (np.isfinite(f) and f > 0):
        raise ValueError(f"refine_pose_velocity: {name} must be finite and > 0, found {val!r}")
    return f


def refine_pose_velocity(lines: Lines3D, obs: Observations, pose: Pose, velocity: Velocity, *,
                         t0: float | None = None, loss: str = "linear", loss_scale_px: float = 2.0,
                         focal: float | None = None, orth_weight: float = 0.0, time_offsets: bool = False,
                         sigma_px: float | None = None, time_sigma: float | None = None, max_nfev: int = 100,
                         return_info: bool = False) -> Any:
    """Refine the pose at ``t0`` and the velocity together on every event at its own timestamp.

    One least-squares problem in 12 parameters ``(delta, t, omega, v)`` (module docstring), plus one
    time offset per window but the reference one with ``time_offsets=True``. Residual of event ``e``:
    its distance to its line's image at ``tau_e`` (plus the window's offset), normalised coordinates;
    with ``orth_weight > 0``, also ``orth_weight * n_s . R(tau_s) d_s`` per slice. Residuals and the
    analytic Jacobian come from one compiled call per evaluation
    (:func:`eventgeom.solvers._joint_kernels.joint_residuals_jacobian`); scipy's ``least_squares``
    minimises (``"lm"`` for the plain loss, ``"trf"`` for robust ones).

    Parameters
    ----------
    lines : Lines3D
    obs : Observations
        All windows; ``event_time`` (absolute seconds) used per event.
    pose : Pose
        Start: world-to-camera pose at ``t0`` (e.g. ``abs_pol(obs.window(0), refine=True)[0]``).
    velocity : Velocity
        Start (e.g. :func:`~eventgeom.solvers.vel_lin` at that pose).
    t0 : float, optional
        Reference time (absolute seconds) of ``pose``, ``velocity`` and the result; default ``obs.t0``.
    loss : {"linear", "huber", "soft_l1", "cauchy"}
        Robust loss on the distances (scipy's), its scale ``loss_scale_px`` pixels.
    loss_scale_px : float
        Inlier scale of a robust loss, pixels (needs ``focal``).
    focal : float, optional
        Focal length in pixels: converts ``loss_scale_px`` and ``sigma_px`` to normalised coordinates;
        required for a robust loss or ``sigma_px``.
    orth_weight : float
        Weight of the per-slice orthogonality rows (default 0: the distances alone are the
        maximum-likelihood cost; measured in ``notes/joint.md``).
    time_offsets : bool
        Estimate the windows' time offsets (seconds) as nuisance parameters, for windows whose stored
        time is off (jitter): ``W - 2`` of them, every offset pattern but a common shift and a common
        scaling of the times, which the model cannot tell from the pose at ``t0`` and the velocity's
        size (needs 3 or more windows; ignored below).
    sigma_px : float, optional
        Known event noise (pixels) for the covariance; default estimated from the residuals.
    time_sigma : float, optional
        Standard deviation (seconds) of each window's stored time, independent across windows: its
        effect through the estimator, ``time_sigma^2 K C C' K'`` (``K = (J'J)^-1 J'``, ``C`` the
        residuals' derivatives in each window's time), is added to the covariance. Default: times exact.
    max_nfev : int
        Evaluation budget of the optimiser.
    return_info : bool
        Also return a :class:`~eventgeom.solvers.SolveInfo`: ``costs`` ([cost], sum of squared
        distances, or the robust cost), ``condition`` of the final distance Jacobian, ``detail`` with
        ``covariance`` (12, 12) in ``(delta, t, omega, v)`` (marginal over the time offsets),
        ``sigma`` (normalised; ``sigma_px`` too with ``focal``), ``std`` (12,), ``time_offsets``
        (W,; seconds, 0 for the reference and without offsets), ``rotation_bound_deg`` (3 sigma),
        ``rel_std`` (as :func:`~eventgeom.solvers.vel_opt`), ``front``, ``nfev``; ``reliable`` /
        ``reasons``: cheirality at the events' own times, the 3-sigma rotation and camera-centre
        bounds of :mod:`eventgeom.solvers._verdict`, and the velocity's ``rel_std``.

    Returns
    -------
    pose : Pose
        Refined pose at ``t0`` (never worse than the start by the cost: the start is returned if the
        optimiser does not decrease it).
    velocity : Velocity
    info : SolveInfo
        Only with ``return_info``.

    Raises
    ------
    TypeError
        Wrong argument types.
    ValueError
        An unknown ``loss``, a non-positive scale, ``focal`` missing where needed, a bad ``t0``.
    DegenerateError
        Below the velocity solvers' minimal data (3 lines seen at ``tau != 0``).
    """
    t0 = check_velocity_problem(lines, obs, pose, "refine_pose_velocity", t0)
    if not isinstance(velocity, Velocity):
        raise TypeError(f"refine_pose_velocity: velocity must be a Velocity, found {type(velocity).__name__}")
    if loss not in LOSSES:
        raise ValueError(f"refine_pose_velocity: loss must be one of {LOSSES}, found {loss!r}")
    focal_f = _check_positive("focal", focal)
    scale_px = _check_positive("loss_scale_px", loss_scale_px, allow_none=False)
    sig_px = _check_positive("sigma_px", sigma_px)
    if focal_f is None and (loss != "linear" or sig_px is not None):
        raise ValueError("refine_pose_velocity: focal (pixels) is required with a robust loss or sigma_px, "
                         "found None")
    if time_sigma is not None and not (np.isfinite(float(time_sigma)) and float(time_sigma) >= 0):
        raise ValueError(f"refine_pose_velocity: time_sigma must be finite and >= 0 (seconds), found {time_sigma!r}")
    w = float(orth_weight)
    if not (np.isfinite(w) and w >= 0):
        raise ValueError(f"refine_pose_velocity: orth_weight must be finite and >= 0, found {orth_weight!r}")
    if int(max_nfev) < 1:
        raise ValueError(f"refine_pose_velocity: max_nfev must be >= 1, found {max_nfev!r}")

    S, E = obs.n_slices, obs.n_events
    if time_offsets:
        P = _offset_map(obs, t0)
    else:
        P = np.zeros((S, 0))
    n_off = P.shape[1]
    row_slice = obs.event_slice if w == 0 else np.concatenate([obs.event_slice, np.arange(S)])
    Prow = P[row_slice]
    kern = _jk().joint_residuals_jacobian
    args = (lines.d, lines.m, obs.slice_line, obs.slice_normal, obs.event_slice, obs.event_bearing,
            obs.event_time - t0, obs.slice_time - t0)
    R0 = np.ascontiguousarray(pose.R)
    cache: dict[bytes, tuple[Array, Array]] = {}

    def state(x: Array) -> tuple[Array, Array, Array]:
        key = x.tobytes()
        if key not in cache:  # fun and jac are evaluated at the same x: one compiled call for both
            cache.clear()
            off = np.ascontiguousarray(P @ x[12:])
            r, J12, dT = kern(*args, off, R0, np.ascontiguousarray(x[:12]), w)
            J = np.concatenate([J12, dT[:, None] * Prow], axis=1) if n_off else J12
            cache[key] = (r, J, dT)
        return cache[key]

    def fun(x: Array) -> Array:
        return state(x)[0]

    def jac(x: Array) -> Array:
        return state(x)[1]

    x0 = np.concatenate([np.zeros(3), pose.t, velocity.omega, velocity.v, np.zeros(n_off)])
    f_scale = 1.0 if loss == "linear" else scale_px / focal_f  # type: ignore[operator]
    r0 = fun(x0)
    rho0 = float(np.sum(_rho(r0, loss, f_scale)))
    method = "lm" if loss == "linear" else "trf"
    try:
        sol = least_squares(fun, x0, jac=jac, method=method, loss=loss, f_scale=f_scale, x_scale="jac",
                            max_nfev=int(max_nfev), xtol=1e-12, ftol=1e-12, gtol=1e-12)
        x, ok = sol.x, bool(np.all(np.isfinite(sol.x)) and 2 * sol.cost <= rho0)
        nfev = int(sol.nfev)
    except (ValueError, np.linalg.LinAlgError):  # pragma: no cover - defensive
        x, ok, nfev = x0, False, 0
    if not ok:
        x = x0
    pose_out = Pose(so3_exp(x[:3]) @ R0, x[3:6])
    vel_out = Velocity(x[6:9], x[9:12])
    if not return_info:
        return pose_out, vel_out
    xc = np.concatenate([np.zeros(3), x[3:]])  # the perturbation about the result itself
    R0 = np.ascontiguousarray(pose_out.R)
    cache.clear()
    r, J, dT = state(xc)
    r, J, dT = r[:E], J[:E], dT[:E]
    wt = _robust_weights(r, loss, f_scale)
    info = _joint_info(lines, obs, pose_out, vel_out, t0, r, J, wt, P @ x[12:], sig_px, focal_f)
    if time_sigma is not None:  # window-time noise propagated through the estimator, added to the covariance
        ts = float(time_sigma)
        Jw = J * np.sqrt(wt)[:, None]
        inv = _inv_psd(Jw.T @ Jw)
        if inv is not None:
            _, win = np.unique(obs.slice_window[obs.event_slice], return_inverse=True)
            M = np.zeros((J.shape[1], win.max() + 1))
            np.add.at(M.T, win, Jw * (np.sqrt(wt) * dT)[:, None])  # J' diag(dT) onehot, (p, W)
            G = (inv @ M)[:12]
            info.detail["covariance"] = info.detail["covariance"] + ts**2 * (G @ G.T)
    detail = {**info.detail, "nfev": nfev, "loss": loss}
    wins = obs.windows
    offs = np.zeros(len(wins))
    off_s = P @ x[12:]
    offs[np.searchsorted(wins, obs.slice_window)] = off_s
    detail["time_offsets"] = offs
    cost = float(np.sum(_rho(r, loss, f_scale)))
    return pose_out, vel_out, SolveInfo(np.array([cost]), info.condition, 1, detail, info.reliable, info.reasons)


def _rho(r: Array, loss: str, scale: float) -> Array:
    """scipy's ``scale^2 rho((r / scale)^2)`` per residual (``r^2`` for the plain loss)."""
    z = (r / scale) ** 2
    if loss == "linear":
        return r * r
    if loss == "huber":
        rho = np.where(z <= 1.0, z, 2.0 * np.sqrt(z) - 1.0)
    elif loss == "soft_l1":
        rho = 2.0 * (np.sqrt(1.0 + z) - 1.0)
    else:
        rho = np.log1p(z)
    return scale**2 * rho


def _joint_info(lines: Lines3D, obs: Observations, pose: Pose, vel: Velocity, t0: float, r: Array, J: Array,
                wt: Array, off: Array, sig_px: float | None, focal: float | None) -> SolveInfo:
    """Covariance, noise and verdict of a joint estimate (see :func:`refine_pose_velocity`)."""
    p = J.shape[1]
    Jw = J * np.sqrt(wt)[:, None]
    if sig_px is not None:
        s2 = (sig_px / focal) ** 2  # type: ignore[operator]
    else:
        s2 = float(np.sum(wt * r * r)) / max(float(np.sum(wt)) - p, 1.0)
    JtJ = Jw.T @ Jw
    ev = np.linalg.eigvalsh(JtJ)  # singular values of Jw squared (an SVD of the tall Jw costs 10x more)
    cond = float(np.sqrt(ev[-1] / ev[0])) if ev[0] > 0 else float("inf")
    inv = _inv_psd(JtJ)
    reasons = []
    if inv is None:
        cov = np.full((12, 12), np.inf)
        reasons.append("singular Jacobian: the data do not determine the pose and velocity")
    else:
        cov = s2 * inv[:12, :12]
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    rb = float(np.degrees(3.0 * np.sqrt(max(np.linalg.eigvalsh(cov[:3, :3])[-1], 0.0)))) if inv is not None \
        else float("inf")
    if inv is not None:
        Jc = -pose.R.T @ np.concatenate([np.cross(np.eye(3), pose.t), np.eye(3)], axis=1)
        tb = float(3.0 * np.sqrt(max(np.linalg.eigvalsh(Jc @ cov[:6, :6] @ Jc.T)[-1], 0.0)))
    else:
        tb = float("inf")
    front = _front_fraction(lines, obs, pose, vel, t0, off)
    depth = event_depth(lines, obs, pose)
    rel = max(float(np.linalg.norm(std[6:9]) / max(np.linalg.norm(vel.omega), 1e-300)),
              float(np.linalg.norm(std[9:12]) / max(np.linalg.norm(vel.v), 1e-300)))
    if not front >= MIN_FRONT:
        reasons.append(f"cheirality: {100 * (1 - front):.0f} % of the events are behind the camera")
    if inv is not None and not rb <= ROTATION_BOUND_DEG:
        reasons.append(f"rotation bound: 3 sigma = {rb:.3g} deg > {ROTATION_BOUND_DEG} deg")
    if inv is not None and not tb <= TRANSLATION_BOUND_REL * max(depth, 1e-300):
        reasons.append(f"translation bound: 3 sigma = {tb:.3g} > {TRANSLATION_BOUND_REL} x the distance to the "
                       f"lines ({depth:.3g})")
    if inv is not None:
        reasons.extend(velocity_verdict(rel)[1])
    detail: dict[str, Any] = {"covariance": cov, "sigma": float(np.sqrt(s2)), "std": std, "rotation_bound_deg": rb,
                              "translation_bound": tb, "rel_std": rel, "front": front, "depth": depth}
    if focal is not None:
        detail["sigma_px"] = float(np.sqrt(s2)) * focal
    return SolveInfo(np.zeros(1), cond, 1, detail, not reasons, tuple(reasons))


def _front_fraction(lines: Lines3D, obs: Observations, pose: Pose, vel: Velocity, t0: float, off: Array) -> float:
    """Fraction of events whose point on their line lies in front of the camera at the slice's own time."""
    Rs, ts = pose.at_times(obs.slice_time + off, vel, t0)
    a = np.einsum("sij,sj->si", Rs, lines.d[obs.slice_line])
    l = np.einsum("sij,sj->si", Rs, lines.m[obs.slice_line]) + np.cross(ts, a)
    es, h = obs.event_slice, obs.event_bearing
    lam = np.einsum("ei,ei->e", l[es], np.cross(h, a[es]))
    return float(np.mean(lam > 0)) if lam.size else float("nan")


def _covariance(J: Array, r: Array, sigma: float | None, who: str) -> Array:
    p = J.shape[1]
    if sigma is None:
        if r.shape[0] <= p:
            raise DegenerateError(f"{who}: {r.shape[0]} residuals cannot estimate the noise of {p} parameters "
                                  "(pass sigma)")
        s2 = float(r @ r) / (r.shape[0] - p)
    else:
        s = float(sigma)
        if not (np.isfinite(s) and s >= 0):
            raise ValueError(f"{who}: sigma must be finite and >= 0 (normalised coordinates), found {sigma!r}")
        s2 = s * s
    inv = _inv_psd(J.T @ J)
    if inv is None:
        raise DegenerateError(f"{who}: singular Jacobian (the data do not determine the {p} parameters)")
    return s2 * inv


def pose_covariance(lines: Lines3D, obs: Observations, pose: Pose, sigma: float | None = None) -> Array:
    """Covariance (6, 6) of a pose refined on one instant's events, in ``(delta, t)``.

    ``sigma^2 (J'J)^-1`` with ``J`` (E, 6) the events' distances to their projected lines in the left
    perturbation ``R <- exp([delta]x) R`` and ``t`` at ``pose``; ``sigma`` (normalised coordinates:
    pixels / focal) defaults to the residual RMS with ``E - 6`` degrees of freedom. The same Jacobian as
    the pose verdict (:mod:`eventgeom.solvers._verdict`), whose noise is the larger of this estimate and
    the event-plane fits'.

    Raises
    ------
    DegenerateError
        Singular Jacobian, or no degree of freedom left for the noise.
    """
    check_problem(lines, obs, solver="pose_covariance", min_lines=3)
    if not isinstance(pose, Pose):
        raise TypeError(f"pose_covariance: pose must be a Pose, found {type(pose).__name__}")
    r, J = _residuals_jacobian(lines, obs, pose.R, pose.t, 0.0)
    E = obs.n_events
    return _covariance(J[:E], r[:E], sigma, "pose_covariance")


def velocity_covariance(lines: Lines3D, obs: Observations, pose: Pose, velocity: Velocity,
                        t0: float | None = None, sigma: float | None = None) -> Array:
    """Covariance (6, 6) of a velocity refined at a known pose (as :func:`~eventgeom.solvers.vel_opt`),
    in ``(omega, v)``.

    ``sigma^2 (J'J)^-1`` with ``J`` (E, 6) the events' distances at their own times; ``sigma``
    (normalised coordinates) defaults to the residual RMS with ``E - 6`` degrees of freedom. The pose's
    own uncertainty is not included (use :func:`refine_pose_velocity` for the joint covariance).

    Raises
    ------
    DegenerateError
        Below the velocity solvers' minimal data, or a singular Jacobian.
    """
    t0 = check_velocity_problem(lines, obs, pose, "velocity_covariance", t0)
    if not isinstance(velocity, Velocity):
        raise TypeError(f"velocity_covariance: velocity must be a Velocity, found {type(velocity).__name__}")
    a0 = lines.d[obs.slice_line] @ pose.R.T
    m0 = lines.m[obs.slice_line] @ pose.R.T + np.cross(pose.t, a0)
    x = np.concatenate([velocity.omega, velocity.v])
    r, J = _kernels.velocity_residuals_jacobian(np.ascontiguousarray(a0), np.ascontiguousarray(m0), obs.event_slice,
                                                obs.event_bearing, obs.event_time - t0, x, True)
    return _covariance(J, r, sigma, "velocity_covariance")


def nees(cov: Any, pose_true: Pose | None = None, pose_est: Pose | None = None,
         vel_true: Velocity | None = None, vel_est: Velocity | None = None) -> float:
    """Normalised estimation error squared ``e' cov^-1 e`` in the module's parametrisation.

    ``e`` stacks, for what is given: ``delta = log(R_est R_true')`` and ``t_est - t_true`` (pose), then
    ``omega_est - omega_true`` and ``v_est - v_true`` (velocity); ``cov`` of matching size (6 or 12).
    Its mean over consistent trials is the number of parameters (chi-square).
    """
    e = []
    if pose_true is not None and pose_est is not None:
        e += [so3_log(pose_est.R @ pose_true.R.T), pose_est.t - pose_true.t]
    if vel_true is not None and vel_est is not None:
        e += [vel_est.omega - vel_true.omega, vel_est.v - vel_true.v]
    if not e:
        raise ValueError("nees: give a pose pair, a velocity pair, or both")
    err = np.concatenate(e)
    C = np.asarray(cov, dtype=float)
    if C.shape != (err.size, err.size):
        raise ValueError(f"nees: cov must have shape ({err.size}, {err.size}) for the errors given, found {C.shape}")
    return float(err @ np.linalg.solve(C, err))
