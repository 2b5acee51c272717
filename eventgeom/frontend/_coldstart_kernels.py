"""Compiled loops of the cold start: 2D segment extraction from events, the line-triple pose search
(rotation from three orthogonality constraints, translation from three plane constraints, scored
against the detected segments), and the scoring of poses on the raw events.

Pixels are undistorted (ideal pinhole ``K``) pixels; ``Kp = (fx, s, cx, fy, cy)``. Poses map world to
camera, ``X_c = R X_w + t``. A detected 2D line is a plane through the camera centre with unit normal
``n`` (normalised coordinates): a map line ``(P, d)`` lies on it iff ``n . R d = 0`` and ``n . (R P + t) = 0``.
"""

from __future__ import annotations

import numpy as np

from ..solvers._kernels import jit

N_HARM = 9  # coefficients of a trigonometric polynomial of degree 4


@jit
def extract_segments(u, v, seg, band, margin, max_gap, min_support, min_len, label, out_end, out_line,
                     out_sup, out_sig, buf, par):  # pragma: no cover - compiled
    """Greedy refinement of candidate segments ``seg`` (H, 4) (longest first) on the events ``(u, v)``.

    Each candidate claims the unclaimed events within ``band`` px of its line (and ``margin`` px of its
    extent), is refitted (total least squares, twice), cut to the contiguous run (gaps <= :func:`_gap`)
    around its middle and kept when it has ``min_support`` events over ``min_len`` px. ``label`` (E,)
    gets the detection index of the claimed events (-1 stays unclaimed). Returns the detections' count;
    per detection ``out_end`` (2, 2) endpoints, ``out_line`` (a, b, c) with ``a u + b v + c = 0``,
    ``a^2 + b^2 = 1``, ``out_sup`` events, ``out_sig`` residual std (px).
    """
    E = u.shape[0]
    nd = 0
    for h in range(seg.shape[0]):
        if nd >= out_end.shape[0]:
            break
        x1, y1, x2, y2 = seg[h, 0], seg[h, 1], seg[h, 2], seg[h, 3]
        dx, dy = x2 - x1, y2 - y1
        ln = np.sqrt(dx * dx + dy * dy)
        if ln < 1e-9:
            continue
        dx /= ln
        dy /= ln
        cx, cy = 0.5 * (x1 + x2), 0.5 * (y1 + y2)
        half = 0.5 * ln + margin
        for it in range(3):
            k = 0
            for e in range(E):
                if label[e] >= 0:
                    continue
                wx, wy = u[e] - cx, v[e] - cy
                s = wx * dx + wy * dy
                r = -wx * dy + wy * dx
                if abs(r) <= band and abs(s) <= half:
                    buf[k] = e
                    par[k] = s
                    k += 1
            if k < min_support:
                break
            if it == 2:
                break
            order, ps, lo, hi = _middle_run(par, k, max_gap)  # contiguous run around the middle
            if hi - lo + 1 < min_support:
                k = hi - lo + 1
                break
            # total least squares on the run
            mx = 0.0
            my = 0.0
            for i in range(lo, hi + 1):
                e = buf[order[i]]
                mx += u[e]
                my += v[e]
            cnt = hi - lo + 1
            mx /= cnt
            my /= cnt
            sxx = 0.0
            sxy = 0.0
            syy = 0.0
            for i in range(lo, hi + 1):
                e = buf[order[i]]
                ax, ay = u[e] - mx, v[e] - my
                sxx += ax * ax
                sxy += ax * ay
                syy += ay * ay
            s0 = (ps[lo] + ps[hi]) * 0.5
            px, py = cx + s0 * dx, cy + s0 * dy  # the run's middle, projected on the fitted line below
            th = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
            dx, dy = np.cos(th), np.sin(th)
            s1 = (px - mx) * dx + (py - my) * dy
            cx, cy = mx + s1 * dx, my + s1 * dy
            half = 0.5 * (ps[hi] - ps[lo]) + margin
        if k < min_support:
            continue
        order, ps, lo, hi = _middle_run(par, k, max_gap)  # final run with the last fit
        cnt = hi - lo + 1
        length = ps[hi] - ps[lo]
        if cnt < min_support or length < min_len:
            continue
        a, b = -dy, dx
        c = -(a * cx + b * cy)
        ss = 0.0
        for i in range(lo, hi + 1):
            e = buf[order[i]]
            r = a * u[e] + b * v[e] + c
            ss += r * r
            label[e] = nd
        out_end[nd, 0, 0] = cx + ps[lo] * dx
        out_end[nd, 0, 1] = cy + ps[lo] * dy
        out_end[nd, 1, 0] = cx + ps[hi] * dx
        out_end[nd, 1, 1] = cy + ps[hi] * dy
        out_line[nd, 0] = a
        out_line[nd, 1] = b
        out_line[nd, 2] = c
        out_sup[nd] = cnt
        out_sig[nd] = np.sqrt(ss / max(cnt - 2, 1))
        nd += 1
    return nd


