"""Compiled pose kernels: candidate scoring (cost and cheirality), least-squares translations, the
conditioning frame, slice spreads and plane fits (planar maps), the linear method ``abs_lin_solve`` and the
pose refinement's residuals and Jacobian. Arguments are the raw arrays of the data model: ``D, Mo`` (L, 3)
line directions and moments; ``sl`` (S,) slice -> line; ``n`` (S, 3) normals; ``es`` (E,) event -> slice;
``h`` (E, 3) bearings; ``Rs`` (K, 3, 3), ``ts`` (K, 3) candidate poses (``X_c = R X_w + t``).
"""

from __future__ import annotations

import numpy as np

from .linalg import eigh3, jit, lm_solve, lm_start, lm_update, mm3, mv3

__all__ = ["OK", "CONCURRENT", "RANK_DEFICIENT", "pose_scores", "translations", "conditioning_frame",
           "slice_spread", "plane_fit", "direction_planes", "abs_lin_solve", "pose_residuals_jacobian", "pose_lm"]


#: ``abs_lin_solve`` status codes (the wrapper turns them into errors).
OK, CONCURRENT, RANK_DEFICIENT = 0, 1, 2


@jit
def _slice_lines(D, Mo, sl, R, t, a, l):  # pragma: no cover - compiled
    """Fill ``a = R d_s`` and ``l = R m_s + t x R d_s`` (S, 3): each slice's line in the camera."""
    for s in range(sl.shape[0]):
        d, m = D[sl[s]], Mo[sl[s]]
        for i in range(3):
            a[s, i] = R[i, 0] * d[0] + R[i, 1] * d[1] + R[i, 2] * d[2]
            l[s, i] = R[i, 0] * m[0] + R[i, 1] * m[1] + R[i, 2] * m[2]
        l[s, 0] += t[1] * a[s, 2] - t[2] * a[s, 1]
        l[s, 1] += t[2] * a[s, 0] - t[0] * a[s, 2]
        l[s, 2] += t[0] * a[s, 1] - t[1] * a[s, 0]


@jit
def pose_scores(D, Mo, sl, n, es, h, Rs, ts, w2):  # pragma: no cover - compiled
    """Pose cost and cheirality of each candidate: ``(costs (K,), front (K,))``.

    ``cost = sum_e dist_e^2 + w2 sum_s (n_s . R d_s)^2`` (NaN -> inf), ``dist_e = h . l / |l_xy|``;
    ``front``: fraction of events whose point on the line lies in front of the camera,
    ``l . (h x a) > 0`` with ``a = R d``, ``l = R m + t x a`` (NaN without events).
    """
    K, S, E = Rs.shape[0], sl.shape[0], es.shape[0]
    costs = np.empty(K)
    front = np.empty(K)
    a = np.empty((S, 3))
    l = np.empty((S, 3))
    for k in range(K):
        _slice_lines(D, Mo, sl, Rs[k], ts[k], a, l)
        orth = 0.0
        for s in range(S):
            r = n[s, 0] * a[s, 0] + n[s, 1] * a[s, 1] + n[s, 2] * a[s, 2]
            orth += r * r
        dist = 0.0
        n_front = 0
        for e in range(E):
            s = es[e]
            num = h[e, 0] * l[s, 0] + h[e, 1] * l[s, 1] + h[e, 2] * l[s, 2]
            dist += num * num / (l[s, 0] * l[s, 0] + l[s, 1] * l[s, 1])
            x0 = h[e, 1] * a[s, 2] - h[e, 2] * a[s, 1]
            x1 = h[e, 2] * a[s, 0] - h[e, 0] * a[s, 2]
            x2 = h[e, 0] * a[s, 1] - h[e, 1] * a[s, 0]
            if l[s, 0] * x0 + l[s, 1] * x1 + l[s, 2] * x2 > 0.0:
                n_front += 1
        c = dist + w2 * orth
        costs[k] = c if np.isfinite(c) else np.inf
        front[k] = n_front / E if E else np.nan
    return costs, front


