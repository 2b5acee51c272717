"""Cold start: the pose from a short window of raw events and a line map, with no prior.

Entry point :func:`cold_start` -> :class:`ColdStartResult` (options: :class:`ColdStartOptions`).
Steps: 2D segments detected on the window's event image (undistorted pixels, OpenCV's probabilistic
Hough transform, refined on the events by total least squares); triples of the longest detections
matched to ordered triples of map lines, each solved in closed form (rotation from the three
orthogonality constraints ``n . R d = 0``, translation from ``n . (R P + t) = 0``) and screened by
cheirality, extent and how many other detections lie on projected map segments; survivors verified on
the raw events (fraction explained, lines supported, coverage of the projected segments), refined on
the events associated at that pose and verified again. Poses map world to camera (``X_c = R X_w + t``)
at ``t0``, the middle of the window used. Method, calibration of the acceptance and measurements:
``notes/coldstart.md``.
"""

from __future__ import annotations

import time
from functools import lru_cache
from itertools import combinations
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..camera import PinholeCamera
from ..errors import DegenerateError
from ..geometry import Pose, Velocity, so3_log
from ..io import EventArray
from ..linemap import LineMap
from ._bearings import check_events, pixel_table
from ._coldstart_options import ColdStartOptions, ColdStartResult

__all__ = ["ColdStartOptions", "ColdStartResult", "cold_start"]

Array = NDArray[np.float64]


def _kern() -> Any:
    from . import _coldstart_kernels
    return _coldstart_kernels


@lru_cache(maxsize=4)
def _harmonics(n_grid: int) -> tuple[Array, Array]:
    """Inverse of the 9 x 9 sampling matrix of degree-4 trigonometric polynomials, and a grid (G, 2) of (cos, sin)."""
    a = 2 * np.pi * np.arange(9) / 9
    M = np.ones((9, 9))
    for k in range(1, 5):
        M[:, 2 * k - 1] = np.cos(k * a)
        M[:, 2 * k] = np.sin(k * a)
    g = 2 * np.pi * (np.arange(n_grid) + 0.5) / n_grid
    return np.linalg.inv(M), np.stack([np.cos(g), np.sin(g)], axis=1)


def _frame_to(v: Array, axis: int) -> Array:
    """A rotation C (3, 3) with ``C v / |v| = e_axis``."""
    v = v / np.linalg.norm(v)
    a = np.eye(3)[np.argmin(np.abs(v))]
    x = np.cross(v, a)
    x /= np.linalg.norm(x)
    y = np.cross(v, x)
    rows = {0: (v, x, y), 2: (x, y, v)}[axis]
    return np.array(rows)


@lru_cache(maxsize=16)
def _rank_triples(L: int) -> NDArray[np.int64]:
    """All ordered triples of distinct ranks 0..L-1, by increasing rank sum (then max rank)."""
    r = np.arange(L)
    a, b, c = np.meshgrid(r, r, r, indexing="ij")
    ok = (a != b) & (a != c) & (b != c)
    tri = np.stack([a[ok], b[ok], c[ok]], axis=1)
    key = tri.sum(1) * L + tri.max(1)
    out = tri[np.argsort(key, kind="stable")]
    out.setflags(write=False)
    return out


def _line_triples(line_map: LineMap) -> NDArray[np.int64]:
    """Ordered triples of map rows, longest segments first, pairwise non-parallel (> 3 deg)."""
    order = np.argsort(-line_map.lengths(), kind="stable")
    tri = order[_rank_triples(len(line_map))]
    d = line_map.lines.d / np.linalg.norm(line_map.lines.d, axis=1, keepdims=True)
    cosang = np.abs(d @ d.T)
    lim = np.cos(np.radians(3.0))
    ok = ((cosang[tri[:, 0], tri[:, 1]] < lim) & (cosang[tri[:, 0], tri[:, 2]] < lim)
          & (cosang[tri[:, 1], tri[:, 2]] < lim))
    return np.ascontiguousarray(tri[ok])


