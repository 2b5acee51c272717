"""Compiled robust pose search (numba, on first use): arguments and scoring as in :mod:`._kernels`.

:func:`pose_search`: one batch of minimal samples drawn, checked for degeneracy (:func:`pair_tables`), solved
(:func:`~eventgeom.solvers._numba.p3l.p3l_rotations`), screened (:func:`screen_forms`), scored per event
(:func:`event_scores`) and locally optimised in one call, with the adaptive stopping (:func:`dynamic_limit`);
:func:`pose_gauss_newton` / :func:`pose_local_opt`: the local optimisation; :func:`verdict_terms`,
:func:`pose_bounds`: the verdict's sums and covariance bounds.
"""

from __future__ import annotations

import numpy as np

from ..solvers._kernels import eigh3, jit
from ..solvers._numba.abs_pol import _exp_left, _solve3
from ..solvers._numba.p3l import P3L_WORK, _p3l

__all__ = ["dynamic_limit", "pose_search", "screen_forms", "pose_gauss_newton", "sample_candidates", "pair_tables",
           "slice_means", "verdict_terms", "event_score", "event_scores", "pose_local_opt", "pose_bounds"]


# ---------------------------------------------------------------------------- pose: compiled search
@jit
def _sample_translation(R, D, Mo, sl, G, smp, N, g, A):  # pragma: no cover - compiled
    """Least-squares ``t`` of a minimal sample's three slices under ``R``: the rows
    ``(G_s,i x a_s) . t = G_s,i . b_s`` (``a = R d``, ``b = R m``) of each slice's scatter root; NaN
    when the system is singular. ``N`` (3, 3), ``g`` (3,), ``A`` (3,): work arrays."""
    N[:, :] = 0.0
    g[:] = 0.0
    for k in range(3):
        s = smp[k]
        d, m = D[sl[s]], Mo[sl[s]]
        a0 = R[0, 0] * d[0] + R[0, 1] * d[1] + R[0, 2] * d[2]
        a1 = R[1, 0] * d[0] + R[1, 1] * d[1] + R[1, 2] * d[2]
        a2 = R[2, 0] * d[0] + R[2, 1] * d[1] + R[2, 2] * d[2]
        b0 = R[0, 0] * m[0] + R[0, 1] * m[1] + R[0, 2] * m[2]
        b1 = R[1, 0] * m[0] + R[1, 1] * m[1] + R[1, 2] * m[2]
        b2 = R[2, 0] * m[0] + R[2, 1] * m[1] + R[2, 2] * m[2]
        for i in range(3):
            Gi = G[s, i]
            A[0] = Gi[1] * a2 - Gi[2] * a1
            A[1] = Gi[2] * a0 - Gi[0] * a2
            A[2] = Gi[0] * a1 - Gi[1] * a0
            y = Gi[0] * b0 + Gi[1] * b1 + Gi[2] * b2
            for j in range(3):
                g[j] += A[j] * y
                for q in range(3):
                    N[j, q] += A[j] * A[q]
    tr = N[0, 0] + N[1, 1] + N[2, 2]
    for i in range(3):
        N[i, i] += 1e-14 * tr + 1e-300
    return _solve3(N, g)


