"""Options and result of the cold start (:func:`~eventgeom.frontend.cold_start`): :class:`ColdStartOptions`
(documented defaults, checked), :class:`ColdStartResult` (pose or the reason it was not found, the
verification statistics). Method: ``notes/coldstart.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..geometry import Pose, Velocity

__all__ = ["ColdStartOptions", "ColdStartResult"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ColdStartOptions:
    """Settings of :func:`cold_start` (pixels are undistorted pixels, times seconds).

    Attributes
    ----------
    target_events, max_window : int, float
        The window used is centred in the events given and holds ``target_events`` events, or spans
        ``max_window`` seconds if that holds fewer (all events if they span less). A segment fires
        events in proportion to its image motion, so a fixed count bounds the motion blur (6000
        events of a 10-line map: ~2 px at any speed), and slow motion gets a longer window.
    max_events : int
        Events scored per pose in the raw-event verification (a seeded random subset beyond it).
    band_px, min_support, min_length_px, max_gap_px, max_detections
        Detection: events within ``band_px`` of a segment's line, at least ``min_support`` events over
        ``min_length_px``, runs cut at gaps > ``max_gap_px``; at most ``max_detections``, best first.
    anchor_pool, max_anchor_triples : int
        Anchor triples are drawn from the ``anchor_pool`` longest detections (all if none of those
        is well-conditioned), at most
        ``max_anchor_triples`` of them (by their worst rank, well-conditioned ones only).
    ext_tol_px, match_px, match_angle_deg : float
        Screening: a detection lies on a projected map segment when both its ends are within
        ``match_px`` of the segment's line and within ``ext_tol_px`` of its extent, and the directions
        agree within ``match_angle_deg``.
    min_match_fraction : float
        A hypothesis is verified on raw events when it places at least
        ``max(5, ceil(min_match_fraction * detections))`` detections on map segments.
    verify_px : float
        An event is explained by a pose when it is within this distance of a projected segment.
    refine_trigger : float
        A hypothesis explaining this fraction of the events on detected segments is refined.
    refine_gates_px : tuple of float
        Association gates (px) of the successive refinement passes (associate at the pose, fit one
        event plane per segment, LM on the pose cost); then up to ``max_extra_passes`` more at the
        last gate until the pose moves < 0.02 deg and < 1e-3 of the map's size (else not accepted).
    refine_keep : float
        After two passes the refinement goes on only if this fraction of the events on detected
        segments is explained (a wrong hypothesis is dropped early).
    min_lines, min_explained, min_coverage, min_line_events
        Acceptance (calibrated on wrong hypotheses, ``notes/coldstart.md``): at least ``min_lines``
        segments with ``min_line_events`` explained events each, a fraction ``min_explained`` of the
        events on detected 2D segments explained, and a fraction ``min_coverage`` of the projected
        length of all visible segments with events near it.
    time_budget : float
        Seconds of search and verification (after the detection) before "not found".
    cpu_clock : bool
        Measure the budget in this process's CPU time instead of wall time (wall time also counts
        the time other processes hold the CPU).
    near : float
        Depth (map unit) in front of the camera where segments are seen.
    joint_passes : int
        Passes of the joint pose-velocity refinement after the pose-only one (0: none, velocity None;
        each costs ~0.1-0.5 s, beyond the time budget).
    """

    target_events: int = 6000
    max_window: float = 0.005
    max_events: int = 6000
    band_px: float = 2.5
    min_support: int = 20
    min_length_px: float = 25.0
    max_gap_px: float = 12.0
    max_detections: int = 24
    anchor_pool: int = 7
    max_anchor_triples: int = 10
    ext_tol_px: float = 20.0
    match_px: float = 4.0
    match_angle_deg: float = 3.0
    min_match_fraction: float = 0.5
    verify_px: float = 3.0
    refine_trigger: float = 0.55
    refine_gates_px: tuple[float, ...] = (10.0, 8.0, 6.0, 4.0, 3.0)
    refine_keep: float = 0.8
    max_extra_passes: int = 4
    min_lines: int = 5
    min_explained: float = 0.95
    min_coverage: float = 0.8
    min_line_events: int = 10
    time_budget: float = 0.2
    cpu_clock: bool = False
    near: float = 1e-3
    joint_passes: int = 0

    def __post_init__(self) -> None:
        if not self.refine_gates_px or any(not (np.isfinite(g) and g > 0) for g in self.refine_gates_px):
            raise ValueError(f"ColdStartOptions.refine_gates_px must be positive gates, found {self.refine_gates_px!r}")
        if int(self.max_extra_passes) != self.max_extra_passes or self.max_extra_passes < 0:
            raise ValueError(f"ColdStartOptions.max_extra_passes must be an integer >= 0, found "
                             f"{self.max_extra_passes!r}")
        for name in ("max_window", "band_px", "min_length_px", "max_gap_px", "ext_tol_px", "match_px",
                     "match_angle_deg", "verify_px", "time_budget", "near"):
            val = getattr(self, name)
            if not (np.isfinite(val) and val > 0):
                raise ValueError(f"ColdStartOptions.{name} must be finite and > 0, found {val!r}")
        for name in ("target_events", "max_events", "min_support", "max_detections", "anchor_pool",
                     "max_anchor_triples", "min_lines", "min_line_events"):
            val = getattr(self, name)
            if int(val) != val or val < 1:
                raise ValueError(f"ColdStartOptions.{name} must be an integer >= 1, found {val!r}")
        if int(self.joint_passes) != self.joint_passes or self.joint_passes < 0:
            raise ValueError(f"ColdStartOptions.joint_passes must be an integer >= 0, found {self.joint_passes!r}")
        if self.anchor_pool < 3:
            raise ValueError(f"ColdStartOptions.anchor_pool must be >= 3, found {self.anchor_pool!r}")
        for name in ("min_match_fraction", "refine_trigger", "refine_keep", "min_explained", "min_coverage"):
            val = getattr(self, name)
            if not (0.0 <= val <= 1.0):
                raise ValueError(f"ColdStartOptions.{name} must be in [0, 1], found {val!r}")


@dataclass(frozen=True)
class ColdStartResult:
    """Outcome of :func:`cold_start`.

    Attributes
    ----------
    found : bool
        A pose passed the verification; otherwise ``pose`` is None and ``reason`` says why.
    pose : Pose or None
        World-to-camera pose at ``t0`` (``X_c = R X_w + t``, the map's unit).
    velocity : Velocity or None
        Angular and linear velocity about ``t0`` (constant-velocity model) from the joint refinement on
        the window's events; None when not estimated (``joint_passes = 0`` or too few slices).
    reason : str
        Why not found ("" when found).
    t0 : float
        Time (absolute s) the pose refers to: the middle of the window used.
    events_explained : float
        Fraction of the window's events within ``verify_px`` of a projected segment at ``pose``
        (of the best hypothesis verified when not found; 0 if none).
    lines_matched : int
        Segments with ``min_line_events`` explained events (likewise).
    coverage : float
        Fraction of the visible projected segments' length with events near it (likewise).
    detections : int
        2D segments detected.
    hypotheses : int
        Poses computed (real roots of the minimal problems over all triples tried).
    triples : int
        Triples of map lines tried (over all anchor triples).
    verified : int
        Hypotheses verified on the raw events.
    time_s : float
        Wall time of the call.
    n_events : int
        Events in the window used.
    window : tuple of float
        ``(t_start, t_end)`` of the window used (absolute s).
    detected_explained : float
        Fraction of the events on detected 2D segments within ``verify_px`` of a projected segment.
    detail : dict
        ``"timing"``: per-stage wall times (s) ``detect``, ``search``, ``verify`` and the CPU time of
        search and verification ``search_verify_cpu``; ``"segments"``: the detected segments (D, 2, 2),
        undistorted px.
    """

    found: bool
    pose: Pose | None
    velocity: Velocity | None
    reason: str
    t0: float
    events_explained: float = 0.0
    lines_matched: int = 0
    coverage: float = 0.0
    detections: int = 0
    hypotheses: int = 0
    triples: int = 0
    verified: int = 0
    time_s: float = 0.0
    n_events: int = 0
    window: tuple[float, float] = (0.0, 0.0)
    detected_explained: float = 0.0
    detail: dict[str, Any] = field(default_factory=dict)
