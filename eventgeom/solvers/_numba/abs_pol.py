"""Compiled kernels of the polynomial pose solvers' wrappers: per-slice arrays (:func:`pol_slice_arrays`)
and the candidates from the Cayley roots (:func:`pol_candidates`: rotation, root polish, mirrors, translation,
cost, verification, dedup, sort). The pipeline: ``notes/abs_pol.md``.
"""

from __future__ import annotations

import numpy as np

from .linalg import eigh3, jit, mm3, svals3

__all__ = ["pol_candidates", "pol_slice_arrays", "p3l_rotations", "p3l_rotations_batch", "real_poly_roots",
           "P3L_WORK"]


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


# ---------------------------------------------------------------------------- three slices, univariate
@jit
def _frame_to(u, axis, Q):  # pragma: no cover - compiled
    """A rotation ``Q`` (3, 3, filled) with ``Q u = |u| e_axis`` (axis 0: e_x, 2: e_z); rows orthonormal."""
    nu = np.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    z0, z1, z2 = u[0] / nu, u[1] / nu, u[2] / nu
    # a helper axis least aligned with u
    if abs(z0) <= abs(z1) and abs(z0) <= abs(z2):
        h0, h1, h2 = 1.0, 0.0, 0.0
    elif abs(z1) <= abs(z2):
        h0, h1, h2 = 0.0, 1.0, 0.0
    else:
        h0, h1, h2 = 0.0, 0.0, 1.0
    x0, x1, x2 = h1 * z2 - h2 * z1, h2 * z0 - h0 * z2, h0 * z1 - h1 * z0
    nx = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    x0, x1, x2 = x0 / nx, x1 / nx, x2 / nx
    y0, y1, y2 = z1 * x2 - z2 * x1, z2 * x0 - z0 * x2, z0 * x1 - z1 * x0  # z x x
    if axis == 2:  # rows x, y, z (right-handed: x cross y = z)
        Q[0, 0], Q[0, 1], Q[0, 2] = x0, x1, x2
        Q[1, 0], Q[1, 1], Q[1, 2] = y0, y1, y2
        Q[2, 0], Q[2, 1], Q[2, 2] = z0, z1, z2
    else:  # rows z, x, y (cyclic: still right-handed), u -> e_x
        Q[0, 0], Q[0, 1], Q[0, 2] = z0, z1, z2
        Q[1, 0], Q[1, 1], Q[1, 2] = x0, x1, x2
        Q[2, 0], Q[2, 1], Q[2, 2] = y0, y1, y2


@jit
def _peval(c, deg, x):  # pragma: no cover - compiled
    """``sum_k c[k] x^k`` (Horner)."""
    v = c[deg]
    for k in range(deg - 1, -1, -1):
        v = v * x + c[k]
    return v


@jit
def _sign_changes(seq, degs, m, x):  # pragma: no cover - compiled
    """Sign changes of the Sturm chain ``seq[:m]`` (ascending coefficients, degrees ``degs``) at ``x``."""
    cnt = 0
    last = 0.0
    for i in range(m):
        v = _peval(seq[i], degs[i], x)
        if v != 0.0:
            if last != 0.0 and (v > 0.0) != (last > 0.0):
                cnt += 1
            last = v
    return cnt


@jit
def real_poly_roots(c, deg, out):  # pragma: no cover - compiled
    """Real roots of ``sum_k c[k] x^k`` (``deg <= 8``, ``c[deg] != 0``) into ``out``; returns how many.

    Sturm chain isolation by bisection inside Fujiwara's bound, then safeguarded Newton (bisection
    fallback) in each isolating interval, to ~1e-15 relative."""
    seq = np.zeros((10, 9))
    degs = np.zeros(9, dtype=np.int64)
    st_a = np.empty(64)
    st_b = np.empty(64)
    st_va = np.empty(64, dtype=np.int64)
    st_vb = np.empty(64, dtype=np.int64)
    st_d = np.empty(64, dtype=np.int64)
    return _real_poly_roots(c, deg, out, seq, degs, st_a, st_b, st_va, st_vb, st_d)


