"""Compiled scoring of candidate poses and velocities over every event (numba, on first use).

Arguments are the raw arrays of the data model (:mod:`eventgeom.solvers._kernels`): ``D, Mo``
(L, 3) line directions and moments, ``sl`` (S,) slice -> line, ``es`` (E,) event -> slice (events
grouped by slice or not), ``h`` (E, 3) bearings ``(x, y, 1)``. Residuals are squared
event-to-projected-line distances in pixels (``f2``: focal length squared), truncated at ``thr2``
(MSAC); an event whose point on the line lies behind the camera counts as an outlier; a slice is an
inlier when more than ``half`` of its events are, and an outlier slice scores ``thr2`` per event.
The pose search, its local optimisation and the verdict's sums: :mod:`._search_kernels`.
"""

from __future__ import annotations

import numpy as np

from ..solvers._kernels import jit

__all__ = ["score_poses", "event_residuals", "score_velocities", "velocity_event_residuals"]


@jit
def _slice_lines(R, t, D, Mo, sl, fl, c):  # pragma: no cover - compiled
    """Per slice the image line scaled to pixel distances, ``fl = l / |l_xy|`` (times ``sqrt(f2)`` by
    the caller), and ``c = a x l`` (``h . c > 0``: the event's point is in front), with
    ``a = R d``, ``l = R m + t x a``. A slice whose line has no finite image gets NaN rows."""
    for s in range(sl.shape[0]):
        d, m = D[sl[s]], Mo[sl[s]]
        a0 = R[0, 0] * d[0] + R[0, 1] * d[1] + R[0, 2] * d[2]
        a1 = R[1, 0] * d[0] + R[1, 1] * d[1] + R[1, 2] * d[2]
        a2 = R[2, 0] * d[0] + R[2, 1] * d[1] + R[2, 2] * d[2]
        l0 = R[0, 0] * m[0] + R[0, 1] * m[1] + R[0, 2] * m[2] + t[1] * a2 - t[2] * a1
        l1 = R[1, 0] * m[0] + R[1, 1] * m[1] + R[1, 2] * m[2] + t[2] * a0 - t[0] * a2
        l2 = R[2, 0] * m[0] + R[2, 1] * m[1] + R[2, 2] * m[2] + t[0] * a1 - t[1] * a0
        _store(a0, a1, a2, l0, l1, l2, fl[s], c[s])


@jit
def _store(a0, a1, a2, l0, l1, l2, fl, c):  # pragma: no cover - compiled
    nrm = np.sqrt(l0 * l0 + l1 * l1)
    inv = 1.0 / nrm if nrm > 0.0 else np.nan
    fl[0], fl[1], fl[2] = l0 * inv, l1 * inv, l2 * inv
    c[0] = a1 * l2 - a2 * l1
    c[1] = a2 * l0 - a0 * l2
    c[2] = a0 * l1 - a1 * l0


@jit
def _event_pass(fl, c, es, h, f2, r2, ok):  # pragma: no cover - compiled
    """Squared pixel distance (E,) and in-front flag (E,) of every event from the slice rows."""
    for e in range(es.shape[0]):
        s = es[e]
        num = h[e, 0] * fl[s, 0] + h[e, 1] * fl[s, 1] + h[e, 2] * fl[s, 2]
        q = f2 * num * num
        r2[e] = q if np.isfinite(q) else np.inf
        ok[e] = h[e, 0] * c[s, 0] + h[e, 1] * c[s, 1] + h[e, 2] * c[s, 2] > 0.0


@jit
def _slice_score(r2, ok, es, S, thr2, half, score_s, inl_s, cnt):  # pragma: no cover - compiled
    """MSAC score and inlier-slice count from per-event ``r2`` and in-front flags ``ok``."""
    for s in range(S):
        score_s[s] = 0.0
        inl_s[s] = 0.0
        cnt[s] = 0.0
    for e in range(es.shape[0]):
        s = es[e]
        cnt[s] += 1.0
        if ok[e] and r2[e] < thr2:
            score_s[s] += r2[e]
            inl_s[s] += 1.0
        else:
            score_s[s] += thr2
    total = 0.0
    n_in = 0
    for s in range(S):
        if cnt[s] > 0.0 and inl_s[s] > half * cnt[s]:
            total += score_s[s]
            n_in += 1
        else:
            total += thr2 * cnt[s]
    return total, n_in


@jit
def score_poses(D, Mo, sl, es, h, Rs, ts, thr2, f2, half):  # pragma: no cover - compiled
    """MSAC score (K,) and inlier-slice count (K,) of candidate poses ``Rs`` (K, 3, 3), ``ts`` (K, 3).

    Non-finite candidates score ``inf`` with 0 inliers."""
    K, S, E = Rs.shape[0], sl.shape[0], es.shape[0]
    scores = np.empty(K)
    n_in = np.zeros(K, np.int64)
    fl = np.empty((S, 3))
    c = np.empty((S, 3))
    r2 = np.empty(E)
    ok = np.empty(E, np.bool_)
    score_s = np.empty(S)
    inl_s = np.empty(S)
    cnt = np.empty(S)
    for k in range(K):
        if not (np.all(np.isfinite(Rs[k])) and np.all(np.isfinite(ts[k]))):
            scores[k] = np.inf
            continue
        _slice_lines(Rs[k], ts[k], D, Mo, sl, fl, c)
        _event_pass(fl, c, es, h, f2, r2, ok)
        scores[k], n_in[k] = _slice_score(r2, ok, es, S, thr2, half, score_s, inl_s, cnt)
    return scores, n_in