@jit
def _sample_in_front(R, t, D, Mo, sl, smp, Hm):  # pragma: no cover - compiled
    """Whether the mean event of each of a minimal sample's slices (``Hm`` (S, 3) mean bearings) sees
    its line's point in front of the camera under ``R, t`` (``h . (a x l) > 0``, ``a = R d``,
    ``l = R m + t x a``)."""
    for k in range(3):
        s = smp[k]
        d, m = D[sl[s]], Mo[sl[s]]
        a0 = R[0, 0] * d[0] + R[0, 1] * d[1] + R[0, 2] * d[2]
        a1 = R[1, 0] * d[0] + R[1, 1] * d[1] + R[1, 2] * d[2]
        a2 = R[2, 0] * d[0] + R[2, 1] * d[1] + R[2, 2] * d[2]
        l0 = R[0, 0] * m[0] + R[0, 1] * m[1] + R[0, 2] * m[2] + t[1] * a2 - t[2] * a1
        l1 = R[1, 0] * m[0] + R[1, 1] * m[1] + R[1, 2] * m[2] + t[2] * a0 - t[0] * a2
        l2 = R[2, 0] * m[0] + R[2, 1] * m[1] + R[2, 2] * m[2] + t[0] * a1 - t[1] * a0
        c0 = a1 * l2 - a2 * l1
        c1 = a2 * l0 - a0 * l2
        c2 = a0 * l1 - a1 * l0
        if not Hm[s, 0] * c0 + Hm[s, 1] * c1 + Hm[s, 2] * c2 > 0.0:
            return False
    return True


@jit
def _degenerate(li, par, cop, dn, tol):  # pragma: no cover - compiled
    """Three lines all parallel, or concurrent (pairwise coplanar, directions not in one plane)."""
    i, j, k = li[0], li[1], li[2]
    if par[i, j] and par[i, k]:
        return True
    if cop[i, j] and cop[i, k] and cop[j, k]:
        det = (dn[i, 0] * (dn[j, 1] * dn[k, 2] - dn[j, 2] * dn[k, 1])
               - dn[i, 1] * (dn[j, 0] * dn[k, 2] - dn[j, 2] * dn[k, 0])
               + dn[i, 2] * (dn[j, 0] * dn[k, 1] - dn[j, 1] * dn[k, 0]))
        return abs(det) > tol
    return False


@jit
def dynamic_limit(n_in, n_data, k, log_fail, lo, hi):  # pragma: no cover - compiled
    """:func:`~eventgeom.robust._ransac.dynamic_iterations` compiled (``log_fail = log(1 - confidence)``)."""
    if n_in < k or n_data < k:
        return hi
    p = 1.0
    for i in range(k):
        p *= (n_in - i) / (n_data - i)
    if p >= 0.9999:
        return lo
    if p <= 1e-4:
        return hi
    return max(lo, min(hi, int(np.ceil(log_fail / np.log(1.0 - p)))))


