"""The tracking loop behind :func:`~eventgeom.track` (one window after another).

Per window: predict (constant velocity, covariance grown by the process noise), associate and fit
event planes (front-end, gates from the prediction's covariance), local refinement from the
prediction when most associated events agree with it, else a robust pose (LO-MSAC) first; then the
joint pose-velocity refinement (every event at its own time, Huber loss) with its 12 x 12
covariance; quality gates; coasting on the prediction; lost after a while; re-initialisation by
the front-end's cold start. Poses map world to camera, ``X_c = R X_w + t``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..camera import PinholeCamera
from ..errors import DegenerateError
from ..frontend import process_window, project_segments
from ..geometry import Pose, Velocity, skew, so3_exp, so3_log
from ..io import EventArray
from ..linemap import LineMap
from ..observations import Observations
from ..robust import estimate_pose
from ._options import TrackOptions
from ._refine import log_rotation, refine, residuals
from ._result import STATUS_COASTING, STATUS_LOST, STATUS_REINITIALISED, STATUS_TRACKED, Track

__all__ = ["track", "predict", "COLD_START_UNAVAILABLE"]

Array = NDArray[np.float64]
COLD_START_UNAVAILABLE = "cold start unavailable"


def _cold_start_fn() -> Any:
    """The front-end's cold start, or None where this installation has none."""
    try:
        from ..frontend import cold_start  # type: ignore[attr-defined]
    except ImportError:
        return None
    return cold_start


def predict(pose: Pose, velocity: Velocity, covariance: Array, dt: float, angular_accel: float,
            linear_accel: float) -> tuple[Pose, Velocity, Array]:
    """Constant-velocity prediction ``dt`` seconds ahead with its 12 x 12 covariance.

    ``R' = exp([omega]x dt) R``, ``t' = exp([omega]x dt) t + v dt``; the covariance of
    ``(delta, t, omega, v)`` is carried by the finite-difference Jacobian ``F`` of that map (left
    rotation perturbations) and grown by white accelerations ``angular_accel`` (rad/s^2) and
    ``linear_accel`` (map unit/s^2), the pose part a rotation about the camera centre: ``F P F' + Q``.
    """
    eps = 1e-7
    D = np.vstack([np.zeros(12), eps * np.eye(12)])  # the point, then one perturbation per parameter
    R = so3_exp(D[:, :3]) @ pose.R
    t, w, v = pose.t + D[:, 3:6], velocity.omega + D[:, 6:9], velocity.v + D[:, 9:12]
    Q = so3_exp(w * dt)
    R1 = Q @ R
    t1 = np.einsum("nij,nj->ni", Q, t) + v * dt
    Rp, tp = R1[0], t1[0]
    F = np.eye(12)
    F[:3, :] = log_rotation(R1[1:] @ Rp.T).T / eps
    F[3:6, :] = (t1[1:] - tp).T / eps
    qa, ql = angular_accel, linear_accel
    Jc = np.eye(12)  # the pose noise is a rotation about the camera centre: t correlated with delta
    Jc[3:6, :3] = -skew(tp)
    Qn = Jc @ np.diag(np.r_[np.full(3, (0.5 * qa * dt * dt) ** 2), np.full(3, (0.5 * ql * dt * dt) ** 2),
                            np.full(3, (qa * dt) ** 2), np.full(3, (ql * dt) ** 2)]) @ Jc.T
    P = F @ covariance @ F.T + Qn
    return Pose(Rp, tp), velocity, 0.5 * (P + P.T)


@dataclass
class _Measurement:
    ok: bool
    reason: str = ""
    pose: Pose | None = None
    velocity: Velocity | None = None
    covariance: Array | None = None
    method: str = "none"
    n_used: int = 0
    n_lines: int = 0
    inlier_ratio: float = math.nan
    rms_px: float = math.nan
    line_ids: NDArray[np.int64] | None = None
    sigma_px: float = math.nan


def _rot_std_deg(cov: Array) -> float:
    return float(np.degrees(np.sqrt(max(np.linalg.eigvalsh(cov[:3, :3])[-1], 0.0))))


