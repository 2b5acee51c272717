"""The wall plane ``n_w . X_w = d_w`` (and the camera offset) from segments seen in several frames.

A plane sweep along the first frame's optical axis, then a robust least-squares fit so that
segments lifted onto the plane from one frame land on the matching segments of the others
(:func:`estimate_wall_plane`); :func:`lift_segments` puts detections on a plane.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._checks import as_array
from ...errors import DegenerateError
from ...io import EcdRecording
from ._geom import Array, lift, plane_basis, point_line_dist, point_segment_dist, project_points
from .detect import FRAME_POSE_OFFSET, Detections, detect_segments, frame_poses, slow_frames

__all__ = ["estimate_wall_plane", "lift_segments"]


def lift_segments(rec: EcdRecording, det: Detections, plane_n: Any, plane_d: float,
                  offset: float = FRAME_POSE_OFFSET, smooth: float | None = None) -> Array:
    """Lift detections onto the plane ``plane_n . X_w = plane_d``: world endpoints, shape (M, 2, 3).

    Poses from :func:`frame_poses` (``offset``, ``smooth``)."""
    n = as_array(plane_n, "plane_n", (3,))
    n = n / np.linalg.norm(n)
    R, t = frame_poses(rec, det.frame, offset, smooth)
    return lift(rec.camera.K, R, t, det.uv, n, float(plane_d))


def _pair_list(C: Array, min_baseline: float, max_pairs: int) -> NDArray[np.int64]:
    i, j = np.triu_indices(C.shape[0], 1)
    b = np.linalg.norm(C[i] - C[j], axis=1)
    keep = b >= min_baseline
    i, j, b = i[keep], j[keep], b[keep]
    order = np.argsort(-b)[:max_pairs]
    return np.stack([i[order], j[order]], axis=1)


def _match_pairs(K: Array, R: Array, t: Array, segs: list[Array], pairs: NDArray[np.int64], n: Array,
                 d: float, thresh: float, max_angle_deg: float = 6.0) -> list[tuple[int, int, Array, Array]]:
    """For each frame pair (a, b): segments of a transferred to b through the plane, matched to b's
    segments (same signed direction within ``max_angle_deg``, overlapping, both endpoints within
    ``thresh`` px of b's line). Returns (a, b, idx_a, idx_b) per pair."""
    out = []
    cos_max = np.cos(np.radians(max_angle_deg))
    for a, b in pairs:
        sa, sb = segs[a], segs[b]
        if sa.shape[0] == 0 or sb.shape[0] == 0:
            continue
        X = lift(K, R[a:a + 1], t[a:a + 1], sa[None], n, d)[0]
        p = project_points(K, R[b:b + 1], t[b:b + 1], X[None])[0]  # (Ma, 2, 2)
        if not np.all(np.isfinite(p)):
            continue
        da = p[:, 1] - p[:, 0]
        da /= np.linalg.norm(da, axis=1, keepdims=True)
        db = sb[:, 1] - sb[:, 0]
        db /= np.linalg.norm(db, axis=1, keepdims=True)
        cos = da @ db.T  # (Ma, Mb)
        e0 = np.abs(point_line_dist(p[:, None, 0], sb[None, :, 0], sb[None, :, 1]))
        e1 = np.abs(point_line_dist(p[:, None, 1], sb[None, :, 0], sb[None, :, 1]))
        err = np.maximum(e0, e1)
        mid = 0.5 * (p[:, 0] + p[:, 1])
        ovl = point_segment_dist(mid[:, None], sb[None, :, 0], sb[None, :, 1])
        midb = 0.5 * (sb[:, 0] + sb[:, 1])
        ovl2 = point_segment_dist(midb[None, :], p[:, None, 0], p[:, None, 1])
        ok = (cos > cos_max) & (np.minimum(ovl, ovl2) < thresh + 1.0)
        err = np.where(ok, err, np.inf)
        jb = np.argmin(err, axis=1)
        good = np.isfinite(err[np.arange(err.shape[0]), jb]) & (err[np.arange(err.shape[0]), jb] < thresh)
        if np.any(good):
            out.append((int(a), int(b), np.flatnonzero(good), jb[good]))
    return out


def _plane_residuals(K: Array, R: Array, t: Array, segs: list[Array], matches: list, n: Array,
                     d: float) -> Array:
    res = []
    for a, b, ia, ib in matches:
        X = lift(K, R[a:a + 1], t[a:a + 1], segs[a][ia][None], n, d)[0]
        p = project_points(K, R[b:b + 1], t[b:b + 1], X[None])[0]
        sb = segs[b][ib]
        r = point_line_dist(p, sb[:, None, 0], sb[:, None, 1]).ravel()
        res.append(r)
    return np.concatenate(res) if res else np.zeros(0)


def _initial_plane(R: Array, t: Array, depth: float) -> tuple[Array, float]:
    """Plane facing the first camera head-on at ``depth`` metres along its optical axis."""
    C = -R[0].T @ t[0]
    z = R[0].T @ np.array([0.0, 0.0, 1.0])
    n = -z
    return n, float(n @ (C + depth * z))


def estimate_wall_plane(rec: EcdRecording, frames: Any = None, det: Detections | None = None, *,
                        min_baseline: float = 0.05, max_pairs: int = 400,
                        depths: Sequence[float] = tuple(np.linspace(0.5, 1.2, 36)),
                        thresholds: Sequence[float] = (3.0, 2.0, 1.5, 1.5),
                        offset: float = FRAME_POSE_OFFSET, smooth: float | None = None,
                        camera_offset: bool = False, return_info: bool = False,
                        progress: bool = False) -> Any:
    """Estimate the wall plane ``n_w . X_w = d_w`` in the world (motion-capture) frame.

    Segments detected in slow frames (``frames``, default :func:`slow_frames`) are transferred
    between every pair of frames at least ``min_baseline`` metres apart through the plane (lift
    onto the plane from one frame, project into the other at the ground-truth poses) and matched to
    the other frame's segments. A sweep over ``depths`` along the first frame's optical axis picks
    the plane with the most matches; then a robust (Huber, 1 px) least-squares fit of the three
    plane parameters minimises the transferred endpoints' distances to their matched lines, with
    matches recomputed at each of ``thresholds`` (px).

    Parameters
    ----------
    rec : EcdRecording
        From :func:`eventgeom.io.load_ecd` (needs ``camera``, ``trajectory``, ``image_times``,
        ``image_paths``).
    frames : array-like of int, optional
        Frame indices to use; default the slow frames.
    det : Detections, optional
        Precomputed detections of those frames (detected here otherwise).
    offset, smooth : float
        Frame-to-pose time offset and ground-truth smoothing, see :func:`frame_poses`.
    camera_offset : bool
        Also fit a constant offset ``delta`` (camera frame) of the optical centre from the
        motion-capture pose (``t -> t - delta``; 3 more parameters, returned in ``info``; a few
        cm on ``shapes_rotation``, ``notes/wallmap.md``); the plane returned is then the plane for
        the corrected cameras.

    Returns
    -------
    n_w : ndarray, shape (3,)
        Unit normal, pointing from the wall towards the camera side.
    d_w : float
        Offset (metres): the plane is ``n_w . X_w = d_w``.
    info : dict
        Only with ``return_info=True``: ``rms_px``, ``median_abs_px``, ``n_residuals``, ``n_pairs``,
        ``frames``, ``depth_scores``, ``camera_offset`` (zeros unless fitted).

    Raises
    ------
    DegenerateError
        If fewer than two frames are ``min_baseline`` apart or too few segments match.
    """
    from scipy.optimize import least_squares

    if det is None:
        if frames is None:
            frames = slow_frames(rec, offset=offset)
        det = detect_segments(rec, frames, progress=progress)
    elif frames is None:
        frames = det.frames
    frames = np.unique(np.asarray(frames, dtype=np.int64))
    if frames.size < 2:
        raise DegenerateError(f"frames: need at least two frames, found {frames.size}")
    K = rec.camera.K
    R, t = frame_poses(rec, frames, offset, smooth)
    C = -np.einsum("fji,fj->fi", R, t)
    segs = [det.uv[det.frame == f] for f in frames]
    pairs = _pair_list(C, min_baseline, max_pairs)
    if pairs.shape[0] == 0:
        raise DegenerateError(f"no pair of frames is at least min_baseline={min_baseline} m apart "
                              f"(largest baseline {np.max(np.linalg.norm(C[:, None] - C[None], axis=2)):.3f} m)")
    # sweep the depth along the first camera's optical axis
    scores = []
    for depth in depths:
        n0, d0 = _initial_plane(R, t, depth)
        m = _match_pairs(K, R, t, segs, pairs, n0, d0, thresholds[0])
        scores.append(sum(len(x[2]) for x in m))
    n, d = _initial_plane(R, t, float(depths[int(np.argmax(scores))]))
    e1, e2 = plane_basis(n)

    npar = 6 if camera_offset else 3

    def unpack(x: Array) -> tuple[Array, float, Array]:
        nn = n + x[0] * e1 + x[1] * e2
        nn = nn / np.linalg.norm(nn)
        return nn, d + x[2], (t - x[3:6]) if camera_offset else t

    def resid(x: Array, mm: list) -> Array:
        nn, dd, tt = unpack(x)
        return _plane_residuals(K, R, tt, segs, mm, nn, dd)

    x = np.zeros(npar)
    matches: list = []
    for th in thresholds:
        nn, dd, tt = unpack(x)
        matches = _match_pairs(K, R, tt, segs, pairs, nn, dd, th)
        if sum(len(m[2]) for m in matches) < 10:
            raise DegenerateError("too few segments match across frames to fit the wall plane")
        sol = least_squares(resid, x, args=(matches,), loss="huber", f_scale=1.0, x_scale=0.01)
        x = sol.x
    n_w, d_w, tt = unpack(x)
    delta = x[3:6].copy() if camera_offset else np.zeros(3)
    if n_w @ C[0] - d_w < 0:  # normal towards the camera side
        n_w, d_w = -n_w, -d_w
    if not return_info:
        return n_w, float(d_w)
    r = _plane_residuals(K, R, tt, segs, matches, n_w, d_w)
    info = {"rms_px": float(np.sqrt(np.mean(r ** 2))), "median_abs_px": float(np.median(np.abs(r))),
            "n_residuals": int(r.size), "n_pairs": len(matches), "frames": frames,
            "depth_scores": np.asarray(scores), "camera_offset": delta}
    return n_w, float(d_w), info
