"""Raw events of a line map seen along a continuous trajectory, with ground-truth labels.

Entry point :func:`event_stream` -> :class:`EventStream` (an :class:`~eventgeom.io.EventArray` in
sensor pixels and absolute seconds, plus per-event truth: line id or -1, true time, noise-free
pixel and bearing). Model: each visible projected segment fires at a rate ``(length in px) x
|normal image speed| / threshold_px``, at points lying exactly on its projection at their own
time; then pixel noise, timestamp jitter, occlusions, uniform clutter, hot pixels and a per-pixel
refractory period. Poses follow ``X_c = R X_w + t`` (``Trajectory.poses_at``). The model and what it
leaves out: ``notes/event-simulator.md``.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from .._checks import as_array
from ..camera import PinholeCamera
from ..io import EventArray, Trajectory
from ..linemap import LineMap

__all__ = ["EventStream", "event_stream", "event_windows", "random_occlusions", "random_hot_pixels", "KIND_LINE",
           "KIND_CLUTTER", "KIND_HOT"]

Array = NDArray[np.float64]

KIND_LINE, KIND_CLUTTER, KIND_HOT = 0, 1, 2  #: values of :attr:`EventStream.kind`
_NODES = 9  # quadrature nodes along the visible part of a segment, per time step
_CHUNK_NODES = 60_000  # (steps x lines x nodes) per vectorised block
_CHUNK_EVENTS = 65_536


@dataclass(frozen=True, eq=False)
class EventStream:
    """Simulated events with their ground truth, sorted by ``events.t``; ``N`` events.

    Attributes
    ----------
    events : EventArray
        What a sensor reports: times (s, with jitter), integer sensor pixels (distorted), polarity.
    line_id : ndarray of int64, shape (N,)
        Id of the segment (``LineMap.ids``) that caused the event, ``-1`` for clutter and hot pixels.
    line_index : ndarray of int64, shape (N,)
        Row of that segment in the map, ``-1`` likewise.
    kind : ndarray of int8, shape (N,)
        ``KIND_LINE`` (0), ``KIND_CLUTTER`` (1) or ``KIND_HOT`` (2).
    t_true : ndarray, shape (N,)
        Time (s) at which the edge crossed the point (before jitter); the pose to score with.
    uv_true : ndarray, shape (N, 2)
        Noise-free sensor pixel (distorted, continuous): the segment's projection at ``t_true``.
    uv : ndarray, shape (N, 2)
        ``uv_true`` plus the pixel noise, before rounding to the pixel grid (``events.x, .y``).
    bearing_true : ndarray, shape (N, 3)
        Noise-free bearing ``(x, y, 1)`` (normalised, undistorted) of ``uv_true``.
    segment_param : ndarray, shape (N,)
        Position along the segment, ``X_w = P + s (Q - P)``, ``s`` in [0, 1]; NaN off the lines.
    counts : mapping str -> int
        Bookkeeping: ``line`` (line events generated in view), ``occluded``, ``clutter``, ``hot``,
        ``refractory`` (events the dead time removed), ``outside`` (pushed off the sensor by noise).

    For clutter and hot-pixel events ``t_true = events.t`` and ``uv_true``/``bearing_true`` are
    those of their own (uniform or pixel-centre) position.
    """

    events: EventArray
    line_id: NDArray[np.int64]
    line_index: NDArray[np.int64]
    kind: NDArray[np.int8]
    t_true: Array
    uv_true: Array
    uv: Array
    bearing_true: Array
    segment_param: Array
    counts: Mapping[str, int]

    def __len__(self) -> int:
        return len(self.events)

    @property
    def is_line(self) -> NDArray[np.bool_]:
        """Mask (N,) of the events caused by a segment."""
        return self.kind == KIND_LINE

    def select(self, mask: Any) -> EventStream:
        """The events picked by a boolean mask (N,) or an index array, with their truth."""
        m = np.asarray(mask)
        if m.dtype == bool and m.shape != (len(self),):
            raise ValueError(f"mask must have shape ({len(self)},), found {m.shape}")
        return EventStream(self.events.select(m), self.line_id[m], self.line_index[m], self.kind[m],
                           self.t_true[m], self.uv_true[m], self.uv[m], self.bearing_true[m],
                           self.segment_param[m], self.counts)

    def between(self, t_start: float | None = None, t_end: float | None = None) -> EventStream:
        """Events with ``t_start <= events.t < t_end`` (either bound may be None)."""
        t = self.events.t
        i0 = 0 if t_start is None else int(np.searchsorted(t, t_start, side="left"))
        i1 = len(self) if t_end is None else int(np.searchsorted(t, t_end, side="left"))
        return self.select(np.arange(i0, max(i0, i1)))


def random_occlusions(rng: np.random.Generator, line_map: LineMap, t_start: float, t_end: float,
                      n: int, duration: float) -> list[tuple[int, float, float]]:
    """``n`` random ``(line id, t0, t1)`` occlusions of length ``duration`` (s) inside ``[t_start, t_end]``,
    for the ``occlusions`` argument of :func:`event_stream` (distinct lines while ``n <= len(line_map)``)."""
    if duration <= 0 or duration > t_end - t_start:
        raise ValueError(f"duration must be in (0, {t_end - t_start}], found {duration!r}")
    ids = line_map.ids
    pick = rng.permutation(len(ids))[:n] if n <= len(ids) else rng.integers(0, len(ids), n)
    t0 = rng.uniform(t_start, t_end - duration, len(pick))
    return [(int(ids[i]), float(a), float(a + duration)) for i, a in zip(pick, t0)]


def random_hot_pixels(rng: np.random.Generator, camera: PinholeCamera, n: int) -> NDArray[np.int64]:
    """``n`` distinct random pixels with a random polarity each, rows ``(x, y, polarity)``, shape (n, 3)."""
    if camera.width is None or camera.height is None:
        raise ValueError("camera must have a width and a height (the sensor's size)")
    if int(n) != n or n < 0:
        raise ValueError(f"hot_pixels must be an integer >= 0, found {n!r}")
    W, H = camera.width, camera.height
    pix = rng.choice(W * H, size=int(n), replace=False)
    return np.stack([pix % W, pix // W, rng.integers(0, 2, int(n))], axis=1).astype(np.int64)


def _check_hot(hot: Any, W: int, H: int) -> NDArray[np.int64]:
    a = np.asarray(hot)
    if a.ndim != 2 or a.shape[1] != 3 or (a.size and not np.issubdtype(a.dtype, np.integer)):
        raise ValueError(f"hot_pixels must be a count or integer rows (x, y, polarity) of shape (M, 3), found "
                         f"shape {a.shape} dtype {a.dtype}")
    a = a.astype(np.int64)
    if a.size and ((a[:, 0] < 0).any() or (a[:, 0] >= W).any() or (a[:, 1] < 0).any() or (a[:, 1] >= H).any()
                   or not np.isin(a[:, 2], (0, 1)).all()):
        raise ValueError(f"hot_pixels: x must be in [0, {W}), y in [0, {H}), polarity 0 or 1")
    return a


def event_windows(rng: np.random.Generator, line_map: LineMap, trajectory: Trajectory, camera: PinholeCamera,
                  window: float, *, t_start: float | None = None, t_end: float | None = None, contrast: Any = None,
                  hot_pixels: Any = 0, **options: Any) -> Iterator[EventStream]:
    """:func:`event_stream` over ``[t_start, t_end)`` in consecutive windows of ``window`` seconds.

    The segments' contrasts and the hot pixels are drawn once, and the refractory state carries
    from one window to the next, so the concatenated windows behave as one stream (except that
    timestamp jitter is clipped to each window). ``options`` are those of :func:`event_stream`.

    Yields
    ------
    EventStream
        One per window, in time order.
    """
    window = _check("window", window, strict=True)
    if not isinstance(line_map, LineMap):
        line_map = LineMap(line_map)
    r0, r1 = trajectory.time_range
    t_start = r0 if t_start is None else float(t_start)
    t_end = r1 if t_end is None else float(t_end)
    if contrast is None:
        col = line_map.columns.get("contrast")
        contrast = np.sign(col) if col is not None else rng.choice([-1.0, 1.0], len(line_map))
    hot = random_hot_pixels(rng, camera, hot_pixels) if np.ndim(hot_pixels) == 0 else hot_pixels
    state = np.full(camera.width * camera.height, -np.inf)
    n = max(1, int(np.ceil((t_end - t_start) / window - 1e-9)))
    for i in range(n):
        a, b = t_start + i * window, (t_end if i == n - 1 else t_start + (i + 1) * window)
        yield event_stream(rng, line_map, trajectory, camera, t_start=a, t_end=b, contrast=contrast,
                           hot_pixels=hot, pixel_state=state, **options)


def _clip_window(camera: PinholeCamera) -> tuple[float, float, float, float]:
    """Undistorted-pixel box ``(umin, umax, vmin, vmax)`` holding the whole sensor."""
    W, H = camera.width, camera.height
    if not camera.has_distortion:
        return -0.5, W - 0.5, -0.5, H - 0.5
    s = np.linspace(0.0, 1.0, 200)
    u, v = -0.5 + W * s, -0.5 + H * s
    border = np.concatenate([np.stack([u, np.full_like(u, -0.5)], 1), np.stack([u, np.full_like(u, H - 0.5)], 1),
                             np.stack([np.full_like(v, -0.5), v], 1), np.stack([np.full_like(v, W - 0.5), v], 1)])
    und = camera.undistort_pixels(border)
    return (float(und[:, 0].min()) - 2.0, float(und[:, 0].max()) + 2.0,
            float(und[:, 1].min()) - 2.0, float(und[:, 1].max()) + 2.0)


def _clip(a: Array, b: Array) -> tuple[Array, Array]:
    """Interval ``[lo, hi]`` of ``s`` in [0, 1] with ``a + b s >= 0`` for all constraints (last axis)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        r = -a / b
    lo = np.max(np.where(b > 0, r, -np.inf), axis=-1, initial=0.0)
    hi = np.min(np.where(b < 0, r, np.inf), axis=-1, initial=1.0)
    hi = np.where(np.any((b == 0) & (a < 0), axis=-1), -np.inf, hi)
    return lo, hi


