"""The estimator protocol the RANSAC driver (:func:`eventgeom.robust.ransac`) runs.

As PoseLib's ``robust/estimators``: the estimator knows the data, draws minimal samples, turns them
into candidate models, scores models and refines one on its inliers; the driver knows nothing of
geometry. A *model batch* is a tuple of arrays with a leading candidate axis ``K`` (pose:
``(R (K, 3, 3), t (K, 3))``; velocity: ``(omega (K, 3), v (K, 3))``); one *model* is the same tuple
without that axis.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

__all__ = ["Estimator", "Model", "ModelBatch"]

Model = tuple[NDArray[np.float64], ...]
ModelBatch = tuple[NDArray[np.float64], ...]


class Estimator(Protocol):
    """What the driver needs of an estimator.

    Attributes
    ----------
    sample_size : int
        Data units in a minimal sample.
    num_data : int
        Data units (e.g. slices) in the problem; the inlier masks have this length.
    """

    sample_size: int
    num_data: int

    def draw_samples(self, rng: np.random.Generator, n: int) -> tuple[NDArray[np.int64], int]:
        """``n`` minimal samples ``(n', sample_size)`` of data indices (``n' <= n``) and how many of
        the ``n`` draws were skipped as degenerate (e.g. three parallel or concurrent lines)."""
        ...

    def generate_models(self, samples: NDArray[np.int64]) -> ModelBatch:
        """All candidate models of the samples ``(B, sample_size)`` as one batch (K candidates)."""
        ...

    def score_models(self, models: ModelBatch) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """MSAC score (K,) (lower is better) and inlier count (K,) of every candidate."""
        ...

    def score_model(self, model: Model) -> tuple[float, NDArray[np.bool_]]:
        """MSAC score and inlier mask ``(num_data,)`` of one model."""
        ...

    def refine_model(self, model: Model, inliers: NDArray[np.bool_]) -> Model:
        """The model refined on the data units ``inliers`` (never worse on them than ``model``)."""
        ...
