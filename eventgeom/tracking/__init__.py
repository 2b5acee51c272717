"""The tracker: raw events, a calibrated camera and a line map -> a trajectory with a status per window.

* :func:`track` — window after window: predict (constant velocity), associate, robust or local pose,
  joint pose-velocity refinement with covariance, quality gates, coasting, re-initialisation;
* :class:`Track` — the result (times, poses, velocities, covariances, counts, status; ``.to_tum``);
* :class:`TrackOptions` — every setting, documented; :func:`predict` — the prediction step.

Poses map world to camera (``X_c = R X_w + t``) at each window's middle; velocities follow the
constant-velocity model about that time. Measurements: ``notes/tracking.md``.
"""

from ._options import TrackOptions
from ._result import Track
from ._track import COLD_START_UNAVAILABLE, predict, track

__all__ = ["track", "Track", "TrackOptions", "predict", "COLD_START_UNAVAILABLE"]
