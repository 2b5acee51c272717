"""Event-to-segment association at each event's own time (constant-velocity prediction).

Segments are projected (ideal pinhole pixels, i.e. undistorted) at ``K`` uniform time knots over
the window and interpolated linearly in between (``K`` raised until the interpolation is within
``max_interp_px`` of the exact projection); each event goes to the nearest projected *segment*
(distance to the finite segment) within that segment's gate, unless a second gated segment is
nearly as likely under Gaussian pixel noise (``(d2^2 - d1^2) / (2 noise_px^2) < ln ambiguity_odds``).
Entry point :func:`associate` -> :class:`Association`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._checks import as_array
from ..camera import PinholeCamera
from ..geometry import Pose, Velocity
from ..io import EventArray
from ..linemap import LineMap
from . import _kernels
from ._bearings import check_events, pixel_table

__all__ = ["Association", "associate", "project_segments", "STATUS_ASSIGNED", "STATUS_CLUTTER",
           "STATUS_AMBIGUOUS"]

Array = NDArray[np.float64]
STATUS_ASSIGNED, STATUS_CLUTTER, STATUS_AMBIGUOUS = (_kernels.STATUS_ASSIGNED, _kernels.STATUS_CLUTTER,
                                                     _kernels.STATUS_AMBIGUOUS)
MAX_KNOTS = 129
#: the first of the two passes (``refine``) runs on at most about this many events (a regular subsample)
REFINE_SAMPLE = 8192
#: line fits of the refinement (each followed by a pass with the narrow gate; the last pass on all events)
REFINE_FITS = 2
#: a segment has a dominant polarity when >= POLARITY_PURITY of its >= POLARITY_MIN_EVENTS single-candidate
#: events share it
POLARITY_PURITY, POLARITY_MIN_EVENTS = 0.9, 20


@dataclass(frozen=True, eq=False)
class Association:
    """Per-event association of one window (``N`` events, ``L`` map segments).

    Attributes
    ----------
    label : ndarray of int64, shape (N,)
        Row of the segment in the map (``LineMap`` row index, not its id), ``-1`` for clutter and
        ambiguous events.
    distance : ndarray, shape (N,)
        Distance (undistorted pixels) to the nearest gated segment, ``inf`` when none.
    status : ndarray of int8, shape (N,)
        ``STATUS_ASSIGNED`` (0), ``STATUS_CLUTTER`` (1: no segment within its gate) or
        ``STATUS_AMBIGUOUS`` (2: a second segment nearly as likely).
    counts : dict str -> int
        ``events``, ``assigned``, ``clutter``, ``ambiguous``, ``visible_segments`` (segments whose
        projection meets the image at some knot), ``knots``.
    t0 : float
        Reference time (absolute s) of the predicted pose and velocity.
    gate : ndarray, shape (K - 1, L)
        Gate (px) of each segment in each knot interval.
    reasons : tuple of str
        Why the window should not be trusted (empty when nothing is suspicious), e.g. no segment
        projecting into the image (a wrong pose, or map and pose in different units).
    """

    label: NDArray[np.int64]
    distance: Array
    status: NDArray[np.int8]
    counts: dict[str, int]
    t0: float
    gate: Array
    reasons: tuple[str, ...]

    def __len__(self) -> int:
        return int(self.label.shape[0])


def project_segments(line_map: LineMap, camera: PinholeCamera, pose: Pose, velocity: Velocity, t0: float,
                     times: Array, near: float) -> tuple[Array, Array, NDArray[np.bool_]]:
    """Undistorted pixel endpoints of every segment at ``times`` (K,) under the constant-velocity model.

    Endpoints behind ``near`` (depth, map unit) are moved along their segment to depth ``near``.

    Returns
    -------
    A, B : ndarray, shape (K, L, 2)
        Pixels of the (clipped) endpoints ``P``, ``Q``.
    valid : ndarray of bool, shape (K, L)
        Some part of the segment lies in front of ``near``.
    """
    tau = np.ascontiguousarray(as_array(times, "times", (None,)) - float(t0))
    P, Q = line_map.endpoints
    K, L = tau.shape[0], P.shape[0]
    A, B, valid = np.empty((K, L, 2)), np.empty((K, L, 2)), np.empty((K, L), np.bool_)
    Kc = camera.K
    _kernels.project_knots(pose.R, pose.t, velocity.omega, velocity.v, tau, np.ascontiguousarray(P),
                           np.ascontiguousarray(Q), np.array([Kc[0, 0], Kc[0, 1], Kc[0, 2], Kc[1, 1], Kc[1, 2]]),
                           float(near), A, B, valid)
    return A, B, valid


def _gates(line_map: LineMap, camera: PinholeCamera, pose: Pose, velocity: Velocity, t0: float, ta: float,
           tb: float, near: float, A: Array, B: Array, cov: Array | None, gate_px: float, k_sigma: float) -> Array:
    """Per-interval gates (K-1, L): ``sqrt(gate_px^2 + (k_sigma * std)^2)``, ``std`` the larger
    propagated endpoint std (px) at the interval's two knots (first order, finite differences)."""
    K, L = A.shape[:2]
    if cov is None:
        return np.full((K - 1, L), float(gate_px))
    n = cov.shape[0]
    eps = 1e-6
    J = np.empty((n, K, L, 4))
    P, Q = (np.ascontiguousarray(X) for X in line_map.endpoints)
    Kc = camera.K
    kc = np.array([Kc[0, 0], Kc[0, 1], Kc[0, 2], Kc[1, 1], Kc[1, 2]])
    tau = np.linspace(ta, tb, K) - float(t0)
    Aj, Bj, vj = np.empty((K, L, 2)), np.empty((K, L, 2)), np.empty((K, L), np.bool_)
    c, s = np.cos(eps), np.sin(eps)
    for j in range(n):
        R, tv, om, v = pose.R, pose.t, velocity.omega, velocity.v
        if j < 3:  # exp(eps [e_j]x) R
            E = np.eye(3)
            p, q = (j + 1) % 3, (j + 2) % 3
            E[p, p] = E[q, q] = c
            E[q, p], E[p, q] = s, -s
            R = E @ R
        elif j < 6:
            tv = tv + eps * np.eye(3)[j - 3]
        elif j < 9:
            om = om + eps * np.eye(3)[j - 6]
        else:
            v = v + eps * np.eye(3)[j - 9]
        _kernels.project_knots(R, tv, om, v, tau, P, Q, kc, float(near), Aj, Bj, vj)
        J[j, ..., :2] = (Aj - A) / eps
        J[j, ..., 2:] = (Bj - B) / eps
    Jf = J.reshape(n, -1)
    var = np.einsum("ip,ij,jp->p", Jf, cov, Jf).reshape(K, L, 2, 2).sum(axis=-1)  # per endpoint: trace
    std = np.sqrt(np.maximum(var.max(axis=-1), 0.0))
    std = np.where(np.isfinite(std), std, 0.0)
    s = np.maximum(std[:-1], std[1:])
    return np.sqrt(gate_px ** 2 + (k_sigma * s) ** 2)