@jit
def translations(D, Mo, sl, es, h, Rs):  # pragma: no cover - compiled
    """Least-squares ``t`` (K, 3) of the collinearity rows ``((R d) x h) . t = -h . (R m)``.

    Normal equations solved through their eigendecomposition (which also gives the rank test:
    smallest eigenvalue <= 1e-20 x largest -> NaN) plus one step of iterative refinement.
    """
    K, S, E = Rs.shape[0], sl.shape[0], es.shape[0]
    out = np.empty((K, 3))
    a = np.empty((S, 3))
    b = np.empty((S, 3))
    A = np.empty((E, 3))
    y = np.empty(E)
    for k in range(K):
        R = Rs[k]
        for s in range(S):
            d, m = D[sl[s]], Mo[sl[s]]
            for i in range(3):
                a[s, i] = R[i, 0] * d[0] + R[i, 1] * d[1] + R[i, 2] * d[2]
                b[s, i] = R[i, 0] * m[0] + R[i, 1] * m[1] + R[i, 2] * m[2]
        G = np.zeros((3, 3))
        g = np.zeros(3)
        for e in range(E):
            s = es[e]
            A[e, 0] = a[s, 1] * h[e, 2] - a[s, 2] * h[e, 1]
            A[e, 1] = a[s, 2] * h[e, 0] - a[s, 0] * h[e, 2]
            A[e, 2] = a[s, 0] * h[e, 1] - a[s, 1] * h[e, 0]
            y[e] = -(h[e, 0] * b[s, 0] + h[e, 1] * b[s, 1] + h[e, 2] * b[s, 2])
            for i in range(3):
                g[i] += A[e, i] * y[e]
                for j in range(i, 3):
                    G[i, j] += A[e, i] * A[e, j]
        G[1, 0], G[2, 0], G[2, 1] = G[0, 1], G[0, 2], G[1, 2]
        ev, V = eigh3(G)
        if not (ev[0] > 1e-20 * max(ev[2], 1e-300)):
            out[k] = np.nan
            continue
        Ginv = mm3(V / ev, V.T)
        t = mv3(Ginv, g)
        r = np.zeros(3)  # one step of iterative refinement: t += G^-1 A' (y - A t)
        for e in range(E):
            res = y[e] - (A[e, 0] * t[0] + A[e, 1] * t[1] + A[e, 2] * t[2])
            for i in range(3):
                r[i] += A[e, i] * res
        out[k] = t + mv3(Ginv, r)
    return out


@jit
def conditioning_frame(D, Mo, lines):  # pragma: no cover - compiled
    """Least-squares meeting point ``c`` of the given lines and their RMS distance from it.

    ``c`` minimises ``sum_l dist(c, line_l)^2`` (pseudo-inverse: parallel lines leave their common
    direction free). Returns ``(c (3,), rms)``.
    """
    A = np.zeros((3, 3))
    bvec = np.zeros(3)
    L = lines.shape[0]
    P = np.empty((L, 3))
    U = np.empty((L, 3))
    for j in range(L):
        d, m = D[lines[j]], Mo[lines[j]]
        dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
        nd = np.sqrt(dd)
        u = d / nd
        p0 = (d[1] * m[2] - d[2] * m[1]) / dd  # closest point to the origin, d x m / |d|^2
        p1 = (d[2] * m[0] - d[0] * m[2]) / dd
        p2 = (d[0] * m[1] - d[1] * m[0]) / dd
        P[j, 0], P[j, 1], P[j, 2] = p0, p1, p2
        U[j] = u
        for r in range(3):
            for c in range(3):
                Prc = (1.0 if r == c else 0.0) - u[r] * u[c]
                A[r, c] += Prc
                bvec[r] += Prc * P[j, c]
    lam, V = eigh3(A)
    Vb = mv3(V.T, bvec)
    for i in range(3):
        Vb[i] = Vb[i] / lam[i] if lam[i] > 1e-12 * lam[2] and lam[i] > 0 else 0.0
    cpt = mv3(V, Vb)
    acc = 0.0
    for j in range(L):
        q0, q1, q2 = P[j, 0] - cpt[0], P[j, 1] - cpt[1], P[j, 2] - cpt[2]
        u = U[j]
        x0 = q1 * u[2] - q2 * u[1]
        x1 = q2 * u[0] - q0 * u[2]
        x2 = q0 * u[1] - q1 * u[0]
        acc += x0 * x0 + x1 * x1 + x2 * x2
    return cpt, np.sqrt(acc / L)


@jit
def slice_spread(es, h, S):  # pragma: no cover - compiled
    """Eigenvalues (S, 3), ascending, of each slice's scatter ``sum h h'`` of its unit bearings."""
    H = np.zeros((S, 3, 3))
    for e in range(es.shape[0]):
        s = es[e]
        nrm = np.sqrt(h[e, 0] * h[e, 0] + h[e, 1] * h[e, 1] + h[e, 2] * h[e, 2])
        for i in range(3):
            for j in range(3):
                H[s, i, j] += h[e, i] * h[e, j] / (nrm * nrm)
    out = np.empty((S, 3))
    for s in range(S):
        out[s] = eigh3(H[s])[0]
    return out


