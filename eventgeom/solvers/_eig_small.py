"""Eigenvalues of small real non-symmetric matrices in compiled code, without LAPACK.

:func:`eigvals_small` (``A`` (n, n) float64 -> ``(w, ok)``: complex eigenvalues, success flag) is
LAPACK's ``dgeev`` path for eigenvalues only, transcribed into plain loops so that numba compiles it into
the caller (no external call, no BLAS, no allocation inside the iteration): 0. scaling by a power of 2
when ``max |a_ij|`` is outside ``[1e-100, 1e100]``; 1. balancing (``dgebal``, ``job = 'B'``);
2. Householder reduction to upper Hessenberg form (``dgehd2``); 3. Francis implicit double-shift QR on
the active window (``dlahqr``, ``wantt = wantz = false``) with the Ahues-Tisseur deflation test,
exceptional shifts and ``dlanv2`` for the final 2x2 blocks (complex-conjugate pairs exactly conjugate).

One algorithm in one file: the four LAPACK stages belong together, which is why this module is longer
than the house's ~500 lines. Meant for ``n`` up to a few dozen (the 8x8 and 27x27 action matrices of
:mod:`._gen`). Rationale, timings and implementation notes: ``notes/kernels.md``.
"""

from __future__ import annotations

import math

import numpy as np

from ._kernels import jit

__all__ = ["eigvals_small"]

_EPS = 2.220446049250313e-16  # dlamch('P'): eps * base
_SAFMIN = 2.2250738585072014e-308  # dlamch('S')
_SAFMN2 = 2.0 ** -485  # dlanv2: base ** int(log(safmin / eps) / log(base) / 2)
_SAFMX2 = 2.0 ** 485
_RFG_MIN = _SAFMIN / (0.5 * _EPS)  # dlarfg: dlamch('S') / dlamch('E')


@jit
def _norm2(a, b):  # pragma: no cover - compiled
    """``sqrt(a^2 + b^2)``; ``math.hypot`` (several times slower) only where squaring would
    overflow or lose digits to underflow."""
    t = a * a + b * b
    if 1e-290 < t < 1e290:
        return math.sqrt(t)
    return math.hypot(a, b)


@jit
def _reflector3(alpha, x1, x2):  # pragma: no cover - compiled
    """``dlarfg`` for a vector of length 3 (or 2, with ``x2 = 0``): ``(beta, tau, v1, v2)`` with
    ``(I - tau (1, v1, v2)' (1, v1, v2)) (alpha, x1, x2)' = (beta, 0, 0)'``."""
    if x1 == 0.0 and x2 == 0.0:
        return alpha, 0.0, 0.0, 0.0
    t = alpha * alpha + x1 * x1 + x2 * x2
    if 1e-290 < t < 1e290:
        beta = -math.copysign(math.sqrt(t), alpha)
    else:
        beta = -math.copysign(math.hypot(alpha, math.hypot(x1, x2)), alpha)
    knt = 0
    if abs(beta) < _RFG_MIN:  # beta may be inaccurate: rescale x and recompute
        rsafmn = 1.0 / _RFG_MIN
        while abs(beta) < _RFG_MIN and knt < 20:
            knt += 1
            x1 *= rsafmn
            x2 *= rsafmn
            beta *= rsafmn
            alpha *= rsafmn
        beta = -math.copysign(math.hypot(alpha, math.hypot(x1, x2)), alpha)
    tau = (beta - alpha) / beta
    f = 1.0 / (alpha - beta)
    for _ in range(knt):
        beta *= _RFG_MIN
    return beta, tau, x1 * f, x2 * f