def _decide(ev: tuple, tab: Any, grid: tuple | None, ta: float, inv_dt: float, A: Array, B: Array,
            vis: NDArray[np.bool_], gate: Array, polarity: bool, ratio: float, L: int, noise_px: float,
            log_odds: float) -> tuple[NDArray[np.int64], Array, NDArray[np.int8]]:
    """One association pass over the events ``ev = (x, y, p, t)``: the two nearest gated candidates
    (compiled), polarity, likelihood and ratio test."""
    x, y, p, t = ev
    N = t.shape[0]
    n_seg, on_seg = np.zeros(L, np.int64), np.zeros(L, np.int64)
    if grid is None:
        l1, l2 = np.full(N, -1, np.int64), np.full(N, -1, np.int64)
        d1, d2 = np.full(N, np.inf), np.full(N, np.inf)
    else:  # every entry is written by the compiled pass
        l1, l2, d1, d2 = np.empty(N, np.int64), np.empty(N, np.int64), np.empty(N), np.empty(N)
        x0, y0, cell, nx, ny = grid
        start, items = _kernels.build_grid(A, B, vis, gate, x0, y0, cell, nx, ny)
        _kernels.assign(x, y, p, t, tab.uv, tab.width, ta, inv_dt,
                        _kernels.interval_table(A, B, gate), start, items, x0, y0, cell, nx, ny, l1, l2, d1, d2,
                        n_seg, on_seg)
    pol = np.full(L, -1, np.int64)
    if polarity:
        frac = on_seg / np.maximum(n_seg, 1)
        pol = np.where(n_seg < POLARITY_MIN_EVENTS, -1, np.where(frac >= POLARITY_PURITY, 1,
                                                                 np.where(frac <= 1 - POLARITY_PURITY, 0, -1)))
    label, dist, status = np.empty(N, np.int64), np.empty(N), np.empty(N, np.int8)
    _kernels.decide(l1, l2, d1, d2, p, pol, float(ratio) ** 2, 0.5 / noise_px ** 2, float(log_odds), label, dist,
                    status)
    return label, dist, status


