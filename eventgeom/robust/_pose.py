"""Robust absolute pose from one instant's slices: :func:`estimate_pose` (LO-MSAC over the batched
minimal solver :func:`~eventgeom.solvers.abs_pol_minimal_batch`).

Data units are slices (one line at one instant); a minimal sample is 3 slices of 3 distinct lines.
Candidates are scored by every event's distance to its projected line in pixels (normalised distance
times ``focal``), events behind the camera counting as outliers; a slice is an inlier when most of its
events are. Local optimisation: Gauss-Newton on the pose cost of the inlier slices.
Conventions: ``X_c = R X_w + t``; bearings ``(x, y, 1)``. Measurements: ``notes/robust.md``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import DegenerateError
from ..geometry import Pose, so3_exp
from ..lines import Lines3D
from ..observations import Observations
from ..solvers import abs_pol_minimal_batch
from ..solvers._common import ORTH_WEIGHT, _residuals_jacobian, check_problem, usable_slices
from ..solvers._verdict import pose_verdict
from . import _kernels
from ._ransac import DEFAULT_SEED, RansacOptions, RansacResult, ransac

__all__ = ["PoseEstimator", "estimate_pose", "THRESHOLD_PX", "MIN_LINES_FOUND", "ROTATION_BOUND_FOUND_DEG"]

Array = NDArray[np.float64]

#: Default inlier threshold (pixels): 3 sigma of 1 px event noise.
THRESHOLD_PX = 3.0
#: Fewest distinct inlier lines of a pose reported as found (three lines fit up to 8 poses exactly).
MIN_LINES_FOUND = 4
#: A pose whose 3-sigma rotation bound (covariance on its inliers) exceeds this is not reported as found
#: (the solvers' reliability bound; measurements in notes/robust.md).
ROTATION_BOUND_FOUND_DEG = 2.0
#: Two line directions with ``|d_i x d_j|`` below this are parallel; lines with a reciprocal product
#: below this (relative to their moments) are coplanar.
PARALLEL_TOL = 1e-6
#: Gauss-Newton steps of one local optimisation (converged to ~1e-6 deg after 3 from a minimal pose).
GN_STEPS = 4


class PoseEstimator:
    """The pose estimator of the protocol (:class:`~eventgeom.robust.Estimator`) on one instant.

    Parameters
    ----------
    lines : Lines3D
    obs : Observations
        One instant (slices of one window).
    threshold_px : float
        Inlier threshold of an event's distance to its projected line (pixels).
    focal : float
        Focal length (pixels) turning normalised distances into pixels.
    """

    sample_size = 3

    def __init__(self, lines: Lines3D, obs: Observations, threshold_px: float, focal: float) -> None:
        self.lines, self.obs = lines, obs
        self.num_data = obs.n_slices
        self.thr2, self.f2 = float(threshold_px) ** 2, float(focal) ** 2
        self.pool = np.flatnonzero(usable_slices(obs) & (obs.events_per_slice() >= 2))
        self._args = (lines.d, lines.m, obs.slice_line, obs.event_slice, obs.event_bearing)
        self._pair_tables()

    def draw_samples(self, rng: np.random.Generator, n: int) -> tuple[NDArray[np.int64], int]:
        """Triples of usable slices of distinct lines; triples of parallel or concurrent lines are skipped."""
        pool, sl = self.pool, self.obs.slice_line
        if np.unique(sl[pool]).size < 3:
            return np.zeros((0, 3), np.int64), n
        out = np.zeros((0, 3), np.int64)
        for _ in range(20):  # rejection of repeated lines; a few rounds suffice
            idx = pool[rng.integers(0, pool.size, size=(2 * n + 8, 3))]
            li = sl[idx]
            idx = idx[(li[:, 0] != li[:, 1]) & (li[:, 0] != li[:, 2]) & (li[:, 1] != li[:, 2])]
            out = np.concatenate([out, idx])
            if len(out) >= n:
                break
        out = out[:n]
        ok = self._nondegenerate(out)
        return out[ok], int(np.count_nonzero(~ok))

    def _nondegenerate(self, idx: NDArray[np.int64]) -> NDArray[np.bool_]:
        """Samples whose lines are neither all parallel nor concurrent (pairwise coplanar, not in one plane)."""
        li = self.obs.slice_line[idx]
        i, j, k = li[:, 0], li[:, 1], li[:, 2]
        par, cop = self._parallel, self._coplanar
        parallel = par[i, j] & par[i, k]
        maybe = cop[i, j] & cop[i, k] & cop[j, k] & ~parallel
        concurrent = np.zeros(len(li), bool)
        if np.any(maybe):
            concurrent[maybe] = np.abs(np.linalg.det(self._dn[li[maybe]])) > PARALLEL_TOL
        return ~(parallel | concurrent)

    def _pair_tables(self) -> None:
        """Pairwise parallel and coplanar flags of the lines (L, L), once."""
        d, m = self.lines.d, self.lines.m
        nd = np.linalg.norm(d, axis=1)
        self._dn = d / nd[:, None]
        mn = m / nd[:, None]
        self._parallel = np.linalg.norm(np.cross(self._dn[:, None], self._dn[None]), axis=-1) < PARALLEL_TOL
        scale = 1.0 + np.max(np.linalg.norm(mn, axis=1))
        self._coplanar = np.abs(self._dn @ mn.T + mn @ self._dn.T) < PARALLEL_TOL * scale

    def generate_models(self, samples: NDArray[np.int64]) -> tuple[Array, Array]:
        """Every valid candidate ``(R (K, 3, 3), t (K, 3))`` of the batched minimal solver."""
        res = abs_pol_minimal_batch(self.lines, self.obs, samples)
        ok = res.valid & np.all(np.isfinite(res.t), axis=-1)
        return np.ascontiguousarray(res.R[ok]), np.ascontiguousarray(res.t[ok])

    def score_models(self, models: tuple[Array, Array]) -> tuple[Array, NDArray[np.int64]]:
        return _kernels.score_poses(*self._args, models[0], models[1], self.thr2, self.f2, 0.5)

    def event_inliers(self, model: tuple[Array, Array]) -> tuple[Array, NDArray[np.bool_], NDArray[np.bool_]]:
        """Squared pixel residuals (E,), event inlier mask (E,) (within the threshold, in front) and
        slice inlier mask (S,) (more than half of its events)."""
        r2, front = _kernels.event_residuals(*self._args, np.ascontiguousarray(model[0]),
                                             np.ascontiguousarray(model[1]), self.f2)
        ev = front & (r2 < self.thr2)
        es = self.obs.event_slice
        cnt = np.bincount(es, minlength=self.num_data)
        sl = np.bincount(es, weights=ev, minlength=self.num_data) > 0.5 * cnt
        return r2, ev & sl[es], sl & (cnt > 0)

    def score_model(self, model: tuple[Array, Array]) -> tuple[float, NDArray[np.bool_]]:
        s, _ = _kernels.score_poses(*self._args, np.ascontiguousarray(model[0])[None],
                                    np.ascontiguousarray(model[1])[None], self.thr2, self.f2, 0.5)
        return float(s[0]), self.event_inliers(model)[2]

    def refine_model(self, model: tuple[Array, Array], inliers: NDArray[np.bool_]) -> tuple[Array, Array]:
        """Gauss-Newton on the solvers' pose cost (:func:`~eventgeom.solvers.refine_pose`'s residuals and
        Jacobian, compiled) restricted to the rows of the inlier slices; the start when it does not
        improve. (``refine_pose`` itself, scipy's LM, costs ~10x more per call here.)"""
        if np.unique(self.obs.slice_line[inliers]).size < 3:
            return model
        rows = np.concatenate([inliers[self.obs.event_slice], inliers])
        R, t = np.asarray(model[0], float), np.asarray(model[1], float)
        r, J = _residuals_jacobian(self.lines, self.obs, R, t, ORTH_WEIGHT)
        cost = float(r[rows] @ r[rows])
        for _ in range(GN_STEPS):
            Jr, rr = J[rows], r[rows]
            try:
                dx = -np.linalg.solve(Jr.T @ Jr + 1e-12 * np.eye(6), Jr.T @ rr)
            except np.linalg.LinAlgError:
                break
            R1, t1 = so3_exp(dx[:3]) @ R, t + dx[3:]
            r1, J1 = _residuals_jacobian(self.lines, self.obs, R1, t1, ORTH_WEIGHT)
            c1 = float(r1[rows] @ r1[rows])
            if not c1 < cost:
                break
            converged = c1 > (1.0 - 1e-8) * cost
            R, t, r, J, cost = R1, t1, r1, J1, c1
            if converged:
                break
        return R, t


def _check(lines: Any, obs: Any, threshold_px: float, focal: float, prior: Any) -> None:
    check_problem(lines, obs, solver="estimate_pose", min_lines=3)
    if not (threshold_px > 0 and math.isfinite(threshold_px)):
        raise ValueError(f"estimate_pose: threshold_px must be finite and > 0, found {threshold_px!r}")
    if not (focal > 0 and math.isfinite(focal)):
        raise ValueError(f"estimate_pose: focal must be finite and > 0 (pixels), found {focal!r}")
    if prior is not None and not isinstance(prior, Pose):
        raise TypeError(f"estimate_pose: prior must be a Pose or None, found {type(prior).__name__}")


def estimate_pose(lines: Lines3D, obs: Observations, *, focal: float, prior: Pose | None = None,
                  rng: np.random.Generator | None = None, threshold_px: float = THRESHOLD_PX,
                  options: RansacOptions | None = None) -> RansacResult:
    """Robust world-to-camera pose from one instant's slices, some of them of the wrong line.

    Parameters
    ----------
    lines : Lines3D
        World lines (L).
    obs : Observations
        One instant (``scene.obs.window(0)``): S slices, E events.
    focal : float
        Focal length in pixels (the residuals and ``threshold_px`` are in pixels).
    prior : Pose, optional
        Scored (and locally optimised) before any sample, e.g. the previous frame's pose.
    rng : numpy.random.Generator, optional
        Draws the samples; default a fixed seed (deterministic).
    threshold_px : float
        Inlier threshold of an event's distance to its projected line (pixels).
    options : RansacOptions, optional
        Driver options; their ``threshold`` is replaced by ``threshold_px``.

    Returns
    -------
    RansacResult
        ``model``: a :class:`~eventgeom.Pose` or None. Found only with at least
        ``max(min_inliers, min_inlier_fraction * S)`` inlier slices of >= :data:`MIN_LINES_FOUND`
        distinct lines and a 3-sigma rotation bound (covariance on the inliers) <=
        :data:`ROTATION_BOUND_FOUND_DEG`; ``reliable``: the solvers' verdict
        (:func:`~eventgeom.solvers._verdict.pose_verdict`) on the inliers. ``detail``: ``rms_px`` of
        the inlier events, ``rotation_bound_deg``, ``reasons`` of the verdict, ``prior_score``.

    Raises
    ------
    DegenerateError
        Fewer than 3 distinct lines with events.
    """
    _check(lines, obs, threshold_px, focal, prior)
    opt = RansacOptions(**{**(options or RansacOptions()).__dict__, "threshold": float(threshold_px)})
    est = PoseEstimator(lines, obs, threshold_px, focal)
    if np.unique(obs.slice_line[est.pool]).size < 3:
        raise DegenerateError("estimate_pose: fewer than 3 lines with slices whose events determine an event plane")
    gen = rng if rng is not None else np.random.default_rng(DEFAULT_SEED)
    out = ransac(est, opt, gen, None if prior is None else (prior.R, prior.t))
    stats = dict(iterations=out.iterations, models_tried=out.models_tried, models_skipped=out.models_skipped,
                 refinements=out.refinements)
    S, E = obs.n_slices, obs.n_events

    def none(reason: str, detail: dict[str, Any] | None = None) -> RansacResult:
        return RansacResult(None, np.zeros(S, bool), np.zeros(E, bool), math.inf, reason=reason,
                            detail={"prior_score": out.prior_score, **(detail or {})}, **stats)

    if out.model is None:
        return none("no sample gave a pose with 3 inlier slices in front of the camera")
    r2, ev, sl = est.event_inliers(out.model)
    n_in = int(np.count_nonzero(sl))
    need = max(opt.min_inliers, math.ceil(opt.min_inlier_fraction * S))
    n_lines = int(np.unique(obs.slice_line[sl]).size)
    if n_in < need:
        return none(f"best pose has {n_in} inlier slices, fewer than the minimum {need}", {"n_inliers": n_in})
    if n_lines < MIN_LINES_FOUND:
        return none(f"best pose's inliers are of {n_lines} lines, fewer than {MIN_LINES_FOUND}")
    pose = Pose(out.model[0], out.model[1])
    sub = obs.select(sl)
    verdict = pose_verdict(lines, sub, pose, 1.0)
    detail = {"rms_px": float(np.sqrt(np.mean(r2[ev]))), "rotation_bound_deg": verdict.rotation_bound_deg,
              "reasons": verdict.reasons, "n_inliers": n_in, "prior_score": out.prior_score}
    if not verdict.rotation_bound_deg <= ROTATION_BOUND_FOUND_DEG:
        return none(f"best pose's 3-sigma rotation bound {verdict.rotation_bound_deg:.3g} deg exceeds "
                    f"{ROTATION_BOUND_FOUND_DEG} deg", detail)
    return RansacResult(pose, sl, ev, out.score, reliable=verdict.reliable, detail=detail, **stats)
