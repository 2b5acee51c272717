"""How well a map fits the data: real events and held-out frames; event support and event refinement.

Events are projected at the interpolated ground truth of their own time, frames at
``+ FRAME_POSE_OFFSET``, both moved by the map's camera offset (:func:`validate_map`). Targets in
:data:`TARGETS`; :func:`label_support` counts the events near each edge.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...camera import PinholeCamera
from ...io import EcdRecording
from ._geom import (
    Array,
    in_plane_basis,
    inside,
    line_pixel_residuals,
    lines_from_params,
    point_segment_dist,
    project_points,
)
from .detect import DETECTION, FRAME_POSE_OFFSET, Detections, default_split, detect_segments, frame_poses
from .mapfile import WallMap

__all__ = ["TARGETS", "event_distances", "label_support", "refine_with_events", "held_out_errors",
           "validate_map", "format_validation"]


def _clip_times(rec: EcdRecording, ts: Array) -> Array:
    lo, hi = rec.trajectory.time_range
    return np.clip(ts, lo, hi)


def event_distances(rec: EcdRecording, wmap: WallMap, events: Any = None, time_offset: float = 0.0,
                    chunk: int = 4096, pose_smoothing: float | None = None) -> tuple[Array, Array]:
    """Distance (undistorted px) of each real event to every projected map segment.

    Each event's pixel is undistorted (``camera.undistort_pixels``); the map is projected at the
    ground-truth pose interpolated at the event's own time ``+ time_offset`` (the first 0.5 s cannot
    resolve an event-clock offset, so 0 by default; times before the first ground-truth sample use
    that sample). Vectorised over events and segments, in chunks of ``chunk`` events.

    ``pose_smoothing`` (seconds, default ``None``: the plain interpolated ground truth, the
    validation metric) instead projects at the ground truth smoothed by a Gaussian of that width
    (``trajectory.smoothed``): a diagnostic of how much of the residual is motion-capture jitter.

    Returns
    -------
    nearest : ndarray, shape (E,)
        Distance to the nearest segment (inf if none is in front of the camera).
    D : ndarray, shape (E, K)
        All distances (NaN for segments behind the camera).
    """
    ev = rec.events if events is None else events
    cam: PinholeCamera = rec.camera
    uv = cam.undistort_pixels(np.stack([np.asarray(ev.x, float), np.asarray(ev.y, float)], axis=1))
    ts = _clip_times(rec, np.asarray(ev.t, float) + time_offset)
    smooth = rec.trajectory.smoothed(pose_smoothing) if pose_smoothing else rec.trajectory
    E, Kn = uv.shape[0], len(wmap)
    D = np.empty((E, Kn))
    for a0 in range(0, E, chunk):
        a = slice(a0, min(E, a0 + chunk))
        if pose_smoothing:
            R, t = smooth.poses_at(ts[a])
        else:
            R, t = rec.trajectory.poses_at(ts[a])
        seg = np.broadcast_to(wmap.segments[None], (R.shape[0],) + wmap.segments.shape)
        p = project_points(cam.K, R, t, seg)  # (A, K, 2, 2)
        D[a] = point_segment_dist(uv[a, None, :], p[:, :, 0], p[:, :, 1])
    with np.errstate(invalid="ignore"):
        nearest = np.where(np.all(np.isnan(D), axis=1), np.inf, np.nanmin(np.where(np.isnan(D), np.inf, D),
                                                                          axis=1))
    return nearest, D


def label_support(rec: EcdRecording, wmap: WallMap, radius: float = 2.0, events: Any = None) -> WallMap:
    """The map with ``support`` = number of real events within ``radius`` px of each segment."""
    _, D = event_distances(rec, wmap, events)
    return wmap.with_support(np.sum(D < radius, axis=0))


def refine_with_events(rec: EcdRecording, wmap: WallMap, radius: float = 2.0, min_events: int = 20,
                       f_scale: float = 0.5, events: Any = None) -> WallMap:
    """Adjust each edge's in-plane line to the real events that it explains.

    Each event is assigned to its nearest projected segment when closer than ``radius`` px; every
    segment with at least ``min_events`` events gets its in-plane line (angle and offset, 2
    parameters; the plane is kept) fitted robustly (Huber, ``f_scale`` px) to the undistorted
    pixel distances of its events to its projection at the ground-truth pose of each event's time.
    Endpoints keep their position along the line (projected onto the new line). Segments with fewer
    events are unchanged. ``support`` is recomputed.
    """
    from scipy.optimize import least_squares
    from scipy.sparse import lil_matrix

    ev = rec.events if events is None else events
    near, D = event_distances(rec, wmap, ev)
    Dm = np.where(np.isnan(D), np.inf, D)
    k = np.argmin(Dm, axis=1)
    use = near < radius
    cnt = np.bincount(k[use], minlength=len(wmap))
    lines = np.flatnonzero(cnt >= min_events)
    if lines.size == 0:
        return label_support(rec, wmap, radius, ev)
    remap = np.full(len(wmap), -1)
    remap[lines] = np.arange(lines.size)
    use &= remap[k] >= 0
    li = remap[k[use]]
    cam: PinholeCamera = rec.camera
    uv = cam.undistort_pixels(np.stack([np.asarray(ev.x, float), np.asarray(ev.y, float)], 1))[use][:, None, :]
    R, t = rec.trajectory.poses_at(_clip_times(rec, np.asarray(ev.t, float)[use]))
    n, d = wmap.plane_n, wmap.plane_d
    o, e1, e2 = in_plane_basis(n, d)
    seg = wmap.segments[lines]
    S2 = np.stack([(seg - o) @ e1, (seg - o) @ e2], axis=-1)  # (L, 2, 2)
    c2 = S2.mean(axis=1)
    u = S2[:, 1] - S2[:, 0]
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    th0 = np.arctan2(-u[:, 0], u[:, 1])  # direction (-sin th, cos th) = u
    L = lines.size

    def fun(x: Array) -> Array:
        P, Dd = lines_from_params(n, d, x[:L], x[L:], c2)
        return line_pixel_residuals(cam.K, R, t, P[li], Dd[li], uv).ravel()

    sp = lil_matrix((li.size, 2 * L), dtype=int)
    sp[np.arange(li.size), li] = 1
    sp[np.arange(li.size), L + li] = 1
    sol = least_squares(fun, np.concatenate([th0, np.zeros(L)]), jac_sparsity=sp, loss="huber",
                        f_scale=f_scale, x_scale=1e-3, max_nfev=50)
    P, Dd = lines_from_params(n, d, sol.x[:L], sol.x[L:], c2)
    s = np.einsum("ljk,lk->lj", seg - P[:, None, :], Dd)  # positions of the old ends on the new lines
    new = wmap.segments.copy()
    new[lines] = P[:, None, :] + s[..., None] * Dd[:, None, :]
    return label_support(rec, WallMap(new, n, d, wmap.n_frames, camera_offset=wmap.camera_offset), radius, ev)


def held_out_errors(rec: EcdRecording, wmap: WallMap, frames: Any, det: Detections | None = None,
                    margin: float = 2.0, offset: float = FRAME_POSE_OFFSET) -> tuple[Array, NDArray[np.int64]]:
    """Per (frame, map segment) error on frames ``frames``: the worse of the two endpoints' distances
    (undistorted px) to the nearest LSD segment detected in that frame, for every map segment whose
    both endpoints project inside the image (``margin`` px). Frames are detected with the same
    settings as the map (:data:`~.detect.DETECTION`) unless ``det`` is given.

    Returns
    -------
    err : ndarray, shape (P,)
    seg : ndarray, shape (P,)
        Map segment index of each error.
    """
    frames = np.atleast_1d(np.asarray(frames, dtype=np.int64))
    if frames.size == 0 or len(wmap) == 0:
        return np.zeros(0), np.zeros(0, np.int64)
    if det is None:
        det = detect_segments(rec, frames, min_length=DETECTION["min_length_px"],
                              log_eps=DETECTION["log_eps"])
    K = rec.camera.K
    R, t = frame_poses(rec, frames, offset)
    p = project_points(K, R, t, np.broadcast_to(wmap.segments[None], (frames.size,) + wmap.segments.shape))
    errs, segs = [], []
    for i, f in enumerate(frames):  # loop over frames
        sb = det.uv[det.frame == f]
        vis = inside(rec.camera, p[i], margin).all(axis=1)
        if sb.shape[0] == 0 or not vis.any():
            continue
        ends = p[i][vis].reshape(-1, 2)  # (2V, 2)
        dist = point_segment_dist(ends[:, None, :], sb[None, :, 0], sb[None, :, 1]).min(axis=1)
        errs.append(dist.reshape(-1, 2).max(axis=1))
        segs.append(np.flatnonzero(vis))
    if not errs:
        return np.zeros(0), np.zeros(0, np.int64)
    return np.concatenate(errs), np.concatenate(segs)


TARGETS = {"held_out_median_px": 0.8, "events_median_px": 0.45, "events_within_2px": 0.92}
"""Validation targets: held-out median <= 0.8 px, events median <= 0.45 px, >= 92 % within 2 px."""


def validate_map(rec: EcdRecording, wmap: WallMap, held_out_frames: Any = None, det: Detections | None = None,
                 radius: float = 2.0, pose_smoothing: float | None = None) -> dict[str, Any]:
    """Validation numbers of a map (targets in :data:`TARGETS`).

    Parameters
    ----------
    rec : EcdRecording
    wmap : WallMap
    held_out_frames : array-like of int, optional
        Frames not used to build the map; default the held-out part of :func:`default_split`.
    det : Detections, optional
        Precomputed detections of the held-out frames.
    pose_smoothing : float, optional
        Diagnostic only: project the map for the events at the smoothed ground truth
        (:func:`event_distances`); ``None`` (default) is the validation metric.

    Poses are the interpolated ground truth (frames at ``+ FRAME_POSE_OFFSET``, events at their own
    time), moved by the map's ``camera_offset`` if it has one.

    Returns
    -------
    dict
        ``held_out_median_px`` (worse endpoint of each visible map segment to the nearest detected
        segment, median over frames and segments), ``held_out_n`` (number of such pairs),
        ``held_out_frames``, ``events_median_px`` (real events, first 0.5 s, distance to the nearest
        projected segment in undistorted pixels), ``events_within_2px`` (fraction),
        ``n_events``, ``n_segments``, ``support`` (K,) events within ``radius`` px of each segment,
        ``targets``, ``passed`` (dict of booleans).
    """
    rec = rec.with_camera_offset(wmap.camera_offset)
    if held_out_frames is None:
        held_out_frames = default_split(rec)[1]
    held_out_frames = np.atleast_1d(np.asarray(held_out_frames, dtype=np.int64))
    err, _ = held_out_errors(rec, wmap, held_out_frames, det)
    nearest, D = event_distances(rec, wmap, pose_smoothing=pose_smoothing)
    out: dict[str, Any] = {
        "held_out_median_px": float(np.median(err)) if err.size else float("nan"),
        "held_out_n": int(err.size),
        "held_out_frames": held_out_frames,
        "events_median_px": float(np.median(nearest)),
        "events_within_2px": float(np.mean(nearest < radius)),
        "n_events": int(nearest.size),
        "n_segments": len(wmap),
        "support": np.sum(D < radius, axis=0),
        "targets": dict(TARGETS),
    }
    out["passed"] = {
        "held_out_median_px": out["held_out_median_px"] <= TARGETS["held_out_median_px"],
        "events_median_px": out["events_median_px"] <= TARGETS["events_median_px"],
        "events_within_2px": out["events_within_2px"] >= TARGETS["events_within_2px"],
    }
    return out


def format_validation(v: dict[str, Any]) -> str:
    """The validation numbers beside the targets, as a small table."""
    lines = [f"{'quantity':<34}{'measured':>10}{'target':>10}  ok",
             f"{'held-out frames median (px)':<34}{v['held_out_median_px']:>10.3f}{'<= 0.80':>10}  "
             f"{v['passed']['held_out_median_px']}",
             f"{'real events median (px)':<34}{v['events_median_px']:>10.3f}{'<= 0.45':>10}  "
             f"{v['passed']['events_median_px']}",
             f"{'real events within 2 px':<34}{100 * v['events_within_2px']:>9.1f}%{'>= 92%':>10}  "
             f"{v['passed']['events_within_2px']}",
             f"segments: {v['n_segments']}, held-out (frame, segment) pairs: {v['held_out_n']} over "
             f"{len(v['held_out_frames'])} frames, events: {v['n_events']}, "
             f"segments with >= 20 supporting events: {int(np.sum(v['support'] >= 20))}"]
    return "\n".join(lines)
