"""Compiled inner loops of the front-end: knot projections, event checks, a per-time-interval grid
of projected segments, the event-to-segment assignment (nearest segment within its gate, likelihood
test), the grouping of assigned events into slices and the robust plane fits.

Segments are given by their undistorted pixel endpoints ``A, B`` (K, L, 2) at ``K`` uniform time
knots; between knots endpoints are interpolated linearly. Cells of the grid list, per interval,
the segments that may lie within their gate of a point in the cell.
"""

from __future__ import annotations

import numpy as np

from ..solvers._kernels import eigh3, jit

STATUS_ASSIGNED, STATUS_CLUTTER, STATUS_AMBIGUOUS = 0, 1, 2
IRLS_SAMPLE = 256  #: the robust (IRLS) iterations of a slice fit run on a regular sample of at most this many events


@jit
def _point_segment(px, py, ax, ay, bx, by):  # pragma: no cover - compiled
    dx, dy = bx - ax, by - ay
    wx, wy = px - ax, py - ay
    ll = dx * dx + dy * dy
    s = (wx * dx + wy * dy) / ll if ll > 0.0 else 0.0
    if s < 0.0:
        s = 0.0
    elif s > 1.0:
        s = 1.0
    ex, ey = wx - s * dx, wy - s * dy
    return np.sqrt(ex * ex + ey * ey)


@jit
def project_knots(R, tv, om, v, tau, P, Q, Kc, near, A, B, valid):  # pragma: no cover - compiled
    """Ideal-pinhole pixels ``A, B`` (K, L, 2) of the endpoints ``P, Q`` (L, 3) at ``tau`` (K,) s from
    the reference time, pose ``exp([om tau]x) R``, ``exp([om tau]x) tv + v tau``; endpoints behind
    ``near`` moved along their segment to depth ``near``; ``valid`` (K, L) false (``A = B = 0``) when
    the segment is wholly behind. ``Kc`` = ``(fx, s, cx, fy, cy)``. In place."""
    fx, sk, cx, fy, cy = Kc[0], Kc[1], Kc[2], Kc[3], Kc[4]
    Rk = np.empty((3, 3))
    tk = np.empty(3)
    for k in range(tau.shape[0]):
        w0, w1, w2 = om[0] * tau[k], om[1] * tau[k], om[2] * tau[k]
        th2 = w0 * w0 + w1 * w1 + w2 * w2
        if th2 < 1e-8:
            a = 1.0 - th2 / 6.0 + th2 * th2 / 120.0
            b = 0.5 - th2 / 24.0 + th2 * th2 / 720.0
        else:
            th = np.sqrt(th2)
            a = np.sin(th) / th
            b = (1.0 - np.cos(th)) / th2
        # exp = I + a W + b W^2, W = [w]x
        E00, E11, E22 = 1.0 - b * (w1 * w1 + w2 * w2), 1.0 - b * (w0 * w0 + w2 * w2), 1.0 - b * (w0 * w0 + w1 * w1)
        E01, E10 = -a * w2 + b * w0 * w1, a * w2 + b * w0 * w1
        E02, E20 = a * w1 + b * w0 * w2, -a * w1 + b * w0 * w2
        E12, E21 = -a * w0 + b * w1 * w2, a * w0 + b * w1 * w2
        for j in range(3):
            Rk[0, j] = E00 * R[0, j] + E01 * R[1, j] + E02 * R[2, j]
            Rk[1, j] = E10 * R[0, j] + E11 * R[1, j] + E12 * R[2, j]
            Rk[2, j] = E20 * R[0, j] + E21 * R[1, j] + E22 * R[2, j]
        tk[0] = E00 * tv[0] + E01 * tv[1] + E02 * tv[2] + v[0] * tau[k]
        tk[1] = E10 * tv[0] + E11 * tv[1] + E12 * tv[2] + v[1] * tau[k]
        tk[2] = E20 * tv[0] + E21 * tv[1] + E22 * tv[2] + v[2] * tau[k]
        for l in range(P.shape[0]):
            px = Rk[0, 0] * P[l, 0] + Rk[0, 1] * P[l, 1] + Rk[0, 2] * P[l, 2] + tk[0]
            py = Rk[1, 0] * P[l, 0] + Rk[1, 1] * P[l, 1] + Rk[1, 2] * P[l, 2] + tk[1]
            pz = Rk[2, 0] * P[l, 0] + Rk[2, 1] * P[l, 1] + Rk[2, 2] * P[l, 2] + tk[2]
            qx = Rk[0, 0] * Q[l, 0] + Rk[0, 1] * Q[l, 1] + Rk[0, 2] * Q[l, 2] + tk[0]
            qy = Rk[1, 0] * Q[l, 0] + Rk[1, 1] * Q[l, 1] + Rk[1, 2] * Q[l, 2] + tk[1]
            qz = Rk[2, 0] * Q[l, 0] + Rk[2, 1] * Q[l, 1] + Rk[2, 2] * Q[l, 2] + tk[2]
            ok = pz >= near or qz >= near
            if ok and (pz < near or qz < near):
                f = (near - pz) / (qz - pz)
                cxx, cyy, czz = px + f * (qx - px), py + f * (qy - py), pz + f * (qz - pz)
                if pz < near:
                    px, py, pz = cxx, cyy, czz
                else:
                    qx, qy, qz = cxx, cyy, czz
            if ok and pz > 0.0 and qz > 0.0:
                ax, ay, bx, by = px / pz, py / pz, qx / qz, qy / qz
                A[k, l, 0], A[k, l, 1] = fx * ax + sk * ay + cx, fy * ay + cy
                B[k, l, 0], B[k, l, 1] = fx * bx + sk * by + cx, fy * by + cy
                ok = np.isfinite(A[k, l, 0]) and np.isfinite(A[k, l, 1]) and np.isfinite(B[k, l, 0]) and \
                    np.isfinite(B[k, l, 1])
            else:
                ok = False
            if not ok:
                A[k, l, 0], A[k, l, 1], B[k, l, 0], B[k, l, 1] = 0.0, 0.0, 0.0, 0.0
            valid[k, l] = ok