def _detect(u: Array, v: Array, origin: tuple[float, float], shape: tuple[int, int], opt: ColdStartOptions
            ) -> tuple[Array, Array, Array, Array, NDArray[np.int64]]:
    """2D segments of the events (undistorted px): endpoints (D, 2, 2), lines (D, 3), support, std, labels."""
    import cv2
    H, W = shape
    xi = np.clip(np.rint(u - origin[0]).astype(np.int64), 0, W - 1)
    yi = np.clip(np.rint(v - origin[1]).astype(np.int64), 0, H - 1)
    img = np.zeros((H, W), np.float32)
    np.add.at(img, (yi, xi), 1.0)
    blur = cv2.blur(img, (3, 3))
    # a line's events are dense along it: keep pixels whose 3x3 neighbourhood holds >= 2 events
    binary = (blur * 9.0 >= 2.0).astype(np.uint8) * 255
    segs = cv2.HoughLinesP(binary, 1.0, np.pi / 360, threshold=int(opt.min_support),
                           minLineLength=float(opt.min_length_px), maxLineGap=float(opt.max_gap_px) * 0.5)
    E = u.size
    Dmax = int(opt.max_detections)
    ends = np.zeros((Dmax, 2, 2))
    lines = np.zeros((Dmax, 3))
    sup = np.zeros(Dmax)
    sig = np.zeros(Dmax)
    label = np.full(E, -1, np.int64)
    if segs is None or E == 0:
        return ends[:0], lines[:0], sup[:0], sig[:0], label
    s = segs.reshape(-1, 4).astype(np.float64)
    s[:, [0, 2]] += origin[0]
    s[:, [1, 3]] += origin[1]
    s = s[np.argsort(-np.hypot(s[:, 2] - s[:, 0], s[:, 3] - s[:, 1]), kind="stable")]
    buf = np.empty(E, np.int64)
    par = np.empty(E)
    nd = _kern().extract_segments(u, v, s, float(opt.band_px), 10.0, float(opt.max_gap_px), int(opt.min_support),
                                  float(opt.min_length_px), label, ends, lines, sup, sig, buf, par)
    o = np.argsort(-np.linalg.norm(ends[:nd, 1] - ends[:nd, 0], axis=1), kind="stable")  # longest first
    remap = np.full(nd + 1, -1, np.int64)
    remap[o] = np.arange(nd)
    label = remap[label]  # -1 stays -1 (index nd... never used) : labels follow the sorted order
    return ends[:nd][o], lines[:nd][o], sup[:nd][o], sig[:nd][o], label


def _anchor_triples(nrm: Array, ends: Array, sup: Array, opt: ColdStartOptions, pool_size: int
                    ) -> list[tuple[int, int, int]]:
    """Triples of the first detections (ranks) whose image lines are neither nearly parallel
    (>= 6 deg apart) nor nearly concurrent (smallest singular value of their unit normals, in
    normalised coordinates, >= 0.01), by worst rank and rank sum traded against both conditionings."""
    pool = range(min(pool_size, len(sup)))
    dirs = ends[:, 1] - ends[:, 0]
    dirs = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    scored = []
    for tri in combinations(pool, 3):
        sv = float(np.linalg.svd(nrm[list(tri)], compute_uv=False)[-1])
        dd = np.abs(dirs[list(tri)] @ dirs[list(tri)].T)
        min_sin = float(np.sqrt(max(0.0, 1.0 - np.max(dd[np.triu_indices(3, 1)]) ** 2)))
        if sv < 0.01 or min_sin < np.sin(np.radians(6.0)):
            continue
        scored.append((max(tri) + 0.1 * sum(tri) - 30.0 * sv - 5.0 * min_sin, tri))
    return [tri for _, tri in sorted(scored)[: int(opt.max_anchor_triples)]]


def _fail(reason: str, t0: float, start: float, **kw: Any) -> ColdStartResult:
    return ColdStartResult(False, None, None, reason, t0, time_s=time.perf_counter() - start, **kw)