@jit
def _real_poly_roots(c, deg, out, seq, degs, st_a, st_b, st_va, st_vb, st_d):  # pragma: no cover - compiled
    """:func:`real_poly_roots` with its work arrays: ``seq`` (>= deg + 2, >= deg + 1; the last row a
    scratch row), ``degs`` (>= deg + 1), the interval stacks (64,)."""
    lead = c[deg]
    bound = 0.0
    for k in range(deg + 1):
        seq[0, k] = c[k] / lead
    for k in range(deg):  # Fujiwara: 2 max(|c_(n-j)|^(1/j), |c_0 / 2|^(1/n))
        j = deg - k
        v = abs(seq[0, k])
        if k == 0:
            v = 0.5 * v
        if v > 0.0:
            bound = max(bound, v ** (1.0 / j))
    bound = 2.0 * bound * (1.0 + 1e-12) + 1e-300
    degs[0] = deg
    for k in range(1, deg + 1):
        seq[1, k - 1] = k * seq[0, k]
    degs[1] = deg - 1
    m = 2
    scale = 0.0
    for k in range(deg + 1):
        scale = max(scale, abs(seq[0, k]))
    a = seq[seq.shape[0] - 1]
    while degs[m - 1] > 0:  # remainder chain: seq[m] = -rem(seq[m-2], seq[m-1])
        da, db = degs[m - 2], degs[m - 1]
        for j in range(da + 1):
            a[j] = seq[m - 2, j]
        b = seq[m - 1]
        for k in range(da - db, -1, -1):
            q = a[k + db] / b[db]
            for j in range(db + 1):
                a[k + j] -= q * b[j]
        dr = db - 1
        mx = 0.0
        for j in range(db):
            mx = max(mx, abs(a[j]))
        if mx <= 1e-13 * max(scale, 1e-300):  # multiple roots: stop the chain (gcd reached)
            break
        while dr > 0 and abs(a[dr]) <= 1e-14 * mx:
            dr -= 1
        for j in range(dr + 1):
            seq[m, j] = -a[j]
        degs[m] = dr
        m += 1
    n_out = 0
    st_a[0], st_b[0] = -bound, bound
    # the chain's signs at -inf and +inf from its leading coefficients (all roots lie inside the bound)
    vlo = vhi = 0
    slo = shi = 0.0
    for i in range(m):
        lc = seq[i, degs[i]]
        lo_ = -lc if degs[i] % 2 == 1 else lc
        if slo != 0.0 and (lo_ > 0.0) != (slo > 0.0):
            vlo += 1
        if shi != 0.0 and (lc > 0.0) != (shi > 0.0):
            vhi += 1
        slo, shi = lo_, lc
    st_va[0], st_vb[0], st_d[0] = vlo, vhi, 0
    top = 1
    while top > 0:
        top -= 1
        a, b, va, vb, dep = st_a[top], st_b[top], st_va[top], st_vb[top], st_d[top]
        nr = va - vb
        if nr <= 0:
            continue
        fa = _peval(seq[0], deg, a)
        fb = _peval(seq[0], deg, b)
        tiny = b - a <= 1e-13 * max(abs(a), abs(b), 1.0)
        if tiny or dep >= 60 or top >= 62:  # a cluster (multiple root): its midpoint
            if n_out < out.shape[0]:
                out[n_out] = 0.5 * (a + b)
                n_out += 1
            continue
        if nr == 1 and fa != 0.0 and fb != 0.0 and (fa > 0.0) != (fb > 0.0):
            # one simple root in (a, b): Newton kept inside the bracket, bisection otherwise
            lo, hi = (a, b) if fa < 0.0 else (b, a)
            x = a - fa * (b - a) / (fb - fa)  # secant start
            if not a < x < b:
                x = 0.5 * (a + b)
            close = False
            for _ in range(60):
                f = seq[0, deg]
                df = 0.0
                for k in range(deg - 1, -1, -1):
                    df = df * x + f
                    f = f * x + seq[0, k]
                if f == 0.0:
                    break
                if f < 0.0:
                    lo = x
                else:
                    hi = x
                dx = f / df if df != 0.0 else np.inf
                if close or abs(dx) <= 1e-15 * max(abs(x), 1.0):
                    # one Newton step after a step below 1e-9 (quadratic convergence: ~1e-16)
                    if abs(dx) < 1e-6 * max(abs(x), 1.0):
                        x -= dx
                    break
                xn = x - dx
                if not (min(lo, hi) < xn < max(lo, hi)):
                    xn = 0.5 * (lo + hi)
                step = abs(xn - x)
                x = xn
                if step <= 1e-9 * max(abs(x), 1.0) or abs(hi - lo) <= 1e-15 * max(abs(x), 1.0):
                    close = True
            if n_out < out.shape[0]:
                out[n_out] = x
                n_out += 1
            continue
        if nr == 1 and fb == 0.0:
            if n_out < out.shape[0]:
                out[n_out] = b
                n_out += 1
            continue
        mid = 0.5 * (a + b)
        vm = _sign_changes(seq, degs, m, mid)
        st_a[top], st_b[top], st_va[top], st_vb[top], st_d[top] = a, mid, va, vm, dep + 1
        top += 1
        st_a[top], st_b[top], st_va[top], st_vb[top], st_d[top] = mid, b, vm, vb, dep + 1
        top += 1
    return n_out


