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
from ..eventplanes import fit_normals_svd
from ..geometry import Pose, Velocity
from ..io import EventArray
from ..linemap import LineMap
from ..observations import Observations
from ._associate import Association, associate
from ._bearings import event_bearings

__all__ = ["FrontendReport", "build_observations", "process_window", "robust_planes"]

Array = NDArray[np.float64]
TUKEY_C = 4.685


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


def _seg_median(x: Array, seg: NDArray[np.int64], n: int) -> Array:
    """Per-group median of ``x`` (groups ``seg`` in [0, n), each non-empty), vectorised (lower median)."""
    order = np.lexsort((x, seg))
    cnt = np.bincount(seg, minlength=n)
    first = np.concatenate([[0], np.cumsum(cnt)[:-1]])
    return x[order][first + (np.maximum(cnt, 1) - 1) // 2]


def robust_planes(h: Array, es: NDArray[np.int64], n_slices: int, *, iterations: int = 4,
                  min_sigma: float = 0.0) -> tuple[Array, NDArray[np.bool_], Array]:
    """Outlier-resistant event-plane normals.

    Tukey-biweight IRLS (``c = 4.685 sigma``, ``sigma = 1.4826 MAD`` of the residuals
    ``h . n / |h|`` per slice, floored at ``min_sigma``), started from the plain fit; then inliers
    ``|r| <= 2.5 sigma`` (within :data:`TUKEY_C` sigma weights) and total least squares on them.

    Parameters
    ----------
    h : ndarray, shape (E, 3)
        Bearings ``(x, y, 1)``.
    es : ndarray of int64, shape (E,)
        Slice of each event, every slice with >= 3 events.
    n_slices : int

    Returns
    -------
    n : ndarray, shape (S, 3)
        Unit normals (camera frame of the bearings).
    inlier : ndarray of bool, shape (E,)
    sigma : ndarray, shape (S,)
        Robust residual scale (normalised units).
    """
    hn = h / np.linalg.norm(h, axis=1, keepdims=True)
    w = np.ones(h.shape[0])
    n = np.zeros((n_slices, 3))
    sigma = np.full(n_slices, np.inf)
    for _ in range(iterations + 1):
        M = np.zeros((n_slices, 9))
        np.add.at(M, es, (w[:, None, None] * hn[:, :, None] * hn[:, None, :]).reshape(-1, 9))
        n = np.linalg.eigh(M.reshape(n_slices, 3, 3))[1][:, :, 0]
        r = np.einsum("ei,ei->e", hn, n[es])
        sigma = np.maximum(1.4826 * _seg_median(np.abs(r), es, n_slices), min_sigma)
        u = r / (TUKEY_C * np.maximum(sigma[es], 1e-300))
        w = np.where(np.abs(u) < 1.0, (1.0 - u * u) ** 2, 0.0)
    inl = np.abs(r) <= 2.5 * sigma[es]
    return n, inl, sigma


def _in_plane_cov(h: Array, es: NDArray[np.int64], n: Array, n_slices: int) -> Array:
    """``C_s = sum_{j=2,3} u_j u_j' / lambda_j`` of ``H_s = sum h h'`` (the in-plane inverse scatter)."""
    M = np.zeros((n_slices, 9))
    np.add.at(M, es, (h[:, :, None] * h[:, None, :]).reshape(-1, 9))
    lam, U = np.linalg.eigh(M.reshape(n_slices, 3, 3))
    C = np.einsum("sik,sk,sjk->sij", U[:, :, 1:], 1.0 / np.maximum(lam[:, 1:], 1e-300), U[:, :, 1:])
    P = np.eye(3)[None] - n[:, :, None] * n[:, None, :]
    return P @ C @ P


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
    sel = np.flatnonzero(assignment.label >= 0)
    lab = assignment.label[sel]
    tt = events.t[sel]
    if slice_duration is not None and sel.size:
        tb = np.floor((tt - tt[0]) / slice_duration).astype(np.int64)
        nb = int(tb.max()) + 1
    else:
        tb, nb = np.zeros(sel.size, np.int64), 1
    key = lab * nb + tb
    uk, es = np.unique(key, return_inverse=True)
    S0 = uk.size
    cnt = np.bincount(es, minlength=S0)
    keep0 = cnt >= min_events
    h_all = event_bearings(events.select(sel), camera) if sel.size else np.zeros((0, 3))
    m0 = keep0[es]
    remap = np.cumsum(keep0) - 1
    es1, h1, sel1 = remap[es[m0]], h_all[m0], sel[m0]
    S1 = int(keep0.sum())
    f = 0.5 * (camera.fx + camera.fy)
    inl = np.zeros(es1.size, bool)
    if S1:
        _, inl, _ = robust_planes(h1, es1, S1, min_sigma=min_sigma_px / f)
    es2, h2, sel2 = es1[inl], h1[inl], sel1[inl]
    cnt2 = np.bincount(es2, minlength=S1)
    # shape of each slice's inliers (normalised coordinates -> px by f)
    ok = cnt2 >= min_events
    if S1:
        c = np.maximum(cnt2, 1)[:, None]
        mu = np.stack([np.bincount(es2, h2[:, k], S1) for k in range(2)], 1) / c
        d = h2[:, :2] - mu[es2]
        cxx, cxy, cyy = (np.bincount(es2, d[:, 0] * d[:, 0], S1), np.bincount(es2, d[:, 0] * d[:, 1], S1),
                         np.bincount(es2, d[:, 1] * d[:, 1], S1))
        tr, det = (cxx + cyy) / c[:, 0], (cxx * cyy - cxy * cxy) / c[:, 0] ** 2
        disc = np.sqrt(np.maximum(tr * tr / 4 - det, 0))
        l1, l2 = tr / 2 + disc, np.maximum(tr / 2 - disc, 1e-300)
        shape_ok = (np.sqrt(12 * l1) * f >= min_length_px) & (np.sqrt(l1 / l2) >= min_elongation)
    else:
        shape_ok = np.zeros(0, bool)
    good = ok & shape_ok
    dropped_few = int(np.count_nonzero(~keep0)) + int(np.count_nonzero(~ok))
    dropped_shape = int(np.count_nonzero(ok & ~shape_ok))
    m2 = good[es2]
    remap2 = np.cumsum(good) - 1
    es3, h3, sel3 = remap2[es2[m2]], h2[m2], sel2[m2]
    S = int(good.sum())
    slice_key = uk[keep0][good]
    slice_line = slice_key // nb
    et = events.t[sel3]
    if S:
        n = fit_normals_svd(h3, es3, S)
        st = np.bincount(es3, et, S) / np.bincount(es3, minlength=S)
        r = np.einsum("ei,ei->e", h3, n[es3])
        dof = np.maximum(np.bincount(es3, minlength=S) - 2, 1)
        sigma = np.sqrt(np.bincount(es3, r * r, S) / dof)
        cov = sigma[:, None, None] ** 2 * _in_plane_cov(h3, es3, n, S)
    else:
        n, st, sigma, cov = np.zeros((0, 3)), np.zeros(0), np.zeros(0), np.zeros((0, 3, 3))
    obs = Observations(slice_line, st, n if S else np.zeros((0, 3)), np.full(S, int(window), np.int64), es3, h3, et,
                       t0=t0)
    lines_used = np.unique(slice_line)
    counts = dict(assignment.counts)
    counts.update(inliers=int(es3.size), outliers=int(sel.size - es3.size), slices=S, lines=int(lines_used.size),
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
