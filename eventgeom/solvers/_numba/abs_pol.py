"""Compiled kernels of the polynomial pose solvers' wrappers: per-slice arrays (:func:`pol_slice_arrays`)
and the candidates from the Cayley roots (:func:`pol_candidates`: rotation, root polish, mirrors, translation,
cost, verification, dedup, sort). The pipeline: ``notes/abs_pol.md``.
"""

from __future__ import annotations

import numpy as np

from .linalg import eigh3, jit, mm3, svals3

__all__ = ["pol_candidates", "pol_slice_arrays"]


@jit
def _solve3(A, b):  # pragma: no cover - compiled
    """``A x = b`` for one 3x3 system by the adjugate (inf/NaN when singular)."""
    c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    c01 = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    c02 = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    det = A[0, 0] * c00 + A[0, 1] * c01 + A[0, 2] * c02
    x = np.empty(3)
    x[0] = (c00 * b[0] + (A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]) * b[1]
            + (A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]) * b[2]) / det
    x[1] = (c01 * b[0] + (A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]) * b[1]
            + (A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]) * b[2]) / det
    x[2] = (c02 * b[0] + (A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]) * b[1]
            + (A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]) * b[2]) / det
    return x


@jit
def _exp_left(phi, R):  # pragma: no cover - compiled
    """``exp([phi]x) R`` (Rodrigues in half angles: exact near zero)."""
    th2 = phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2]
    th = np.sqrt(th2)
    q = np.sin(0.5 * th) / th if th > 0 else 0.5
    a = 2.0 * q * np.cos(0.5 * th)
    b = 2.0 * q * q
    E = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            E[i, j] = b * phi[i] * phi[j] + (1.0 - b * th2 if i == j else 0.0)
    E[0, 1] -= a * phi[2]
    E[1, 0] += a * phi[2]
    E[0, 2] += a * phi[1]
    E[2, 0] -= a * phi[1]
    E[1, 2] -= a * phi[0]
    E[2, 1] += a * phi[0]
    return mm3(E, R)


@jit
def _cayley_R(s):  # pragma: no cover - compiled
    """Rotation of finite Cayley parameters ``s`` (3,), huge ones included (no overflow)."""
    r = max(abs(s[0]), abs(s[1]), abs(s[2]), 1.0)
    c = r * np.sqrt((s[0] / r) ** 2 + (s[1] / r) ** 2 + (s[2] / r) ** 2 + (1.0 / r) ** 2)  # sqrt(1 + s's)
    u = s / c
    v = u / c
    uu = u[0] * u[0] + u[1] * u[1] + u[2] * u[2]
    R = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            R[i, j] = 2.0 * u[i] * u[j] + (1.0 - 2.0 * uu if i == j else 0.0)
    R[0, 1] -= 2.0 * v[2]
    R[1, 0] += 2.0 * v[2]
    R[0, 2] += 2.0 * v[1]
    R[2, 0] -= 2.0 * v[1]
    R[1, 2] -= 2.0 * v[0]
    R[2, 1] += 2.0 * v[0]
    return R