@jit
def choose_knots(R, tv, om, v, ta, tb, t0, P, Q, Kc, near, tol, half_cell, width, height, margin,
                 kmax):  # pragma: no cover - compiled
    """Knots over ``[ta, tb]``: ``K`` raised (from 2) until the linear interpolation of the endpoints is
    within ``tol`` px of their projection at the midpoints and no endpoint moves more than
    ``half_cell`` px per interval (intervals where the segment is in view at both knots), at most
    ``kmax``. Returns ``(K, A, B, valid, vis)`` at the ``K`` knots (:func:`project_knots`; ``vis``:
    valid and the endpoints' box within ``margin`` px of the image)."""
    L = P.shape[0]
    nmax = 2 * kmax - 1
    Af = np.empty((nmax, L, 2))
    Bf = np.empty((nmax, L, 2))
    vf = np.empty((nmax, L), np.bool_)
    vis = np.empty((kmax, L), np.bool_)
    K = 2
    while True:
        nf = 2 * K - 1
        tau = np.empty(nf)
        for i in range(nf):
            tau[i] = (ta - t0) + (tb - ta) * (i / (nf - 1))
        project_knots(R, tv, om, v, tau, P, Q, Kc, near, Af[:nf], Bf[:nf], vf[:nf])
        for k in range(K):
            for l in range(L):
                ax, ay, bx, by = Af[2 * k, l, 0], Af[2 * k, l, 1], Bf[2 * k, l, 0], Bf[2 * k, l, 1]
                vis[k, l] = vf[2 * k, l] and max(ax, bx) >= -margin and min(ax, bx) <= width + margin and \
                    max(ay, by) >= -margin and min(ay, by) <= height + margin
        if K >= kmax:
            break
        err, mot, used = 0.0, 0.0, False
        for k in range(K - 1):
            for l in range(L):
                if not (vis[k, l] and vis[k + 1, l] and vf[2 * k + 1, l]):
                    continue
                used = True
                for c in range(2):
                    err = max(err, abs(Af[2 * k + 1, l, c] - 0.5 * (Af[2 * k, l, c] + Af[2 * k + 2, l, c])),
                              abs(Bf[2 * k + 1, l, c] - 0.5 * (Bf[2 * k, l, c] + Bf[2 * k + 2, l, c])))
                da = (Af[2 * k + 2, l, 0] - Af[2 * k, l, 0]) ** 2 + (Af[2 * k + 2, l, 1] - Af[2 * k, l, 1]) ** 2
                db = (Bf[2 * k + 2, l, 0] - Bf[2 * k, l, 0]) ** 2 + (Bf[2 * k + 2, l, 1] - Bf[2 * k, l, 1]) ** 2
                mot = max(mot, np.sqrt(max(da, db)))
        if not used:
            break
        need = max(int(np.ceil((K - 1) * np.sqrt(err / tol) * 1.05)), int(np.ceil((K - 1) * mot / half_cell))) + 1
        if err <= tol and need <= K:
            break
        K = min(max(need, K + 1), kmax)
    nf = 2 * K - 1
    return K, Af[:nf:2].copy(), Bf[:nf:2].copy(), vf[:nf:2].copy(), vis[:K].copy()