@jit
def _gap(ps, max_gap):  # pragma: no cover - compiled
    """Largest gap (px) inside a run: 5 x the median gap of the sorted parameters ``ps``, in [3, max_gap]
    (a dense line's run stops where only sparse clutter continues it)."""
    if ps.shape[0] < 2:
        return max_gap
    g = np.median(ps[1:] - ps[:-1])
    return min(max(5.0 * g, 3.0), max_gap)


@jit
def _middle_run(par, k, max_gap):  # pragma: no cover - compiled
    """Sort the along-line parameters ``par[:k]`` and take the contiguous run (gaps <= :func:`_gap`) about the
    one nearest 0: ``(order, sorted, lo, hi)``, the run ``sorted[lo:hi + 1]``."""
    order = np.argsort(par[:k])
    ps = par[:k][order]
    gap = _gap(ps, max_gap)
    mid = 0
    best = 1e300
    for i in range(k):
        if abs(ps[i]) < best:
            best = abs(ps[i])
            mid = i
    lo, hi = mid, mid
    while lo > 0 and ps[lo] - ps[lo - 1] <= gap:
        lo -= 1
    while hi < k - 1 and ps[hi + 1] - ps[hi] <= gap:
        hi += 1
    return order, ps, lo, hi


@jit
def _project(R, t, P, Q, Kp, near, out):  # pragma: no cover - compiled
    """Undistorted pixel endpoints (out[0:2], out[2:4]) of segment P-Q clipped to z >= near; False if unseen."""
    a0 = R[0, 0] * P[0] + R[0, 1] * P[1] + R[0, 2] * P[2] + t[0]
    a1 = R[1, 0] * P[0] + R[1, 1] * P[1] + R[1, 2] * P[2] + t[1]
    a2 = R[2, 0] * P[0] + R[2, 1] * P[1] + R[2, 2] * P[2] + t[2]
    b0 = R[0, 0] * Q[0] + R[0, 1] * Q[1] + R[0, 2] * Q[2] + t[0]
    b1 = R[1, 0] * Q[0] + R[1, 1] * Q[1] + R[1, 2] * Q[2] + t[1]
    b2 = R[2, 0] * Q[0] + R[2, 1] * Q[1] + R[2, 2] * Q[2] + t[2]
    if a2 < near and b2 < near:
        return False
    if a2 < near:
        s = (near - a2) / (b2 - a2)
        a0, a1, a2 = a0 + s * (b0 - a0), a1 + s * (b1 - a1), near
    elif b2 < near:
        s = (near - b2) / (a2 - b2)
        b0, b1, b2 = b0 + s * (a0 - b0), b1 + s * (a1 - b1), near
    xa, ya = a0 / a2, a1 / a2
    xb, yb = b0 / b2, b1 / b2
    out[0] = Kp[0] * xa + Kp[1] * ya + Kp[2]
    out[1] = Kp[3] * ya + Kp[4]
    out[2] = Kp[0] * xb + Kp[1] * yb + Kp[2]
    out[3] = Kp[3] * yb + Kp[4]
    return True


@jit
def _covers(p, e, tol):  # pragma: no cover - compiled
    """Whether the detection endpoints e (2, 2) lie along the projected segment p (4,) within tol px."""
    dx, dy = p[2] - p[0], p[3] - p[1]
    ll = np.sqrt(dx * dx + dy * dy)
    if ll < 1e-9:
        return False
    dx /= ll
    dy /= ll
    for j in range(2):
        s = (e[j, 0] - p[0]) * dx + (e[j, 1] - p[1]) * dy
        if s < -tol or s > ll + tol:
            return False
    return True


