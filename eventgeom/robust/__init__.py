"""Robust estimation: an estimator protocol and one RANSAC driver (LO-MSAC, adaptive, batched).

Entry points: :func:`estimate_pose` (one instant's slices, some of the wrong line) and
:func:`estimate_velocity` (all windows, pose at ``t0`` known), both returning a
:class:`RansacResult` (model or None with a reason, inlier masks per slice and per event).
The generic pieces: :class:`Estimator` (protocol), :func:`ransac`, :class:`RansacOptions`.
The solvers never import this package.
"""

from ._estimator import Estimator
from ._pose import PoseEstimator, estimate_pose
from ._ransac import RansacOptions, RansacResult, ransac
from ._velocity import VelocityEstimator, estimate_velocity

__all__ = ["Estimator", "RansacOptions", "RansacResult", "ransac", "PoseEstimator", "estimate_pose",
           "VelocityEstimator", "estimate_velocity"]