def cold_start(events: EventArray, camera: PinholeCamera, line_map: LineMap, *,
               rng: np.random.Generator | None = None, options: ColdStartOptions | None = None,
               prior_pose: Pose | None = None, return_candidates: bool = False) -> ColdStartResult:
    """The pose of the camera from raw events and a line map, without a prior pose.

    Parameters
    ----------
    events : EventArray
        Raw events (sensor pixels, absolute seconds, sorted), inside ``camera``'s sensor; a window
        about their middle is used (``options.target_events``, ``options.max_window``).
    camera : PinholeCamera
        With width and height (distortion removed through the per-pixel table).
    line_map : LineMap
        ``L >= 3`` world segments (the unit of the returned translation).
    rng : numpy.random.Generator, optional
        For the subset of events scored per pose (default a fixed seed).
    options : ColdStartOptions, optional
    prior_pose : Pose, optional
        A pose near the truth (e.g. the last one before a blackout), tried first: refined on the
        window's events and verified like a hypothesis (the search runs if it fails).
    return_candidates : bool
        Keep the statistics of every hypothesis verified on raw events in
        ``detail["candidates"]`` (rows: explained, explained of the detected, lines, coverage, matched
        detections or -1 after refinement, accepted, explained of the detected within ``verify_px / 2``) and
        their poses in ``detail["candidate_poses"]`` (for calibration).

    Returns
    -------
    ColdStartResult
        ``found`` with the verified and refined pose at ``t0``, or not found with the reason (empty
        window, too few detected segments, no hypothesis passing the verification in the budget).

    Raises
    ------
    ValueError
        Events not an :class:`EventArray`, unsorted or off the sensor; a camera without a size;
        ``line_map`` not a :class:`LineMap`; bad ``options``, ``rng`` or ``prior_pose``.
    DegenerateError
        A map of fewer than three segments.
    """
    start = time.perf_counter()
    opt = options if options is not None else ColdStartOptions()
    if not isinstance(opt, ColdStartOptions):
        raise ValueError(f"options must be ColdStartOptions, found {type(opt).__name__}")
    if not isinstance(line_map, LineMap):
        raise ValueError(f"line_map must be a LineMap, found {type(line_map).__name__}")
    if rng is not None and not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator or None, found {type(rng).__name__}")
    if prior_pose is not None and not isinstance(prior_pose, Pose):
        raise ValueError(f"prior_pose must be a Pose or None, found {type(prior_pose).__name__}")
    if len(line_map) < 3:
        raise DegenerateError(f"line_map must hold >= 3 segments for a pose, found {len(line_map)}")
    tab = pixel_table(camera)  # computed once per camera, cached
    check_events(events, camera)
    K = _kern()  # compiled once (disk cache), loaded once per process
    rng = rng if rng is not None else np.random.default_rng(0)
    if len(events) == 0:
        return _fail("the window holds no events", float("nan"), start)
    t = events.t
    mid = 0.5 * (float(t[0]) + float(t[-1]))
    ta, tb = mid - 0.5 * opt.max_window, mid + 0.5 * opt.max_window
    i0, i1 = int(np.searchsorted(t, ta, "left")), int(np.searchsorted(t, tb, "right"))
    if i1 - i0 > opt.target_events:  # the target count of events about the middle
        c = int(np.searchsorted(t, mid))
        i0 = max(i0, c - opt.target_events // 2)
        i1 = min(i1, i0 + opt.target_events)
    if i1 <= i0:  # a gap in the stream around its middle
        return _fail(f"no events within {opt.max_window} s of the middle of the stream ({mid!r} s)", mid, start)
    ta, tb = float(t[i0]), float(t[i1 - 1])
    ev = events.select(np.arange(i0, i1))
    t0 = 0.5 * (ta + tb)
    base = {"n_events": len(ev), "window": (ta, tb)}
    if len(ev) < 3 * opt.min_support:
        return _fail(f"the window holds {len(ev)} events, fewer than 3 x min_support = {3 * opt.min_support}",
                     t0, start, **base)
    idx = ev.y.astype(np.int64) * tab.width + ev.x
    u = np.ascontiguousarray(tab.u[idx])
    v = np.ascontiguousarray(tab.v[idx])
    u0, v0, u1, v1 = tab.bounds
    origin = (np.floor(u0) - 2.0, np.floor(v0) - 2.0)
    shape = (int(np.ceil(v1 - origin[1])) + 3, int(np.ceil(u1 - origin[0])) + 3)
    timing: dict[str, Any] = {}
    t_det = time.perf_counter()
    ends, lines2d, sup, _sig, label = _detect(u, v, origin, shape, opt)
    timing["detect"] = time.perf_counter() - t_det
    D = len(sup)
    base["detections"] = D
    now = time.process_time if opt.cpu_clock else time.perf_counter
    clock = now()  # the time budget is the search's (detection: ~10-30 ms more)
    base["detail"] = {"segments": ends, "timing": timing}
    if D < 3:
        return _fail(f"{D} 2D segment(s) detected in the window, fewer than 3", t0, start, **base)
    Kc = camera.K
    Kp = np.array([Kc[0, 0], Kc[0, 1], Kc[0, 2], Kc[1, 1], Kc[1, 2]])
    nrm = lines2d @ Kc  # (K' l)' : the plane normals in normalised coordinates
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    anchors = _anchor_triples(nrm, ends, sup, opt, int(opt.anchor_pool))
    if not anchors:  # all nearly parallel or concurrent: look further down the list
        anchors = _anchor_triples(nrm, ends, sup, opt, D)
    if not anchors and prior_pose is None:
        return _fail(f"no well-conditioned triple among the {D} detected segments (concurrent or parallel)", t0,
                     start, **base)
    # map side
    P, Q = (np.ascontiguousarray(a, dtype=np.float64) for a in line_map.endpoints)
    Dn = Q - P
    Dn /= np.linalg.norm(Dn, axis=1, keepdims=True)
    Wl = np.ascontiguousarray(np.stack([_frame_to(d, 0) for d in Dn]))
    triples = _line_triples(line_map)
    scale = float(np.sqrt(np.mean(np.sum((np.r_[P, Q] - line_map.centroid()) ** 2, axis=1))))  # map size
    harm_inv, grid = _harmonics(36)
    # raw-event verification data: a subset of the events, the dilated occupancy (-1 off the sensor)
    sub = rng.choice(len(ev), opt.max_events, replace=False) if len(ev) > opt.max_events else np.arange(len(ev))
    su, sv = np.ascontiguousarray(u[sub]), np.ascontiguousarray(v[sub])
    s_det = np.ascontiguousarray(label[sub] >= 0)
    occ = _occupancy(u, v, tab, origin, shape, opt.verify_px)
    need = max(5, int(np.ceil(opt.min_match_fraction * D)))
    cap = 64
    out_R = np.empty((cap, 3, 3))
    out_t = np.empty((cap, 3))
    out_m = np.empty(cap, np.int64)
    out_s = np.empty(cap)
    out_tri = np.empty(cap, np.int64)
    cos_tol = float(np.cos(np.radians(opt.match_angle_deg)))
    n_hyp = n_tri = n_ver = 0
    best = np.zeros(5)  # statistics of the best hypothesis verified (explained, of the detected, lines, coverage)
    cands: list[Array] = []
    cand_poses: list[Pose] = []
    t_search, c_search = time.perf_counter(), time.process_time()
    deadline = clock + opt.time_budget
    timing["verify"] = 0.0

    def finish(found: bool, pose: Pose | None, vel: Velocity | None, st: Array, why: str) -> ColdStartResult:
        timing["search"] = time.perf_counter() - t_search - timing["verify"]
        timing["search_verify_cpu"] = time.process_time() - c_search
        if return_candidates:
            base["detail"].update(candidates=np.array(cands).reshape(-1, 7), candidate_poses=cand_poses)
        return ColdStartResult(found, pose, vel, why, t0, float(st[0]), int(st[2]), float(st[3]), D, n_hyp, n_tri,
                               n_ver, time.perf_counter() - start, base["n_events"], base["window"], float(st[1]),
                               base["detail"])

    def check(p: Pose) -> float:  # fraction of the events on detected segments explained by p
        return float(_verify(K, su, sv, s_det, p.R[None], p.t[None], P, Q, Kp, origin, occ, opt)[0, 1])

    def note(st: Array, pose: Pose, matched: int) -> None:
        nonlocal best
        if return_candidates:
            cands.append(np.r_[st[:4], matched, _accepted(st, opt), st[4]])
            cand_poses.append(pose)
        if st[1] > best[1]:
            best = st

    if prior_pose is not None:
        tv = time.perf_counter()
        ref = _refine(ev, camera, line_map, prior_pose, t0, opt, scale, check)
        n_ver += 1
        if ref is not None:
            st = _verify(K, su, sv, s_det, ref[0].R[None], ref[0].t[None], P, Q, Kp, origin, occ, opt)[0]
            note(st, ref[0], -1)
            if _accepted(st, opt):
                timing["verify"] += time.perf_counter() - tv
                return finish(True, ref[0], ref[1], st, "")
        timing["verify"] += time.perf_counter() - tv
    for anc in anchors:
        a = np.array(anc, np.int64)
        Cn = _frame_to(nrm[a[0]], 2)
        Ninv = np.linalg.inv(nrm[a])
        q = 0
        while q < len(triples) and now() <= deadline:
            stop = min(len(triples), q + 1024)  # chunks: the deadline is checked between them
            q_next, kept, tried = K.search_triples(triples[:stop], q, Wl, Dn, P, Q, Cn, nrm, Ninv, a, ends, sup, Kp,
                                                   float(opt.near), float(opt.ext_tol_px), float(opt.match_px),
                                                   cos_tol, grid, harm_inv, need, need, 1, out_R, out_t, out_m,
                                                   out_s, out_tri)
            n_tri += int(q_next - q)
            n_hyp += int(tried)
            q = int(q_next)
            if kept == 0:
                continue
            tv = time.perf_counter()
            hyp = Pose(out_R[0].copy(), out_t[0].copy())
            st = _verify(K, su, sv, s_det, out_R[:1], out_t[:1], P, Q, Kp, origin, occ, opt)[0]
            n_ver += 1
            note(st, hyp, int(out_m[0]))
            if st[1] >= opt.refine_trigger:
                ref = _refine(ev, camera, line_map, hyp, t0, opt, scale, check)
                if ref is not None:
                    pose, vel = ref
                    st2 = _verify(K, su, sv, s_det, pose.R[None], pose.t[None], P, Q, Kp, origin, occ, opt)[0]
                    note(st2, pose, -1)
                    if _accepted(st2, opt):
                        timing["verify"] += time.perf_counter() - tv
                        return finish(True, pose, vel, st2, "")
            timing["verify"] += time.perf_counter() - tv
        if now() > deadline:
            break
    stop = f"time budget of {opt.time_budget} s spent" if now() > deadline else "all triples tried"
    return finish(False, None, None, best, (
        f"no hypothesis passed the verification ({stop}; "
        f"{n_tri} line triples over {len(anchors)} anchor triple(s), {n_ver} verified on raw events, best: "
        f"{best[0]:.2f} of the events explained ({best[1]:.2f} of those on detected segments), {int(best[2])} "
        f"lines, coverage {best[3]:.2f})"))


def _occupancy(u: Array, v: Array, tab: Any, origin: tuple[float, float], shape: tuple[int, int], r: float
               ) -> NDArray[np.int8]:
    import cv2
    H, W = shape
    img = np.zeros((H, W), np.uint8)
    xi = np.clip(np.rint(u - origin[0]).astype(np.int64), 0, W - 1)
    yi = np.clip(np.rint(v - origin[1]).astype(np.int64), 0, H - 1)
    img[yi, xi] = 1
    k = 2 * int(np.ceil(r)) + 1
    occ = cv2.dilate(img, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))).astype(np.int8)
    sensor = np.zeros((H, W), np.uint8)
    sx = np.clip(np.rint(tab.u - origin[0]).astype(np.int64), 0, W - 1)
    sy = np.clip(np.rint(tab.v - origin[1]).astype(np.int64), 0, H - 1)
    sensor[sy, sx] = 1
    sensor = cv2.erode(cv2.dilate(sensor, np.ones((3, 3), np.uint8)), np.ones((3, 3), np.uint8))
    occ[sensor == 0] = -1
    return occ