@jit
def _polish(R, d, n, W, steps, weighted):  # pragma: no cover - compiled
    """Gauss-Newton on ``r_s = n_s . (R d_s)`` (weights ``1 / |W_s' R d_s|^2`` when ``weighted``),
    update ``R <- exp(-[delta]x) R``; slices with ``n_s = 0`` (padding) drop out."""
    S = d.shape[0]
    wt = np.empty(S)
    J = np.empty((S, 3))
    r = np.empty(S)
    for _ in range(steps):
        wmax = 0.0
        for s in range(S):
            a0 = R[0, 0] * d[s, 0] + R[0, 1] * d[s, 1] + R[0, 2] * d[s, 2]
            a1 = R[1, 0] * d[s, 0] + R[1, 1] * d[s, 1] + R[1, 2] * d[s, 2]
            a2 = R[2, 0] * d[s, 0] + R[2, 1] * d[s, 1] + R[2, 2] * d[s, 2]
            J[s, 0] = a1 * n[s, 2] - a2 * n[s, 1]  # a x n
            J[s, 1] = a2 * n[s, 0] - a0 * n[s, 2]
            J[s, 2] = a0 * n[s, 1] - a1 * n[s, 0]
            r[s] = a0 * n[s, 0] + a1 * n[s, 1] + a2 * n[s, 2]
            if weighted:
                v0 = W[s, 0, 0] * a0 + W[s, 1, 0] * a1 + W[s, 2, 0] * a2
                v1 = W[s, 0, 1] * a0 + W[s, 1, 1] * a1 + W[s, 2, 1] * a2
                var = v0 * v0 + v1 * v1
                wt[s] = 1.0 / var if var > 0 else 0.0
                wmax = max(wmax, wt[s])
            else:
                wt[s] = 1.0
        if weighted:
            wmax = max(wmax, 1e-300)
            for s in range(S):
                wt[s] /= wmax
        N = np.zeros((3, 3))
        g = np.zeros(3)
        for s in range(S):
            for i in range(3):
                g[i] += wt[s] * J[s, i] * r[s]
                for j in range(3):
                    N[i, j] += wt[s] * J[s, i] * J[s, j]
        reg = 1e-12 * (N[0, 0] + N[1, 1] + N[2, 2]) + 1e-300
        for i in range(3):
            N[i, i] += reg
        R = _exp_left(-_solve3(N, g), R)
    return R


@jit
def _translation_cost(R, d, m, n, G, W, w2, out_orth, out_var):  # pragma: no cover - compiled
    """Least-squares ``t``, pose cost and condition of the ``t`` rows for one candidate ``R``.

    The three rows ``G_s [a_s]x t = G_s b_s`` per slice (``a = R d_s``, ``b = R m_s``, ``G_s' G_s``
    the slice's event scatter) stand exactly for all its events' collinearity rows. Normal
    equations with a tiny Tikhonov term (finite ``t`` for a singular system) and one step of
    iterative refinement. Fills ``out_orth`` (``n_s . a_s``) and ``out_var`` (``|W_s' a_s|^2``).
    """
    S = d.shape[0]
    A = np.empty((S, 3, 3))  # rows G_s_i x a (so that row . t = G_s_i . (a x t))
    y = np.empty((S, 3))  # G_s b
    a = np.empty((S, 3))
    b = np.empty((S, 3))
    N = np.zeros((3, 3))
    g = np.zeros(3)
    for s in range(S):
        for i in range(3):
            a[s, i] = R[i, 0] * d[s, 0] + R[i, 1] * d[s, 1] + R[i, 2] * d[s, 2]
            b[s, i] = R[i, 0] * m[s, 0] + R[i, 1] * m[s, 1] + R[i, 2] * m[s, 2]
        for i in range(3):
            Gi = G[s, i]
            A[s, i, 0] = Gi[1] * a[s, 2] - Gi[2] * a[s, 1]
            A[s, i, 1] = Gi[2] * a[s, 0] - Gi[0] * a[s, 2]
            A[s, i, 2] = Gi[0] * a[s, 1] - Gi[1] * a[s, 0]
            y[s, i] = Gi[0] * b[s, 0] + Gi[1] * b[s, 1] + Gi[2] * b[s, 2]
            for j in range(3):
                g[j] += A[s, i, j] * y[s, i]
                for k in range(3):
                    N[j, k] += A[s, i, j] * A[s, i, k]
        out_orth[s] = n[s, 0] * a[s, 0] + n[s, 1] * a[s, 1] + n[s, 2] * a[s, 2]
        v0 = W[s, 0, 0] * a[s, 0] + W[s, 1, 0] * a[s, 1] + W[s, 2, 0] * a[s, 2]
        v1 = W[s, 0, 1] * a[s, 0] + W[s, 1, 1] * a[s, 1] + W[s, 2, 1] * a[s, 2]
        out_var[s] = v0 * v0 + v1 * v1
    ev = eigh3(N)[0]
    cond = np.sqrt(ev[2] / ev[0]) if ev[0] > 0 else np.inf
    Nr = N.copy()
    reg = 1e-14 * max(ev[2], 0.0) + 1e-300
    for i in range(3):
        Nr[i, i] += reg
    t = _solve3(Nr, g)
    res = np.zeros(3)  # one step of iterative refinement with the explicit rows
    for s in range(S):
        for i in range(3):
            e = y[s, i] - (A[s, i, 0] * t[0] + A[s, i, 1] * t[1] + A[s, i, 2] * t[2])
            for j in range(3):
                res[j] += A[s, i, j] * e
    t = t + _solve3(Nr, res)
    cost = 0.0
    for s in range(S):
        num = 0.0
        for i in range(3):
            e = y[s, i] - (A[s, i, 0] * t[0] + A[s, i, 1] * t[1] + A[s, i, 2] * t[2])  # G_s . l_s
            num += e * e
        l0 = b[s, 0] + (t[1] * a[s, 2] - t[2] * a[s, 1])
        l1 = b[s, 1] + (t[2] * a[s, 0] - t[0] * a[s, 2])
        den = l0 * l0 + l1 * l1
        cost += num / den if den > 0 else (np.inf if num > 0 else 0.0)
        cost += w2 * out_orth[s] * out_orth[s]
    return t, cost, cond


