"""Front-end: raw events -> :class:`~eventgeom.Observations` given a predicted pose.

* :func:`event_bearings` / :func:`pixel_table` — undistorted bearings of raw events (per-pixel table);
* :func:`associate` — each event to the nearest projected segment at its own time (gated, likelihood test);
* :func:`build_observations` — slices per line (and time), robust event-plane fits, ``Observations``;
* :func:`process_window` — both in one call, with a :class:`FrontendReport`;
* :func:`cold_start` — the pose from raw events with no prior (:class:`ColdStartResult`).

Pixels are sensor pixels; distances are in undistorted (ideal pinhole) pixels; poses map world to
camera (``X_c = R X_w + t``) under the constant-velocity model about ``t0``.
"""

from ._associate import STATUS_AMBIGUOUS, STATUS_ASSIGNED, STATUS_CLUTTER, Association, associate, project_segments
from ._bearings import PixelTable, event_bearings, pixel_table
from ._coldstart import ColdStartOptions, ColdStartResult, cold_start
from ._planes import FrontendReport, build_observations, process_window

__all__ = ["event_bearings", "pixel_table", "PixelTable", "associate", "Association", "project_segments",
           "STATUS_ASSIGNED", "STATUS_CLUTTER", "STATUS_AMBIGUOUS", "build_observations", "process_window",
           "FrontendReport", "cold_start", "ColdStartResult", "ColdStartOptions"]
