"""The three-slice rotation solver of the robust sampler: the orthogonality of three slices reduced to one
degree-8 polynomial in one angle (:func:`p3l_rotations`, :func:`p3l_rotations_batch`), whose real roots
:func:`real_poly_roots` finds by Sturm sequences and bisection, then a secant polish. Same rotations as the
template solver ``abs_pol_minimal``, without its translations and costs: ``notes/robust.md``.
"""

from __future__ import annotations

import numpy as np

from .linalg import jit

__all__ = ["p3l_rotations", "p3l_rotations_batch", "real_poly_roots", "P3L_WORK"]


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