@jit
def pose_search(u, limit, done, pool, D, Mo, sl, N, G, Q, Ds, hs, off, cnt, Hm, par, cop, dn, deg_tol, thr2, f2,
                half, best_score, min_in, margin, focal, steps, rounds, log_fail, lo, hi):  # pragma: no cover
    """The robust pose search: minimal samples drawn from the uniform numbers ``u`` (M, 3) over
    ``pool`` (usable slices; triples repeating a line are redrawn) until ``done`` + drawn reaches
    ``limit`` or ``u`` runs out; degenerate triples skipped; every real rotation of
    :func:`p3l_rotations` with its sample's translation scored as :func:`event_score` (events grouped
    by slice: ``hs``, ``off``), where slices failing the orthogonality screen ``a' Q_s a <= 0``
    (``a = R d_s``, ``Ds`` (S, 3) the slices' line directions, ``Q`` (S, 3, 3) from
    :func:`screen_forms`) count as outliers without their pixel distances (the screen stops once their
    share reaches the bound); a candidate whose sample slices are not in front of the camera (their
    mean events, ``Hm`` (S, 3)) is dropped, the others scored, each dropped as soon as its score
    reaches the best so far plus ``margin`` (only the best itself when too few slices pass the screen
    for a near miss). A candidate beating the best (>= ``min_in`` inlier slices), or a near miss
    within ``margin`` of it with >= ``min_in + 1``, is optimised locally (:func:`pose_local_opt`); a
    new best sets ``limit`` to :func:`dynamic_limit` of its inlier count. Returns the best ``R, t,
    score, n_in`` (score ``inf`` when nothing beat ``best_score``) and its inlier slices (S,), the
    counts ``drawn, skipped, tried`` (candidates scored), ``screened`` (rejected by the bound or the
    front check), ``refinements`` and the final ``limit``."""
    S = sl.shape[0]
    P = pool.shape[0]
    smp = np.empty(3, dtype=np.int64)
    li = np.empty(3, dtype=np.int64)
    n3 = np.empty((3, 3))
    d3 = np.empty((3, 3))
    Rk = np.empty((8, 3, 3))
    work = np.empty(P3L_WORK)
    iwork = np.empty(P3L_WORK, dtype=np.int64)
    ok_s = np.empty(S, dtype=np.bool_)
    wN = np.empty((3, 3))
    wg = np.empty(3)
    wA = np.empty(3)
    best_R = np.eye(3)
    best_t = np.zeros(3)
    best_inl = np.zeros(S, dtype=np.bool_)
    best = best_score
    found = np.inf
    best_n = 0
    drawn = skipped = tried = screened = n_ref = 0
    r = 0
    while done + drawn < limit and r < u.shape[0]:
        for k in range(3):
            smp[k] = pool[min(int(u[r, k] * P), P - 1)]
            li[k] = sl[smp[k]]
        r += 1
        if li[0] == li[1] or li[0] == li[2] or li[1] == li[2]:
            continue
        drawn += 1
        if _degenerate(li, par, cop, dn, deg_tol):
            skipped += 1
            continue
        for k in range(3):
            for j in range(3):
                n3[k, j] = N[smp[k], j]
                d3[k, j] = D[li[k], j]
        nr = _p3l(n3, d3, Rk, work, iwork)
        for q in range(nr):
            R = Rk[q]
            bound = best + margin
            lb = 0.0
            n_pass = 0
            r00, r01, r02 = R[0, 0], R[0, 1], R[0, 2]
            r10, r11, r12 = R[1, 0], R[1, 1], R[1, 2]
            r20, r21, r22 = R[2, 0], R[2, 1], R[2, 2]
            for s in range(S):  # orthogonality screen: slices that cannot be pixel inliers
                d0, d1, d2 = Ds[s, 0], Ds[s, 1], Ds[s, 2]
                a0 = r00 * d0 + r01 * d1 + r02 * d2
                a1 = r10 * d0 + r11 * d1 + r12 * d2
                a2 = r20 * d0 + r21 * d1 + r22 * d2
                qf = (Q[s, 0, 0] * a0 * a0 + Q[s, 1, 1] * a1 * a1 + Q[s, 2, 2] * a2 * a2
                      + 2.0 * (Q[s, 0, 1] * a0 * a1 + Q[s, 0, 2] * a0 * a2 + Q[s, 1, 2] * a1 * a2))
                ok_s[s] = not qf > 0.0
                if not ok_s[s]:
                    lb += thr2 * cnt[s]
                    if lb >= bound:
                        break
                else:
                    n_pass += 1
            if n_pass <= min_in:  # cannot be a near miss (needs min_in + 1 inlier slices): beat the best
                bound = min(bound, best)
            if lb >= bound:
                screened += 1
                continue
            t = _sample_translation(R, D, Mo, sl, G, smp, wN, wg, wA)
            if not (np.isfinite(t[0]) and np.isfinite(t[1]) and np.isfinite(t[2])):
                continue
            if not _sample_in_front(R, t, D, Mo, sl, smp, Hm):  # a sample slice behind: a wrong pose
                screened += 1
                continue
            tried += 1
            sc = lb  # the screened-out slices' share, then the others' (stop once no better)
            n_in = 0
            for s in range(S):
                if not ok_s[s]:
                    continue
                sh, ok = _slice_events_score(R, t, D[sl[s]], Mo[sl[s]], hs, off[s], off[s + 1], f2, thr2, half)
                sc += sh
                n_in += ok
                if sc >= bound:
                    break
            if not ((sc < best and n_in >= min_in) or (sc < bound and n_in >= min_in + 1)):
                continue
            R2, t2, s2, inl2, nr2 = pose_local_opt(D, Mo, sl, G, hs, off, R, t, thr2, f2, half, focal, steps,
                                                   rounds)
            n_ref += nr2
            if s2 < best:
                best = found = s2
                best_n = 0
                for s in range(S):
                    best_n += inl2[s]
                    best_inl[s] = inl2[s]
                best_R[:, :] = R2
                best_t[:] = t2
                limit = dynamic_limit(best_n, S, 3, log_fail, lo, hi)
    return best_R, best_t, found, best_n, best_inl, drawn, skipped, tried, screened, n_ref, limit


