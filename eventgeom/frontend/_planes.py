"""Slices and robust event planes: the associated events of each line, cut per window (and
optionally per time slice), fitted by Tukey-weighted IRLS (scale from the MAD), then total least
squares on the inliers, with the normal's covariance ``sigma^2 C_s`` (``C_s`` the in-plane inverse
scatter of the inlier bearings). Entry points :func:`build_observations`, :func:`process_window`
-> ``(Observations, FrontendReport)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..camera import PinholeCamera
from ..errors import DegenerateError
from ..geometry import Pose, Velocity
from ..io import EventArray
from ..linemap import LineMap
from ..observations import Observations
from . import _kernels
from ._associate import Association, associate
from ._bearings import pixel_table

__all__ = ["FrontendReport", "build_observations", "process_window"]

Array = NDArray[np.float64]
TUKEY_C = 4.685  #: Tukey biweight constant (in robust sigmas)
INLIER_K = 2.5  #: inliers of a slice: |residual| <= INLIER_K robust sigmas


@dataclass(frozen=True, eq=False)
class FrontendReport:
    """What one window used.

    Attributes
    ----------
    counts : dict str -> int
        ``events``, ``assigned``, ``clutter``, ``ambiguous`` (association), ``inliers`` (events kept
        in the Observations), ``outliers`` (assigned events the plane fits rejected), ``slices``,
        ``lines`` (distinct lines with a slice), ``dropped_few`` and ``dropped_shape`` (slices with too
        few inliers / not elongated enough to fix a plane), ``visible_segments``, ``knots``.
    line_ids : ndarray of int64
        Map ids (``LineMap.ids``) of the lines used.
    slice_sigma : ndarray, shape (S,)
        Robust noise of each slice's events about its plane (normalised units).
    slice_cov : ndarray, shape (S, 3, 3)
        Covariance ``sigma^2 C_s`` of each unit normal (normalised units).
    ok : bool
        False when the window should not be trusted (see ``reasons``).
    reasons : tuple of str
    """

    counts: dict[str, int]
    line_ids: NDArray[np.int64]
    slice_sigma: Array
    slice_cov: Array
    ok: bool
    reasons: tuple[str, ...] = field(default=())


def build_observations(events: EventArray, camera: PinholeCamera, line_map: LineMap, assignment: Association, *,
                       window: int = 0, slice_duration: float | None = None, min_events: int = 10,
                       min_length_px: float = 10.0, min_elongation: float = 4.0, min_sigma_px: float = 0.3,
                       t0: float | None = None) -> tuple[Observations, FrontendReport]:
    """Slices of the associated events, robust event planes, and the :class:`Observations` of one window.

    Parameters
    ----------
    events : EventArray
        The events the ``assignment`` was made on (same order).
    camera : PinholeCamera
    line_map : LineMap
        At least three segments; ``slice_line`` indexes its rows (its :attr:`~LineMap.lines`).
    assignment : Association
        From :func:`associate` on ``events``.
    window : int
        ``slice_window`` of every slice.
    slice_duration : float, optional
        Cut each line's events further into time slices this long (s); default one slice per line.
    min_events : int
        Slices with fewer inlier events are dropped (``dropped_few``).
    min_length_px, min_elongation : float
        Slices whose inliers span less than ``min_length_px`` (undistorted px, ``sqrt(12 lambda_1)``
        of their 2D scatter) or whose scatter's axis ratio ``sqrt(lambda_1 / lambda_2)`` is below
        ``min_elongation`` do not fix a plane and are dropped (``dropped_shape``).
    min_sigma_px : float
        Floor (px) of the robust residual scale (pixel quantisation).
    t0 : float, optional
        ``Observations.t0``; default the assignment's ``t0``.

    Returns
    -------
    (Observations, FrontendReport)
        Slice times are the mean of their inliers' times; event times are the events' own.

    Raises
    ------
    ValueError
        ``assignment`` not of ``events`` (length), bad arguments.
    DegenerateError
        A map of fewer than three segments.
    """
    if not isinstance(assignment, Association):
        raise ValueError(f"assignment must be an Association, found {type(assignment).__name__}")
    if len(assignment) != len(events):
        raise ValueError(f"assignment has {len(assignment)} events, events has {len(events)}")
    if len(line_map) < 3:
        raise DegenerateError(f"line_map must hold >= 3 segments for a pose, found {len(line_map)}")
    if slice_duration is not None and not (np.isfinite(slice_duration) and slice_duration > 0):
        raise ValueError(f"slice_duration must be finite and > 0 or None, found {slice_duration!r}")
    if int(min_events) != min_events or min_events < 3:
        raise ValueError(f"min_events must be an integer >= 3, found {min_events!r}")
    t0 = assignment.t0 if t0 is None else float(t0)
    tab = pixel_table(camera)
    L = len(line_map)
    lab_all = assignment.label
    t_first = float(events.t[0]) if len(events) else 0.0
    if slice_duration is not None and len(events):
        nb = int(np.floor((float(events.t[-1]) - t_first) / slice_duration)) + 1
        inv_slice = 1.0 / slice_duration
    else:
        nb, inv_slice = 1, 0.0
    if L * nb <= max(4 * len(events), 1 << 20):
        sel, kc, h, et = _kernels.group_events(lab_all, events.x, events.y, events.t, tab.xn, tab.yn, tab.width,
                                               t_first, inv_slice, nb, L * nb)
        uk = np.flatnonzero(kc)
        cnt = kc[uk]
    else:  # more (line, bin) keys than events: number the keys present first
        a = lab_all >= 0
        bins = np.minimum(((events.t[a] - t_first) * inv_slice).astype(np.int64), nb - 1)
        ukeys, compact = np.unique(lab_all[a] * nb + bins, return_inverse=True)
        lab_c = np.full(len(events), -1, np.int64)
        lab_c[a] = compact
        sel, kc, h, et = _kernels.group_events(lab_c, events.x, events.y, events.t, tab.xn, tab.yn, tab.width,
                                               0.0, 0.0, 1, ukeys.size)
        uk, cnt = ukeys, kc
    start = np.zeros(uk.size + 1, np.int64)
    np.cumsum(cnt, out=start[1:])
    f = 0.5 * (camera.fx + camera.fy)
    n, sigma, C, st, l1, l2, n_inl, inl = _kernels.fit_slices(h, et, start, 3, TUKEY_C, INLIER_K, min_sigma_px / f)
    few = n_inl < min_events
    shape_ok = (np.sqrt(12 * l1) * f >= min_length_px) & (np.sqrt(l1) >= min_elongation * np.sqrt(l2))
    good = ~few & shape_ok
    dropped_few, dropped_shape = int(np.count_nonzero(few)), int(np.count_nonzero(~few & ~shape_ok))
    slice_of = np.repeat(np.arange(uk.size), cnt)
    keep_ev = inl & good[slice_of]
    remap = np.cumsum(good) - 1
    S = int(good.sum())
    es = remap[slice_of[keep_ev]]
    slice_line = uk[good] // nb
    sigma, cov = sigma[good], sigma[good, None, None] ** 2 * C[good]
    normals = n[good] if S else np.zeros((0, 3))
    # arrays fresh from the fits: unit normals, bearings (x, y, 1), times sorted within each slice
    obs = Observations._unchecked(np.ascontiguousarray(slice_line, np.int64), np.ascontiguousarray(st[good]),
                                  np.ascontiguousarray(normals), np.full(S, int(window), np.int64),
                                  np.ascontiguousarray(es, np.int64), np.ascontiguousarray(h[keep_ev]),
                                  np.ascontiguousarray(et[keep_ev]), float(t0))
    lines_used = np.unique(slice_line)
    counts = dict(assignment.counts)
    counts.update(inliers=int(es.size), outliers=int(sel.size - es.size), slices=S, lines=int(lines_used.size),
                  dropped_few=dropped_few, dropped_shape=dropped_shape)
    reasons = list(assignment.reasons)
    if lines_used.size < 3:
        reasons.append(f"only {lines_used.size} line(s) with a usable slice (a pose needs >= 3)")
    rep = FrontendReport(counts, line_map.ids[lines_used], sigma, cov, not reasons, tuple(reasons))
    return obs, rep


def process_window(events: EventArray, camera: PinholeCamera, line_map: LineMap, pose: Pose,
                   velocity: Velocity | None = None, *, t0: float | None = None, covariance: Any = None,
                   window: int = 0, slice_duration: float | None = None, associate_options: dict | None = None,
                   slice_options: dict | None = None) -> tuple[Observations, FrontendReport]:
    """:func:`associate` then :func:`build_observations`: one window of raw events -> Observations.

    Parameters
    ----------
    events, camera, line_map, pose, velocity, t0, covariance
        As :func:`~eventgeom.frontend.associate` (``line_map`` with >= 3 segments).
    window, slice_duration
        As :func:`build_observations`.
    associate_options, slice_options : dict, optional
        Further keywords of :func:`associate` (``gate_px``, ``ambiguity_ratio``, ...) and of
        :func:`build_observations` (``min_events``, ...).

    Returns
    -------
    (Observations, FrontendReport)
        ``report.ok`` is False, with reasons, for a window that cannot fix a pose (no events, no
        segment in view, fewer than three lines with a slice); the Observations may then be empty.

    Raises
    ------
    ValueError
        Unsorted times, events outside the sensor, bad arguments.
    DegenerateError
        A map of fewer than three segments.
    """
    if isinstance(line_map, LineMap) and len(line_map) < 3:
        raise DegenerateError(f"line_map must hold >= 3 segments for a pose, found {len(line_map)}")
    a = associate(events, camera, line_map, pose, velocity, t0=t0, covariance=covariance, **(associate_options or {}))
    obs, rep = build_observations(events, camera, line_map, a, window=window, slice_duration=slice_duration,
                                  **(slice_options or {}))
    if len(events) == 0:
        rep = FrontendReport(rep.counts, rep.line_ids, rep.slice_sigma, rep.slice_cov, False,
                             ("the window holds no events",) + rep.reasons)
    return obs, rep