@jit
def _eig2(a, b, c, d):  # pragma: no cover - compiled
    """Eigenvalues ``(rt1r, rt1i, rt2r, rt2i)`` of ``[[a, b], [c, d]]`` by LAPACK's ``dlanv2``
    (Schur factorisation of a real 2x2 block; only the eigenvalues are returned)."""
    if c == 0.0:
        pass
    elif b == 0.0:  # swap rows and columns
        a, d = d, a
        b = -c
        c = 0.0
    elif a - d == 0.0 and (b > 0.0) != (c > 0.0):
        pass  # standard form already: complex pair
    else:
        temp = a - d
        p = 0.5 * temp
        bcmax = max(abs(b), abs(c))
        bcmis = min(abs(b), abs(c)) * math.copysign(1.0, b) * math.copysign(1.0, c)
        scale = max(abs(p), bcmax)
        z = (p / scale) * p + (bcmax / scale) * bcmis
        if z >= 4.0 * _EPS:  # real eigenvalues
            z = p + math.copysign(math.sqrt(scale) * math.sqrt(z), p)
            a = d + z
            d = d - (bcmax / z) * bcmis
            c = 0.0
        else:  # complex, or real (almost) equal eigenvalues: make the diagonal elements equal
            sigma = b + c
            for _ in range(21):
                scale = max(abs(temp), abs(sigma))
                if scale >= _SAFMX2:
                    sigma *= _SAFMN2
                    temp *= _SAFMN2
                elif scale <= _SAFMN2:
                    sigma *= _SAFMX2
                    temp *= _SAFMX2
                else:
                    break
            p = 0.5 * temp
            tau = _norm2(sigma, temp)
            cs = math.sqrt(0.5 * (1.0 + abs(sigma) / tau))
            sn = -(p / (tau * cs)) * math.copysign(1.0, sigma)
            aa = a * cs + b * sn  # [aa bb; cc dd] = [a b; c d] [cs -sn; sn cs]
            bb = -a * sn + b * cs
            cc = c * cs + d * sn
            dd = -c * sn + d * cs
            b = bb * cs + dd * sn  # [a b; c d] = [cs sn; -sn cs] [aa bb; cc dd]
            c = -aa * sn + cc * cs
            temp = 0.5 * ((aa * cs + cc * sn) + (-bb * sn + dd * cs))
            a = temp
            d = temp
            if c != 0.0:
                if b != 0.0:
                    if (b > 0.0) == (c > 0.0):  # real eigenvalues: reduce to upper triangular form
                        sab = math.sqrt(abs(b))
                        sac = math.sqrt(abs(c))
                        p = math.copysign(sab * sac, c)
                        a = temp + p
                        d = temp - p
                        c = 0.0
                else:
                    b = -c
                    c = 0.0
    if c == 0.0:
        return a, 0.0, d, 0.0
    im = math.sqrt(abs(b)) * math.sqrt(abs(c))
    return a, im, d, -im


@jit
def _balance(H, scale):  # pragma: no cover - compiled
    """``dgebal(job='S')`` in place: ``H <- D^-1 H D`` with ``D = diag(scale)`` powers of 2
    (row and column 2-norms of each index brought within a factor 2, iterated to convergence)."""
    n = H.shape[0]
    sfmin1 = _SAFMIN / _EPS
    sfmax1 = 1.0 / sfmin1
    sfmin2 = sfmin1 * 2.0
    sfmax2 = 1.0 / sfmin2
    for i in range(n):
        scale[i] = 1.0
    for _ in range(200):  # dgebal has no cap; it converges in a handful of sweeps
        noconv = False
        for i in range(n):
            c = 0.0
            r = 0.0
            ca = 0.0
            ra = 0.0
            for k in range(n):  # column and row 2-norms and max-norms
                x = abs(H[k, i])
                y = abs(H[i, k])
                c += x * x
                r += y * y
                ca = max(ca, x)
                ra = max(ra, y)
            if ca == 0.0 or ra == 0.0:
                continue
            if 1e-290 < c < 1e290 and 1e-290 < r < 1e290:
                c = math.sqrt(c)
                r = math.sqrt(r)
            else:  # again, without overflow or underflow
                c = 0.0
                r = 0.0
                for k in range(n):
                    c = math.hypot(c, H[k, i])
                    r = math.hypot(r, H[i, k])
            g = r / 2.0
            f = 1.0
            s = c + r
            while c < g and max(f, c, ca) < sfmax2 and min(r, g, ra) > sfmin2:
                f *= 2.0
                c *= 2.0
                ca *= 2.0
                r /= 2.0
                g /= 2.0
                ra /= 2.0
            g = c / 2.0
            while g >= r and max(r, ra) < sfmax2 and min(f, c, g, ca) > sfmin2:
                f /= 2.0
                c /= 2.0
                g /= 2.0
                ca /= 2.0
                r *= 2.0
                ra *= 2.0
            if c + r >= 0.95 * s:
                continue
            if f < 1.0 and scale[i] < 1.0 and f * scale[i] <= sfmin1:
                continue
            if f > 1.0 and scale[i] > 1.0 and scale[i] >= sfmax1 / f:
                continue
            g = 1.0 / f
            scale[i] *= f
            noconv = True
            for k in range(n):
                H[i, k] *= g
            for k in range(n):
                H[k, i] *= f
        if not noconv:
            break