def _corrected(ev: tuple, tab: Any, label: NDArray[np.int64], camera: PinholeCamera, ta: float,
               inv_dt: float, A: Array, B: Array, min_events: int = 20) -> tuple[Array, Array, NDArray[np.bool_]]:
    """Predicted segments moved onto the image lines robustly fitted to their events: each endpoint
    shifted (at every knot) by its offset to the fitted line at the events' mean time."""
    L = A.shape[1]
    x, y, _, t = ev
    _, cnt, h, tt = _kernels.group_events(label, x, y, t, tab.xn, tab.yn, tab.width, 0.0, 0.0,
                                          1, L)
    start = np.zeros(L + 1, np.int64)
    np.cumsum(cnt, out=start[1:])
    f = 0.5 * (camera.fx + camera.fy)
    n, _, _, tm, l1, _, n_inl, _ = _kernels.fit_slices(h, tt, start, 3, 4.685, 2.5, 0.3 / f)
    moved = (n_inl >= min_events) & (np.sqrt(12 * l1) * f >= 10.0)
    lp = n @ np.linalg.inv(camera.K)  # pixel lines (L, 3)
    K = A.shape[0]
    q = np.clip((tm - ta) * inv_dt, 0, K - 1)
    k = np.minimum(q.astype(np.int64), K - 2)
    w = (q - k)[:, None]
    idx = np.arange(L)
    out = []
    for X in (A, B):
        Xm = (1 - w) * X[k, idx] + w * X[k + 1, idx]  # (L, 2) at the mean time
        nrm = np.maximum(lp[:, 0] ** 2 + lp[:, 1] ** 2, 1e-300)
        off = -(lp[:, 0] * Xm[:, 0] + lp[:, 1] * Xm[:, 1] + lp[:, 2]) / nrm
        delta = np.where(moved[:, None], off[:, None] * lp[:, :2], 0.0)
        out.append(X + delta[None])
    return out[0], out[1], moved


def _check_cov(covariance: Any) -> Array | None:
    if covariance is None:
        return None
    c = as_array(covariance, "covariance", (None, None))
    if c.shape not in ((6, 6), (12, 12)):
        raise ValueError(f"covariance must have shape (6, 6) (pose) or (12, 12) (pose and velocity), found {c.shape}")
    if np.abs(c - c.T).max() > 1e-9 * max(np.abs(c).max(), 1e-300) or np.linalg.eigvalsh(0.5 * (c + c.T)).min() < \
            -1e-9 * max(np.abs(c).max(), 1e-300):
        raise ValueError("covariance must be symmetric positive semi-definite")
    return 0.5 * (c + c.T)