@jit
def event_residuals(D, Mo, sl, es, h, R, t, f2):  # pragma: no cover - compiled
    """Squared pixel distances (E,) and in-front flags (E,) of every event under one pose."""
    S, E = sl.shape[0], es.shape[0]
    fl = np.empty((S, 3))
    c = np.empty((S, 3))
    r2 = np.empty(E)
    ok = np.empty(E, np.bool_)
    _slice_lines(R, t, D, Mo, sl, fl, c)
    _event_pass(fl, c, es, h, f2, r2, ok)
    return r2, ok


@jit
def _velocity_r2(A0, M0, es, h, tau, w, v, f2, r2, ok):  # pragma: no cover - compiled
    """Per-event squared pixel distance at the event's own time under ``(omega, v)``.

    ``A0 = R0 d``, ``M0 = R0 m + t0 x R0 d`` per slice (S, 3); the line at ``tau`` is
    ``l = Q M0 + tau v x (Q A0)``, ``Q = exp([omega]x tau)`` (Rodrigues)."""
    a = np.empty(3)
    l = np.empty(3)
    for e in range(es.shape[0]):
        s = es[e]
        th = tau[e]
        p0, p1, p2 = w[0] * th, w[1] * th, w[2] * th
        ang = np.sqrt(p0 * p0 + p1 * p1 + p2 * p2)
        if ang < 1e-8:
            c1, c2 = 1.0 - ang * ang / 6.0, 0.5 - ang * ang / 24.0
        else:
            c1, c2 = np.sin(ang) / ang, (1.0 - np.cos(ang)) / (ang * ang)
        for which in range(2):
            x = A0[s] if which == 0 else M0[s]
            cx0 = p1 * x[2] - p2 * x[1]
            cx1 = p2 * x[0] - p0 * x[2]
            cx2 = p0 * x[1] - p1 * x[0]
            cc0 = p1 * cx2 - p2 * cx1
            cc1 = p2 * cx0 - p0 * cx2
            cc2 = p0 * cx1 - p1 * cx0
            y = a if which == 0 else l
            y[0] = x[0] + c1 * cx0 + c2 * cc0
            y[1] = x[1] + c1 * cx1 + c2 * cc1
            y[2] = x[2] + c1 * cx2 + c2 * cc2
        u0, u1, u2 = v[0] * th, v[1] * th, v[2] * th
        l[0] += u1 * a[2] - u2 * a[1]
        l[1] += u2 * a[0] - u0 * a[2]
        l[2] += u0 * a[1] - u1 * a[0]
        nrm2 = l[0] * l[0] + l[1] * l[1]
        num = h[e, 0] * l[0] + h[e, 1] * l[1] + h[e, 2] * l[2]
        q = f2 * num * num / nrm2 if nrm2 > 0.0 else np.inf
        r2[e] = q if np.isfinite(q) else np.inf
        x0 = h[e, 1] * a[2] - h[e, 2] * a[1]
        x1 = h[e, 2] * a[0] - h[e, 0] * a[2]
        x2 = h[e, 0] * a[1] - h[e, 1] * a[0]
        ok[e] = l[0] * x0 + l[1] * x1 + l[2] * x2 > 0.0


@jit
def score_velocities(A0, M0, es, h, tau, ws, vs, thr2, f2, half):  # pragma: no cover - compiled
    """MSAC score (K,) and inlier-slice count (K,) of candidate velocities ``ws, vs`` (K, 3)."""
    K, S, E = ws.shape[0], A0.shape[0], es.shape[0]
    scores = np.empty(K)
    n_in = np.zeros(K, np.int64)
    r2 = np.empty(E)
    ok = np.empty(E, np.bool_)
    score_s = np.empty(S)
    inl_s = np.empty(S)
    cnt = np.empty(S)
    for k in range(K):
        if not (np.all(np.isfinite(ws[k])) and np.all(np.isfinite(vs[k]))):
            scores[k] = np.inf
            continue
        _velocity_r2(A0, M0, es, h, tau, ws[k], vs[k], f2, r2, ok)
        scores[k], n_in[k] = _slice_score(r2, ok, es, S, thr2, half, score_s, inl_s, cnt)
    return scores, n_in


@jit
def velocity_event_residuals(A0, M0, es, h, tau, w, v, f2):  # pragma: no cover - compiled
    """Squared pixel distances (E,) and in-front flags (E,) of every event under one velocity."""
    E = es.shape[0]
    r2 = np.empty(E)
    ok = np.empty(E, np.bool_)
    _velocity_r2(A0, M0, es, h, tau, w, v, f2, r2, ok)
    return r2, ok