@jit
def _vnorm(v, m, ss):  # pragma: no cover - compiled
    """2-norm of ``v[1:m]`` given ``ss``, its sum of squares: ``sqrt(ss)``, or where that over- or
    underflowed, accumulated by ``math.hypot`` (no overflow, subnormals kept)."""
    if 1e-290 < ss < 1e290:
        return math.sqrt(ss)
    r = 0.0
    for k in range(1, m):
        r = math.hypot(r, v[k])
    return r


@jit
def _hessenberg(H, v, w):  # pragma: no cover - compiled
    """``dgehd2`` in place without keeping the reflectors: ``H <- Q' H Q`` upper Hessenberg
    (entries below the first subdiagonal set to 0). ``v``, ``w``: workspaces (n,)."""
    n = H.shape[0]
    for i in range(n - 2):
        m = n - i - 1  # reflector acts on rows / columns i+1 .. n-1
        alpha = H[i + 1, i]
        xmax = 0.0
        ss = 0.0
        for k in range(1, m):
            x = H[i + 1 + k, i]
            v[k] = x
            xmax = max(xmax, abs(x))
            ss += x * x
        if xmax == 0.0:
            continue  # tau = 0: H(i) = I
        xnorm = _vnorm(v, m, ss)
        beta = -math.copysign(_norm2(alpha, xnorm), alpha)
        knt = 0
        if abs(beta) < _RFG_MIN:  # tiny column: rescale (dlarfg)
            rsafmn = 1.0 / _RFG_MIN
            while abs(beta) < _RFG_MIN and knt < 20:
                knt += 1
                for k in range(1, m):
                    v[k] *= rsafmn
                beta *= rsafmn
                alpha *= rsafmn
            ss = 0.0
            for k in range(1, m):
                ss += v[k] * v[k]
            xnorm = _vnorm(v, m, ss)
            beta = -math.copysign(_norm2(alpha, xnorm), alpha)
        tau = (beta - alpha) / beta
        f = 1.0 / (alpha - beta)
        v[0] = 1.0
        for k in range(1, m):
            v[k] *= f
        for _ in range(knt):
            beta *= _RFG_MIN
        H[i + 1, i] = beta
        for k in range(1, m):
            H[i + 1 + k, i] = 0.0
        r = 0
        while r + 4 <= n:  # from the right: H[:, i+1:] -= tau (H[:, i+1:] v) v'; 4 rows at a time
            s0 = 0.0  # (4 independent sums: latency hidden, each row's sum in the usual order)
            s1 = 0.0
            s2 = 0.0
            s3 = 0.0
            for k in range(m):
                vk = v[k]
                s0 += H[r, i + 1 + k] * vk
                s1 += H[r + 1, i + 1 + k] * vk
                s2 += H[r + 2, i + 1 + k] * vk
                s3 += H[r + 3, i + 1 + k] * vk
            s0 *= tau
            s1 *= tau
            s2 *= tau
            s3 *= tau
            for k in range(m):
                vk = v[k]
                H[r, i + 1 + k] -= s0 * vk
                H[r + 1, i + 1 + k] -= s1 * vk
                H[r + 2, i + 1 + k] -= s2 * vk
                H[r + 3, i + 1 + k] -= s3 * vk
            r += 4
        while r < n:
            s = 0.0
            for k in range(m):
                s += H[r, i + 1 + k] * v[k]
            s *= tau
            for k in range(m):
                H[r, i + 1 + k] -= s * v[k]
            r += 1
        for j in range(m):  # from the left: H[i+1:, i+1:] -= tau v (v' H[i+1:, i+1:])
            w[j] = 0.0
        for k in range(m):
            vk = v[k]
            for j in range(m):
                w[j] += vk * H[i + 1 + k, i + 1 + j]
        for k in range(m):
            tvk = tau * v[k]
            for j in range(m):
                H[i + 1 + k, i + 1 + j] -= tvk * w[j]