@jit
def screen_forms(N, W, cnt, thr2, f2, screen):  # pragma: no cover - compiled
    """Quadratic forms (S, 3, 3) of the orthogonality screen of :func:`pose_search`:
    ``Q_s = n_s n_s' - screen thr2 / f2 cnt_s W_s W_s'`` (``W`` (S, 3, 2): the slices' event-scatter
    frames), so ``a' Q_s a > 0`` iff ``(n . a)^2 > screen thr2 / f2 cnt |W' a|^2``; slices without
    events get ``-I`` (never screened out, their share is zero)."""
    S = N.shape[0]
    Q = np.empty((S, 3, 3))
    c = screen * thr2 / f2
    for s in range(S):
        for i in range(3):
            for j in range(3):
                if cnt[s] <= 0.0:
                    Q[s, i, j] = -1.0 if i == j else 0.0
                else:
                    Q[s, i, j] = N[s, i] * N[s, j] - c * cnt[s] * (W[s, i, 0] * W[s, j, 0] + W[s, i, 1] * W[s, j, 1])
    return Q


@jit
def pose_gauss_newton(D, Mo, sl, G, inl, R, t, f, steps):  # pragma: no cover - compiled
    """Gauss-Newton on the squared pixel distances of the events of the slices ``inl`` to their
    projected lines (each slice's events summed exactly by its 3 rows ``f G_s l / |l_xy|``), left
    perturbation ``R <- exp([delta]x) R``, ``t <- t + dt``. Returns ``R, t``, the cost and
    ``J'J`` (6, 6) at the result (pixels^2)."""
    S = sl.shape[0]
    R = R.copy()
    t = t.copy()
    JtJ = np.zeros((6, 6))
    g = np.zeros(6)
    Jl = np.empty((3, 6))
    Jr = np.empty((3, 6))
    a = np.empty(3)
    b = np.empty(3)
    cost = np.inf
    R_prev, t_prev = R.copy(), t.copy()
    for it in range(steps + 1):
        for i in range(6):
            g[i] = 0.0
            for j in range(6):
                JtJ[i, j] = 0.0
        c = 0.0
        for s in range(S):
            if not inl[s]:
                continue
            d, m = D[sl[s]], Mo[sl[s]]
            for i in range(3):
                a[i] = R[i, 0] * d[0] + R[i, 1] * d[1] + R[i, 2] * d[2]
                b[i] = R[i, 0] * m[0] + R[i, 1] * m[1] + R[i, 2] * m[2]
            l0 = b[0] + t[1] * a[2] - t[2] * a[1]
            l1 = b[1] + t[2] * a[0] - t[0] * a[2]
            l2 = b[2] + t[0] * a[1] - t[1] * a[0]
            # dl / d(delta) = -[b]x - [t]x [a]x ; dl / dt = -[a]x
            ta = t[0] * a[0] + t[1] * a[1] + t[2] * a[2]
            for i in range(3):
                for j in range(3):
                    Jl[i, j] = (ta if i == j else 0.0) - a[i] * t[j]  # -[t]x [a]x = (t.a) I - a t'
            Jl[0, 1] += b[2]
            Jl[0, 2] -= b[1]
            Jl[1, 0] -= b[2]
            Jl[1, 2] += b[0]
            Jl[2, 0] += b[1]
            Jl[2, 1] -= b[0]
            Jl[0, 3], Jl[0, 4], Jl[0, 5] = 0.0, a[2], -a[1]
            Jl[1, 3], Jl[1, 4], Jl[1, 5] = -a[2], 0.0, a[0]
            Jl[2, 3], Jl[2, 4], Jl[2, 5] = a[1], -a[0], 0.0
            rho2 = l0 * l0 + l1 * l1
            rho = np.sqrt(rho2)
            Gs = G[s]
            for i in range(3):
                gl = Gs[i, 0] * l0 + Gs[i, 1] * l1 + Gs[i, 2] * l2
                ri = f * gl / rho
                c += ri * ri
                for j in range(6):
                    dgl = Gs[i, 0] * Jl[0, j] + Gs[i, 1] * Jl[1, j] + Gs[i, 2] * Jl[2, j]
                    drho = (l0 * Jl[0, j] + l1 * Jl[1, j]) / rho
                    Jr[i, j] = f * (dgl / rho - gl * drho / rho2)
                for j in range(6):
                    g[j] += Jr[i, j] * ri
                    for k in range(6):
                        JtJ[j, k] += Jr[i, j] * Jr[i, k]
        if it > 0 and not c < cost:  # no decrease: back to the previous point
            R, t = R_prev, t_prev
            break
        if it > 0 and c > (1.0 - 1e-10) * cost:
            cost = c
            break
        cost = c
        if it == steps:
            break
        Nm = JtJ.copy()
        tr = 0.0
        for i in range(6):
            tr += Nm[i, i]
        for i in range(6):
            Nm[i, i] += 1e-12 * tr + 1e-300
        dx = np.linalg.solve(Nm, -g)
        R_prev, t_prev = R.copy(), t.copy()
        R = _exp_left(dx[:3].copy(), R)
        for i in range(3):
            t[i] += dx[3 + i]
    return R, t, cost, JtJ


