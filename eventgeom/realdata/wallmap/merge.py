"""Merge the lifted detections of one edge across frames and refine each edge's line.

Detections with the same signed direction, on the same line within ``max_offset`` and overlapping
are one edge (connected components); each kept edge is refined in the plane against all its
detections (:func:`merge_detections`). :func:`duplicate_pairs` finds copies of one edge in a map.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._checks import as_array
from ...camera import PinholeCamera
from ...errors import DegenerateError
from ...io import EcdRecording
from ._geom import Array, in_plane_basis, inside, lift, line_pixel_residuals, lines_from_params, project_points
from .detect import FRAME_POSE_OFFSET, Detections, frame_poses
from .mapfile import WallMap

__all__ = ["merge_detections", "duplicate_pairs"]


def _cluster(X2: Array, max_angle_deg: float, max_offset: float, max_gap: float) -> NDArray[np.int64]:
    """Connected components of lifted 2D segments ``X2`` (M, 2, 2) that are the same edge."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    M = X2.shape[0]
    D = X2[:, 1] - X2[:, 0]
    L = np.linalg.norm(D, axis=1)
    u = D / L[:, None]
    nrm = np.stack([-u[:, 1], u[:, 0]], axis=1)
    rows, cols = [], []
    cos_max = np.cos(np.radians(max_angle_deg))
    chunk = 512
    for a0 in range(0, M, chunk):
        a = slice(a0, min(M, a0 + chunk))
        cos = u[a] @ u.T
        # perpendicular offsets of b's endpoints from a's line, and of a's from b's
        off_ab = np.abs(np.einsum("ak,abjk->abj", nrm[a], X2[None, :, :, :] - X2[a, None, None, 0]))
        off_ba = np.abs(np.einsum("bk,abjk->abj", nrm, X2[a, None, :, :] - X2[None, :, None, 0]))
        off = np.maximum(off_ab.max(axis=2), off_ba.max(axis=2))
        # gap along a's direction between the intervals
        sa = np.einsum("ak,ajk->aj", u[a], X2[a])  # (A, 2)
        sb = np.einsum("ak,bjk->abj", u[a], X2)  # (A, B, 2)
        gap = np.maximum(sb.min(axis=2) - sa.max(axis=1)[:, None], sa.min(axis=1)[:, None] - sb.max(axis=2))
        ok = (cos > cos_max) & (off < max_offset) & (gap < max_gap)
        r, c = np.nonzero(ok)
        rows.append(r + a0)
        cols.append(c)
    r = np.concatenate(rows)
    c = np.concatenate(cols)
    G = coo_matrix((np.ones(r.size), (r, c)), shape=(M, M))
    _, lab = connected_components(G, directed=False)
    return lab.astype(np.int64)


