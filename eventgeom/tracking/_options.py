"""Tracker options: one documented defaults object (:class:`TrackOptions`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

__all__ = ["TrackOptions"]


@dataclass(frozen=True)
class TrackOptions:
    """Every setting of :func:`~eventgeom.track`; units are seconds, pixels, radians and the map's unit.

    Attributes
    ----------
    window : float
        Longest tracking window (s); one pose and velocity per window, at its middle.
    window_angle_deg : float or None
        Windows shorten so that the predicted rotation over one is at most this (deg; at the predicted
        speed plus its standard deviation): the constant-velocity model stays within a pixel at high
        speed and each window holds about the same number of events; None: every window is ``window``
        long.
    window_events : int
        A window is at least long enough to hold this many events (within ``window`` and the
        acceleration limit): slow motion fires few events.
    accel_angle_deg : float
        Windows also shorten so that a constant angular acceleration (estimated from the measured
        velocities) leaves the constant-velocity model by at most this (deg) over one window.
    accel_smoothing : float
        Weight (0, 1] of the newest window in the running acceleration estimate.
    min_window : float
        Shortest window (s).
    narrow_sigma_px : float
        When the prediction's 3-sigma image uncertainty is below this (px), association is one pass
        with the fixed gate ``hypot(gate_px, 3 sigma)``; above, per-segment gates from the covariance
        and the front-end's second pass.
    gate_px : float
        Association gate (undistorted px) of a well-predicted segment (the front-end's ``gate_px``).
    loss_scale_px : float
        Huber scale (px) of the joint pose-velocity refinement.
    inlier_px : float
        An event is an inlier of a pose when within this distance (px) of its line's image at its time.
    local_ratio : float
        Local refinement from the prediction when at least this fraction of the window's associated
        events are inliers of the prediction; otherwise a robust pose (LO-MSAC) first.
    min_lines, min_events : int
        Fewest distinct lines / associated events of a window that is trusted (otherwise coast).
    min_inlier_ratio : float
        Fewest inlier fraction of the refined result (otherwise coast: "unreliable").
    max_step_deg, max_step_sigma : float
        Implausible step: the estimate is off the prediction by more than ``max_step_deg`` and by more
        than ``max_step_sigma`` predicted standard deviations of the rotation.
    max_speed_deg_s : float
        An estimated angular speed above this is implausible.
    angular_accel, linear_accel : float
        Process noise of the constant-velocity prediction: angular (rad/s^2) and linear (map unit/s^2)
        acceleration standard deviations; the angular one is raised to ``accel_margin`` times the
        running estimate of the acceleration.
    accel_margin : float
        See ``angular_accel``.
    init_sigma_deg, init_sigma_t, init_sigma_omega, init_sigma_v : float
        Standard deviations of a given initial pose (deg, map unit) and velocity (rad/s, map unit/s;
        used when no initial velocity is given, else a tenth of them).
    lost_after : float
        After coasting this long (s) the track is lost: no pose is reported until re-initialised.
    max_coast_sigma_deg : float
        Lost as soon as the predicted rotation standard deviation exceeds this (deg).
    cold_start_window : float
        Window length (s) while lost: the cold start's (a short window keeps fast motion sharp).
    cold_start_every : float
        While lost, a cold start is tried on at most one window every this many seconds.
    prior : {"velocity", "state", "none"}
        What of the prediction the joint refinement fuses as a prior (maximum a posteriori): its
        ``(omega, v)`` marginal, the whole 12-d state, or nothing (each window's velocity then rests on
        that window's events alone).
    sigma_px : float
        Event noise (px) weighting the events against the prior.
    max_steps : int
        Gauss-Newton steps of the joint refinement.
    reacquire_within, reacquire_sigma_deg : float
        While lost, if the cold start fails within ``reacquire_within`` s of the last measured window, the window is
        measured from that window's pose (zero velocity: a camera that stopped firing events has mostly stopped)
        with a rotation standard deviation of ``reacquire_sigma_deg`` (the robust pose).
    cold_start_options : ColdStartOptions, optional
        Of :func:`eventgeom.frontend.cold_start` (e.g. ``max_window`` for a sparse sensor).
    associate_options, slice_options : dict, optional
        Further keywords of :func:`eventgeom.frontend.associate` (e.g. ``ambiguity_odds``) and of
        :func:`eventgeom.frontend.build_observations` (``min_events``, ``min_length_px``, ``min_elongation``:
        a sparse sensor or a slow camera fires 3-10 events per edge per window, below the defaults).
    """

    window: float = 0.02
    window_angle_deg: float | None = 1.0
    window_events: int = 1500
    accel_angle_deg: float = 0.25
    accel_smoothing: float = 0.3
    min_window: float = 0.0005
    narrow_sigma_px: float = 12.0
    gate_px: float = 3.0
    loss_scale_px: float = 2.0
    inlier_px: float = 3.0
    local_ratio: float = 0.7
    min_lines: int = 4
    min_events: int = 60
    min_inlier_ratio: float = 0.9
    max_step_deg: float = 3.0
    max_step_sigma: float = 8.0
    max_speed_deg_s: float = 3000.0
    angular_accel: float = 300.0
    accel_margin: float = 1.5
    linear_accel: float = 5.0
    init_sigma_deg: float = 1.0
    init_sigma_t: float = 0.02
    init_sigma_omega: float = 5.0
    init_sigma_v: float = 0.2
    lost_after: float = 0.03
    max_coast_sigma_deg: float = 3.0
    cold_start_window: float = 0.005
    cold_start_every: float = 0.0
    prior: str = "velocity"
    sigma_px: float = 1.0
    max_steps: int = 3
    reacquire_within: float = 1.0
    reacquire_sigma_deg: float = 3.0
    cold_start_options: Any = None
    associate_options: dict | None = None
    slice_options: dict | None = None

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if (f.name == "window_angle_deg" and v is None) or f.name == "prior":
                continue
            if f.name == "cold_start_options":
                continue  # checked by cold_start itself
            if f.name in ("associate_options", "slice_options"):
                if v is not None and not isinstance(v, dict):
                    raise ValueError(f"TrackOptions.{f.name} must be a dict of keywords or None, found {v!r}")
                continue
            if f.name in ("min_lines", "min_events", "max_steps", "window_events"):
                if int(v) != v or v < 1:
                    raise ValueError(f"TrackOptions.{f.name} must be an integer >= 1, found {v!r}")
                continue
            ok = isinstance(v, int | float) and math.isfinite(v) and (v >= 0 if f.name in (
                "cold_start_every", "linear_accel", "angular_accel", "init_sigma_v", "init_sigma_t",
                "init_sigma_omega") else v > 0)
            if not ok:
                raise ValueError(f"TrackOptions.{f.name} must be a finite number > 0, found {v!r}")
        if self.prior not in ("velocity", "state", "none"):
            raise ValueError(f"TrackOptions.prior must be 'velocity', 'state' or 'none', found {self.prior!r}")
        for name in ("local_ratio", "min_inlier_ratio", "accel_smoothing"):
            if getattr(self, name) > 1:
                raise ValueError(f"TrackOptions.{name} must be in (0, 1], found {getattr(self, name)!r}")

    @classmethod
    def sparse(cls, **changes: Any) -> TrackOptions:
        """Options for streams with few events per edge (a 240 x 180 sensor, a slow camera: 3-10 events per
        edge per 20 ms): slices of >= 3 events spanning >= 3 px (elongation >= 2), no likelihood ambiguity test
        (it drops most events of a sparse edge), a 100 ms cold-start window, a prediction that assumes a slow
        start unless an initial velocity is given (``init_sigma_omega`` 0.5 rad/s; with the default 5 rad/s the
        first windows' predicted rotation passes ``max_coast_sigma_deg``), ``angular_accel`` 30 rad/s^2 (raised by
        the running estimate of the acceleration). Measured on the real recording: ``notes/tracking.md``."""
        from ..frontend import ColdStartOptions

        base = dict(init_sigma_omega=0.5, angular_accel=30.0, cold_start_window=0.1,
                    cold_start_options=ColdStartOptions(max_window=0.1), associate_options=dict(ambiguity_odds=1.0),
                    slice_options=dict(min_events=3, min_length_px=3.0, min_elongation=2.0))
        return cls(**{**base, **changes})

    def updated(self, **changes: Any) -> TrackOptions:
        """A copy with ``changes`` (validated)."""
        return replace(self, **changes)