@jit
def check_pass(t, x, y, width, height):  # pragma: no cover - compiled
    """One pass over the events: ``(non-finite times, decreasing steps, first decrease (index of the
    later event, -1 if none), x off the sensor, y off the sensor)``."""
    nf, nd, first, bx, by = 0, 0, -1, 0, 0
    prev = -np.inf
    for e in range(t.shape[0]):
        te = t[e]
        if not np.isfinite(te):
            nf += 1
        elif te < prev:
            nd += 1
            if first < 0:
                first = e
        if np.isfinite(te):
            prev = te
        if x[e] < 0 or x[e] >= width:
            bx += 1
        if y[e] < 0 or y[e] >= height:
            by += 1
    return nf, nd, first, bx, by


@jit
def build_grid(A, B, valid, gate, x0, y0, cell, nx, ny):  # pragma: no cover - compiled
    """CSR lists ``(start ((K-1) * nx * ny + 1,), items)`` of the segments near each cell of each interval."""
    K, L = A.shape[0], A.shape[1]
    nc = nx * ny
    counts = np.zeros((K - 1, nc), np.int64)
    half = 0.7072 * cell
    start = np.zeros((K - 1) * nc + 1, np.int64)
    items = np.empty(0, np.int32)
    for p in range(2):
        fill = np.zeros((K - 1) * nc, np.int64)
        for k in range(K - 1):
            for l in range(L):
                if not (valid[k, l] and valid[k + 1, l]):
                    continue
                a0x, a0y, b0x, b0y = A[k, l, 0], A[k, l, 1], B[k, l, 0], B[k, l, 1]
                a1x, a1y, b1x, b1y = A[k + 1, l, 0], A[k + 1, l, 1], B[k + 1, l, 0], B[k + 1, l, 1]
                mot = max(np.hypot(a1x - a0x, a1y - a0y), np.hypot(b1x - b0x, b1y - b0y))
                g = gate[k, l] + 0.5 * mot
                reach = g + half
                lox = min(min(a0x, b0x), min(a1x, b1x)) - g
                hix = max(max(a0x, b0x), max(a1x, b1x)) + g
                loy = min(min(a0y, b0y), min(a1y, b1y)) - g
                hiy = max(max(a0y, b0y), max(a1y, b1y)) + g
                if hix < x0 or hiy < y0 or lox > x0 + nx * cell or loy > y0 + ny * cell:
                    continue
                i0 = max(int(np.floor((max(lox, x0 - cell) - x0) / cell)), 0)
                i1 = min(int(np.floor((min(hix, x0 + (nx + 1) * cell) - x0) / cell)), nx - 1)
                j0 = max(int(np.floor((max(loy, y0 - cell) - y0) / cell)), 0)
                j1 = min(int(np.floor((min(hiy, y0 + (ny + 1) * cell) - y0) / cell)), ny - 1)
                for j in range(j0, j1 + 1):
                    cy = y0 + (j + 0.5) * cell
                    for i in range(i0, i1 + 1):
                        cx = x0 + (i + 0.5) * cell
                        if (_point_segment(cx, cy, a0x, a0y, b0x, b0y) > reach
                                and _point_segment(cx, cy, a1x, a1y, b1x, b1y) > reach):
                            continue
                        c = k * nc + j * nx + i
                        if p == 0:
                            counts[k, j * nx + i] += 1
                        else:
                            items[start[c] + fill[c]] = l
                            fill[c] += 1
        if p == 0:
            flat = counts.ravel()
            for c in range(flat.shape[0]):
                start[c + 1] = start[c] + flat[c]
            items = np.empty(start[-1], np.int32)
    return start, items


def interval_table(A, B, gate):
    """Per interval and segment ``(ax, ay, dx, dy, dax, day, ddx, ddy, gate^2)`` (K-1, L, 9): the endpoint
    ``a = A_k + f dA`` and the direction ``d = (B - A)_k + f d(B - A)`` at the fraction ``f`` of the interval."""
    D = B - A
    return np.ascontiguousarray(np.concatenate([A[:-1], D[:-1], A[1:] - A[:-1], D[1:] - D[:-1],
                                                (gate * gate)[..., None]], axis=-1))