@jit
def _p3l_poly(A2, A3, ca, sa, P, w_coef):  # pragma: no cover - compiled
    """Degree-8 polynomial ``P`` (9,) in ``x = tan(gamma / 2)``, ``alpha = alpha0 + gamma``
    (``ca, sa`` = cos, sin of ``alpha0``), and the quartic coefficients ``w_coef`` (3, 5) of
    ``w(x) = g_2(x) x g_3(x)``; ``g_i(x) = (1 - x^2, 2x, 1 + x^2) A_i'`` with ``A_i'`` the rows of
    ``A_i`` turned by ``alpha0``."""
    g = np.empty((2, 3, 3))  # (equation, power of x, component)
    for e in range(2):
        A = A2 if e == 0 else A3
        for j in range(3):
            r0 = ca * A[0, j] + sa * A[1, j]
            r1 = -sa * A[0, j] + ca * A[1, j]
            r2 = A[2, j]
            g[e, 0, j] = r0 + r2
            g[e, 1, j] = 2.0 * r1
            g[e, 2, j] = r2 - r0
    for k in range(3):
        for p in range(5):
            w_coef[k, p] = 0.0
    for p in range(3):
        for q in range(3):
            u, v = g[0, p], g[1, q]
            w_coef[0, p + q] += u[1] * v[2] - u[2] * v[1]
            w_coef[1, p + q] += u[2] * v[0] - u[0] * v[2]
            w_coef[2, p + q] += u[0] * v[1] - u[1] * v[0]
    for k in range(9):
        P[k] = 0.0
    for p in range(5):
        for q in range(5):
            P[p + q] += w_coef[0, p] * w_coef[0, q] + w_coef[1, p] * w_coef[1, q] - w_coef[2, p] * w_coef[2, q]


@jit
def p3l_rotations(n, d, R_out):  # pragma: no cover - compiled
    """All real rotations ``R`` with ``n_i . (R d_i) = 0`` for three slices (rows of ``n``, ``d`` (3, 3))
    into ``R_out`` (>= 8, 3, 3); returns how many (0 for a degenerate triple). See :func:`_p3l`."""
    return _p3l(n, d, R_out, np.empty(P3L_WORK), np.empty(P3L_WORK, dtype=np.int64))


#: Length of the work arrays (float and int) of :func:`_p3l`.
P3L_WORK = 512