@jit
def _match(p, e, dist_tol, cos_tol, ext_tol):  # pragma: no cover - compiled
    """Detection e (2, 2) on projected segment p (4,): parallel, both ends within dist_tol of its line,
    along it within ext_tol."""
    dx, dy = p[2] - p[0], p[3] - p[1]
    ll = np.sqrt(dx * dx + dy * dy)
    if ll < 1e-9:
        return False
    dx /= ll
    dy /= ll
    ex, ey = e[1, 0] - e[0, 0], e[1, 1] - e[0, 1]
    le = np.sqrt(ex * ex + ey * ey)
    if le < 1e-9 or abs(ex * dx + ey * dy) < cos_tol * le:
        return False
    for j in range(2):
        wx, wy = e[j, 0] - p[0], e[j, 1] - p[1]
        s = wx * dx + wy * dy
        r = -wx * dy + wy * dx
        if abs(r) > dist_tol or s < -ext_tol or s > ll + ext_tol:
            return False
    return True


@jit
def _trig_eval(c, ca, sa):  # pragma: no cover - compiled
    """Value and derivative of sum c0 + sum_k (c[2k-1] cos k a + c[2k] sin k a), k = 1..4."""
    f = c[0]
    df = 0.0
    ck, sk = ca, sa
    for k in range(1, 5):
        f += c[2 * k - 1] * ck + c[2 * k] * sk
        df += k * (-c[2 * k - 1] * sk + c[2 * k] * ck)
        ck, sk = ck * ca - sk * sa, sk * ca + ck * sa
    return f, df


@jit
def _w_of(A2, A3, ca, sa, w):  # pragma: no cover - compiled
    """w = (A2' u) x (A3' u), u = (cos a, sin a, 1)."""
    a0 = A2[0, 0] * ca + A2[1, 0] * sa + A2[2, 0]
    a1 = A2[0, 1] * ca + A2[1, 1] * sa + A2[2, 1]
    a2 = A2[0, 2] * ca + A2[1, 2] * sa + A2[2, 2]
    b0 = A3[0, 0] * ca + A3[1, 0] * sa + A3[2, 0]
    b1 = A3[0, 1] * ca + A3[1, 1] * sa + A3[2, 1]
    b2 = A3[0, 2] * ca + A3[1, 2] * sa + A3[2, 2]
    w[0] = a1 * b2 - a2 * b1
    w[1] = a2 * b0 - a0 * b2
    w[2] = a0 * b1 - a1 * b0


@jit
def _bilinear(n, d, A):  # pragma: no cover - compiled
    """A with n' Rz(a) Rx(b) d = u' A v, u = (cos a, sin a, 1), v = (cos b, sin b, 1)."""
    A[0, 0] = n[1] * d[1]
    A[0, 1] = -n[1] * d[2]
    A[0, 2] = n[0] * d[0]
    A[1, 0] = -n[0] * d[1]
    A[1, 1] = n[0] * d[2]
    A[1, 2] = n[1] * d[0]
    A[2, 0] = n[2] * d[2]
    A[2, 1] = n[2] * d[1]
    A[2, 2] = 0.0


@jit
def _bracket_root(coef, lo, hi, flo, fhi):  # pragma: no cover - compiled
    """The root of the trigonometric polynomial in [lo, hi] (f(lo) = flo and f(hi) = fhi of opposite
    signs): from the secant point, Newton steps kept inside the bracket, bisection otherwise."""
    al = lo + (hi - lo) * flo / (flo - fhi)
    for _ in range(40):
        f, df = _trig_eval(coef, np.cos(al), np.sin(al))
        if abs(f) < 1e-13 or hi - lo < 1e-13:
            break
        if (f > 0.0) == (flo > 0.0):
            lo, flo = al, f
        else:
            hi = al
        nxt = al - f / df if df != 0.0 else lo - 1.0
        if nxt <= lo or nxt >= hi:
            nxt = 0.5 * (lo + hi)
        if abs(nxt - al) < 1e-14:
            return nxt
        al = nxt
    return al