class _Tracker:
    def __init__(self, camera: PinholeCamera, line_map: LineMap, opt: TrackOptions, rng: np.random.Generator) -> None:
        self.camera, self.map, self.opt, self.rng = camera, line_map, opt, rng
        self.lines = line_map.lines
        self.focal = 0.5 * (camera.fx + camera.fy)

    def pixel_std(self, pose: Pose, cov: Array, half: float) -> float:
        """Largest predicted image std (px) of the map's endpoints in view, over ``tau = +-half`` (s)."""
        RX = self.map.segments.reshape(-1, 3) @ pose.R.T
        X = RX + pose.t
        front = X[:, 2] > 1e-3
        RX, X = RX[front], X[front]
        if X.size == 0:
            return math.inf
        z = X[:, 2]
        x, y = X[:, 0] / z, X[:, 1] / z
        P = np.zeros((X.shape[0], 2, 3))
        P[:, 0, 0] = P[:, 1, 1] = self.focal / z
        P[:, 0, 2], P[:, 1, 2] = -self.focal * x / z, -self.focal * y / z
        I3 = np.broadcast_to(np.eye(3), (X.shape[0], 3, 3))
        worst = 0.0
        for tau in (-half, half):  # dX_c = -[R X]x delta + dt - tau [X_c]x domega + tau dv
            G = np.concatenate([-skew(RX), I3, -tau * skew(X), tau * I3], axis=2)  # (N, 3, 12)
            PG = P @ G
            var = np.einsum("nij,jk,nik->n", PG, cov, PG)
            worst = max(worst, float(np.sqrt(max(var.max(), 0.0))))
        return worst

    def measure(self, ev: EventArray, pose_p: Pose, vel_p: Velocity, cov_p: Array, c: float) -> _Measurement:
        """Estimate pose and velocity at ``c`` from the window's events, starting from the prediction."""
        opt = self.opt
        if len(ev) < opt.min_events:
            return _Measurement(False, f"{len(ev)} events in the window (fewer than {opt.min_events})")
        half = 0.5 * float(ev.t[-1] - ev.t[0])
        sigma = self.pixel_std(pose_p, cov_p, half)
        if 3.0 * sigma <= opt.narrow_sigma_px:  # a sharp prediction: one pass with a fixed, slightly wider gate
            gate = math.hypot(opt.gate_px, 3.0 * sigma)
            obs, rep = process_window(ev, self.camera, self.map, pose_p, vel_p, t0=c,
                                      associate_options={**(opt.associate_options or {}), "gate_px": gate},
                                      slice_options=opt.slice_options)
        else:  # per-segment gates from the covariance, and the front-end's second pass on refitted lines
            obs, rep = process_window(ev, self.camera, self.map, pose_p, vel_p, t0=c, covariance=cov_p,
                                      associate_options={**(opt.associate_options or {}), "gate_px": opt.gate_px},
                                      slice_options=opt.slice_options)
        base = dict(n_used=obs.n_events, n_lines=int(rep.counts.get("lines", 0)), line_ids=rep.line_ids,
                    sigma_px=sigma)
        if not rep.ok:
            return _Measurement(False, "; ".join(rep.reasons), **base)
        if base["n_lines"] < opt.min_lines:
            return _Measurement(False, f"{base['n_lines']} lines with a slice (fewer than {opt.min_lines})", **base)
        if obs.n_events < opt.min_events:
            return _Measurement(False, f"{obs.n_events} associated events (fewer than {opt.min_events})", **base)
        x_p = np.concatenate([np.zeros(3), pose_p.t, vel_p.omega, vel_p.v])
        ratio_p = float(np.mean(np.abs(residuals(self.lines, obs, pose_p.R, x_p, c)[0]) * self.focal < opt.inlier_px))
        order = ("local", "robust") if ratio_p >= opt.local_ratio else ("robust", "local")
        starts = [(name, pose_p) for name in order]
        last = ""
        for method, start in starts:
            if method == "robust":
                try:
                    res = estimate_pose(self.lines, obs, focal=self.focal, prior=pose_p, rng=self.rng,
                                        threshold_px=opt.inlier_px)
                except DegenerateError as exc:
                    last = f"robust pose: {exc}"
                    continue
                if res.model is None:
                    last = f"robust pose not found: {res.reason}"
                    continue
                start = res.model
            m = self._refine(obs, start, vel_p, cov_p, pose_p, c, method, base)
            if m.ok:
                return m
            last = m.reason
        return _Measurement(False, last, **base)

    def _refine(self, obs: Observations, start: Pose, vel_p: Velocity, cov_p: Array, pose_p: Pose, c: float,
                method: str, base: dict[str, Any]) -> _Measurement:
        opt = self.opt
        try:
            pose, vel, info, r = refine(self.lines, obs, start, vel_p, c, focal=self.focal,
                                        loss_scale_px=opt.loss_scale_px, max_steps=opt.max_steps,
                                        prior=None if opt.prior == "none" else (pose_p, vel_p, cov_p),
                                        sigma_px=opt.sigma_px, prior_on=opt.prior)
        except DegenerateError as exc:
            return _Measurement(False, f"joint refinement: {exc}", **base)
        r = np.abs(r) * self.focal
        inl = r < opt.inlier_px
        ratio = float(np.mean(inl))
        rms = float(np.sqrt(np.mean(r[inl] ** 2))) if inl.any() else math.nan
        base = {**base, "inlier_ratio": ratio, "rms_px": rms}
        if ratio < opt.min_inlier_ratio:
            return _Measurement(False, f"unreliable: {100 * ratio:.1f} % inlier events (< "
                                       f"{100 * opt.min_inlier_ratio:g} %)", method=method, **base)
        pose_reasons = [s for s in info.reasons if not s.startswith("uncertainty")]
        if pose_reasons:
            return _Measurement(False, "unreliable: " + "; ".join(pose_reasons), method=method, **base)
        cov = info.detail["covariance"]
        if not np.all(np.isfinite(cov)):
            return _Measurement(False, "unreliable: no finite covariance", method=method, **base)
        step = float(np.degrees(np.linalg.norm(so3_log(pose.R @ pose_p.R.T))))
        if step > opt.max_step_deg and step > opt.max_step_sigma * _rot_std_deg(cov_p):
            return _Measurement(False, f"implausible step: {step:.2f} deg from the prediction", method=method, **base)
        speed = float(np.degrees(np.linalg.norm(vel.omega)))
        if speed > opt.max_speed_deg_s:
            return _Measurement(False, f"implausible speed: {speed:.0f} deg/s", method=method, **base)
        return _Measurement(True, "", pose, vel, cov, method, **base)

    def cold_start(self, ev: EventArray, c: float, prior: Pose | None = None) -> tuple[Pose | None, Velocity | None,
                                                                                     str]:
        """Re-initialise from the window's events; ``prior`` (the last measured pose) is tried first."""
        fn = _cold_start_fn()
        if fn is None:
            return None, None, COLD_START_UNAVAILABLE
        try:
            res = fn(ev, self.camera, self.map, rng=self.rng, options=self.opt.cold_start_options, prior_pose=prior)
        except DegenerateError as exc:
            return None, None, f"cold start: {exc}"
        if not res.found or res.pose is None:
            return None, None, f"cold start: {res.reason}"
        pose, vel = res.pose, res.velocity if res.velocity is not None else Velocity.zero()
        t_ref = getattr(res, "t0", None)
        if t_ref is not None and float(t_ref) != c:  # carry the result to the window's middle
            pose = pose.at(c, vel, float(t_ref))
        return pose, vel, ""