@jit
def pol_candidates(roots, frames, d, m, n, G, W, w2, imag_tol, n_fallback, polish_steps, weighted,
                   dedup_tol, large_root, sig2, chi2_redo, mirror_N, mirror):  # pragma: no cover - compiled
    """Candidates of the polynomial pose solvers from the complex Cayley roots of each frame.

    Parameters
    ----------
    roots : complex (B, F, N, 3)
        Roots of ``R Q_f'`` in frames ``frames`` (F, 3, 3).
        NaN: not computed (not real), inf: at infinity.
    d, m, n : (B, S, 3); G : (B, S, 3, 3); W : (B, S, 3, 2)
        Slice directions, moments, normals (zero rows pad), scatter roots, normal covariance roots.
    large_root : float
        A root larger than this (or at infinity, or no root at all) sets ``redo``.
    sig2 : (B,)
        Event noise variance estimates; where ``>= 0`` the best candidate is verified: a mean
        normalised orthogonality chi^2 ``sum_s r_s^2 / (sig2 |W_s' R d_s|^2) / S``
        (over the slices with ``n_s != 0``) above ``chi2_redo``, or no valid candidate, sets ``redo``.
    mirror_N : (B, 3); mirror : bool (B,)
        Where ``mirror``, every candidate ``R`` also gives ``R Rot_N(180 deg)`` (``N = mirror_N``, then
        polished as the roots): the mirror pose of planar line directions, which the orthogonality
        residuals cannot tell apart.

    Returns
    -------
    R (B, K, 3, 3), t (B, K, 3), cost (B, K), valid (B, K), cond (B, K), n_real (B,), redo (B,)
        Best first by cost, valid first; ``K`` the largest number of valid candidates (>= 1). See
        :mod:`eventgeom.solvers.abs_pol` (steps 2-6 of its pipeline); ``redo``: the instance needs
        the second pass.
    """
    B, F, N = roots.shape[0], roots.shape[1], roots.shape[2]
    S = d.shape[1]
    K0 = F * N
    K = 2 * K0  # root candidates, then their mirrors
    R_out = np.zeros((B, K, 3, 3))
    t_out = np.zeros((B, K, 3))
    c_out = np.full((B, K), np.inf)
    v_out = np.zeros((B, K), dtype=np.bool_)
    k_out = np.full((B, K), np.inf)
    n_real = np.zeros(B, dtype=np.int64)
    redo = np.zeros(B, dtype=np.bool_)
    kmax = 0
    Rk = np.empty((K, 3, 3))
    tk = np.empty((K, 3))
    ck = np.empty(K)
    condk = np.empty(K)
    keep = np.empty(K, dtype=np.bool_)
    rel = np.empty(K)
    orth = np.empty((K, S))
    var = np.empty((K, S))
    sr = np.empty(3)
    for bi in range(B):
        # 3. real roots: relative imaginary part <= imag_tol, else the n_fallback most real ones
        nkeep = 0
        n_fin = 0
        for q in range(K0, K):
            keep[q] = False
            rel[q] = np.inf
        for f in range(F):
            for j in range(N):
                q = f * N + j
                im, re2, mag2 = 0.0, 0.0, 0.0
                fin = True
                for i in range(3):
                    z = roots[bi, f, j, i]
                    fin = fin and np.isfinite(z.real) and np.isfinite(z.imag)
                    if np.isinf(z.real) or np.isinf(z.imag):
                        redo[bi] = True
                    im = max(im, abs(z.imag))
                    re2 += z.real * z.real
                    mag2 += z.real * z.real + z.imag * z.imag
                if fin:
                    n_fin += 1
                    if mag2 > large_root * large_root:
                        redo[bi] = True
                rel[q] = im / (1.0 + np.sqrt(re2)) if fin else np.inf
                if not np.isfinite(rel[q]):
                    rel[q] = np.inf
                keep[q] = rel[q] <= imag_tol
                if keep[q]:
                    nkeep += 1
        if n_fin == 0:
            redo[bi] = True
        if nkeep == 0 and n_fallback > 0:
            order = np.argsort(rel[:K0], kind="mergesort")
            for q in order[:n_fallback]:
                keep[q] = np.isfinite(rel[q])
        Fm = np.empty((3, 3))
        for i in range(3):
            for j in range(3):
                Fm[i, j] = 2.0 * mirror_N[bi, i] * mirror_N[bi, j] - (1.0 if i == j else 0.0)
        # rotation, polish, translation and cost of every kept root (and of its mirror)
        for q in range(K):
            ck[q] = np.inf
            condk[q] = np.inf
            tk[q] = 0.0
            if q >= K0:
                keep[q] = mirror[bi] and keep[q - K0]
            if not keep[q]:
                Rk[q] = np.eye(3)
                continue
            if q >= K0:
                R = mm3(Rk[q - K0], Fm)
            else:
                f, j = q // N, q % N
                for i in range(3):
                    sr[i] = roots[bi, f, j, i].real
                R = mm3(_cayley_R(sr), frames[f])
            if polish_steps > 0:
                R = _polish(R, d[bi], n[bi], W[bi], polish_steps, weighted)
            if not np.all(np.isfinite(R)):
                keep[q] = False
                Rk[q] = np.eye(3)
                continue
            Rk[q] = R
            t, c, cd = _translation_cost(R, d[bi], m[bi], n[bi], G[bi], W[bi], w2, orth[q], var[q])
            tk[q], ck[q], condk[q] = t, c, cd
            keep[q] = np.isfinite(c)
            if not keep[q]:
                ck[q] = np.inf
        cnt = 0
        for q in range(K):
            if keep[q]:
                cnt += 1
        n_real[bi] = cnt
        # merge duplicates: drop a candidate within dedup_tol of a better kept one
        order = np.argsort(ck, kind="mergesort")
        dup = np.zeros(K, dtype=np.bool_)
        for ii in range(K):
            qi = order[ii]
            if not keep[qi]:
                continue
            for jj in range(ii):
                qj = order[jj]
                if not keep[qj]:
                    continue
                d2 = 0.0
                for r_ in range(3):
                    for c_ in range(3):
                        dd = Rk[qi, r_, c_] - Rk[qj, r_, c_]
                        d2 += dd * dd
                if d2 < dedup_tol * dedup_tol:
                    dup[qi] = True
                    break
        pos = 0
        for ii in range(K):
            q = order[ii]
            if keep[q] and not dup[q]:
                R_out[bi, pos], t_out[bi, pos], c_out[bi, pos] = Rk[q], tk[q], ck[q]
                v_out[bi, pos], k_out[bi, pos] = True, condk[q]
                if pos == 0 and sig2[bi] >= 0:  # verification of the best candidate
                    s2 = sig2[bi]
                    chi2, n_s = 0.0, 0
                    for si in range(S):
                        if n[bi, si, 0] != 0 or n[bi, si, 1] != 0 or n[bi, si, 2] != 0:
                            n_s += 1
                        if var[q, si] > 0:
                            chi2 += orth[q, si] * orth[q, si] / (var[q, si] * s2)
                    if not (chi2 / max(n_s, 1) <= chi2_redo):
                        redo[bi] = True
                pos += 1
        if pos == 0 and sig2[bi] >= 0:
            redo[bi] = True
        for ii in range(pos, K):
            R_out[bi, ii] = np.eye(3)
        kmax = max(kmax, pos)
    kmax = max(kmax, 1)  # trimmed to the widest instance
    return (R_out[:, :kmax], t_out[:, :kmax], c_out[:, :kmax], v_out[:, :kmax], k_out[:, :kmax], n_real,
            redo)