def _line_events(rng: np.random.Generator, P: Array, D: Array, trajectory: Trajectory, camera: PinholeCamera,
                 edges: Array, threshold_px: float, contrast: Array, near: float,
                 max_events: int) -> tuple[NDArray[np.int64], NDArray[np.int64], Array, Array, NDArray[np.int8]]:
    """Draw (segment row, step index, segment parameter, true time, polarity) of the line events."""
    L = P.shape[0]
    if L == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros(0), np.zeros(0, np.int8)
    K = camera.K
    umin, umax, vmin, vmax = _clip_window(camera)
    nodes = np.linspace(0.0, 1.0, _NODES)
    chunk = max(1, _CHUNK_NODES // (L * _NODES))
    out_l, out_k, out_s, out_t, out_p = [], [], [], [], []
    total = 0
    for c0 in range(0, edges.size - 1, chunk):
        te = edges[c0:c0 + chunk + 1]
        R, t = trajectory.poses_at(te)
        HP = (np.einsum("kij,lj->kli", R, P) + t[:, None, :]) @ K.T  # (k+1, L, 3) homogeneous pixels of P
        HD = np.einsum("kij,lj->kli", R, D) @ K.T  # of the direction Q - P
        # constraints a + b s >= 0: in front (z >= near), then the four sides of the window (times z > 0)
        a = np.stack([HP[..., 2] - near, HP[..., 0] - umin * HP[..., 2], umax * HP[..., 2] - HP[..., 0],
                      HP[..., 1] - vmin * HP[..., 2], vmax * HP[..., 2] - HP[..., 1]], axis=-1)
        b = np.stack([HD[..., 2], HD[..., 0] - umin * HD[..., 2], umax * HD[..., 2] - HD[..., 0],
                      HD[..., 1] - vmin * HD[..., 2], vmax * HD[..., 2] - HD[..., 1]], axis=-1)
        zlo, zhi = _clip(a[..., :1], b[..., :1])
        ilo, ihi = _clip(a, b)
        iok = ihi > ilo
        # in front at both ends of the step; in the window at either end
        lo_img = np.minimum(np.where(iok[:-1], ilo[:-1], np.inf), np.where(iok[1:], ilo[1:], np.inf))
        hi_img = np.maximum(np.where(iok[:-1], ihi[:-1], -np.inf), np.where(iok[1:], ihi[1:], -np.inf))
        lo = np.maximum(lo_img, np.maximum(zlo[:-1], zlo[1:]))
        hi = np.minimum(hi_img, np.minimum(zhi[:-1], zhi[1:]))
        valid = hi > lo
        lo, hi = np.where(valid, lo, 0.0), np.where(valid, hi, 1.0)
        s = lo[..., None] + (hi - lo)[..., None] * nodes  # (k, L, Q)
        H0 = HP[:-1, :, None, :] + s[..., None] * HD[:-1, :, None, :]
        H1 = HP[1:, :, None, :] + s[..., None] * HD[1:, :, None, :]
        z0 = np.where(valid[..., None, None], H0[..., 2:3], 1.0)
        z1 = np.where(valid[..., None, None], H1[..., 2:3], 1.0)
        u0, u1 = H0[..., :2] / z0, H1[..., :2] / z1
        e = u0[..., -1, :] - u0[..., 0, :]
        ne = np.linalg.norm(e, axis=-1, keepdims=True)
        n_img = np.stack([-e[..., 1], e[..., 0]], axis=-1) / np.where(ne > 0, ne, 1.0)  # left normal
        delta = np.einsum("klqi,kli->klq", u1 - u0, n_img)  # signed normal displacement over the step (px)
        ell = 0.5 * (np.linalg.norm(np.diff(u0, axis=-2), axis=-1) + np.linalg.norm(np.diff(u1, axis=-2), axis=-1))
        ad = np.abs(delta)
        mean = ell * 0.5 * (ad[..., :-1] + ad[..., 1:]) / threshold_px
        mean[~valid] = 0.0
        counts = rng.poisson(mean)
        n = int(counts.sum())
        total += n
        if total > max_events:
            raise ValueError(f"event_stream: more than max_events={max_events} line events; shorten the time "
                             f"range, raise threshold_px or max_events")
        flat = np.repeat(np.arange(counts.size), counts.ravel())
        kk, ll, qq = np.unravel_index(flat, counts.shape)
        w = rng.random(n)
        s_a, s_b = s[kk, ll, qq], s[kk, ll, qq + 1]
        d_a, d_b = delta[kk, ll, qq], delta[kk, ll, qq + 1]
        out_l.append(ll)
        out_k.append(c0 + kk)
        out_s.append(s_a + w * (s_b - s_a))
        out_t.append(te[kk] + rng.random(n) * (te[kk + 1] - te[kk]))
        # contrast +1: the left side (of P -> Q in the image) is brighter; the edge moving towards it
        # darkens the pixels it crosses (polarity 0), moving away brightens them (polarity 1)
        out_p.append((contrast[ll] * (d_a + w * (d_b - d_a)) < 0).astype(np.int8))
    if not out_l:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros(0), np.zeros(0, np.int8)
    return (np.concatenate(out_l), np.concatenate(out_k), np.concatenate(out_s), np.concatenate(out_t),
            np.concatenate(out_p))


def _bearings(trajectory: Trajectory, edges: Array, k: NDArray[np.int64], P: Array, D: Array,
              rows: NDArray[np.int64], sp: Array, t: Array, near: float) -> Array:
    """Bearings (N, 3) of ``P[rows] + sp D[rows]`` at times ``t`` (N,) inside steps ``k``; NaN if behind.

    Poses by SLERP / linear centre between the step's two ends, which is the trajectory's own
    interpolation (the steps contain its sample times), in one compiled pass over the events.
    """
    R_e, t_e = trajectory.poses_at(edges)
    off = np.asarray(getattr(trajectory, "camera_offset", np.zeros(3)), float)
    p_e = -np.einsum("kji,kj->ki", R_e, t_e + off)  # camera centres: t = -R p - offset
    q_e = Rotation.from_matrix(R_e).as_quat()
    flip = np.sum(q_e[1:] * q_e[:-1], axis=1) < 0  # one hemisphere along the path
    q_e[1:] *= np.where(np.cumsum(flip) % 2 == 1, -1.0, 1.0)[:, None]
    th_e = 2.0 * np.arctan2(np.linalg.norm(q_e[1:] - q_e[:-1], axis=1), np.linalg.norm(q_e[1:] + q_e[:-1], axis=1))
    from ._compiled import segment_bearings

    return segment_bearings(P, D, rows, sp, k, t, edges, q_e, th_e, p_e, off, near)


def _check(name: str, val: Any, lo: float = 0.0, strict: bool = False) -> float:
    v = float(val)
    if not np.isfinite(v) or v < lo or (strict and v == lo):
        raise ValueError(f"{name} must be finite and {'>' if strict else '>='} {lo}, found {val!r}")
    return v


def event_stream(rng: np.random.Generator, line_map: LineMap, trajectory: Trajectory, camera: PinholeCamera, *,
                 t_start: float | None = None, t_end: float | None = None, threshold_px: float = 1.0,
                 contrast: Any = None, pixel_noise: float = 0.0, time_jitter: float = 0.0,
                 refractory: float = 0.0, clutter_fraction: float = 0.0, clutter_rate: float = 0.0,
                 hot_pixels: Any = 0, hot_pixel_rate: float = 1000.0, occlusions: Any = (),
                 near: float = 0.01, dt: float = 5e-4, max_events: int = 50_000_000,
                 pixel_state: NDArray[np.float64] | None = None) -> EventStream:
    """Simulate the events a sensor would report while ``trajectory`` views ``line_map``.

    Parameters
    ----------
    rng : numpy.random.Generator
    line_map : LineMap (or array-like (L, 2, 3) of world endpoints)
    trajectory : Trajectory
        Ground truth; poses from ``trajectory.poses_at`` (world to camera).
    camera : PinholeCamera
        With ``width`` and ``height``; distortion, if any, is applied to the emitted pixels.
    t_start, t_end : float, optional
        Time range (absolute s), default the trajectory's ``time_range``.
    threshold_px : float
        Normal image motion (px) per event per pixel of edge length: a segment ``ell`` px long
        moving at normal speed ``v`` px/s fires ``ell |v| / threshold_px`` events/s (a still
        camera fires none). Lengths and speeds in the undistorted pixel image.
    contrast : array-like (L,) of +-1, optional
        Which side of each segment is brighter (+1: the left of ``P -> Q`` in the image); sets
        the polarity: ``1`` where the edge moves away from its bright side. Default the map's
        ``columns["contrast"]`` sign if present, else random.
    pixel_noise : float
        Std (px) of the Gaussian noise added to each line event's sensor position (before the
        events are rounded to integer pixels).
    time_jitter : float
        Std (s) of the Gaussian noise on line events' timestamps (clipped to the range).
    refractory : float
        Dead time (s) of a pixel after each event it emits (applied to all events, on the
        reported times).
    clutter_fraction : float in [0, 1)
        Uniform background events (pixels and times uniform, random polarity) in this expected
        fraction of line + clutter events (before the refractory filter). Or ``clutter_rate``:
        events per second on the whole sensor (not both).
    hot_pixels : int or array-like of int, shape (M, 3)
        Number of distinct random pixels that fire on their own, each a Poisson process of
        ``hot_pixel_rate`` events/s with one polarity; or the pixels themselves as rows
        ``(x, y, polarity)`` (:func:`random_hot_pixels`).
    occlusions : sequence of (line id, t0, t1)
        The segment ``line id`` emits nothing while ``t0 <= t_true < t1`` (see :func:`random_occlusions`).
    near : float
        Points closer than this depth (map unit) are not seen.
    dt : float
        Internal step (s) over which each segment's visible extent and rate are evaluated;
        event positions are exact at every event's own time whatever ``dt``.
    max_events : int
        Refuse (``ValueError``) to draw more line events than this.
    pixel_state : ndarray of float64, shape (height * width,), optional
        Time of each pixel's last emitted event (``-inf``: none), read and updated in place by
        the refractory filter: pass the same array to consecutive windows (:func:`event_windows`).

    Returns
    -------
    EventStream
        Events sorted by time with per-event ground truth.

    Notes
    -----
    Long sequences are best simulated window by window, :func:`event_windows` (the same
    contrasts, hot pixels and refractory state in every window; memory bounded by a window).

    Raises
    ------
    ValueError
        Bad parameters, a time range outside the trajectory, a camera without size, unknown
        occluded ids.
    """
    if not isinstance(line_map, LineMap):
        line_map = LineMap(line_map)
    if not isinstance(trajectory, Trajectory):
        raise ValueError(f"trajectory must be an eventgeom.io.Trajectory, found {type(trajectory).__name__}")
    if camera.width is None or camera.height is None:
        raise ValueError("camera must have a width and a height (the sensor's size)")
    r0, r1 = trajectory.time_range
    t_start = r0 if t_start is None else float(t_start)
    t_end = r1 if t_end is None else float(t_end)
    if not (r0 <= t_start < t_end <= r1):
        raise ValueError(f"need {r0!r} <= t_start < t_end <= {r1!r} (the trajectory's range), found "
                         f"t_start={t_start!r}, t_end={t_end!r}")
    threshold_px = _check("threshold_px", threshold_px, strict=True)
    pixel_noise, time_jitter = _check("pixel_noise", pixel_noise), _check("time_jitter", time_jitter)
    refractory, clutter_rate = _check("refractory", refractory), _check("clutter_rate", clutter_rate)
    hot_pixel_rate, near = _check("hot_pixel_rate", hot_pixel_rate), _check("near", near, strict=True)
    dt = _check("dt", dt, strict=True)
    clutter_fraction = _check("clutter_fraction", clutter_fraction)
    if clutter_fraction >= 1:
        raise ValueError(f"clutter_fraction must be in [0, 1), found {clutter_fraction!r}")
    if clutter_fraction > 0 and clutter_rate > 0:
        raise ValueError("give clutter_fraction or clutter_rate, not both")
    L = len(line_map)
    if contrast is None:
        col = line_map.columns.get("contrast")
        contrast = np.sign(col) if col is not None else rng.choice([-1.0, 1.0], L)
    contrast = as_array(contrast, "contrast", (L,))
    if np.any(np.abs(contrast) != 1):
        raise ValueError("contrast must hold +1 or -1 per segment")
    occ = np.asarray(occlusions, float).reshape(-1, 3) if len(occlusions) else np.zeros((0, 3))
    occ_rows = line_map.index_of(occ[:, 0].astype(np.int64)) if occ.size else np.zeros(0, np.int64)
    W, H = camera.width, camera.height
    hot_xyp = (random_hot_pixels(rng, camera, hot_pixels) if np.ndim(hot_pixels) == 0 else
               _check_hot(hot_pixels, W, H))
    if pixel_state is not None and (not isinstance(pixel_state, np.ndarray) or pixel_state.dtype != np.float64
                                    or pixel_state.shape != (W * H,)):
        raise ValueError(f"pixel_state must be a float64 array of shape ({W * H},) (height * width)")

    # ---- line events: where and when, then exact positions at their own times
    # steps: a regular grid plus the trajectory's own sample times, so that within a step the
    # trajectory is one SLERP / linear piece and interpolating between the step's ends is exact
    n_steps = max(1, int(np.ceil((t_end - t_start) / dt - 1e-9)))
    grid = np.minimum(t_start + dt * np.arange(n_steps + 1), t_end)
    ts = trajectory.times
    edges = np.union1d(np.concatenate([grid, [t_end]]), ts[(ts > t_start) & (ts < t_end)])
    P, Q = line_map.endpoints
    D = Q - P
    rows, kstep, sp, tt, pol = _line_events(rng, P, D, trajectory, camera, edges, threshold_px, contrast,
                                            near, int(max_events))
    occluded = np.zeros(rows.shape, bool)
    for r, a, b in zip(occ_rows, occ[:, 1], occ[:, 2]):
        occluded |= (rows == r) & (tt >= a) & (tt < b)
    n_occluded = int(occluded.sum())
    if n_occluded:
        keep = ~occluded
        rows, kstep, sp, tt, pol = rows[keep], kstep[keep], sp[keep], tt[keep], pol[keep]
    bear = _bearings(trajectory, edges, kstep, P, D, rows, sp, tt, near)
    uv_true = camera.normalized_to_pixels(np.nan_to_num(bear[:, :2], nan=1e6))
    seen = np.isfinite(bear[:, 0]) & camera.in_image(uv_true)
    if not seen.all():
        rows, sp, tt, pol, bear, uv_true = rows[seen], sp[seen], tt[seen], pol[seen], bear[seen], uv_true[seen]
    n_line = rows.size
    uv = uv_true + rng.normal(0.0, pixel_noise, uv_true.shape) if pixel_noise > 0 else uv_true.copy()
    t_rep = np.clip(tt + rng.normal(0.0, time_jitter, n_line), t_start, t_end) if time_jitter > 0 else tt.copy()

    # ---- clutter and hot pixels
    n_cl = int(rng.poisson(n_line * clutter_fraction / (1.0 - clutter_fraction))) if clutter_fraction > 0 else 0
    if clutter_rate > 0:
        n_cl = int(rng.poisson(clutter_rate * (t_end - t_start)))
    pix = rng.integers(0, W * H, n_cl)
    uv_cl = np.stack([pix % W, pix // W], 1) + rng.uniform(-0.5, 0.5, (n_cl, 2))
    t_cl = rng.uniform(t_start, t_end, n_cl)
    p_cl = rng.integers(0, 2, n_cl).astype(np.int8)
    n_hot = rng.poisson(hot_pixel_rate * (t_end - t_start), hot_xyp.shape[0])
    hp = np.repeat(np.arange(hot_xyp.shape[0]), n_hot)
    uv_hot = hot_xyp[hp, :2].astype(float)
    t_hot = rng.uniform(t_start, t_end, hp.size)
    p_hot = hot_xyp[hp, 2].astype(np.int8)

    # ---- merge, round to pixels, drop what noise pushed off the sensor, sort, dead time
    n_off = n_cl + hp.size
    uv_all = np.concatenate([uv, uv_cl, uv_hot])
    x = np.rint(uv_all[:, 0]).astype(np.int32)
    y = np.rint(uv_all[:, 1]).astype(np.int32)
    inside = (x >= 0) & (x < W) & (y >= 0) & (y < H)
    t_all = np.concatenate([t_rep, t_cl, t_hot])
    order = np.flatnonzero(inside)
    t_sorted = t_all[order]
    by_time = np.argsort(t_sorted, kind="stable")
    order, t_sorted = order[by_time], t_sorted[by_time]
    n_refr = 0
    if refractory > 0 and order.size:
        from ._compiled import refractory_keep

        pix = y.astype(np.int64) * W + x
        state = np.full(W * H, -np.inf) if pixel_state is None else pixel_state
        keep = refractory_keep(pix[order], t_sorted, refractory, state)
        n_refr = int(order.size - keep.sum())
        order, t_sorted = order[keep], t_sorted[keep]
    kind = np.concatenate([np.full(n_line, KIND_LINE, np.int8), np.full(n_cl, KIND_CLUTTER, np.int8),
                           np.full(hp.size, KIND_HOT, np.int8)])
    rows_all = np.concatenate([rows, np.full(n_off, -1, np.int64)])
    ids = np.concatenate([line_map.ids[rows], np.full(n_off, -1, np.int64)])
    bear_all = np.concatenate([bear, camera.pixels_to_bearings(np.concatenate([uv_cl, uv_hot]))])
    ev = EventArray(t_sorted, x[order], y[order], np.concatenate([pol, p_cl, p_hot])[order])
    counts = {"line": n_line, "occluded": n_occluded, "clutter": n_cl, "hot": int(hp.size),
              "refractory": n_refr, "outside": int(inside.size - order.size - n_refr)}
    return EventStream(ev, ids[order], rows_all[order], kind[order],
                       np.concatenate([tt, t_cl, t_hot])[order], np.concatenate([uv_true, uv_cl, uv_hot])[order],
                       uv_all[order], bear_all[order], np.concatenate([sp, np.full(n_off, np.nan)])[order],
                       MappingProxyType(counts))