def _initial_covariance(opt: TrackOptions, pose: Pose, have_velocity: bool) -> Array:
    k = 0.1 if have_velocity else 1.0
    sd = np.r_[np.full(3, np.radians(opt.init_sigma_deg)), np.full(3, opt.init_sigma_t),
               np.full(3, k * opt.init_sigma_omega), np.full(3, k * opt.init_sigma_v)]
    J = np.eye(12)  # translation error about the camera centre: t = -R C correlates with delta
    J[3:6, :3] = -skew(pose.t)
    return J @ np.diag(sd**2) @ J.T


def _check_inputs(events: Any, camera: Any, line_map: Any, initial_pose: Any, initial_velocity: Any,
                  t_start: float) -> None:
    if not isinstance(events, EventArray):
        raise ValueError(f"events must be an eventgeom.io.EventArray, found {type(events).__name__}")
    if not isinstance(camera, PinholeCamera):
        raise ValueError(f"camera must be a PinholeCamera, found {type(camera).__name__}")
    if camera.width is None or camera.height is None:
        raise ValueError("camera must have a width and a height (the sensor's size)")
    if not isinstance(line_map, LineMap):
        raise ValueError(f"line_map must be a LineMap, found {type(line_map).__name__}")
    if len(line_map) < 3:
        raise DegenerateError(f"line_map must hold >= 3 segments for a pose, found {len(line_map)}")
    if initial_pose is not None and not isinstance(initial_pose, Pose):
        raise ValueError(f"initial_pose must be a Pose or None, found {type(initial_pose).__name__}")
    if initial_velocity is not None and not isinstance(initial_velocity, Velocity):
        raise ValueError(f"initial_velocity must be a Velocity or None, found {type(initial_velocity).__name__}")
    t = events.t
    if t.size and not np.all(np.isfinite(t)):
        raise ValueError("events.t must be finite")
    if t.size > 1 and np.any(np.diff(t) < 0):
        i = int(np.flatnonzero(np.diff(t) < 0)[0])
        raise ValueError(f"events.t must be sorted (non-decreasing): t[{i + 1}] = {t[i + 1]!r} < t[{i}] = {t[i]!r}")
    if t.size:
        out = (events.x < 0) | (events.x >= camera.width) | (events.y < 0) | (events.y >= camera.height)
        if out.any():
            i = int(np.flatnonzero(out)[0])
            raise ValueError(f"events: {int(out.sum())} events outside the {camera.width} x {camera.height} sensor "
                             f"(first: #{i} at x={int(events.x[i])}, y={int(events.y[i])})")
    if initial_pose is not None:
        A, B, valid = project_segments(line_map, camera, initial_pose, Velocity.zero(), t_start,
                                       np.array([t_start]), 1e-3)
        lo, hi = np.minimum(A[0], B[0]), np.maximum(A[0], B[0])
        seen = valid[0] & (hi[:, 0] >= 0) & (lo[:, 0] <= camera.width) & (hi[:, 1] >= 0) & (lo[:, 1] <= camera.height)
        if not seen.any():
            depth = float(np.median(np.abs(line_map.segments.reshape(-1, 3) @ initial_pose.R.T + initial_pose.t)[:, 2]))
            raise ValueError(f"initial_pose: no segment of line_map projects into the image (median depth {depth:.3g} "
                             "map units): a wrong pose, or the map and the pose in different units (mm vs m?)")