def merge_detections(rec: EcdRecording, det: Detections, plane_n: Any, plane_d: float, *, min_frames: int = 3,
                     min_ratio: float = 0.3, max_angle_deg: float = 3.0, max_offset: float = 0.004,
                     max_gap: float = 0.01, min_length: float = 0.015, refine: bool = True,
                     refine_plane: bool = False, end_quantile: float = 0.5,
                     offset: float = FRAME_POSE_OFFSET,
                     smooth: float | None = None) -> tuple[WallMap, NDArray[np.int64]]:
    """Lift detections onto the plane, merge repeated detections of one edge, keep consistent edges.

    Two detections are the same edge when their lifted world segments have the same signed direction
    within ``max_angle_deg``, each one's endpoints lie within ``max_offset`` metres of the other's
    line, and they overlap or leave a gap below ``max_gap`` metres; edges are the connected
    components of that relation. An edge is kept when detected in at least ``min_frames`` frames and
    in at least ``min_ratio`` of the frames in which it projects inside the image.

    With ``refine``, each edge's in-plane line (2 parameters; with ``refine_plane`` also the plane's
    3) is the robust least-squares fit (Huber, 0.5 px) of the pixel distances of all its detections'
    endpoints to its projection, at each frame's ground-truth pose. Its extent along the line: for
    each end, the ``end_quantile`` (median) over frames of that frame's extreme detected endpoint,
    over the frames in which that end projects inside the image.

    Returns
    -------
    wmap : WallMap
        ``support`` unknown (-1); see :func:`label_support`.
    label : ndarray, shape (M,)
        Edge index of each detection, -1 for dropped ones.
    """
    from scipy.optimize import least_squares
    from scipy.sparse import lil_matrix

    n = as_array(plane_n, "plane_n", (3,))
    n = n / np.linalg.norm(n)
    d = float(plane_d)
    if len(det) == 0:
        raise DegenerateError("det: no detections to merge")
    K = rec.camera.K
    cam: PinholeCamera = rec.camera
    R, t = frame_poses(rec, det.frame, offset, smooth)
    X = lift(K, R, t, det.uv, n, d)  # (M, 2, 3)
    o, e1, e2 = in_plane_basis(n, d)
    X2 = np.stack([(X - o) @ e1, (X - o) @ e2], axis=-1)
    lab = _cluster(X2, max_angle_deg, max_offset, max_gap)
    ncl = int(lab.max()) + 1
    # initial in-plane line of each cluster: length-weighted mean direction, mean offset
    w = np.linalg.norm(X2[:, 1] - X2[:, 0], axis=1)
    u = (X2[:, 1] - X2[:, 0]) / w[:, None]
    U = np.zeros((ncl, 2))
    np.add.at(U, lab, u * w[:, None])
    U /= np.linalg.norm(U, axis=1, keepdims=True)
    nr = np.stack([U[:, 1], -U[:, 0]], axis=1)  # normal (cos th, sin th) with direction (-sin, cos)
    theta = np.arctan2(nr[:, 1], nr[:, 0])
    mid = 0.5 * (X2[:, 0] + X2[:, 1])
    W = np.bincount(lab, weights=w, minlength=ncl)
    cen = np.stack([np.bincount(lab, weights=mid[:, k] * w, minlength=ncl) for k in range(2)], 1) / W[:, None]
    rho = np.zeros(ncl)
    # frames per cluster
    pair = np.unique(np.stack([lab, det.frame], 1), axis=0)
    nfr = np.bincount(pair[:, 0], minlength=ncl)
    keep = nfr >= min_frames
    if not np.any(keep):
        raise DegenerateError(f"no edge is detected in at least min_frames={min_frames} frames")
    # refine lines (and optionally the plane) on the kept clusters
    kid = np.flatnonzero(keep)
    remap = np.full(ncl, -1)
    remap[kid] = np.arange(kid.size)
    sel = remap[lab] >= 0
    li = remap[lab[sel]]
    uv_sel, R_sel, t_sel = det.uv[sel], R[sel], t[sel]
    th, rh, c2 = theta[kid], rho[kid], cen[kid]
    nk = kid.size
    if refine:
        def unpack(x: Array) -> tuple[Array, float, Array, Array]:
            if refine_plane:
                nn = n + x[0] * e1 + x[1] * e2
                nn = nn / np.linalg.norm(nn)
                return nn, d + x[2], x[3:3 + nk], x[3 + nk:]
            return n, d, x[:nk], x[nk:]

        def fun(x: Array) -> Array:
            nn, dd, a, b = unpack(x)
            P, D = lines_from_params(nn, dd, a, b, c2)
            return line_pixel_residuals(K, R_sel, t_sel, P[li], D[li], uv_sel).ravel()

        npl = 3 if refine_plane else 0
        sp = lil_matrix((2 * li.size, npl + 2 * nk), dtype=int)
        rows = np.arange(2 * li.size)
        sp[rows, npl + np.repeat(li, 2)] = 1
        sp[rows, npl + nk + np.repeat(li, 2)] = 1
        if refine_plane:
            sp[:, :3] = 1
        x0 = np.concatenate([np.zeros(npl), th, rh])
        sol = least_squares(fun, x0, jac_sparsity=sp, loss="huber", f_scale=0.5, x_scale=1e-3, method="trf",
                            max_nfev=50)
        n, d, th, rh = unpack(sol.x)
        if n @ (-R[0].T @ t[0]) - d < 0:
            raise DegenerateError("refined plane flipped to the other side of the camera")
    P, D = lines_from_params(n, d, th, rh, c2)
    # extents: per frame, extreme detected endpoints along the line, then a quantile over frames
    Xs = lift(K, R_sel, t_sel, uv_sel, n, d)
    s = np.einsum("mjk,mk->mj", Xs - P[li][:, None, :], D[li])  # (Ms, 2)
    fr_sel = det.frame[sel]
    key = li * (int(det.frame.max()) + 1) + fr_sel
    ukey, inv = np.unique(key, return_inverse=True)
    smin = np.full(ukey.size, np.inf)
    smax = np.full(ukey.size, -np.inf)
    np.minimum.at(smin, inv, s.min(axis=1))
    np.maximum.at(smax, inv, s.max(axis=1))
    kl = ukey // (int(det.frame.max()) + 1)
    kf = ukey % (int(det.frame.max()) + 1)
    # does each end project inside the image (margin 4 px) in that frame?
    Rf, tf = frame_poses(rec, kf, offset, smooth)
    ends = np.stack([P[kl] + smin[:, None] * D[kl], P[kl] + smax[:, None] * D[kl]], axis=1)
    pe = project_points(K, Rf, tf, ends)
    ends_in = inside(cam, pe, 4.0)
    lo = np.full(nk, np.nan)
    hi = np.full(nk, np.nan)
    for k in range(nk):  # loop over edges (not events): a few hundred
        m = kl == k
        a = smin[m][ends_in[m, 0]]
        b = smax[m][ends_in[m, 1]]
        lo[k] = np.quantile(a, 1 - end_quantile) if a.size else np.min(smin[m])
        hi[k] = np.quantile(b, end_quantile) if b.size else np.max(smax[m])
    seg = np.stack([P + lo[:, None] * D, P + hi[:, None] * D], axis=1)
    ok = (hi - lo) >= min_length
    # consistency: detected in >= min_ratio of the frames where it is fully visible
    frames = det.frames
    Rv, tv = frame_poses(rec, frames, offset, smooth)
    pv = project_points(K, Rv, tv, np.broadcast_to(seg[None], (frames.size,) + seg.shape))
    vis = inside(cam, pv, 0.0).all(axis=2)  # (F, K)
    seen = np.zeros((frames.size, nk), bool)
    seen[np.searchsorted(frames, fr_sel), li] = True
    ratio = seen.sum(0) / np.maximum(vis.sum(0) + (seen & ~vis).sum(0), 1)
    nfk = seen.sum(0)
    ok &= (ratio >= min_ratio) & (nfk >= min_frames)
    out = WallMap(seg[ok], n, d, nfk[ok])
    final = np.full(nk, -1)
    final[ok] = np.arange(int(ok.sum()))
    label = np.full(len(det), -1, dtype=np.int64)
    label[np.flatnonzero(sel)] = final[li]
    return out, label