@jit
def assign(x, y, p, t, tab_uv, width, ta, inv_dt, seg, start, items, x0, y0, cell, nx, ny,
           lab1, lab2, d1s, d2s, n_seg, on_seg):  # pragma: no cover - compiled
    """The two nearest gated segments of every event (``lab1``, ``lab2``, -1 when none) and their squared
    distances (``inf`` when none), in place; ``n_seg`` / ``on_seg`` (L,) count each segment's events with
    a single candidate and those of them with polarity 1. ``seg``: :func:`interval_table`."""
    K1 = seg.shape[0]
    nc = nx * ny
    inv_cell = 1.0 / cell
    for e in range(t.shape[0]):
        pix = y[e] * width + x[e]
        u, v = tab_uv[pix, 0], tab_uv[pix, 1]
        q = (t[e] - ta) * inv_dt
        k = int(q)
        if k < 0:
            k = 0
        elif k > K1 - 1:
            k = K1 - 1
        f = q - k
        if f < 0.0:
            f = 0.0
        elif f > 1.0:
            f = 1.0
        i = int((u - x0) * inv_cell)
        j = int((v - y0) * inv_cell)
        best, second, d1, d2 = -1, -1, np.inf, np.inf
        if 0 <= i < nx and 0 <= j < ny:
            c = k * nc + j * nx + i
            for r in range(start[c], start[c + 1]):
                l = items[r]
                wx = u - (seg[k, l, 0] + f * seg[k, l, 4])
                wy = v - (seg[k, l, 1] + f * seg[k, l, 5])
                dx = seg[k, l, 2] + f * seg[k, l, 6]
                dy = seg[k, l, 3] + f * seg[k, l, 7]
                ll = dx * dx + dy * dy
                sp = wx * dx + wy * dy
                if sp <= 0.0 or ll <= 0.0:
                    d = wx * wx + wy * wy
                elif sp >= ll:
                    ex, ey = wx - dx, wy - dy
                    d = ex * ex + ey * ey
                else:
                    cr = wx * dy - wy * dx
                    d = cr * cr / ll
                if d > seg[k, l, 8]:
                    continue
                if d < d1:
                    d2, second = d1, best
                    d1, best = d, l
                elif d < d2:
                    d2, second = d, l
        lab1[e], lab2[e], d1s[e], d2s[e] = best, second, d1, d2
        if best >= 0 and second < 0:
            n_seg[best] += 1
            on_seg[best] += p[e]


@jit
def decide(lab1, lab2, d1s, d2s, p, pol, ratio2, inv2s2, log_odds, label, dist, status):  # pragma: no cover - compiled
    """Final label / distance (px) / status of every event: candidates whose segment has the other dominant
    polarity (``pol`` (L,) 0 / 1, -1: none) are dropped; of two remaining candidates the nearer wins when
    its Gaussian log-likelihood ratio ``(d2 - d1) inv2s2`` (squared distances) reaches ``log_odds`` and
    ``d1 <= ratio2 d2``; otherwise the event is ambiguous."""
    for e in range(lab1.shape[0]):
        a, b, da, db = lab1[e], lab2[e], d1s[e], d2s[e]
        if b >= 0 and pol[b] >= 0 and pol[b] != p[e]:
            b, db = -1, np.inf
        if a >= 0 and pol[a] >= 0 and pol[a] != p[e]:
            a, da, b, db = b, db, -1, np.inf
        if a >= 0 and b >= 0:
            if (db - da) * inv2s2 < log_odds or da > ratio2 * db:
                dist[e] = np.sqrt(da)
                label[e] = -1
                status[e] = STATUS_AMBIGUOUS
                continue
        dist[e] = np.sqrt(da)
        if a < 0:
            label[e] = -1
            status[e] = STATUS_CLUTTER
        else:
            label[e] = a
            status[e] = STATUS_ASSIGNED