def track(events: EventArray, camera: PinholeCamera, line_map: LineMap, *, initial_pose: Pose | None = None,
          initial_velocity: Velocity | None = None, window: float | None = None,
          options: TrackOptions | None = None, progress: bool = False, t_start: float | None = None,
          rng: np.random.Generator | None = None) -> Track:
    """Track the camera's pose and velocity through a stream of raw events, window after window.

    Parameters
    ----------
    events : EventArray
        Raw events (sensor pixels, absolute seconds, sorted), all on ``camera``'s sensor.
    camera : PinholeCamera
        Calibrated, with width and height.
    line_map : LineMap
        At least three world segments, in the unit of the poses (e.g. metres).
    initial_pose : Pose, optional
        World-to-camera pose at ``t_start``; default: found by the front-end's cold start.
    initial_velocity : Velocity, optional
        About ``t_start`` (rad/s, map unit/s); default zero with a wide uncertainty.
    window : float, optional
        Window length (s); overrides ``options.window``.
    options : TrackOptions, optional
    progress : bool
        Show a tqdm progress bar over the windows.
    t_start : float, optional
        Absolute time (s) of ``initial_pose`` and of the first window's start; default the first event's.
    rng : numpy.random.Generator, optional
        For the robust estimators and the cold start (default a fixed seed: deterministic).

    Returns
    -------
    Track
        One row per window (consecutive, from ``t_start`` to past the last event; each
        ``min(window, max(min_window, window_angle_deg / predicted speed))`` long), pose and velocity at its middle,
        with a status: tracked, reinitialised, ``coasting: <reason>`` (the prediction, flagged) or
        ``lost: <reason>`` (no pose).

    Raises
    ------
    ValueError
        Events unsorted, off the sensor or not an EventArray; a camera without size; an initial pose
        from which no segment is in view (e.g. map and pose in different units); no initial pose
        where no cold start is available.
    DegenerateError
        A map of fewer than three segments.
    """
    opt = options if options is not None else TrackOptions()
    if not isinstance(opt, TrackOptions):
        raise ValueError(f"options must be a TrackOptions, found {type(opt).__name__}")
    if window is not None:
        opt = opt.updated(window=float(window))
    if t_start is None:
        t_start = float(events.t[0]) if isinstance(events, EventArray) and len(events) else 0.0
    t_start = float(t_start)
    if not math.isfinite(t_start):
        raise ValueError(f"t_start must be finite, found {t_start!r}")
    _check_inputs(events, camera, line_map, initial_pose, initial_velocity, t_start)
    if initial_pose is None and _cold_start_fn() is None:
        raise ValueError(f"initial_pose is required here: {COLD_START_UNAVAILABLE} (eventgeom.frontend has no "
                         "cold_start)")
    t_end = float(events.t[-1]) if len(events) else t_start
    tr = _Tracker(camera, line_map, opt, rng if rng is not None else np.random.default_rng(0))
    rows: list[dict[str, Any]] = []
    state: tuple[Pose, Velocity, Array, float] | None = None
    if initial_pose is not None:
        vel0 = initial_velocity if initial_velocity is not None else Velocity.zero()
        state = (initial_pose, vel0, _initial_covariance(opt, initial_pose, initial_velocity is not None), t_start)
    last_good, last_cold = t_start, -math.inf
    last_pose = initial_pose  # the last measured pose: the cold start tries it first when the track is lost
    accel = 0.0  # running estimate of the angular acceleration (rad/s^2) from consecutive measured windows
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(events), desc="track", unit="ev", unit_scale=True)
    a, i0 = t_start, int(np.searchsorted(events.t, t_start, side="left"))
    nan3 = np.full(3, np.nan)
    while True:
        w = opt.window if state is not None else opt.cold_start_window
        if state is None:  # lost: the cold start's window, shorter where events are dense (fast motion blurs)
            j = min(i0 + 4 * opt.window_events, len(events)) - 1
            if j >= i0:
                w = min(w, max(opt.min_window, float(events.t[j]) - a))
        if state is not None and opt.window_angle_deg is not None:
            sd = math.sqrt(max(float(np.linalg.eigvalsh(state[2][6:9, 6:9])[-1]), 0.0))
            speed = float(np.degrees(np.linalg.norm(state[1].omega) + sd))  # an unknown speed shortens too
            w = opt.window_angle_deg / max(speed, 1e-9)
            j = min(i0 + opt.window_events, len(events)) - 1  # long enough for window_events events
            if j >= i0:
                w = max(w, float(events.t[j]) - a)
            w = min(w, opt.window)
            if accel > 0:  # the constant-velocity model leaves the motion by ~accel w^2 / 2
                w = min(w, math.sqrt(2.0 * math.radians(opt.accel_angle_deg) / accel))
            w = max(opt.min_window, w)
        b = a + w
        tick = time.perf_counter()
        i1 = int(np.searchsorted(events.t, b, side="left"))
        c = 0.5 * (a + b)
        ev = EventArray(events.t[i0:i1], events.x[i0:i1], events.y[i0:i1], events.p[i0:i1])
        row: dict[str, Any] = dict(time=c, a=a, b=b, R=np.full((3, 3), np.nan), t=nan3, omega=nan3, v=nan3,
                                   cov=np.full((12, 12), np.nan), n_events=len(ev), n_used=0, n_lines=0,
                                   ratio=math.nan, rms=math.nan, sigma=math.nan, elapsed=0.0, status="", method="none",
                                   ids=np.zeros(0, np.int64))
        rows.append(row)
        if bar is not None:
            bar.update(len(ev))
        a, i0 = b, i1
        last = b > t_end
        reinit = False
        if state is None:
            if len(ev) < opt.min_events:
                row["status"] = f"{STATUS_LOST}: {len(ev)} events in the window"
            elif c - last_cold < opt.cold_start_every:
                row["status"] = f"{STATUS_LOST}: waiting to retry the cold start"
            else:
                last_cold = c
                p0, v0, why = tr.cold_start(ev, c, last_pose)
                if p0 is None and last_pose is not None and c - last_good <= opt.reacquire_within:
                    # near the last measured pose: the window's own robust measurement from a wide prior
                    cov_w = _initial_covariance(opt.updated(init_sigma_deg=opt.reacquire_sigma_deg), last_pose, False)
                    m0 = tr.measure(ev, last_pose, Velocity.zero(), cov_w, c)
                    if m0.ok and m0.pose is not None:
                        p0, v0 = m0.pose, m0.velocity
                    else:
                        why += f"; from the last pose: {m0.reason}"
                if p0 is None:
                    row["status"] = f"{STATUS_LOST}: {why}"
                else:
                    cov0 = _initial_covariance(opt.updated(init_sigma_deg=0.5, init_sigma_t=0.01), p0, True)
                    state, reinit = (p0, v0, cov0, c), True
            if state is None:
                row["elapsed"] = time.perf_counter() - tick
                if last:
                    break
                continue
        pose, vel, cov, ts = state
        qa = max(opt.angular_accel, opt.accel_margin * accel)
        pose_p, vel_p, cov_p = predict(pose, vel, cov, c - ts, qa, opt.linear_accel)
        m = tr.measure(ev, pose_p, vel_p, cov_p, c)
        row.update(n_used=m.n_used, n_lines=m.n_lines, ratio=m.inlier_ratio, rms=m.rms_px, sigma=m.sigma_px)
        if m.line_ids is not None:
            row["ids"] = np.asarray(m.line_ids, np.int64)
        if m.ok:
            assert m.pose is not None and m.velocity is not None and m.covariance is not None
            if not reinit and c > ts:
                acc = float(np.linalg.norm(m.velocity.omega - vel.omega)) / (c - ts)
                accel = acc if accel == 0.0 else (1.0 - opt.accel_smoothing) * accel + opt.accel_smoothing * acc
            state = (m.pose, m.velocity, m.covariance, c)
            last_good, last_pose = c, m.pose
            row.update(status=STATUS_REINITIALISED if reinit else STATUS_TRACKED,
                       method="cold start" if reinit else m.method, R=m.pose.R, t=m.pose.t, omega=m.velocity.omega,
                       v=m.velocity.v, cov=m.covariance)
        elif reinit:  # the cold start's pose did not survive the window's own checks
            state = None
            row["status"] = f"{STATUS_LOST}: cold start pose rejected: {m.reason}"
        elif c - last_good > opt.lost_after or _rot_std_deg(cov_p) > opt.max_coast_sigma_deg:
            state = None
            row["status"] = f"{STATUS_LOST}: {m.reason}"
        else:
            state = (pose_p, vel_p, cov_p, c)
            row.update(status=f"{STATUS_COASTING}: {m.reason}", method="prediction", R=pose_p.R, t=pose_p.t,
                       omega=vel_p.omega, v=vel_p.v, cov=cov_p)
        row["elapsed"] = time.perf_counter() - tick
        if last:
            break
    if bar is not None:
        bar.close()

    def col(key: str, dtype: Any = float) -> Any:
        return np.array([r[key] for r in rows], dtype=dtype)

    return Track(col("time"), col("a"), col("b"), col("R"), col("t"), col("omega"), col("v"), col("cov"),
                 col("n_events", np.int64), col("n_used", np.int64), col("n_lines", np.int64), col("ratio"),
                 col("rms"), col("sigma"), col("elapsed"), tuple(r["status"] for r in rows),
                 tuple(r["method"] for r in rows), tuple(r["ids"] for r in rows))
