"""Robust absolute pose from one instant's slices: :func:`estimate_pose` (LO-MSAC, compiled search).

Data units are slices (one line at one instant); a minimal sample is 3 slices of 3 distinct lines,
solved by :func:`~eventgeom.solvers._numba.p3l.p3l_rotations` (the orthogonality of the three
slices as one degree-8 polynomial) with a translation from the sample's events. Candidates are scored
by every event's distance to its projected line in pixels (normalised distance times ``focal``),
truncated at the threshold (MSAC), events behind the camera counting as outliers; a slice is an inlier
when most of its events are. Local optimisation: Gauss-Newton on the inlier slices' event distances
(each slice's summed exactly from its event scatter), after every new best and every near miss (one
inlier slice beyond the sample, within two outlier slices' score of the best); default confidence
:data:`CONFIDENCE`. Conventions: ``X_c = R X_w + t``; bearings ``(x, y, 1)``. Measurements: ``notes/robust.md``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import DegenerateError
from ..geometry import Pose
from ..lines import Lines3D
from ..observations import Observations
from ..solvers._common import check_problem, usable_slices
from ..solvers._numba.abs_pol import pol_slice_arrays
from ..solvers._verdict import bound_reasons, noise_reasons
from . import _kernels, _search_kernels
from ._ransac import DEFAULT_SEED, RansacOptions, RansacResult, ransac

__all__ = ["PoseEstimator", "estimate_pose", "THRESHOLD_PX", "MIN_LINES_FOUND", "ROTATION_BOUND_FOUND_DEG",
           "CONFIDENCE"]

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
GN_STEPS = 6
#: Orthogonality screen of a candidate rotation (before its translation and score): a slice with
#: ``(n . R d)^2 > SCREEN thr^2 / f^2 k |W' R d|^2`` cannot be a pixel inlier (first-order bound of the
#: event-plane normal's deviation for ``k`` events within ``thr``: factor 2, times 4 for margin).
SCREEN = 8.0
#: Near misses also get a local optimisation: a candidate with one inlier slice beyond its sample scoring
#: within this many outlier slices' worth (``thr^2`` times the mean events per slice) of the best so far.
LO_MARGIN_SLICES = 2.0
#: Default confidence of the adaptive sample count (when no ``options`` are given): 0.99 is as successful
#: as 0.9999 at 30-70 % wrong slices with half the samples at 70 %; 0.9 (a quarter) is faster than tuned
#: PoseLib there but reported one pose > 5 deg off as found in 2000 trials (notes/robust.md).
CONFIDENCE = 0.99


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
        self.num_data = S = obs.n_slices
        self.thr2, self.f2, self.focal = float(threshold_px) ** 2, float(focal) ** 2, float(focal)
        self.pool = np.flatnonzero(usable_slices(obs) & (obs.events_per_slice() >= 2))
        _, _, _, G, W, resid, dof = pol_slice_arrays(lines.d, lines.m, obs.slice_line, obs.slice_normal,
                                                      obs.event_slice, obs.event_bearing, np.arange(S), False)[:7]
        self.G, self.W, self.fit_resid, self.fit_dof = G, W, resid, dof
        self.cnt, self.hm = _search_kernels.slice_means(obs.event_slice, obs.event_bearing, S)
        order = np.argsort(obs.event_slice, kind="stable")  # events grouped by slice
        self.hs = np.ascontiguousarray(obs.event_bearing[order], dtype=float)
        self.off = np.concatenate([[0], np.cumsum(self.cnt.astype(np.int64))])
        self.D = np.ascontiguousarray(lines.d, dtype=float)
        self.Mo = np.ascontiguousarray(lines.m, dtype=float)
        self.N = np.ascontiguousarray(obs.slice_normal, dtype=float)
        self.sl = np.ascontiguousarray(obs.slice_line, dtype=np.int64)
        self.Ds = np.ascontiguousarray(self.D[self.sl])
        self.Q = _search_kernels.screen_forms(self.N, W, self.cnt, self.thr2, self.f2, SCREEN)
        self._args = (lines.d, lines.m, obs.slice_line, obs.event_slice, obs.event_bearing)
        self._pair_tables()
        self.n_pool_lines = int(np.unique(self.sl[self.pool]).size)
        self.lo_margin = LO_MARGIN_SLICES * self.thr2 * float(np.mean(self.cnt[self.pool])) if self.pool.size else 0.0

    def draw_samples(self, rng: np.random.Generator, n: int) -> tuple[NDArray[np.int64], int]:
        """Triples of usable slices of distinct lines; triples of parallel or concurrent lines are skipped."""
        pool, sl = self.pool, self.sl
        if self.n_pool_lines < 3:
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
        self._dn, self._parallel, self._coplanar = _search_kernels.pair_tables(
            np.ascontiguousarray(self.lines.d, dtype=float), np.ascontiguousarray(self.lines.m, dtype=float),
            PARALLEL_TOL)

    def generate_models(self, samples: NDArray[np.int64]) -> tuple[Array, Array]:
        """Every real rotation of each sample with its sample's translation ``(R (K, 3, 3), t (K, 3))``."""
        return _search_kernels.sample_candidates(self.D, self.Mo, self.sl, self.N, self.G,
                                          np.ascontiguousarray(samples, dtype=np.int64))

    def score_models(self, models: tuple[Array, Array]) -> tuple[Array, NDArray[np.int64]]:
        return _search_kernels.event_scores(self.D, self.Mo, self.sl, self.hs, self.off,
                                     np.ascontiguousarray(models[0]), np.ascontiguousarray(models[1]),
                                     self.thr2, self.f2, 0.5)

    def search_batch(self, rng: np.random.Generator, n: int, best_score: float, done: int, options: RansacOptions
                     ) -> tuple[tuple[Array, Array] | None, float, NDArray[np.bool_], int, int, int, int]:
        """Up to ``n`` samples drawn, solved, scored and locally optimised in compiled calls of up to 256 (candidates
        whose lower bound cannot come within :attr:`lo_margin` of the best are not scored; near misses
        within it are optimised too), the count adapting to the best's inlier slices as the driver's
        (``done`` samples already drawn, ``options``' confidence and bounds). Returns the best model
        beating ``best_score`` (None if none), its score and inlier slices (S,), and the samples drawn,
        skipped, candidates scored and refinements run."""
        if self.n_pool_lines < 3:
            return None, math.inf, np.zeros(self.num_data, bool), n, n, 0, 0
        drawn = skipped = tried = n_ref = 0
        best: tuple[Array, Array] | None = None
        best_s, best_inl = best_score, np.zeros(self.num_data, bool)
        limit, stalls = done + n, 0
        log_fail = math.log1p(-options.confidence)
        while done + drawn < limit and stalls < 20:  # stalls: chunks of triples all repeating a line
            u = rng.random((2 * min(limit - done - drawn, 256) + 8, 3))
            R, t, sc, _, inl, dr, sk, tr, _, nr, limit = _search_kernels.pose_search(
                u, limit, done + drawn, self.pool, self.D, self.Mo, self.sl, self.N, self.G, self.Q, self.Ds,
                self.hs, self.off, self.cnt, self.hm, self._parallel, self._coplanar, self._dn, PARALLEL_TOL, self.thr2,
                self.f2, 0.5, best_s, self.sample_size, self.lo_margin, self.focal, GN_STEPS, options.lo_rounds,
                log_fail, options.min_iterations, options.max_iterations)
            drawn, skipped, tried, n_ref = drawn + dr, skipped + sk, tried + tr, n_ref + nr
            stalls = stalls + 1 if dr == 0 else 0
            if sc < best_s:
                best, best_s, best_inl = (R, t), sc, inl
        if done + drawn < limit:  # the redraws ran out: count the rest as skipped
            skipped, drawn = skipped + (limit - done - drawn), limit - done
        return best, best_s, best_inl, drawn, skipped, tried, n_ref

    def event_inliers(self, model: tuple[Array, Array], slices: NDArray[np.bool_] | None = None
                      ) -> tuple[Array, NDArray[np.bool_], NDArray[np.bool_]]:
        """Squared pixel residuals (E,), event inlier mask (E,) (within the threshold, in front, of an
        inlier slice) and slice inlier mask (S,) (``slices`` when given, else from :meth:`score_model`)."""
        r2, front = _kernels.event_residuals(*self._args, np.array(model[0], dtype=float),
                                             np.array(model[1], dtype=float), self.f2)
        sl = self.score_model(model)[1] if slices is None else slices
        ev = front & (r2 < self.thr2) & sl[self.obs.event_slice]
        return r2, ev, sl

    def score_model(self, model: tuple[Array, Array]) -> tuple[float, NDArray[np.bool_]]:
        inl = np.zeros(self.num_data, bool)
        s, _ = _search_kernels.event_score(self.D, self.Mo, self.sl, self.hs, self.off,
                                    np.array(model[0], dtype=float),
                                    np.array(model[1], dtype=float), self.thr2, self.f2, 0.5, inl)
        return float(s), inl

    def refine_model(self, model: tuple[Array, Array], inliers: NDArray[np.bool_]) -> tuple[Array, Array]:
        """Gauss-Newton (compiled) on the pixel distances of the inlier slices' events; the start when
        it does not improve."""
        if np.count_nonzero(np.bincount(self.sl[inliers], minlength=3)) < 3:  # fewer than 3 distinct lines
            return model
        R, t, _, _ = _search_kernels.pose_gauss_newton(self.D, self.Mo, self.sl, self.G, inliers,
                                                np.array(model[0], dtype=float),
                                                np.array(model[1], dtype=float), self.focal, GN_STEPS)
        return R, t

    def optimise(self, model: tuple[Array, Array], rounds: int
                 ) -> tuple[tuple[Array, Array], float, NDArray[np.bool_], int]:
        """:meth:`score_model`, then up to ``rounds`` of :meth:`refine_model` and re-scoring while the
        score decreases (compiled, one call). Returns the model, its score, inlier slices (S,) and the
        refinements run."""
        R, t, sc, inl, n_ref = _search_kernels.pose_local_opt(
            self.D, self.Mo, self.sl, self.G, self.hs, self.off, np.array(model[0], dtype=float),
            np.array(model[1], dtype=float), self.thr2, self.f2, 0.5, self.focal, GN_STEPS, rounds)
        return (R, t), float(sc), inl, int(n_ref)

    def verdict(self, model: tuple[Array, Array], inliers: NDArray[np.bool_]) -> dict[str, Any]:
        """The solvers' pose verdict (:func:`~eventgeom.solvers._verdict.pose_verdict`, same rules and
        constants) on the inlier slices, from compiled sums and the Gauss-Newton ``J'J`` of the local
        optimisation (the per-event distance rows' ``J'J`` exactly). Returns ``reliable``, ``reasons``,
        ``rotation_bound_deg``, ``translation_bound``, ``covariance`` (6, 6; ``(delta, t)``)."""
        R, t = np.array(model[0], dtype=float), np.array(model[1], dtype=float)
        _, _, _, JtJ = _search_kernels.pose_gauss_newton(self.D, self.Mo, self.sl, self.G, inliers, R, t, 1.0, 0)
        E, front, sse, fit, dof_fit, depth = _search_kernels.verdict_terms(
            self.D, self.Mo, self.sl, self.N, self.obs.event_slice, self.obs.event_bearing, inliers, R, t)
        s2_pose = sse / max(E - 6, 1)
        s2_fit = fit / dof_fit if dof_fit > 0 else math.nan
        reasons, _, s2 = noise_reasons(front, s2_pose, s2_fit, dof_fit)
        cov, rb, tb = _search_kernels.pose_bounds(JtJ, s2, R, t)
        reasons += bound_reasons(rb, tb, depth)
        return {"reliable": not reasons, "reasons": tuple(reasons), "rotation_bound_deg": rb,
                "translation_bound": tb, "covariance": cov}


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
        Driver options; their ``threshold`` is replaced by ``threshold_px``. Default: the
        :class:`RansacOptions` defaults with ``confidence`` :data:`CONFIDENCE` (0.99).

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
    opt = RansacOptions(**{**(options or RansacOptions(confidence=CONFIDENCE)).__dict__,
                           "threshold": float(threshold_px)})
    est = PoseEstimator(lines, obs, threshold_px, focal)
    if est.n_pool_lines < 3:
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
    r2, ev, sl = est.event_inliers(out.model, out.inliers)
    n_in = int(np.count_nonzero(sl))
    need = max(opt.min_inliers, math.ceil(opt.min_inlier_fraction * S))
    n_lines = int(np.unique(obs.slice_line[sl]).size)
    if n_in < need:
        return none(f"best pose has {n_in} inlier slices, fewer than the minimum {need}", {"n_inliers": n_in})
    if n_lines < MIN_LINES_FOUND:
        return none(f"best pose's inliers are of {n_lines} lines, fewer than {MIN_LINES_FOUND}")
    verdict = est.verdict(out.model, sl)
    rb = verdict["rotation_bound_deg"]
    detail = {"rms_px": float(np.sqrt(np.mean(r2[ev]))) if ev.any() else math.inf, "rotation_bound_deg": rb,
              "n_inliers": n_in, "prior_score": out.prior_score}
    if not rb <= ROTATION_BOUND_FOUND_DEG:
        return none(f"best pose's 3-sigma rotation bound {rb:.3g} deg exceeds {ROTATION_BOUND_FOUND_DEG} deg", detail)
    detail["reasons"] = verdict["reasons"]
    detail["covariance"] = verdict["covariance"]
    # R: a minimal rotation or the prior times exp() updates, orthonormal to rounding
    pose = Pose._unchecked(np.array(out.model[0], dtype=float), np.array(out.model[1], dtype=float))
    return RansacResult(pose, sl, ev, out.score, reliable=verdict["reliable"],
                        detail=detail, **stats)