@jit
def group_events(label, x, y, t, xn, yn, width, t_first, inv_slice, nb, n_keys):  # pragma: no cover - compiled
    """Counting sort of the assigned events (``label >= 0``) by slice key ``label * nb + bin`` (bin of
    ``(t - t_first) * inv_slice``, clipped to ``nb - 1``), time order kept inside a key. Returns
    ``(index (M,), key counts (n_keys,), bearings h (M, 3), times (M,))`` in grouped order."""
    cnt = np.zeros(n_keys, np.int64)
    key = np.empty(label.shape[0], np.int64)
    m = 0
    for e in range(label.shape[0]):
        if label[e] >= 0:
            b = int((t[e] - t_first) * inv_slice) if nb > 1 else 0
            if b > nb - 1:
                b = nb - 1
            k = label[e] * nb + b
            key[e] = k
            cnt[k] += 1
            m += 1
        else:
            key[e] = -1
    pos = np.empty(n_keys, np.int64)
    acc = 0
    for k in range(n_keys):
        pos[k] = acc
        acc += cnt[k]
    idx = np.empty(m, np.int64)
    h = np.empty((m, 3))
    tt = np.empty(m)
    for e in range(label.shape[0]):
        k = key[e]
        if k >= 0:
            j = pos[k]
            pos[k] += 1
            idx[j] = e
            pix = y[e] * width + x[e]
            h[j, 0], h[j, 1], h[j, 2] = xn[pix], yn[pix], 1.0
            tt[j] = t[e]
    return idx, cnt, h, tt