@jit
def sample_candidates(D, Mo, sl, N, G, samples):  # pragma: no cover - compiled
    """Every real rotation of each minimal sample (B, 3) (:func:`p3l_rotations`) with its sample's
    translation: ``R`` (K, 3, 3), ``t`` (K, 3) (non-finite translations dropped)."""
    B = samples.shape[0]
    Rs = np.empty((8 * B, 3, 3))
    ts = np.empty((8 * B, 3))
    n3 = np.empty((3, 3))
    d3 = np.empty((3, 3))
    Rk = np.empty((8, 3, 3))
    work = np.empty(P3L_WORK)
    iwork = np.empty(P3L_WORK, dtype=np.int64)
    wN = np.empty((3, 3))
    wg = np.empty(3)
    wA = np.empty(3)
    K = 0
    for b in range(B):
        for k in range(3):
            for j in range(3):
                n3[k, j] = N[samples[b, k], j]
                d3[k, j] = D[sl[samples[b, k]], j]
        nr = _p3l(n3, d3, Rk, work, iwork)
        for q in range(nr):
            t = _sample_translation(Rk[q], D, Mo, sl, G, samples[b], wN, wg, wA)
            if np.isfinite(t[0]) and np.isfinite(t[1]) and np.isfinite(t[2]):
                Rs[K] = Rk[q]
                ts[K] = t
                K += 1
    return Rs[:K].copy(), ts[:K].copy()