@jit
def plane_fit(D, Mo, lines):  # pragma: no cover - compiled
    """Best-fit plane of the lines ``lines`` (see ``eventgeom.solvers._planar.Plane``).

    Points: each line's point closest to the lines' least-squares meeting point; the plane's normal is
    the smallest eigenvector of ``sum (q - q_c)(q - q_c)' / s^2 + sum d d'`` (``s``: RMS distance of the
    points from their centroid ``q_c``). Returns ``(normal, offset, q_c, s, planarity,
    direction_planarity, direction_normal)`` with the planarities ``sqrt(smallest eigenvalue / rows)``.
    """
    c0, _ = conditioning_frame(D, Mo, lines)
    L = lines.shape[0]
    q = np.empty((L, 3))
    u = np.empty((L, 3))
    qc = np.zeros(3)
    for j in range(L):
        d, m = D[lines[j]], Mo[lines[j]]
        dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
        nd = np.sqrt(dd)
        p0 = (d[1] * m[2] - d[2] * m[1]) / dd  # closest point to the origin
        p1 = (d[2] * m[0] - d[0] * m[2]) / dd
        p2 = (d[0] * m[1] - d[1] * m[0]) / dd
        for i in range(3):
            u[j, i] = d[i] / nd
        lam = (c0[0] - p0) * u[j, 0] + (c0[1] - p1) * u[j, 1] + (c0[2] - p2) * u[j, 2]
        q[j, 0], q[j, 1], q[j, 2] = p0 + lam * u[j, 0], p1 + lam * u[j, 1], p2 + lam * u[j, 2]
        for i in range(3):
            qc[i] += q[j, i] / L
    acc = 0.0
    for j in range(L):
        for i in range(3):
            acc += (q[j, i] - qc[i]) ** 2
    s = max(np.sqrt(acc / L), 1e-300)
    A = np.zeros((3, 3))
    Ad = np.zeros((3, 3))
    for j in range(L):
        for a in range(3):
            for b in range(3):
                Ad[a, b] += u[j, a] * u[j, b]
                A[a, b] += (q[j, a] - qc[a]) * (q[j, b] - qc[b]) / (s * s)
    for a in range(3):
        for b in range(3):
            A[a, b] += Ad[a, b]
    w, V = eigh3(A)
    wd, Vd = eigh3(Ad)
    N = V[:, 0].copy()
    off = N[0] * qc[0] + N[1] * qc[1] + N[2] * qc[2]
    return (N, off, qc, s, np.sqrt(max(w[0], 0.0) / (2 * L)), np.sqrt(max(wd[0], 0.0) / L) if L >= 3 else 0.0,
            Vd[:, 0].copy())


@jit
def direction_planes(d):  # pragma: no cover - compiled
    """Per instance of ``d`` (B, S, 3; zero rows pad): the normal (B, 3) of the best-fit plane of the unit
    directions and their RMS sine off it (B,)."""
    B, S = d.shape[0], d.shape[1]
    N = np.zeros((B, 3))
    rms = np.zeros(B)
    for b in range(B):
        A = np.zeros((3, 3))
        cnt = 0
        for s in range(S):
            nrm2 = d[b, s, 0] ** 2 + d[b, s, 1] ** 2 + d[b, s, 2] ** 2
            if nrm2 == 0.0:
                continue
            cnt += 1
            for i in range(3):
                for j in range(3):
                    A[i, j] += d[b, s, i] * d[b, s, j] / nrm2
        w, V = eigh3(A)
        N[b] = V[:, 0]
        rms[b] = np.sqrt(max(w[0], 0.0) / max(cnt, 1))
    return N, rms


_W = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