@jit
def _trig_roots(coef, grid_cs, fg, dfg, roots):  # pragma: no cover - compiled
    """Real roots (angles) of a degree-4 trigonometric polynomial: sign changes on the grid, and pairs of
    close roots around an extremum inside a grid interval (found from the derivative's sign change)."""
    G = grid_cs.shape[0]
    step = 2.0 * np.pi / G
    for g in range(G):
        fg[g], dfg[g] = _trig_eval(coef, grid_cs[g, 0], grid_cs[g, 1])
    nr = 0
    for g in range(G):
        g2 = g + 1 if g + 1 < G else 0
        lo = np.arctan2(grid_cs[g, 1], grid_cs[g, 0])
        hi = lo + step
        if (fg[g] > 0.0) != (fg[g2] > 0.0):
            if nr < roots.shape[0]:
                roots[nr] = _bracket_root(coef, lo, hi, fg[g], fg[g2])
                nr += 1
        elif ((dfg[g] > 0.0) != (dfg[g2] > 0.0) and (dfg[g] > 0.0) != (fg[g] > 0.0)
              and abs(fg[g]) < abs(dfg[g]) * step and abs(fg[g2]) < abs(dfg[g2]) * step):
            # |f| falls then rises inside, steeply enough to reach 0: bisect f' for the extremum, and
            # two roots if f changes sign there
            a, b, da = lo, hi, dfg[g]
            for _ in range(14):
                c = 0.5 * (a + b)
                fc, dc = _trig_eval(coef, np.cos(c), np.sin(c))
                if (dc > 0.0) == (da > 0.0):
                    a, da = c, dc
                else:
                    b = c
            c = 0.5 * (a + b)
            fc = _trig_eval(coef, np.cos(c), np.sin(c))[0]
            if (fc > 0.0) != (fg[g] > 0.0) and nr + 1 < roots.shape[0]:
                roots[nr] = _bracket_root(coef, lo, c, fg[g], fc)
                roots[nr + 1] = _bracket_root(coef, c, hi, fc, fg[g2])
                nr += 2
    return nr