@jit
def pair_tables(D, Mo, tol):  # pragma: no cover - compiled
    """Unit directions (L, 3) and the pairwise parallel (``|d_i x d_j| < tol``) and coplanar
    (reciprocal product below ``tol (1 + max |m|)``, unit directions) flags (L, L) of the lines."""
    L = D.shape[0]
    dn = np.empty((L, 3))
    mn = np.empty((L, 3))
    mmax = 0.0
    for i in range(L):
        nd = np.sqrt(D[i, 0] ** 2 + D[i, 1] ** 2 + D[i, 2] ** 2)
        for k in range(3):
            dn[i, k] = D[i, k] / nd
            mn[i, k] = Mo[i, k] / nd
        mmax = max(mmax, np.sqrt(mn[i, 0] ** 2 + mn[i, 1] ** 2 + mn[i, 2] ** 2))
    par = np.zeros((L, L), dtype=np.bool_)
    cop = np.zeros((L, L), dtype=np.bool_)
    ctol = tol * (1.0 + mmax)
    for i in range(L):
        for j in range(L):
            c0 = dn[i, 1] * dn[j, 2] - dn[i, 2] * dn[j, 1]
            c1 = dn[i, 2] * dn[j, 0] - dn[i, 0] * dn[j, 2]
            c2 = dn[i, 0] * dn[j, 1] - dn[i, 1] * dn[j, 0]
            par[i, j] = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2) < tol
            rp = (dn[i, 0] * mn[j, 0] + dn[i, 1] * mn[j, 1] + dn[i, 2] * mn[j, 2]
                  + mn[i, 0] * dn[j, 0] + mn[i, 1] * dn[j, 1] + mn[i, 2] * dn[j, 2])
            cop[i, j] = abs(rp) < ctol
    return dn, par, cop


@jit
def slice_means(es, h, S):  # pragma: no cover - compiled
    """Event count (S,) and mean bearing (S, 3) of every slice."""
    cnt = np.zeros(S)
    hb = np.zeros((S, 3))
    for e in range(es.shape[0]):
        s = es[e]
        cnt[s] += 1.0
        for k in range(3):
            hb[s, k] += h[e, k]
    for s in range(S):
        if cnt[s] > 0.0:
            for k in range(3):
                hb[s, k] /= cnt[s]
    return cnt, hb


@jit
def verdict_terms(D, Mo, sl, N, es, h, inl, R, t):  # pragma: no cover - compiled
    """The quantities of the solvers' pose verdict over the events of the slices ``inl``: events
    (count), fraction in front, sum of squared normalised distances to the projected lines, the
    plane fits' squared distances and degrees of freedom (``fit_noise``), and the median distance
    of the events' points from the camera (``event_depth``)."""
    S = sl.shape[0]
    E = es.shape[0]
    lam = np.empty(E)
    cnt = np.zeros(S)
    n_ev = 0
    front = 0
    sse = 0.0
    fit = 0.0
    a = np.empty(3)
    l = np.empty(3)
    for e in range(E):
        s = es[e]
        if not inl[s]:
            continue
        cnt[s] += 1.0
        d, m = D[sl[s]], Mo[sl[s]]
        for i in range(3):
            a[i] = R[i, 0] * d[0] + R[i, 1] * d[1] + R[i, 2] * d[2]
        for i in range(3):
            l[i] = R[i, 0] * m[0] + R[i, 1] * m[1] + R[i, 2] * m[2]
        l0 = l[0] + t[1] * a[2] - t[2] * a[1]
        l1 = l[1] + t[2] * a[0] - t[0] * a[2]
        l2 = l[2] + t[0] * a[1] - t[1] * a[0]
        he = h[e]
        num = he[0] * l0 + he[1] * l1 + he[2] * l2
        rho2 = l0 * l0 + l1 * l1
        sse += num * num / rho2 if rho2 > 0.0 else np.inf
        x0 = he[1] * a[2] - he[2] * a[1]
        x1 = he[2] * a[0] - he[0] * a[2]
        x2 = he[0] * a[1] - he[1] * a[0]
        q = l0 * x0 + l1 * x1 + l2 * x2
        if q > 0.0:
            front += 1
        hxa2 = x0 * x0 + x1 * x1 + x2 * x2
        lam[n_ev] = abs(q / max(hxa2, 1e-300)) * np.sqrt(he[0] * he[0] + he[1] * he[1] + he[2] * he[2])
        n = N[s]
        fd = (he[0] * n[0] + he[1] * n[1] + he[2] * n[2]) / np.sqrt(n[0] * n[0] + n[1] * n[1])
        fit += fd * fd
        n_ev += 1
    dof = 0.0
    for s in range(S):
        dof += max(cnt[s] - 2.0, 0.0)
    depth = np.median(lam[:n_ev]) if n_ev > 0 else np.nan
    return n_ev, front / max(n_ev, 1), sse, fit, dof, depth