@jit
def abs_lin_solve(D, Mo, sl, n, es, h, lines, normalize, w2):  # pragma: no cover - compiled
    """The linear pose method of :func:`eventgeom.solvers.abs_lin` (without the polish).

    Returns ``(status, Rs (2, 3, 3), ts (2, 3), costs (2,), front (2,), sv (18,))``: the twisted
    pair of ``E`` from the null vector of ``M [vec R; vec E] = 0`` (built in the conditioned frame
    when ``normalize``), their least-squares translations in the given frame, pose costs, front
    fractions and the singular values of ``M`` (zero padded). ``status``: ``OK``,
    ``CONCURRENT`` (all lines through one point) or ``RANK_DEFICIENT`` (condition > 1e12).
    """
    S, E = sl.shape[0], es.shape[0]
    Rs = np.zeros((2, 3, 3))
    ts = np.zeros((2, 3))
    costs = np.full(2, np.inf)
    front = np.zeros(2)
    sv = np.zeros(18)
    c = np.zeros(3)
    k = 1.0
    Mn = Mo
    if normalize:
        c, rms = conditioning_frame(D, Mo, lines)
        if rms <= 1e-9 * (1.0 + np.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])):
            return CONCURRENT, Rs, ts, costs, front, sv
        k = 1.0 / rms
        Mn = np.empty_like(Mo)  # moments in the conditioned frame: k (m - c x d)
        for j in range(Mo.shape[0]):
            d = D[j]
            Mn[j, 0] = k * (Mo[j, 0] - (c[1] * d[2] - c[2] * d[1]))
            Mn[j, 1] = k * (Mo[j, 1] - (c[2] * d[0] - c[0] * d[2]))
            Mn[j, 2] = k * (Mo[j, 2] - (c[0] * d[1] - c[1] * d[0]))
    # rows (d (x) n) and [m (x) h, d (x) h]: entry 3 j + i multiplies R_ij / E_ij (column-major vec)
    M = np.zeros((S + E, 18))
    for s in range(S):
        d = D[sl[s]]
        for j in range(3):
            for i in range(3):
                M[s, 3 * j + i] = d[j] * n[s, i]
    for e in range(E):
        d, m = D[sl[es[e]]], Mn[sl[es[e]]]
        for j in range(3):
            for i in range(3):
                M[S + e, 3 * j + i] = m[j] * h[e, i]
                M[S + e, 9 + 3 * j + i] = d[j] * h[e, i]
    if S + E > 36:  # QR compresses the rows (same right singular vectors)
        M = np.ascontiguousarray(np.linalg.qr(M)[1])
    _, s_, Vt = np.linalg.svd(M)
    sv[: s_.shape[0]] = s_
    if not (sv[16] > 0 and sv[0] / sv[16] <= 1e12):
        return RANK_DEFICIENT, Rs, ts, costs, front, sv
    Emat = np.empty((3, 3))
    for j in range(3):
        for i in range(3):
            Emat[i, j] = Vt[17, 9 + 3 * j + i]
    U, _, Vt3 = np.linalg.svd(Emat)
    for q in range(2):
        Wq = _W if q == 0 else _W.T.copy()
        R = mm3(mm3(U, Wq), Vt3)
        if np.linalg.det(R) < 0:
            R = -R
        Rs[q] = R
    tn = translations(D, Mn, sl, es, h, Rs)
    for q in range(2):  # back to the given frame: t = t_n / k - R c
        ts[q] = tn[q] / k - mv3(Rs[q], c)
    costs, front = pose_scores(D, Mo, sl, n, es, h, Rs, ts, w2)
    for q in range(2):  # a pose without translation (rows of rank < 3) has cost inf; zero its t
        if not (np.isfinite(ts[q, 0]) and np.isfinite(ts[q, 1]) and np.isfinite(ts[q, 2])):
            ts[q] = 0.0
    return OK, Rs, ts, costs, front, sv


# ---------------------------------------------------------------------------- pose refinement
@jit
def _so3_coeffs(phi):  # pragma: no cover - compiled
    """``sin(th)/th, (1 - cos th)/th^2, (th - sin th)/th^3`` (Taylor series below th^2 = 1e-2,
    as :func:`eventgeom.geometry.so3_coeffs`)."""
    x = phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2]
    if x < 1e-2:
        a = 1.0 - x / 6.0 * (1.0 - x / 20.0 * (1.0 - x / 42.0 * (1.0 - x / 72.0)))
        b = 0.5 * (1.0 - x / 12.0 * (1.0 - x / 30.0 * (1.0 - x / 56.0 * (1.0 - x / 90.0))))
        g = (1.0 - x / 20.0 * (1.0 - x / 42.0 * (1.0 - x / 72.0 * (1.0 - x / 110.0)))) / 6.0
        return a, b, g
    th = np.sqrt(x)
    s = np.sin(th)
    return s / th, (1.0 - np.cos(th)) / x, (th - s) / (x * th)