def _verify(K: Any, u: Array, v: Array, on_det: NDArray[np.bool_], Rs: Array, ts: Array, P: Array, Q: Array,
            Kp: Array, origin: tuple[float, float], occ: NDArray[np.int8], opt: ColdStartOptions) -> Array:
    """Raw-event statistics of poses (K,): rows (explained, explained of the detected, lines, coverage,
    explained of the detected within verify_px / 2)."""
    n = Rs.shape[0]
    expl = np.empty((n, 3))
    nl = np.empty(n, np.int64)
    cov = np.empty((n, 2))
    K.score_events(u, v, on_det, np.ascontiguousarray(Rs), np.ascontiguousarray(ts), P, Q, Kp, float(opt.near),
                   float(opt.verify_px), np.array(origin), 3.0, occ, occ.shape[1], occ.shape[0],
                   int(opt.min_line_events), expl, nl, cov, np.empty(P.shape[0], np.int64))
    return np.column_stack([expl[:, :2], nl, cov[:, 1], expl[:, 2]])


def _accepted(st: Array, opt: ColdStartOptions) -> bool:
    """Whether the statistics ``st`` (explained, explained of the detected, lines, coverage) pass."""
    return bool(st[1] >= opt.min_explained and st[2] >= opt.min_lines and st[3] >= opt.min_coverage)