@jit
def _rows3(r0, r1, r2, lo, hi, v2, v3, t1, t2, t3):  # pragma: no cover - compiled
    """Reflector ``I - t1 (1, v2, v3)' (1, v2, v3)`` applied from the left to rows ``r0, r1, r2``,
    columns ``lo:hi`` (unsigned indices: see the module notes)."""
    for jj in range(hi - lo):
        j = np.uintp(lo + jj)
        s = r0[j] + v2 * r1[j] + v3 * r2[j]
        r0[j] -= s * t1
        r1[j] -= s * t2
        r2[j] -= s * t3


@jit
def _cols3(H, lo, hi, k, v2, v3, t1, t2, t3):  # pragma: no cover - compiled
    """The same reflector from the right to columns ``k, k+1, k+2`` of ``H``, rows ``lo:hi``."""
    k0 = np.uintp(k)
    k1 = np.uintp(k + 1)
    k2 = np.uintp(k + 2)
    for jj in range(hi - lo):
        j = np.uintp(lo + jj)
        s = H[j, k0] + v2 * H[j, k1] + v3 * H[j, k2]
        H[j, k0] -= s * t1
        H[j, k1] -= s * t2
        H[j, k2] -= s * t3


@jit
def _hqr(H, wr, wi, itmax):  # pragma: no cover - compiled
    """``dlahqr`` (eigenvalues only) on the upper Hessenberg ``H`` (overwritten): eigenvalues into
    ``wr``, ``wi``. Returns False if more than ``itmax`` QR sweeps in total were needed."""
    n = H.shape[0]
    smlnum = _SAFMIN * (n / _EPS)
    ulp = _EPS
    kexsh = 10
    total = 0
    kdefl = 0
    i = n - 1
    while i >= 0:
        l = 0
        while True:
            # look for a single small subdiagonal element
            k = i
            while k > l:
                hkk1 = abs(H[k, k - 1])
                if hkk1 <= smlnum:
                    break
                tst = abs(H[k - 1, k - 1]) + abs(H[k, k])
                if tst == 0.0:
                    if k - 2 >= 0:
                        tst += abs(H[k - 1, k - 2])
                    if k + 1 <= n - 1:
                        tst += abs(H[k + 1, k])
                if hkk1 <= ulp * tst:  # Ahues & Tisseur's conservative criterion
                    hk1k = abs(H[k - 1, k])
                    ab = max(hkk1, hk1k)
                    ba = min(hkk1, hk1k)
                    d = abs(H[k - 1, k - 1] - H[k, k])
                    aa = max(abs(H[k, k]), d)
                    bb = min(abs(H[k, k]), d)
                    s = aa + ab
                    if ba * (ab / s) <= max(smlnum, ulp * (bb * (aa / s))):
                        break
                k -= 1
            l = k
            if l > 0:
                H[l, l - 1] = 0.0
            if l >= i - 1:
                break  # a 1x1 or 2x2 block split off
            total += 1
            if total > itmax:
                return False
            kdefl += 1
            # shifts
            if kdefl % (2 * kexsh) == 0:  # exceptional shift at the bottom
                s = abs(H[i, i - 1]) + abs(H[i - 1, i - 2])
                h11 = 0.75 * s + H[i, i]
                h12 = -0.4375 * s
                h21 = s
                h22 = h11
            elif kdefl % kexsh == 0:  # exceptional shift at the top
                s = abs(H[l + 1, l]) + abs(H[l + 2, l + 1])
                h11 = 0.75 * s + H[l, l]
                h12 = -0.4375 * s
                h21 = s
                h22 = h11
            else:  # Francis double shift
                h11 = H[i - 1, i - 1]
                h21 = H[i, i - 1]
                h12 = H[i - 1, i]
                h22 = H[i, i]
            s = abs(h11) + abs(h12) + abs(h21) + abs(h22)
            if s == 0.0:
                rt1r = 0.0
                rt1i = 0.0
                rt2r = 0.0
                rt2i = 0.0
            else:
                h11 /= s
                h21 /= s
                h12 /= s
                h22 /= s
                tr = 0.5 * (h11 + h22)
                det = (h11 - tr) * (h22 - tr) - h12 * h21
                rtdisc = math.sqrt(abs(det))
                if det >= 0.0:  # complex conjugate shifts
                    rt1r = tr * s
                    rt2r = rt1r
                    rt1i = rtdisc * s
                    rt2i = -rt1i
                else:  # real shifts: use the one closer to h22 twice
                    rt1r = tr + rtdisc
                    rt2r = tr - rtdisc
                    if abs(rt1r - h22) <= abs(rt2r - h22):
                        rt1r *= s
                        rt2r = rt1r
                    else:
                        rt2r *= s
                        rt1r = rt2r
                    rt1i = 0.0
                    rt2i = 0.0
            # look for two consecutive small subdiagonal elements
            m = i - 2
            v1 = 0.0
            v2 = 0.0
            v3 = 0.0
            while True:
                hmm = H[m, m]
                h21s = H[m + 1, m]
                s = abs(hmm - rt2r) + abs(rt2i) + abs(h21s)
                inv = 1.0 / s
                h21s *= inv
                v1 = h21s * H[m, m + 1] + (hmm - rt1r) * ((hmm - rt2r) * inv) - rt1i * (rt2i * inv)
                v2 = h21s * (hmm + H[m + 1, m + 1] - rt1r - rt2r)
                v3 = h21s * H[m + 2, m + 1]
                if m == l:
                    break
                h00 = abs(H[m, m - 1]) * (abs(v2) + abs(v3))  # (homogeneous in v: normalised after)
                h01 = abs(v1) * (abs(H[m - 1, m - 1]) + abs(hmm) + abs(H[m + 1, m + 1]))
                if h00 <= ulp * h01:
                    break
                m -= 1
            s = abs(v1) + abs(v2) + abs(v3)
            v1 /= s
            v2 /= s
            v3 /= s
            # double-shift QR sweep on rows / columns l .. i, chasing the bulge from m
            for k in range(m, i):
                nr = min(3, i - k + 1)
                if k > m:
                    v1 = H[k, k - 1]
                    v2 = H[k + 1, k - 1]
                    v3 = H[k + 2, k - 1] if nr == 3 else 0.0
                beta, t1, v2, v3 = _reflector3(v1, v2, v3)
                if k > m:
                    H[k, k - 1] = beta
                    H[k + 1, k - 1] = 0.0
                    if k < i - 1:
                        H[k + 2, k - 1] = 0.0
                elif m > l:
                    H[k, k - 1] *= 1.0 - t1
                t2 = t1 * v2
                if nr == 3:
                    t3 = t1 * v3
                    _rows3(H[k], H[k + 1], H[k + 2], k, i + 1, v2, v3, t1, t2, t3)
                    _cols3(H, l, min(k + 3, i) + 1, k, v2, v3, t1, t2, t3)
                else:
                    for j in range(k, i + 1):
                        s = H[k, j] + v2 * H[k + 1, j]
                        H[k, j] -= s * t1
                        H[k + 1, j] -= s * t2
                    for j in range(l, i + 1):
                        s = H[j, k] + v2 * H[j, k + 1]
                        H[j, k] -= s * t1
                        H[j, k + 1] -= s * t2
        if l == i:
            wr[i] = H[i, i]
            wi[i] = 0.0
        else:  # l == i - 1
            a, b, c, d = _eig2(H[i - 1, i - 1], H[i - 1, i], H[i, i - 1], H[i, i])
            wr[i - 1] = a
            wi[i - 1] = b
            wr[i] = c
            wi[i] = d
        kdefl = 0
        i = l - 1
    return True