@jit
def _median(r, k, buf):  # pragma: no cover - compiled
    """Median of ``r[:k]`` (as ``np.median``) by quickselect in ``buf`` (no allocation, O(k))."""
    for i in range(k):
        buf[i] = r[i]
    lo, hi, m = 0, k - 1, k // 2
    while lo < hi:
        piv = buf[(lo + hi) // 2]
        i, j = lo, hi
        while i <= j:
            while buf[i] < piv:
                i += 1
            while buf[j] > piv:
                j -= 1
            if i <= j:
                buf[i], buf[j] = buf[j], buf[i]
                i += 1
                j -= 1
        if m <= j:
            hi = j
        elif m >= i:
            lo = i
        else:
            break
    upper = buf[m]
    if k % 2:
        return upper
    lower = buf[0]
    for i in range(1, m):  # the largest of the lower part
        if buf[i] > lower:
            lower = buf[i]
    return 0.5 * (lower + upper) if m > 0 else upper


@jit
def fit_slices(h, t, start, iterations, tukey_c, inlier_k, min_sigma):  # pragma: no cover - compiled
    """Robust event planes of slices whose events are contiguous (``start`` (S+1,)).

    Per slice: Tukey IRLS on the unit bearings (scale ``1.4826 MAD``, floored at ``min_sigma``; on a
    regular sample of at most :data:`IRLS_SAMPLE` events), inliers ``|r| <= inlier_k sigma`` among
    all events, then the total-least-squares normal of the inliers, their
    residual std ``sigma`` (``h . n``, ``k - 2`` dof), the in-plane inverse scatter ``C_s`` of
    ``H = sum h h'``, mean time and the eigenvalues of their 2D scatter. Returns
    ``(n, sigma, C, tmean, l1, l2, n_inliers, inlier)``.
    """
    S = start.shape[0] - 1
    E = h.shape[0]
    n_out = np.zeros((S, 3))
    sig = np.zeros(S)
    C = np.zeros((S, 3, 3))
    tm = np.zeros(S)
    l1 = np.zeros(S)
    l2 = np.zeros(S)
    cnt = np.zeros(S, np.int64)
    inl = np.zeros(E, np.bool_)
    kmax = 0
    for s in range(S):
        kmax = max(kmax, start[s + 1] - start[s])
    kmax = min(kmax, IRLS_SAMPLE)
    hn = np.empty((kmax, 3))
    r = np.empty(kmax)
    buf = np.empty(kmax)
    M = np.empty((3, 3))
    H = np.empty((3, 3))
    for s in range(S):
        a, b = start[s], start[s + 1]
        k = b - a
        if k < 3:
            continue
        # the IRLS runs on a regular sample of at most IRLS_SAMPLE events; inliers and TLS use all
        stride = (k + IRLS_SAMPLE - 1) // IRLS_SAMPLE
        ks = (k + stride - 1) // stride
        m00, m01, m02, m11, m12, m22 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        for e in range(ks):
            q0, q1, q2 = h[a + e * stride, 0], h[a + e * stride, 1], h[a + e * stride, 2]
            nr = 1.0 / np.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
            q0, q1, q2 = q0 * nr, q1 * nr, q2 * nr
            hn[e, 0], hn[e, 1], hn[e, 2] = q0, q1, q2
            m00 += q0 * q0
            m01 += q0 * q1
            m02 += q0 * q2
            m11 += q1 * q1
            m12 += q1 * q2
            m22 += q2 * q2
        sigma = 0.0
        n0, n1, n2 = 0.0, 0.0, 1.0
        for it in range(iterations + 1):
            M[0, 0], M[0, 1], M[0, 2], M[1, 1], M[1, 2], M[2, 2] = m00, m01, m02, m11, m12, m22
            M[1, 0], M[2, 0], M[2, 1] = m01, m02, m12
            _, V = eigh3(M)
            n0, n1, n2 = V[0, 0], V[1, 0], V[2, 0]
            for e in range(ks):
                r[e] = abs(hn[e, 0] * n0 + hn[e, 1] * n1 + hn[e, 2] * n2)
            sigma = max(1.4826 * _median(r, ks, buf), min_sigma)
            if it == iterations:
                break
            m00, m01, m02, m11, m12, m22 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
            ic = 1.0 / (tukey_c * sigma)
            for e in range(ks):
                u = r[e] * ic
                if u < 1.0:
                    w = (1.0 - u * u) ** 2
                    q0, q1, q2 = hn[e, 0], hn[e, 1], hn[e, 2]
                    m00 += w * q0 * q0
                    m01 += w * q0 * q1
                    m02 += w * q0 * q2
                    m11 += w * q1 * q1
                    m12 += w * q1 * q2
                    m22 += w * q2 * q2
        m00, m01, m02, m11, m12, m22 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        h00, h01, h02, h11, h12, h22 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        m = 0
        tsum = 0.0
        lim = inlier_k * sigma
        for e in range(k):
            p0, p1, p2 = h[a + e, 0], h[a + e, 1], h[a + e, 2]
            nr = 1.0 / np.sqrt(p0 * p0 + p1 * p1 + p2 * p2)
            q0, q1, q2 = p0 * nr, p1 * nr, p2 * nr
            if abs(q0 * n0 + q1 * n1 + q2 * n2) <= lim:
                inl[a + e] = True
                m += 1
                tsum += t[a + e]
                m00 += q0 * q0
                m01 += q0 * q1
                m02 += q0 * q2
                m11 += q1 * q1
                m12 += q1 * q2
                m22 += q2 * q2
                h00 += p0 * p0
                h01 += p0 * p1
                h02 += p0 * p2
                h11 += p1 * p1
                h12 += p1 * p2
                h22 += p2 * p2
        cnt[s] = m
        if m < 3:
            continue
        M[0, 0], M[0, 1], M[0, 2], M[1, 1], M[1, 2], M[2, 2] = m00, m01, m02, m11, m12, m22
        M[1, 0], M[2, 0], M[2, 1] = m01, m02, m12
        _, V = eigh3(M)
        nv = V[:, 0].copy()
        H[0, 0], H[0, 1], H[0, 2], H[1, 1], H[1, 2], H[2, 2] = h00, h01, h02, h11, h12, h22
        H[1, 0], H[2, 0], H[2, 1] = h01, h02, h12
        rr = 0.0
        for i in range(3):
            for j in range(3):
                rr += nv[i] * H[i, j] * nv[j]
        # the inliers' 2D scatter from the moments of h = (x, y, 1): sum x = H[0, 2], sum 1 = H[2, 2], ...
        mx, my = h02 / m, h12 / m
        cxx, cxy, cyy = h00 / m - mx * mx, h01 / m - mx * my, h11 / m - my * my
        lam, U = eigh3(H)
        for i in range(3):
            for j in range(3):
                C[s, i, j] = U[i, 1] * U[j, 1] / max(lam[1], 1e-300) + U[i, 2] * U[j, 2] / max(lam[2], 1e-300)
        # keep C in the plane of nv (the eigenvectors of H and M differ by the bearings' norms)
        P = np.eye(3)
        for i in range(3):
            for j in range(3):
                P[i, j] -= nv[i] * nv[j]
        C[s] = P @ C[s] @ P
        n_out[s] = nv
        sig[s] = np.sqrt(max(rr, 0.0) / max(m - 2, 1))
        tm[s] = tsum / m
        tr = cxx + cyy
        det = cxx * cyy - cxy * cxy
        disc = np.sqrt(max(tr * tr / 4.0 - det, 0.0))
        l1[s] = tr / 2.0 + disc
        l2[s] = max(tr / 2.0 - disc, 0.0)
    return n_out, sig, C, tm, l1, l2, cnt, inl