@jit
def search_triples(triples, start, Wl, Dn, P, Q, Cn, nrm, Ninv, anchors, ends, sup, Kp, near, ext_tol,
                   dist_tol, cos_tol, grid_cs, harm_inv, min_keep, stop_matches, stop_after,
                   out_R, out_t, out_m, out_s, out_tri):  # pragma: no cover - compiled
    """Poses of line triples ``triples[start:]`` (T, 3) matched to the anchor detections ``anchors`` (3,).

    Rotation: ``R = Cn' Rz(a) Rx(b) Wl[a]`` (``Cn nrm[anchor 0] = e3``, ``Wl[l] Dn[l] = e1``), ``a`` the
    real roots of a degree-4 trigonometric polynomial (sampled at 9 angles, bracketed on ``grid_cs``,
    close pairs found at extrema, safeguarded Newton), ``b`` from the two other constraints;
    translation ``t = -Ninv (n_k . R P_k)``.
    A pose is kept when the three anchor segments are in front and cover their detections, and at
    least ``min_keep`` detections lie on some projected map segment. Stops after ``stop_after`` kept
    poses or at a pose matching ``stop_matches`` detections. Returns (next triple, kept, poses tried).
    """
    D = nrm.shape[0]
    L = P.shape[0]
    M = out_R.shape[0]
    A2 = np.empty((3, 3))
    A3 = np.empty((3, 3))
    n2 = np.empty(3)
    n3 = np.empty(3)
    d2 = np.empty(3)
    d3 = np.empty(3)
    w = np.empty(3)
    fs = np.empty(N_HARM)
    coef = np.empty(N_HARM)
    G = grid_cs.shape[0]
    fg = np.empty(G)
    dfg = np.empty(G)
    roots = np.empty(16)
    R = np.empty((3, 3))
    Rz = np.empty((3, 3))
    tt = np.empty(3)
    b = np.empty(3)
    proj = np.empty((L, 4))
    seen = np.zeros(L, np.bool_)
    p4 = np.empty(4)
    c9 = np.cos(2.0 * np.pi * np.arange(N_HARM) / N_HARM)
    s9 = np.sin(2.0 * np.pi * np.arange(N_HARM) / N_HARM)
    i1, i2 = anchors[1], anchors[2]
    for k in range(3):
        n2[k] = Cn[k, 0] * nrm[i1, 0] + Cn[k, 1] * nrm[i1, 1] + Cn[k, 2] * nrm[i1, 2]
        n3[k] = Cn[k, 0] * nrm[i2, 0] + Cn[k, 1] * nrm[i2, 1] + Cn[k, 2] * nrm[i2, 2]
    kept = 0
    tried = 0
    T = triples.shape[0]
    q = start
    while q < T:
        la, lb, lc = triples[q, 0], triples[q, 1], triples[q, 2]
        q += 1
        W = Wl[la]
        for k in range(3):
            d2[k] = W[k, 0] * Dn[lb, 0] + W[k, 1] * Dn[lb, 1] + W[k, 2] * Dn[lb, 2]
            d3[k] = W[k, 0] * Dn[lc, 0] + W[k, 1] * Dn[lc, 1] + W[k, 2] * Dn[lc, 2]
        _bilinear(n2, d2, A2)
        _bilinear(n3, d3, A3)
        scale = 0.0
        for j in range(N_HARM):
            _w_of(A2, A3, c9[j], s9[j], w)
            fs[j] = w[0] * w[0] + w[1] * w[1] - w[2] * w[2]
            scale = max(scale, abs(fs[j]))
        if scale < 1e-12:
            continue
        for j in range(N_HARM):
            acc = 0.0
            for i in range(N_HARM):
                acc += harm_inv[j, i] * fs[i]
            coef[j] = acc / scale
        nr = _trig_roots(coef, grid_cs, fg, dfg, roots)
        for ir in range(nr):
            al = roots[ir]
            ca, sa = np.cos(al), np.sin(al)
            _w_of(A2, A3, ca, sa, w)
            nw = np.sqrt(w[0] * w[0] + w[1] * w[1])
            if nw < 1e-9 * (abs(w[2]) + 1e-300) or nw < 1e-12:
                continue
            sg = 1.0 if w[2] > 0.0 else -1.0
            cb, sb = sg * w[0] / nw, sg * w[1] / nw
            # Rz(a) Rx(b)
            Rz[0, 0] = ca
            Rz[0, 1] = -sa * cb
            Rz[0, 2] = sa * sb
            Rz[1, 0] = sa
            Rz[1, 1] = ca * cb
            Rz[1, 2] = -ca * sb
            Rz[2, 0] = 0.0
            Rz[2, 1] = sb
            Rz[2, 2] = cb
            # R = Cn' Rz W
            for r in range(3):
                for c in range(3):
                    acc = 0.0
                    for m in range(3):
                        x = 0.0
                        for z in range(3):
                            x += Rz[m, z] * W[z, c]
                        acc += Cn[m, r] * x
                    R[r, c] = acc
            tried += 1
            # orthogonality of the three anchors (a spurious root fails it)
            bad = False
            for j in range(3):
                ia = anchors[j]
                lj = la if j == 0 else (lb if j == 1 else lc)
                o = 0.0
                for r in range(3):
                    o += nrm[ia, r] * (R[r, 0] * Dn[lj, 0] + R[r, 1] * Dn[lj, 1] + R[r, 2] * Dn[lj, 2])
                if abs(o) > 1e-6:
                    bad = True
            if bad:
                continue
            for j in range(3):
                ia = anchors[j]
                lj = la if j == 0 else (lb if j == 1 else lc)
                acc = 0.0
                for r in range(3):
                    acc += nrm[ia, r] * (R[r, 0] * P[lj, 0] + R[r, 1] * P[lj, 1] + R[r, 2] * P[lj, 2])
                b[j] = acc
            for r in range(3):
                tt[r] = -(Ninv[r, 0] * b[0] + Ninv[r, 1] * b[1] + Ninv[r, 2] * b[2])
            ok = True
            for j in range(3):
                lj = la if j == 0 else (lb if j == 1 else lc)
                if not _project(R, tt, P[lj], Q[lj], Kp, near, p4) or not _covers(p4, ends[anchors[j]], ext_tol):
                    ok = False
                    break
            if not ok:
                continue
            for lq in range(L):
                seen[lq] = _project(R, tt, P[lq], Q[lq], Kp, near, proj[lq])
            nm = 0
            ssum = 0.0
            for dq in range(D):
                if nm + D - dq < min_keep:  # cannot reach min_keep any more
                    break
                for lq in range(L):
                    if seen[lq] and _match(proj[lq], ends[dq], dist_tol, cos_tol, ext_tol):
                        nm += 1
                        ssum += sup[dq]
                        break
            if nm < min_keep:
                continue
            if kept < M:
                for r in range(3):
                    out_t[kept, r] = tt[r]
                    for c in range(3):
                        out_R[kept, r, c] = R[r, c]
                out_m[kept] = nm
                out_s[kept] = ssum
                out_tri[kept] = q - 1
                kept += 1
            if nm >= stop_matches or kept >= stop_after or kept >= M:
                return q, kept, tried
    return q, kept, tried


