"""Robust angular and linear velocity given the pose at ``t0``: :func:`estimate_velocity`.

Data units are slices of all windows; a minimal sample is 3 slices of 3 distinct lines in one window
at ``tau = t - t0 != 0`` (with the pose at ``t0``: 3 lines seen in 2 windows, :func:`~eventgeom.solvers.vel_lin`'s
minimum), solved as :func:`~eventgeom.solvers.vel_lin` does, many samples at once. Candidates are scored by
every event's distance in pixels to its line projected at the event's own time (constant-velocity model
``R(tau) = exp([omega]x tau) R0``, ``t(tau) = exp([omega]x tau) t0 + v tau``); local optimisation:
:func:`~eventgeom.solvers.vel_opt` on the inlier slices.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import DegenerateError
from ..geometry import Pose, Velocity, so3_exp
from ..lines import Lines3D
from ..observations import Observations
from ..solvers import vel_opt
from ..solvers._common import usable_slices
from ..solvers._vel_lin import check_velocity_problem
from . import _kernels
from ._ransac import DEFAULT_SEED, RansacOptions, RansacResult, ransac

__all__ = ["VelocityEstimator", "estimate_velocity", "THRESHOLD_PX_VELOCITY"]

Array = NDArray[np.float64]

#: Default inlier threshold (pixels) of the velocity score.
THRESHOLD_PX_VELOCITY = 3.0
#: A sample whose 3x3 angular-velocity system is worse conditioned than this is skipped as degenerate.
COND_MAX = 1e8


class VelocityEstimator:
    """The velocity estimator of the protocol (:class:`~eventgeom.robust.Estimator`).

    Parameters
    ----------
    lines : Lines3D
    obs : Observations
        All windows (absolute times).
    pose : Pose
        World-to-camera pose at ``t0``.
    t0 : float
        Reference time (absolute seconds).
    threshold_px, focal : float
        Inlier threshold (pixels) and focal length (pixels).
    """

    sample_size = 3

    def __init__(self, lines: Lines3D, obs: Observations, pose: Pose, t0: float, threshold_px: float,
                 focal: float) -> None:
        self.lines, self.obs, self.pose, self.t0 = lines, obs, pose, t0
        self.num_data = obs.n_slices
        self.thr2, self.f2 = float(threshold_px) ** 2, float(focal) ** 2
        d, m = lines.d[obs.slice_line], lines.m[obs.slice_line]
        self.a0 = np.ascontiguousarray(d @ pose.R.T)
        self.m0 = np.ascontiguousarray(m @ pose.R.T + np.cross(pose.t, self.a0))
        self.tau_s = obs.slice_time - t0
        self.tau_e = np.ascontiguousarray(obs.event_time - t0)
        ok = usable_slices(obs) & (obs.events_per_slice() >= 2) & (self.tau_s != 0)
        # per window, the usable slices at tau != 0; windows with >= 3 distinct lines can be sampled
        self.groups = [g for g in (np.flatnonzero(ok & (obs.slice_window == w)) for w in obs.windows)
                       if np.unique(obs.slice_line[g]).size >= 3]
        order = np.argsort(obs.event_slice, kind="stable")
        self._ev_order = order
        self._ev_start = np.searchsorted(obs.event_slice[order], np.arange(obs.n_slices))
        self._ev_count = obs.events_per_slice()

    def draw_samples(self, rng: np.random.Generator, n: int) -> tuple[NDArray[np.int64], int]:
        """Triples of slices of distinct lines, each triple within one window at ``tau != 0``."""
        if not self.groups:
            return np.zeros((0, 3), np.int64), n
        gi = rng.integers(0, len(self.groups), size=2 * n + 8)
        sizes = np.array([len(g) for g in self.groups])[gi]
        pick = (rng.random((gi.size, 3)) * sizes[:, None]).astype(np.int64)
        flat = np.concatenate(self.groups)
        off = np.concatenate([[0], np.cumsum([len(g) for g in self.groups])[:-1]])[gi]
        idx = flat[off[:, None] + pick]
        li = self.obs.slice_line[idx]
        idx = idx[(li[:, 0] != li[:, 1]) & (li[:, 0] != li[:, 2]) & (li[:, 1] != li[:, 2])][:n]
        ok = self._omega_ok(idx)
        return idx[ok], int(np.count_nonzero(~ok))

    def _omega_rows(self, samples: NDArray[np.int64]) -> tuple[Array, Array]:
        """The first-order orthogonality rows ``A omega = b`` of each sample, (B, 3, 3) and (B, 3)."""
        a, n, tau = self.a0[samples], self.obs.slice_normal[samples], self.tau_s[samples]
        return tau[..., None] * np.cross(a, n), -np.einsum("bsi,bsi->bs", n, a)

    def _omega_ok(self, samples: NDArray[np.int64]) -> NDArray[np.bool_]:
        """Samples whose omega rows are well conditioned (not parallel or concurrent lines)."""
        if not len(samples):
            return np.zeros(0, bool)
        sv = np.linalg.svd(self._omega_rows(samples)[0], compute_uv=False)
        return sv[:, -1] > sv[:, 0] / COND_MAX

    def generate_models(self, samples: NDArray[np.int64]) -> tuple[Array, Array]:
        """``vel_lin`` on every sample at once: omega from the 3 first-order orthogonality rows, then
        v by least squares on the collinearity rows of the samples' events. Ill-conditioned samples
        (skipped when drawn) give no model."""
        A, b = self._omega_rows(samples)
        w = np.linalg.solve(A, b[..., None])[..., 0]  # (B', 3)
        # the samples' events: (sample, event) pairs
        cnt = self._ev_count[samples]  # (B', 3)
        tot = cnt.sum(axis=1)
        owner = np.repeat(np.arange(len(samples)), tot)
        starts = np.repeat(self._ev_start[samples].ravel(), cnt.ravel())
        within = np.arange(starts.size) - np.repeat(np.cumsum(cnt.ravel()) - cnt.ravel(), cnt.ravel())
        ev = self._ev_order[starts + within]
        s_of = self.obs.event_slice[ev]
        te = self.tau_e[ev]
        Q = so3_exp(w[owner] * te[:, None])
        Qa = np.einsum("eij,ej->ei", Q, self.a0[s_of])
        Qm = np.einsum("eij,ej->ei", Q, self.m0[s_of])
        h = self.obs.event_bearing[ev]
        Ar = te[:, None] * np.cross(Qa, h)
        br = -np.einsum("ei,ei->e", h, Qm)
        G = np.zeros((len(samples), 9))
        np.add.at(G, owner, (Ar[:, :, None] * Ar[:, None, :]).reshape(-1, 9))
        g = np.zeros((len(samples), 3))
        np.add.at(g, owner, Ar * br[:, None])
        G = G.reshape(-1, 3, 3)
        ev_g = np.linalg.eigvalsh(G)
        ok = ev_g[:, 0] > ev_g[:, -1] / COND_MAX**2
        v = np.linalg.solve(G[ok], g[ok][..., None])[..., 0]
        return np.ascontiguousarray(w[ok]), np.ascontiguousarray(v)

    def score_models(self, models: tuple[Array, Array]) -> tuple[Array, NDArray[np.int64]]:
        return _kernels.score_velocities(self.a0, self.m0, self.obs.event_slice, self.obs.event_bearing, self.tau_e,
                                         np.ascontiguousarray(models[0]), np.ascontiguousarray(models[1]),
                                         self.thr2, self.f2, 0.5)

    def event_inliers(self, model: tuple[Array, Array]) -> tuple[Array, NDArray[np.bool_], NDArray[np.bool_]]:
        """Squared pixel residuals (E,), event inlier mask (E,) and slice inlier mask (S,)."""
        r2, front = _kernels.velocity_event_residuals(self.a0, self.m0, self.obs.event_slice, self.obs.event_bearing,
                                                      self.tau_e, np.ascontiguousarray(model[0], dtype=float),
                                                      np.ascontiguousarray(model[1], dtype=float), self.f2)
        ev = front & (r2 < self.thr2)
        es = self.obs.event_slice
        cnt = np.bincount(es, minlength=self.num_data)
        sl = (np.bincount(es, weights=ev, minlength=self.num_data) > 0.5 * cnt) & (cnt > 0)
        return r2, ev & sl[es], sl

    def score_model(self, model: tuple[Array, Array]) -> tuple[float, NDArray[np.bool_]]:
        s, _ = self.score_models((np.asarray(model[0])[None], np.asarray(model[1])[None]))
        return float(s[0]), self.event_inliers(model)[2]

    def refine_model(self, model: tuple[Array, Array], inliers: NDArray[np.bool_]) -> tuple[Array, Array]:
        sub = self.obs.select(inliers)
        try:
            vel = vel_opt(self.lines, sub, self.pose, init=Velocity(model[0], model[1]), t0=self.t0, max_nfev=30)[0]
        except DegenerateError:
            return model
        return vel.omega, vel.v


def estimate_velocity(lines: Lines3D, obs: Observations, pose: Pose, *, focal: float, t0: float | None = None,
                      prior: Velocity | None = None, rng: np.random.Generator | None = None,
                      threshold_px: float = THRESHOLD_PX_VELOCITY,
                      options: RansacOptions | None = None) -> RansacResult:
    """Robust ``(omega, v)`` from all windows given the pose at ``t0``, some slices of the wrong line.

    Parameters
    ----------
    lines : Lines3D
    obs : Observations
        All windows (S slices, E events), absolute times.
    pose : Pose
        World-to-camera pose at ``t0``.
    focal : float
        Focal length (pixels).
    t0 : float, optional
        Reference time (absolute seconds) of ``pose``; default ``obs.t0``.
    prior : Velocity, optional
        Scored first.
    rng : numpy.random.Generator, optional
        Default a fixed seed (deterministic).
    threshold_px : float
        Inlier threshold of an event's distance to its line at the event's time (pixels).
    options : RansacOptions, optional
        Driver options; ``threshold`` is replaced by ``threshold_px``.

    Returns
    -------
    RansacResult
        ``model``: a :class:`~eventgeom.Velocity` (rad/s, m/s) or None with a ``reason``; found with
        at least ``max(min_inliers, min_inlier_fraction * S)`` inlier slices of >= 3 lines;
        ``reliable``: :func:`~eventgeom.solvers.vel_opt`'s verdict on the inliers (relative 1-sigma below
        its bound). ``detail``: ``rms_px``, ``rel_std``, ``reasons``.

    Raises
    ------
    DegenerateError
        Fewer than 3 lines seen at ``tau != 0``.
    """
    t0 = check_velocity_problem(lines, obs, pose, "estimate_velocity", t0)
    if not (threshold_px > 0 and math.isfinite(threshold_px)):
        raise ValueError(f"estimate_velocity: threshold_px must be finite and > 0, found {threshold_px!r}")
    if not (focal > 0 and math.isfinite(focal)):
        raise ValueError(f"estimate_velocity: focal must be finite and > 0 (pixels), found {focal!r}")
    if prior is not None and not isinstance(prior, Velocity):
        raise TypeError(f"estimate_velocity: prior must be a Velocity or None, found {type(prior).__name__}")
    opt = RansacOptions(**{**(options or RansacOptions()).__dict__, "threshold": float(threshold_px)})
    est = VelocityEstimator(lines, obs, pose, t0, threshold_px, focal)
    if not est.groups:
        raise DegenerateError("estimate_velocity: no window at tau != 0 holds usable slices of 3 distinct lines")
    gen = rng if rng is not None else np.random.default_rng(DEFAULT_SEED)
    out = ransac(est, opt, gen, None if prior is None else (prior.omega, prior.v))
    stats: dict[str, Any] = dict(iterations=out.iterations, models_tried=out.models_tried,
                                 models_skipped=out.models_skipped, refinements=out.refinements)
    S, E = obs.n_slices, obs.n_events

    def none(reason: str) -> RansacResult:
        return RansacResult(None, np.zeros(S, bool), np.zeros(E, bool), math.inf, reason=reason, **stats)

    if out.model is None:
        return none("no sample gave a velocity with 3 inlier slices")
    r2, ev, sl = est.event_inliers(out.model)
    n_in = int(np.count_nonzero(sl))
    need = max(opt.min_inliers, math.ceil(opt.min_inlier_fraction * S))
    if n_in < need:
        return none(f"best velocity has {n_in} inlier slices, fewer than the minimum {need}")
    vel = Velocity(out.model[0], out.model[1])
    try:
        _, info = vel_opt(lines, obs.select(sl), pose, init=vel, t0=t0, max_nfev=1, return_info=True)
        reliable, reasons, rel = info.reliable, info.reasons, info.detail["rel_std"]
    except DegenerateError as exc:
        reliable, reasons, rel = False, (str(exc),), math.inf
    detail = {"rms_px": float(np.sqrt(np.mean(r2[ev]))), "rel_std": rel, "reasons": reasons, "n_inliers": n_in}
    return RansacResult(vel, sl, ev, out.score, reliable=reliable, detail=detail, **stats)