def associate(events: EventArray, camera: PinholeCamera, line_map: LineMap, pose: Pose,
              velocity: Velocity | None = None, *, t0: float | None = None, covariance: Any = None,
              gate_px: float = 3.0, k_sigma: float = 3.0, ambiguity_ratio: float = 1.0,
              near: float = 1e-3, max_interp_px: float = 0.05, cell_px: float = 16.0,
              polarity: bool = True, refine: bool | None = None, noise_px: float = 1.0,
              ambiguity_odds: float = 5.0) -> Association:
    """Assign each event of one window to the nearest projected map segment.

    Parameters
    ----------
    events : EventArray
        Raw events (sensor pixels, absolute seconds, sorted), all inside ``camera``'s sensor.
    camera : PinholeCamera
        With width and height; distortion is removed through the per-pixel table.
    line_map : LineMap
        ``L`` world segments (the pose's unit).
    pose : Pose
        Predicted world-to-camera pose at ``t0``.
    velocity : Velocity, optional
        Predicted velocity about ``t0`` (constant-velocity model); default zero.
    t0 : float, optional
        Reference time (absolute s) of ``pose`` and ``velocity``; default the first event's time.
    covariance : array-like, shape (6, 6) or (12, 12), optional
        Of the prediction's ``(delta, t)`` (left rotation perturbation ``R = exp([delta]x) R_hat``,
        radians; translation, map unit) or ``(delta, t, omega, v)``; widens each segment's gate to
        ``sqrt(gate_px^2 + (k_sigma * std)^2)`` with ``std`` the propagated endpoint std (px).
    gate_px : float
        Gate (undistorted px) of an exact prediction: the event noise's reach.
    k_sigma : float
        Sigmas of the propagated prediction uncertainty added to the gate.
    ambiguity_ratio : float in [0, 1]
        Also ambiguous when a second gated segment is at ``d2`` with ``d1 > ratio * d2`` (default 1:
        this scale-free test off; the likelihood test below is the default one).
    near : float
        Depth (map unit) in front of which segments are seen.
    max_interp_px : float
        Tolerance (px) of the knot interpolation of the projected endpoints.
    cell_px : float
        Side (px) of the spatial grid's cells.
    polarity : bool
        Use polarity: a segment whose unambiguous events share one polarity (>= 90 % of >= 20) is
        no candidate for events of the other (a moving edge fires one polarity; clutter either).
    refine : bool, optional
        Second pass: move each predicted segment onto the image line robustly fitted to its
        first-pass events, then associate again with ``gate_px`` (default: when ``covariance``
        is given, i.e. when the first pass used wide gates). The first pass and the refits use a
        regular subsample of at most ~8k events; the last pass uses all.
    noise_px : float
        Std (undistorted px) of an event's distance to its segment (pixel noise and rounding).
    ambiguity_odds : float >= 1
        An event with two gated candidates at ``d1 <= d2`` is assigned only when the nearer one is this
        many times more likely, ``exp((d2^2 - d1^2) / (2 noise_px^2)) >= ambiguity_odds``; otherwise it
        is ambiguous (default 5: a posterior of >= 0.83 between the two).

    Returns
    -------
    Association

    Raises
    ------
    ValueError
        Unsorted or non-finite times, events outside the sensor, bad arguments (named).
    """
    if not isinstance(line_map, LineMap):
        raise ValueError(f"line_map must be a LineMap, found {type(line_map).__name__}")
    if not isinstance(pose, Pose):
        raise ValueError(f"pose must be a Pose, found {type(pose).__name__}")
    velocity = Velocity.zero() if velocity is None else velocity
    if not isinstance(velocity, Velocity):
        raise ValueError(f"velocity must be a Velocity or None, found {type(velocity).__name__}")
    tab = pixel_table(camera)
    check_events(events, camera)
    for name, val, lo in (("gate_px", gate_px, 0.0), ("k_sigma", k_sigma, -1e-300), ("near", near, 0.0),
                          ("max_interp_px", max_interp_px, 0.0), ("cell_px", cell_px, 0.0),
                          ("noise_px", noise_px, 0.0)):
        if not (np.isfinite(val) and val > lo):
            raise ValueError(f"{name} must be finite and > {max(lo, 0.0):g}, found {val!r}")
    if not (0.0 <= ambiguity_ratio <= 1.0):
        raise ValueError(f"ambiguity_ratio must be in [0, 1], found {ambiguity_ratio!r}")
    if not (np.isfinite(ambiguity_odds) and ambiguity_odds >= 1.0):
        raise ValueError(f"ambiguity_odds must be finite and >= 1, found {ambiguity_odds!r}")
    cov = _check_cov(covariance)
    N, L = len(events), len(line_map)
    if t0 is None:
        t0 = float(events.t[0]) if N else 0.0
    t0 = float(t0)
    if not np.isfinite(t0):
        raise ValueError(f"t0 must be finite, found {t0!r}")
    ta, tb = (float(events.t[0]), float(events.t[-1])) if N else (t0, t0)
    tb = max(tb, ta + 1e-9)
    # knots: the linear interpolation of the endpoints within max_interp_px of their projection at the
    # midpoints, and no endpoint moving more than half a grid cell per interval (few candidates per cell)
    P, Q = (np.ascontiguousarray(X) for X in line_map.endpoints)
    Kc = camera.K
    K, A, B, valid, vis = _kernels.choose_knots(
        pose.R, pose.t, velocity.omega, velocity.v, ta, tb, t0, P, Q,
        np.array([Kc[0, 0], Kc[0, 1], Kc[0, 2], Kc[1, 1], Kc[1, 2]]), float(near), float(max_interp_px),
        0.5 * float(cell_px), float(camera.width), float(camera.height), 4.0 * float(gate_px), MAX_KNOTS)
    gate = _gates(line_map, camera, pose, velocity, t0, ta, tb, near, A, B, cov, gate_px, k_sigma)
    n_visible = int(np.count_nonzero(vis.any(axis=0)))
    grid = None
    if N and n_visible:
        x0, y0, x1, y1 = tab.bounds
        grid = (x0, y0, float(cell_px), int(np.ceil((x1 - x0) / cell_px)) + 1, int(np.ceil((y1 - y0) / cell_px)) + 1)
    inv_dt = (K - 1) / (tb - ta)
    full = (events.x, events.y, events.p, events.t)
    opts = (polarity, ambiguity_ratio, L, noise_px, np.log(ambiguity_odds))
    refine = cov is not None if refine is None else bool(refine)
    first = full
    if refine and N > REFINE_SAMPLE:  # the first pass only moves the segments: a subsample of events suffices
        stride = -(-N // REFINE_SAMPLE)
        first = tuple(np.ascontiguousarray(a[::stride]) for a in full)
    label, dist, status = _decide(first, tab, grid, ta, inv_dt, A, B, vis, gate, *opts)
    if refine and grid is not None and np.any(status == STATUS_ASSIGNED):
        # move the segments onto the lines fitted to the first pass, associate the (sub)sample again with
        # the narrow gate, fit again (cleaner events: fewer neighbours and clutter inside the gates)
        A0, B0, wide = A, B, gate
        for it in range(REFINE_FITS):
            A, B, moved = _corrected(first, tab, label, camera, ta, inv_dt, A0, B0)
            gate = np.where(moved[None, :], float(gate_px), wide)
            label, dist, status = _decide(full if it == REFINE_FITS - 1 else first, tab, grid, ta, inv_dt, A, B,
                                          vis, gate, *opts)
    elif first is not full:
        label, dist, status = _decide(full, tab, grid, ta, inv_dt, A, B, vis, gate, *opts)
    cnt = np.bincount(status, minlength=3)
    counts = {"events": N, "assigned": int(cnt[0]), "clutter": int(cnt[1]), "ambiguous": int(cnt[2]),
              "visible_segments": n_visible, "knots": K}
    reasons = []
    if L and n_visible == 0:
        front = float(np.mean(valid))
        reasons.append(f"no segment of the map projects into the image at the predicted pose ({front:.0%} of "
                       f"segment-knots in front of the camera): a wrong pose, or map and pose in different units")
    elif N and cnt[0] == 0:
        reasons.append("no event lies within the gate of a projected segment")
    return Association(label, dist, status, counts, t0, gate, tuple(reasons))