@jit
def score_events(u, v, on_det, Rs, ts, P, Q, Kp, near, thr, origin, step_px, occ, occ_w, occ_h, min_line_events,
                 out_expl, out_lines, out_cov, counts):  # pragma: no cover - compiled
    """Raw-event statistics of K poses (Rs (K, 3, 3), ts (K, 3)) of the map segments P-Q (L, 3).

    Per pose: ``out_expl[k, 0]`` the fraction of events within ``thr`` px of some projected segment,
    ``out_expl[k, 1]`` that of the events ``on_det`` (E,) (those on detected 2D segments) and
    ``out_expl[k, 2]`` theirs within ``thr / 2``;
    ``out_lines`` the segments with >= ``min_line_events`` of them; ``out_cov`` the fraction of the
    projected length on the sensor (sampled every ``step_px``) whose pixel is 1 in the dilated event
    occupancy ``occ`` (occ_h, occ_w) of int8 (-1 off the sensor, 0 no event near; pixel (x, y) at
    ``occ[y - origin[1], x - origin[0]]``), over the segments of ``out_lines`` and over all visible ones
    (``out_cov[k, 0]`` and ``[k, 1]``). ``counts`` (L,) workspace.
    """
    K = Rs.shape[0]
    L = P.shape[0]
    E = u.shape[0]
    proj = np.empty((L, 4))
    seen = np.zeros(L, np.bool_)
    thr2 = thr * thr
    for k in range(K):
        for lq in range(L):
            seen[lq] = _project(Rs[k], ts[k], P[lq], Q[lq], Kp, near, proj[lq])
            counts[lq] = 0
        ne = 0
        nd = 0
        nd_in = 0
        nd_tight = 0
        for e in range(E):
            if on_det[e]:
                nd += 1
            best = thr2
            arg = -1
            for lq in range(L):
                if not seen[lq]:
                    continue
                ax, ay = proj[lq, 0], proj[lq, 1]
                dx, dy = proj[lq, 2] - ax, proj[lq, 3] - ay
                wx, wy = u[e] - ax, v[e] - ay
                ll = dx * dx + dy * dy
                s = (wx * dx + wy * dy) / ll if ll > 0.0 else 0.0
                s = min(max(s, 0.0), 1.0)
                ex, ey = wx - s * dx, wy - s * dy
                d2 = ex * ex + ey * ey
                if d2 <= best:
                    best = d2
                    arg = lq
            if arg >= 0:
                ne += 1
                counts[arg] += 1
                if on_det[e]:
                    nd_in += 1
                    if best <= 0.25 * thr2:
                        nd_tight += 1
        out_expl[k, 0] = ne / max(E, 1)
        out_expl[k, 1] = nd_in / max(nd, 1)
        out_expl[k, 2] = nd_tight / max(nd, 1)
        nl = 0
        tot = 0.0
        hit = 0.0
        tot_all = 0.0
        hit_all = 0.0
        for lq in range(L):
            if not seen[lq]:
                continue
            strong = counts[lq] >= min_line_events
            if strong:
                nl += 1
            ax, ay = proj[lq, 0], proj[lq, 1]
            dx, dy = proj[lq, 2] - ax, proj[lq, 3] - ay
            ll = np.sqrt(dx * dx + dy * dy)
            ns = int(ll / step_px) + 1
            for i in range(ns + 1):
                s = i / ns
                x, y = ax + s * dx, ay + s * dy
                xf, yf = x - origin[0], y - origin[1]
                if xf < 0.0 or yf < 0.0:
                    continue
                xi, yi = int(xf + 0.5), int(yf + 0.5)
                if xi < 0 or yi < 0 or xi >= occ_w or yi >= occ_h:
                    continue
                o = occ[yi, xi]
                if o < 0:  # off the sensor
                    continue
                tot_all += 1.0
                hit_all += o
                if strong:
                    tot += 1.0
                    hit += o
        out_lines[k] = nl
        out_cov[k, 0] = hit / tot if tot > 0 else 0.0
        out_cov[k, 1] = hit_all / tot_all if tot_all > 0 else 0.0