@jit
def _isolate(H, keep):  # pragma: no cover - compiled
    """``dgebal``'s permutation step, as index sets: repeatedly set ``keep[j] = 0`` for an index
    ``j`` whose row or whose column is zero off the diagonal within the indices still kept (then
    ``H[j, j]`` is an eigenvalue: a symmetric permutation makes ``H`` block upper triangular with
    that 1x1 block). ``keep[j] = 1`` for the rest; returns their number. About ``n`` operations
    for a matrix without such rows or columns (each test stops at the first nonzero)."""
    n = H.shape[0]
    for j in range(n):
        keep[j] = 1
    nh = n
    changed = True
    while changed and nh > 1:
        changed = False
        for j in range(n):
            if keep[j] == 0:
                continue
            isolated = True
            for k in range(n):
                if k != j and keep[k] == 1 and H[j, k] != 0.0:
                    isolated = False
                    break
            if not isolated:
                isolated = True
                for k in range(n):
                    if k != j and keep[k] == 1 and H[k, j] != 0.0:
                        isolated = False
                        break
            if isolated:
                keep[j] = 0
                nh -= 1
                changed = True
    return nh


@jit
def eigvals_small(A):  # pragma: no cover - compiled
    """Eigenvalues of a small real square matrix, without LAPACK (for ``n`` up to a few dozen).

    Parameters
    ----------
    A : float64 array (n, n)
        Not modified.

    Returns
    -------
    w : complex128 array (n,)
        The eigenvalues (complex-conjugate pairs adjacent, positive imaginary part first), in no
        particular order.
    ok : bool
        False if ``A`` has a non-finite entry (``w`` all NaN) or the QR iteration did not converge
        within ``30 max(n, 10)`` sweeps in total (``w`` partly undefined): fall back to LAPACK.

    Balancing (isolated eigenvalues, then powers of 2), Householder Hessenberg reduction and Francis
    double-shift QR as in LAPACK's ``dgeev`` (``dgebal``, ``dgehd2``, ``dlahqr``): backward
    stable, so accurate to ``~eps |A|`` (after balancing) for well-conditioned eigenvalues.
    """
    n = A.shape[0]
    w = np.empty(n, np.complex128)
    H = np.empty((n, n))
    anrm = 0.0  # max |a_ij|
    finite = True
    for i in range(n):
        for j in range(n):
            x = A[i, j]
            H[i, j] = x
            anrm = max(anrm, abs(x))
            if not math.isfinite(x):
                finite = False
    if not finite:
        for i in range(n):
            w[i] = complex(np.nan, np.nan)
        return w, False
    if n == 0:
        return w, True
    if n == 1:
        w[0] = complex(H[0, 0], 0.0)
        return w, True
    keep = np.empty(n, np.intp)
    nh = _isolate(H, keep)
    G = H
    if nh < n:  # isolated eigenvalues first, then the principal submatrix of the rest
        k = 0
        for j in range(n):
            if keep[j] == 0:
                w[k] = complex(H[j, j], 0.0)
                k += 1
        if nh <= 1:
            for j in range(n):
                if keep[j] == 1:
                    w[k] = complex(H[j, j], 0.0)
            return w, True
        G = np.empty((nh, nh))
        anrm = 0.0
        ii = 0
        for i in range(n):
            if keep[i] == 1:
                jj = 0
                for j in range(n):
                    if keep[j] == 1:
                        G[ii, jj] = H[i, j]
                        anrm = max(anrm, abs(H[i, j]))
                        jj += 1
                ii += 1
    e = 0  # as dgeev: bring a tiny or huge matrix to |A| ~ 1 (by a power of 2: exact)
    if anrm > 0.0 and not 1e-100 < anrm < 1e100:
        e = math.frexp(anrm)[1]
        for i in range(nh):
            for j in range(nh):
                G[i, j] = math.ldexp(G[i, j], -e)
    v = np.empty(nh)
    u = np.empty(nh)
    _balance(G, v)
    _hessenberg(G, v, u)
    wr = v  # the workspaces are free again
    wi = u
    ok = _hqr(G, wr, wi, 30 * max(nh, 10))
    k = n - nh
    for i in range(nh):
        w[k + i] = complex(math.ldexp(wr[i], e), math.ldexp(wi[i], e)) if e != 0 else complex(wr[i], wi[i])
    return w, ok