@jit
def _p3l(n, d, R_out, work, istack):  # pragma: no cover - compiled
    """All real rotations ``R`` with ``n_i . (R d_i) = 0`` for three slices (rows of ``n``, ``d`` (3, 3))
    into ``R_out`` (>= 8, 3, 3); returns how many (0 for a degenerate triple).

    ``R = Q_n' Rz(alpha) Rx(beta) Q_d`` (``Q_n n_1 ~ e_z``, ``Q_d d_1 ~ e_x``) satisfies the first
    equation for every ``alpha, beta``; the other two are bilinear in ``(cos, sin, 1)`` of
    ``alpha`` and of ``beta``; eliminating ``beta`` leaves a degree-8 polynomial in
    ``tan((alpha - alpha0) / 2)`` (the 8 solutions), solved by :func:`real_poly_roots`."""
    par = True  # three parallel directions: a one-parameter family of rotations, no isolated solution
    n0 = np.sqrt(d[0, 0] ** 2 + d[0, 1] ** 2 + d[0, 2] ** 2)
    for i in range(1, 3):
        c0 = d[0, 1] * d[i, 2] - d[0, 2] * d[i, 1]
        c1 = d[0, 2] * d[i, 0] - d[0, 0] * d[i, 2]
        c2 = d[0, 0] * d[i, 1] - d[0, 1] * d[i, 0]
        ni = np.sqrt(d[i, 0] ** 2 + d[i, 1] ** 2 + d[i, 2] ** 2)
        par = par and np.sqrt(c0 * c0 + c1 * c1 + c2 * c2) <= 1e-9 * n0 * ni
    if par:
        return 0
    Qn = work[300:309].reshape((3, 3))
    Qd = work[309:318].reshape((3, 3))
    _frame_to(n[0], 2, Qn)
    _frame_to(d[0], 0, Qd)
    As = work[0:18].reshape((2, 3, 3))
    P = work[18:27]
    wc = work[27:42].reshape((3, 5))
    roots = work[42:50]
    seq = work[50:140].reshape((10, 9))
    st_a = work[140:204]
    st_b = work[204:268]
    fwork = work[268:300]
    for e in range(2):
        i = e + 1
        nx = Qn[0, 0] * n[i, 0] + Qn[0, 1] * n[i, 1] + Qn[0, 2] * n[i, 2]
        ny = Qn[1, 0] * n[i, 0] + Qn[1, 1] * n[i, 1] + Qn[1, 2] * n[i, 2]
        nz = Qn[2, 0] * n[i, 0] + Qn[2, 1] * n[i, 1] + Qn[2, 2] * n[i, 2]
        dx = Qd[0, 0] * d[i, 0] + Qd[0, 1] * d[i, 1] + Qd[0, 2] * d[i, 2]
        dy = Qd[1, 0] * d[i, 0] + Qd[1, 1] * d[i, 1] + Qd[1, 2] * d[i, 2]
        dz = Qd[2, 0] * d[i, 0] + Qd[2, 1] * d[i, 1] + Qd[2, 2] * d[i, 2]
        A = As[e]
        A[0, 0], A[0, 1], A[0, 2] = ny * dy, -ny * dz, nx * dx
        A[1, 0], A[1, 1], A[1, 2] = -nx * dy, nx * dz, ny * dx
        A[2, 0], A[2, 1], A[2, 2] = nz * dz, nz * dy, 0.0
    ca, sa = 1.0, 0.0
    for attempt in range(2):  # a root near gamma = 180 deg (tiny leading term): turn alpha0 by 90 deg
        if attempt == 1:
            ca, sa = 0.0, 1.0
        _p3l_poly(As[0], As[1], ca, sa, P, wc)
        mx = 0.0
        for k in range(9):
            mx = max(mx, abs(P[k]))
        if not (mx > 0.0 and np.isfinite(mx)):
            return 0
        if abs(P[8]) > 1e-6 * mx:
            break
    deg = 8
    while deg > 0 and abs(P[deg]) <= 1e-12 * mx:
        deg -= 1
    if deg == 0:
        return 0
    nr = _real_poly_roots(P, deg, roots, seq, istack[192:201], st_a, st_b, istack[0:64], istack[64:128],
                          istack[128:192])
    cnt = 0
    T = fwork[0:9].reshape((3, 3))
    for q in range(nr):
        x = roots[q]
        w0 = _peval(wc[0], 4, x)
        w1 = _peval(wc[1], 4, x)
        w2 = _peval(wc[2], 4, x)
        rho = np.sqrt(w0 * w0 + w1 * w1)
        if not (rho > 1e-9 * (abs(w2) + rho)) or w2 == 0.0:  # both equations vanish: no beta
            continue
        sg = 1.0 if w2 > 0.0 else -1.0
        cb, sb = sg * w0 / rho, sg * w1 / rho
        den = 1.0 + x * x
        cg, sg_ = (1.0 - x * x) / den, 2.0 * x / den
        c_a, s_a = ca * cg - sa * sg_, sa * cg + ca * sg_
        if cnt >= R_out.shape[0]:
            break
        # T = Rz(alpha) Rx(beta) Qd (rows of Rz Rx: (c_a, -s_a cb, s_a sb), (s_a, c_a cb, -c_a sb), (0, sb, cb))
        for j in range(3):
            T[0, j] = c_a * Qd[0, j] - s_a * cb * Qd[1, j] + s_a * sb * Qd[2, j]
            T[1, j] = s_a * Qd[0, j] + c_a * cb * Qd[1, j] - c_a * sb * Qd[2, j]
            T[2, j] = sb * Qd[1, j] + cb * Qd[2, j]
        for i in range(3):  # R = Qn' T
            for j in range(3):
                R_out[cnt, i, j] = Qn[0, i] * T[0, j] + Qn[1, i] * T[1, j] + Qn[2, i] * T[2, j]
        cnt += 1
    return cnt


@jit
def p3l_rotations_batch(D, sl, N, samples):  # pragma: no cover - compiled
    """:func:`p3l_rotations` of every sample ``samples`` (B, 3) of slice indices (``D`` (L, 3) line
    directions, ``sl`` (S,) slice -> line, ``N`` (S, 3) slice normals): ``R`` (B, 8, 3, 3) and the
    count (B,) of each."""
    B = samples.shape[0]
    R = np.zeros((B, 8, 3, 3))
    cnt = np.zeros(B, dtype=np.int64)
    n = np.empty((3, 3))
    d = np.empty((3, 3))
    work = np.empty(P3L_WORK)
    iwork = np.empty(P3L_WORK, dtype=np.int64)
    for b in range(B):
        for i in range(3):
            s = samples[b, i]
            for j in range(3):
                n[i, j] = N[s, j]
                d[i, j] = D[sl[s], j]
        cnt[b] = _p3l(n, d, R[b], work, iwork)
    return R, cnt