@jit
def pose_residuals_jacobian(D, Mo, sl, n, es, h, R0, x, w):  # pragma: no cover - compiled
    """Residuals ``[dist_e (E), w n_s . R d_s (S)]`` of the pose cost at ``R = exp([phi]x) R0``,
    ``t`` (``x = (phi, t)``), and their Jacobian (E + S, 6) in ``x`` (see
    :func:`eventgeom.solvers._common.refine_pose` for the formulas)."""
    S, E = sl.shape[0], es.shape[0]
    phi = x[:3]
    t = x[3:]
    ca, cb, cg = _so3_coeffs(phi)
    K = np.zeros((3, 3))
    K[0, 1], K[0, 2], K[1, 0], K[1, 2], K[2, 0], K[2, 1] = -phi[2], phi[1], phi[2], -phi[0], -phi[1], phi[0]
    KK = mm3(K, K)
    Rx = np.eye(3) + ca * K + cb * KK
    R = mm3(Rx, R0)
    JlT = np.eye(3) - cb * K + cg * KK  # J_l(phi)'
    a = np.empty((S, 3))
    b = np.empty((S, 3))
    for s in range(S):
        a[s] = mv3(R, D[sl[s]])
        b[s] = mv3(R, Mo[sl[s]])
    r = np.empty(E + S)
    J = np.zeros((E + S, 6))
    rot = np.empty(3)
    for e in range(E):
        s = es[e]
        a0, a1, a2 = a[s, 0], a[s, 1], a[s, 2]
        l0 = b[s, 0] + (t[1] * a2 - t[2] * a1)
        l1 = b[s, 1] + (t[2] * a0 - t[0] * a2)
        l2 = b[s, 2] + (t[0] * a1 - t[1] * a0)
        s2 = l0 * l0 + l1 * l1
        sq = np.sqrt(s2)
        hl = h[e, 0] * l0 + h[e, 1] * l1 + h[e, 2] * l2
        r[e] = hl / sq
        f = hl / (s2 * sq)
        g0, g1, g2 = h[e, 0] / sq - f * l0, h[e, 1] / sq - f * l1, h[e, 2] / sq
        # d dist / d t = -(g x a); d dist / d phi = -J_l' (g x b + (g x t) x a)
        gt0, gt1, gt2 = g1 * t[2] - g2 * t[1], g2 * t[0] - g0 * t[2], g0 * t[1] - g1 * t[0]
        rot[0] = -((g1 * b[s, 2] - g2 * b[s, 1]) + (gt1 * a2 - gt2 * a1))
        rot[1] = -((g2 * b[s, 0] - g0 * b[s, 2]) + (gt2 * a0 - gt0 * a2))
        rot[2] = -((g0 * b[s, 1] - g1 * b[s, 0]) + (gt0 * a1 - gt1 * a0))
        for i in range(3):
            J[e, i] = JlT[i, 0] * rot[0] + JlT[i, 1] * rot[1] + JlT[i, 2] * rot[2]
        J[e, 3] = -(g1 * a2 - g2 * a1)
        J[e, 4] = -(g2 * a0 - g0 * a2)
        J[e, 5] = -(g0 * a1 - g1 * a0)
    for s in range(S):
        r[E + s] = w * (n[s, 0] * a[s, 0] + n[s, 1] * a[s, 1] + n[s, 2] * a[s, 2])
        rot[0] = w * (a[s, 1] * n[s, 2] - a[s, 2] * n[s, 1])  # w (a x n)
        rot[1] = w * (a[s, 2] * n[s, 0] - a[s, 0] * n[s, 2])
        rot[2] = w * (a[s, 0] * n[s, 1] - a[s, 1] * n[s, 0])
        for i in range(3):
            J[E + s, i] = JlT[i, 0] * rot[0] + JlT[i, 1] * rot[1] + JlT[i, 2] * rot[2]
    return r, J, R



@jit
def pose_lm(D, Mo, sl, n, es, h, R0, t0, w, max_iter, tol):  # pragma: no cover - compiled
    """Levenberg-Marquardt (:func:`~.linalg.lm_solve`, :func:`~.linalg.lm_update`) on the pose cost from
    ``(R0, t0)`` in ``x = (phi, t)``, ``R = exp([phi]x) R0``; stops when the step or the relative decrease
    of the cost is below ``tol`` or after ``max_iter`` evaluations. Returns ``(x (6,), cost, cost0,
    evaluations)``; ``x`` never has a higher cost than the start."""
    x = np.zeros(6)
    x[3:] = t0
    r, J, _ = pose_residuals_jacobian(D, Mo, sl, n, es, h, R0, x, w)
    cost0 = r @ r
    state = lm_start(J, r)
    nfev = 1
    while np.isfinite(state[2][0]) and nfev < max_iter:
        dx, pred, ok = lm_solve(state, x)
        if not ok:
            break
        rn, Jn, _ = pose_residuals_jacobian(D, Mo, sl, n, es, h, R0, x + dx, w)
        nfev += 1
        x, done = lm_update(state, x, dx, pred, rn, Jn, tol)
        if done:
            break
    return x, state[2][0], cost0, nfev