@jit
def pol_slice_arrays(D, Mo, sl, n, es, h, pos, with_sv):  # pragma: no cover - compiled
    """Per-slice arrays of the polynomial solvers (see ``abs_pol._slice_arrays``).

    ``pos`` (S_all,): the output row of each input slice, -1 to skip it (a batch that uses a few of
    many slices); ``S = pos.max() + 1`` rows. Returns ``d, m, n`` (S, 3), ``G`` (S, 3, 3), ``W``
    (S, 3, 2), plane-fit residuals (S,), degrees of freedom (S,) and, if ``with_sv`` (else zeros),
    the singular values of the directions ``d`` (3,) and of the normals of the slices with events
    (3,; zero padded).
    """
    S = 0
    for i in range(pos.shape[0]):
        S = max(S, pos[i] + 1)
    d = np.empty((S, 3))
    m = np.empty((S, 3))
    nn = np.empty((S, 3))
    H = np.zeros((S, 3, 3))
    cnt = np.zeros(S)
    for i in range(pos.shape[0]):
        s = pos[i]
        if s >= 0:
            d[s], m[s], nn[s] = D[sl[i]], Mo[sl[i]], n[i]
    for e in range(es.shape[0]):
        s = pos[es[e]]
        if s < 0:
            continue
        cnt[s] += 1.0
        for i in range(3):
            for j in range(3):
                H[s, i, j] += h[e, i] * h[e, j]
    G = np.empty((S, 3, 3))
    W = np.zeros((S, 3, 2))
    resid = np.empty(S)
    n_ev = 0
    for s in range(S):
        ev, U = eigh3(H[s])
        for i in range(3):
            r = np.sqrt(max(ev[i], 0.0))
            for j in range(3):
                G[s, i, j] = r * U[j, i]
        for q in range(2):
            lam = ev[q + 1]
            inv = 1.0 / lam if lam > 1e-12 * max(ev[2], 1e-300) else 0.0
            for j in range(3):
                W[s, j, q] = U[j, q + 1] * np.sqrt(inv)
        acc = 0.0
        for i in range(3):
            for j in range(3):
                acc += nn[s, i] * H[s, i, j] * nn[s, j]
        resid[s] = acc
        if cnt[s] > 0:
            n_ev += 1
    n_with = np.empty((n_ev, 3))
    q = 0
    for s in range(S):
        if cnt[s] > 0:
            n_with[q] = nn[s]
            q += 1
    sv_d = np.zeros(3)
    sv_n = np.zeros(3)
    if with_sv:
        sv_d = svals3(d)
        sv_n = svals3(n_with)
    return d, m, nn, G, W, resid, cnt - 2.0, sv_d, sv_n