@jit
def _slice_events_score(R, t, d, m, hs, lo, hi, f2, thr2, half):  # pragma: no cover - compiled
    """A slice's MSAC share from its events ``hs[lo:hi]``: each event's squared pixel distance to the
    projected line, truncated at ``thr2``, an event behind the camera (its point on the line) an
    outlier; the slice is an inlier when more than ``half`` of its events are. Returns ``(share,
    inlier)``: the truncated sum for an inlier slice, ``thr2`` per event otherwise."""
    a0 = R[0, 0] * d[0] + R[0, 1] * d[1] + R[0, 2] * d[2]
    a1 = R[1, 0] * d[0] + R[1, 1] * d[1] + R[1, 2] * d[2]
    a2 = R[2, 0] * d[0] + R[2, 1] * d[1] + R[2, 2] * d[2]
    l0 = R[0, 0] * m[0] + R[0, 1] * m[1] + R[0, 2] * m[2] + t[1] * a2 - t[2] * a1
    l1 = R[1, 0] * m[0] + R[1, 1] * m[1] + R[1, 2] * m[2] + t[2] * a0 - t[0] * a2
    l2 = R[2, 0] * m[0] + R[2, 1] * m[1] + R[2, 2] * m[2] + t[0] * a1 - t[1] * a0
    rho2 = l0 * l0 + l1 * l1
    k = hi - lo
    if not rho2 > 0.0:
        return thr2 * k, False
    sc = np.sqrt(f2 / rho2)
    g0, g1, g2 = l0 * sc, l1 * sc, l2 * sc
    c0 = a1 * l2 - a2 * l1
    c1 = a2 * l0 - a0 * l2
    c2 = a0 * l1 - a1 * l0
    tot = 0.0
    n_ok = 0
    for e in range(lo, hi):
        num = hs[e, 0] * g0 + hs[e, 1] * g1 + hs[e, 2] * g2
        q = num * num
        if q < thr2 and hs[e, 0] * c0 + hs[e, 1] * c1 + hs[e, 2] * c2 > 0.0:
            tot += q
            n_ok += 1
        else:
            tot += thr2
    if n_ok > half * k:
        return tot, True
    return thr2 * k, False


@jit
def event_score(D, Mo, sl, hs, off, R, t, thr2, f2, half, inl):  # pragma: no cover - compiled
    """MSAC score over events of one pose (:func:`_slice_events_score` per slice; events grouped by
    slice: ``hs[off[s]:off[s + 1]]``), the slice inlier mask ``inl`` (S,, filled) and the inlier count."""
    total = 0.0
    n_in = 0
    for s in range(sl.shape[0]):
        sh, ok = _slice_events_score(R, t, D[sl[s]], Mo[sl[s]], hs, off[s], off[s + 1], f2, thr2, half)
        inl[s] = ok and off[s + 1] > off[s]
        total += sh
        n_in += inl[s]
    return total, n_in


@jit
def event_scores(D, Mo, sl, hs, off, Rs, ts, thr2, f2, half):  # pragma: no cover - compiled
    """:func:`event_score` of every candidate ``Rs`` (K, 3, 3), ``ts`` (K, 3): scores (K,), inlier counts (K,)."""
    K = Rs.shape[0]
    out = np.empty(K)
    n_in = np.zeros(K, np.int64)
    inl = np.empty(sl.shape[0], dtype=np.bool_)
    for k in range(K):
        out[k], n_in[k] = event_score(D, Mo, sl, hs, off, Rs[k], ts[k], thr2, f2, half, inl)
    return out, n_in