def duplicate_pairs(wmap: WallMap, max_angle_deg: float = 8.0, max_offset: float = 0.010,
                    min_overlap: float = -0.002) -> NDArray[np.int64]:
    """Pairs of map segments that look like two copies of one edge.

    A pair ``(i, j)``, ``i < j``, qualifies when the segments have the same signed direction (LSD
    keeps the dark side on a fixed hand, so the two borders of a strip do not qualify) within
    ``max_angle_deg``, both endpoints of ``j`` lie within ``max_offset`` metres of ``i``'s line, and
    their extents along ``i`` overlap by more than ``min_overlap`` metres (a small gap counts).
    A map with one segment per edge has none; copies would lower the event distances artificially
    (each event picks the nearer copy).

    Returns
    -------
    ndarray, shape (P, 2)
        Index pairs.
    """
    o, e1, e2 = in_plane_basis(wmap.plane_n, wmap.plane_d)
    S = np.stack([(wmap.segments - o) @ e1, (wmap.segments - o) @ e2], axis=-1)  # (K, 2, 2)
    u = S[:, 1] - S[:, 0]
    u = u / np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)
    nrm = np.stack([-u[:, 1], u[:, 0]], axis=1)
    cos = u @ u.T
    off = np.abs(np.einsum("ik,ijek->ije", nrm, S[None] - S[:, None, None, 0])).max(axis=2)  # (K, K)
    si = np.einsum("ik,iek->ie", u, S)  # (K, 2)
    sj = np.einsum("ik,jek->ije", u, S)  # (K, K, 2)
    ovl = np.minimum(si.max(1)[:, None], sj.max(2)) - np.maximum(si.min(1)[:, None], sj.min(2))
    ok = (cos > np.cos(np.radians(max_angle_deg))) & (off < max_offset) & (ovl > min_overlap)
    ok = ok | ok.T  # symmetric: either one's endpoints within max_offset of the other's line
    i, j = np.nonzero(np.triu(ok, 1))
    return np.stack([i, j], axis=1).astype(np.int64)