def _refine(ev: EventArray, camera: PinholeCamera, line_map: LineMap, pose: Pose, t0: float,
            opt: ColdStartOptions, scale: float, check: Any) -> tuple[Pose, Velocity | None] | None:
    """Refine ``pose`` on the events associated at it: the pose alone (one plane per segment, LM)
    until it moves less than 0.02 deg and 1e-3 ``scale`` (None if it does not converge, loses the lines
    or, after two passes, ``check(pose)`` (the fraction of detected events explained) is below
    ``opt.refine_keep``), then optionally pose and velocity together on every event at its own time."""
    from ..solvers import refine_pose, refine_pose_velocity
    from ._associate import associate
    from ._planes import build_observations
    pose_k, vel = pose, Velocity.zero()
    gates = tuple(opt.refine_gates_px) + (opt.refine_gates_px[-1],) * opt.max_extra_passes
    for i, gate in enumerate(gates):  # wide to narrow: a hypothesis a few degrees off converges
        a = associate(ev, camera, line_map, pose_k, vel, t0=t0, gate_px=gate, polarity=False)
        obs, rep = build_observations(ev, camera, line_map, a, t0=t0)
        if not rep.ok or obs.n_slices < 3:
            return None
        new = refine_pose(line_map.lines, obs, pose_k)
        if i == 1 and check(new) < opt.refine_keep:  # two passes did not bring it near the events: wrong
            return None
        step_deg = float(np.degrees(np.linalg.norm(so3_log(new.R @ pose_k.R.T))))
        step_t = float(np.linalg.norm(new.R.T @ new.t - pose_k.R.T @ pose_k.t))
        pose_k = new
        if i >= len(opt.refine_gates_px) - 1 and step_deg <= 0.02 and step_t <= 1e-3 * scale:
            break
    else:
        return None  # still moving: not converged
    dt = float(ev.t[-1] - ev.t[0])
    if dt <= 0 or opt.joint_passes == 0:
        return pose_k, None
    for _ in range(opt.joint_passes):
        a = associate(ev, camera, line_map, pose_k, vel, t0=t0, gate_px=opt.verify_px, polarity=False)
        obs, rep = build_observations(ev, camera, line_map, a, t0=t0, slice_duration=dt / 4)
        if not rep.ok or obs.n_slices < 6:
            return pose_k, None
        pose_k, vel = refine_pose_velocity(line_map.lines, obs, pose_k, vel, t0=t0, loss="huber",
                                           focal=float(camera.K[0, 0]))
    return pose_k, vel