@jit
def pose_local_opt(D, Mo, sl, G, hs, off, R, t, thr2, f2, half, focal, steps, rounds):  # pragma: no cover
    """Local optimisation of one candidate: scored (:func:`event_score`), then up to ``rounds`` times
    :func:`pose_gauss_newton` (``steps`` steps, pixels through ``focal``) on its inlier slices and
    re-scored, kept while the score decreases, stopped when the inliers no longer change or span fewer
    than 3 lines. Returns ``R, t, score, inl`` (S,) and the refinements run."""
    S, L = sl.shape[0], D.shape[0]
    inl = np.zeros(S, dtype=np.bool_)
    inl2 = np.zeros(S, dtype=np.bool_)
    seen = np.zeros(L, dtype=np.bool_)
    score, _ = event_score(D, Mo, sl, hs, off, R, t, thr2, f2, half, inl)
    R = R.copy()
    t = t.copy()
    n_ref = 0
    for _ in range(rounds):
        seen[:] = False
        n_lines = 0
        for s in range(S):
            if inl[s] and not seen[sl[s]]:
                seen[sl[s]] = True
                n_lines += 1
        if n_lines < 3:
            break
        R2, t2, _, _ = pose_gauss_newton(D, Mo, sl, G, inl, R, t, focal, steps)
        n_ref += 1
        s2, _ = event_score(D, Mo, sl, hs, off, R2, t2, thr2, f2, half, inl2)
        if not s2 < score:
            break
        same = True
        for s in range(S):
            if inl2[s] != inl[s]:
                same = False
            inl[s] = inl2[s]
        R, t, score = R2, t2, s2
        if same:  # the same inliers: refining again returns the same optimum
            break
    return R, t, score, inl, n_ref


@jit
def pose_bounds(JtJ, s2, R, t):  # pragma: no cover - compiled
    """Covariance ``s2 (J'J)^-1`` (6, 6) of ``(delta, t)`` and its 3-sigma bounds: of the rotation
    (degrees) and of the camera centre ``c = -R' t`` (``dc = -R' ([t]x delta + dt)``, world units);
    ``inf`` (and an ``inf`` covariance) when ``J'J`` is singular, as ``pose_verdict``."""
    w, V = np.linalg.eigh(JtJ)
    cov = np.full((6, 6), np.inf)
    if not (np.all(np.isfinite(w)) and w[0] > 1e-13 * max(w[5], 1e-300)):
        return cov, np.inf, np.inf
    for i in range(6):
        for j in range(6):
            acc = 0.0
            for k in range(6):
                acc += V[i, k] * V[j, k] / w[k]
            cov[i, j] = s2 * acc
    Cr = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            Cr[i, j] = cov[i, j]
    rb = np.degrees(3.0 * np.sqrt(max(eigh3(Cr)[0][2], 0.0)))
    # Jc = -R' [T | I] with T's rows e_i x t
    T = np.zeros((3, 6))
    T[0, 1], T[0, 2] = -t[2], t[1]
    T[1, 0], T[1, 2] = t[2], -t[0]
    T[2, 0], T[2, 1] = -t[1], t[0]
    for i in range(3):
        T[i, 3 + i] = 1.0
    Jc = np.empty((3, 6))
    for i in range(3):
        for j in range(6):
            Jc[i, j] = -(R[0, i] * T[0, j] + R[1, i] * T[1, j] + R[2, i] * T[2, j])
    Cc = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for a in range(6):
                for b in range(6):
                    acc += Jc[i, a] * cov[a, b] * Jc[j, b]
            Cc[i, j] = acc
    tb = 3.0 * np.sqrt(max(eigh3(Cc)[0][2], 0.0))
    return cov, rb, tb
