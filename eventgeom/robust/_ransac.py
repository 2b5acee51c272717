"""One RANSAC driver for every estimator: MSAC scoring, adaptive iteration count, local
optimisation (LO-RANSAC) and batched minimal samples, modelled on PoseLib's ``robust/ransac_impl.h``.

Entry point :func:`ransac` (estimator protocol: :mod:`._estimator`); options :class:`RansacOptions`,
result :class:`RansacResult`. Deterministic: samples come from the given ``rng`` (default: a fixed seed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._estimator import Estimator, Model

__all__ = ["RansacOptions", "RansacResult", "ransac", "DEFAULT_SEED", "dynamic_iterations"]

#: Seed of the default generator (deterministic results when no ``rng`` is given).
DEFAULT_SEED = 20261217


@dataclass(frozen=True)
class RansacOptions:
    """Options of the driver.

    Attributes
    ----------
    threshold : float
        Inlier threshold of the estimator's residual (pose and velocity: pixels).
    confidence : float
        Probability of drawing at least one all-inlier sample; sets the adaptive iteration count.
    max_iterations, min_iterations : int
        Bounds on the number of minimal samples drawn.
    batch_size : int
        Samples solved per call of the (batched) minimal solver (the first call: at most
        ``min_iterations``).
    lo_rounds : int
        Local-optimisation rounds (refine on the inliers, re-score) after each new best.
    min_inliers : int
        Fewest inlier data units of a result reported as found.
    min_inlier_fraction : float
        Fewest inliers as a fraction of the data units (the larger of the two minima applies).
    """

    threshold: float = 2.0
    confidence: float = 0.9999
    max_iterations: int = 1000
    min_iterations: int = 16
    batch_size: int = 32
    lo_rounds: int = 3
    min_inliers: int = 6
    min_inlier_fraction: float = 0.2

    def __post_init__(self) -> None:
        if not (self.threshold > 0 and math.isfinite(self.threshold)):
            raise ValueError(f"RansacOptions: threshold must be finite and > 0, found {self.threshold!r}")
        if not 0 < self.confidence < 1:
            raise ValueError(f"RansacOptions: confidence must lie in (0, 1), found {self.confidence!r}")
        if not 1 <= self.min_iterations <= self.max_iterations:
            raise ValueError("RansacOptions: need 1 <= min_iterations <= max_iterations, found "
                             f"{self.min_iterations!r}, {self.max_iterations!r}")
        if self.batch_size < 1 or self.lo_rounds < 0 or self.min_inliers < 1:
            raise ValueError("RansacOptions: batch_size >= 1, lo_rounds >= 0 and min_inliers >= 1 needed, found "
                             f"{self.batch_size!r}, {self.lo_rounds!r}, {self.min_inliers!r}")
        if not 0 <= self.min_inlier_fraction <= 1:
            raise ValueError(f"RansacOptions: min_inlier_fraction must lie in [0, 1], found "
                             f"{self.min_inlier_fraction!r}")


@dataclass(frozen=True)
class RansacResult:
    """What a robust estimate returns.

    Attributes
    ----------
    model : object or None
        The estimate (:class:`~eventgeom.Pose` or :class:`~eventgeom.Velocity`), None when not found.
    inliers : ndarray of bool, shape (S,)
        Inlier mask per data unit (slice); all False when not found.
    event_inliers : ndarray of bool, shape (E,)
        Inlier mask per event (within the threshold, in front of the camera, of an inlier slice).
    score : float
        MSAC score of the model (sum of truncated squared residuals; ``inf`` when not found).
    iterations : int
        Minimal samples drawn (degenerate ones included).
    models_tried, models_skipped : int
        Candidate models scored, and samples skipped as degenerate.
    refinements : int
        Local-optimisation refinements run.
    reason : str
        Why nothing was found (empty when found).
    reliable : bool
        Found, and the estimate passes the verification (see the estimate's function).
    detail : dict
        Estimator-specific extras (e.g. the inlier RMS residual in pixels).
    """

    model: Any
    inliers: NDArray[np.bool_]
    event_inliers: NDArray[np.bool_]
    score: float
    iterations: int
    models_tried: int
    models_skipped: int
    refinements: int
    reason: str = ""
    reliable: bool = False
    detail: dict[str, Any] = field(default_factory=dict)

    @property
    def found(self) -> bool:
        """Whether a model was found."""
        return self.model is not None


@dataclass
class DriverOutput:
    """Raw output of :func:`ransac`: the best model (as the estimator's tuple) and the statistics."""

    model: Model | None
    score: float
    inliers: NDArray[np.bool_]
    iterations: int = 0
    models_tried: int = 0
    models_skipped: int = 0
    refinements: int = 0
    prior_score: float = math.inf


def dynamic_iterations(n_inliers: int, n_data: int, k: int, confidence: float, lo: int, hi: int) -> int:
    """Samples needed to draw an all-inlier sample of size ``k`` with probability ``confidence``
    (hypergeometric, as PoseLib), clipped to ``[lo, hi]``."""
    if n_inliers < k or n_data < k:
        return hi
    p = 1.0
    for i in range(k):
        p *= (n_inliers - i) / (n_data - i)
    if p >= 0.9999:
        return lo
    if p <= 1e-4:
        return hi
    return max(lo, min(hi, math.ceil(math.log(1 - confidence) / math.log(1 - p))))


def ransac(estimator: Estimator, options: RansacOptions | None = None, rng: np.random.Generator | None = None,
           prior: Model | None = None) -> DriverOutput:
    """LO-MSAC over ``estimator`` (protocol :class:`~._estimator.Estimator`).

    ``prior`` (a model) is scored first. Samples are drawn ``options.batch_size`` at a time and solved
    together; the best candidate of a batch that beats the best so far is refined on its inliers and
    re-scored (``lo_rounds`` times, while it improves and its inliers change; by the estimator's
    ``optimise(model, rounds) -> (model, score, inliers, refinements)`` when it has one). An estimator
    with ``search_batch(rng, n, best_score, done, options) -> (model, score, inliers, drawn, skipped,
    scored, refinements)`` runs all of it fused (draw, solve, score, optimise locally, adapt the count)
    and returns its best when it beats ``best_score``; the iteration count adapts to the
    best inlier count. Returns a :class:`DriverOutput` (model None when no candidate had any inlier).
    """
    opt = options or RansacOptions()
    gen = rng if rng is not None else np.random.default_rng(DEFAULT_SEED)
    n, k = estimator.num_data, estimator.sample_size
    out = DriverOutput(None, math.inf, np.zeros(n, bool))

    fused = getattr(estimator, "optimise", None)  # score + local optimisation in one (compiled) call

    def local_opt(model: Model, score: float, inl: NDArray[np.bool_]) -> None:
        if fused is not None:
            model, score, inl, n_ref = fused(model, opt.lo_rounds)
            out.refinements += n_ref
            if score < out.score:
                out.model, out.score, out.inliers = model, score, inl
            return
        for _ in range(opt.lo_rounds):
            if np.count_nonzero(inl) < k:
                break
            cand = estimator.refine_model(model, inl)
            out.refinements += 1
            s2, inl2 = estimator.score_model(cand)
            if not s2 < score:
                break
            same = np.array_equal(inl2, inl)
            model, score, inl = cand, s2, inl2
            if same:  # the same inliers: refining again returns the same optimum
                break
        if score < out.score:
            out.model, out.score, out.inliers = model, score, inl

    if prior is not None:
        s0, inl0 = estimator.score_model(prior)
        out.prior_score = s0
        out.models_tried += 1
        if np.isfinite(s0):
            local_opt(prior, s0, inl0)
    search = getattr(estimator, "search_batch", None)
    limit = opt.max_iterations
    if out.model is not None:
        limit = dynamic_iterations(int(np.count_nonzero(out.inliers)), n, k, opt.confidence,
                                   opt.min_iterations, opt.max_iterations)
    while out.iterations < limit:
        # the first batch no larger than min_iterations: an easy problem stops after it
        want = min(opt.batch_size if out.iterations else min(opt.batch_size, opt.min_iterations),
                   limit - out.iterations)
        if search is not None:  # the estimator's fused (compiled) search, its local optimisation included
            model, best, inl, drawn, skipped, tried, n_ref = search(gen, limit - out.iterations, out.score,
                                                                     out.iterations, opt)
            out.iterations += drawn
            out.models_skipped += skipped
            out.models_tried += tried
            out.refinements += n_ref
            if model is not None and best < out.score:
                out.model, out.score, out.inliers = model, best, inl
                limit = dynamic_iterations(int(np.count_nonzero(out.inliers)), n, k, opt.confidence,
                                           opt.min_iterations, opt.max_iterations)
            continue
        else:
            samples, skipped = estimator.draw_samples(gen, want)
            out.iterations += want
            out.models_skipped += skipped
            if len(samples) == 0:
                continue
            models = estimator.generate_models(samples)
            if len(models[0]) == 0:
                continue
            scores, n_in = estimator.score_models(models)
            out.models_tried += len(scores)
            i = int(np.argmin(scores))
            if not (scores[i] < out.score and n_in[i] >= k):
                continue
            model = tuple(x[i] for x in models)
        if fused is not None:
            local_opt(model, math.inf, out.inliers)
        else:
            s1, inl1 = estimator.score_model(model)
            local_opt(model, s1, inl1)
        limit = dynamic_iterations(int(np.count_nonzero(out.inliers)), n, k, opt.confidence,
                                   opt.min_iterations, opt.max_iterations)
    return out
