"""Compiled kernels (numba) of the pose solvers' inner loops: one implementation each.

The solver modules and :mod:`._common` keep the checks, the errors and the documentation; the arithmetic
over events, slices and candidates lives here as plain loops compiled by :func:`jit` (numba, ``cache=True``).
``NUMBA_DISABLE_JIT=1`` runs them as Python, all but the LAPACK binding :func:`eig_real`; each compiled
function's Python original is its ``.py_func``. Arguments are the raw arrays of the data model:

* ``D, Mo`` (L, 3): line directions and moments (:class:`~eventgeom.Lines3D` ``d``, ``m``);
* ``sl`` (S,): slice -> line; ``n`` (S, 3): event-plane normals; ``es`` (E,): event -> slice;
  ``h`` (E, 3): event bearings; ``Rs`` (K, 3, 3), ``ts`` (K, 3): candidate poses (``X_c = R X_w + t``).

Contents: small dense linear algebra (:func:`mm3`, :func:`eigh3`, :func:`lu_solve`, :func:`eig_real`, ...),
pose scoring (:func:`pose_scores`, :func:`translations`), the linear method (:func:`abs_lin_solve`), the
polynomial solvers' wrappers (:func:`pol_candidates`), the refinements' residuals and Jacobians
(:func:`pose_residuals_jacobian`, :func:`velocity_residuals_jacobian`). Why compiled: ``notes/kernels.md``.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import llvmlite.binding as llvm
import numpy as np
from numba import njit, types
from numba.extending import get_cython_function_address

__all__ = ["jit", "mm3", "mv3", "eig_real", "eig_work_size", "lu_solve", "null_vector", "eigh3", "svals3",
           "pose_scores", "translations", "conditioning_frame", "abs_lin_solve",
           "pol_candidates", "pol_slice_arrays", "pose_residuals_jacobian",
           "velocity_residuals_jacobian", "slice_spread", "plane_fit", "direction_planes"]


def jit(fn: Callable) -> Callable:
    """Compile ``fn`` with numba: float errors as NumPy's (inf/NaN, no exceptions), machine code
    cached on disk beside its source file (not for code executed from a string, e.g. a freshly
    generated module under test, which is compiled in memory)."""
    return njit(cache=os.path.isfile(fn.__code__.co_filename), nogil=True, error_model="numpy")(fn)


# LAPACK's dgeev from SciPy's Cython bindings, callable from compiled code (numba's own
# ``np.linalg.eig`` refuses real matrices with complex eigenvalues under NumPy < 2.5, and cannot
# skip the eigenvectors). The symbol is registered by name so that compiled callers stay cacheable.
llvm.add_symbol("eventgeom_dgeev", get_cython_function_address("scipy.linalg.cython_lapack", "dgeev"))
_p = types.CPointer
_dgeev = types.ExternalFunction("eventgeom_dgeev", types.void(
    _p(types.int8), _p(types.int8), _p(types.int32), _p(types.float64), _p(types.int32),  # jobvl jobvr n a lda
    _p(types.float64), _p(types.float64), _p(types.float64), _p(types.int32),  # wr wi vl ldvl
    _p(types.float64), _p(types.int32), _p(types.float64), _p(types.int32), _p(types.int32)))  # vr ldvr work lwork info


@jit
def eig_real(A, vectors, work):  # pragma: no cover - compiled
    """Eigenvalues ``w`` (n,) complex and, if ``vectors``, right eigenvectors ``V`` (n, n) complex
    (columns, unit 2-norm, as ``numpy.linalg.eig``) of a real square matrix, by LAPACK dgeev.

    ``work``: workspace, at least ``eig_work_size(n)`` long. Returns ``(w, V, info)``; ``info != 0``
    (no convergence) leaves ``w``, ``V`` undefined. ``V`` is (0, 0) without ``vectors``.
    """
    n = A.shape[0]
    a = A.T.copy()  # Fortran order, overwritten
    flags = np.array([ord("N"), ord("V") if vectors else ord("N")], np.int8)
    ints = np.array([n, n, 1, n if vectors else 1, work.shape[0], 0], np.int32)  # n lda ldvl ldvr lwork info
    wr = np.empty(n)
    wi = np.empty(n)
    vl = np.empty(1)
    vr = np.empty((n, n) if vectors else (1, 1))
    _dgeev(flags[0:].ctypes, flags[1:].ctypes, ints[0:].ctypes, a.ctypes, ints[1:].ctypes, wr.ctypes, wi.ctypes,
           vl.ctypes, ints[2:].ctypes, vr.ctypes, ints[3:].ctypes, work.ctypes, ints[4:].ctypes, ints[5:].ctypes)
    w = np.empty(n, np.complex128)
    for j in range(n):
        w[j] = complex(wr[j], wi[j])
    V = np.empty((n, n) if vectors else (0, 0), np.complex128)
    if vectors:  # vr (Fortran) column j = row j here; a complex pair is stored as (Re, Im)
        j = 0
        while j < n:
            if wi[j] == 0.0 or j + 1 == n:
                for i in range(n):
                    V[i, j] = vr[j, i]
                j += 1
            else:
                for i in range(n):
                    V[i, j] = complex(vr[j, i], vr[j + 1, i])
                    V[i, j + 1] = complex(vr[j, i], -vr[j + 1, i])
                j += 2
    return w, V, ints[5]


@jit
def eig_work_size(n):  # pragma: no cover - compiled
    """dgeev's optimal workspace length for ``n x n`` with eigenvectors (a workspace query)."""
    flags = np.array([ord("N"), ord("V")], np.int8)
    ints = np.array([n, n, 1, n, -1, 0], np.int32)
    a = np.zeros((n, n))
    wr = np.empty(n)
    wi = np.empty(n)
    vl = np.empty(1)
    vr = np.empty((n, n))
    q = np.zeros(1)
    _dgeev(flags[0:].ctypes, flags[1:].ctypes, ints[0:].ctypes, a.ctypes, ints[1:].ctypes, wr.ctypes, wi.ctypes,
           vl.ctypes, ints[2:].ctypes, vr.ctypes, ints[3:].ctypes, q.ctypes, ints[4:].ctypes, ints[5:].ctypes)
    return max(int(q[0]), 4 * n)


@jit
def lu_solve(A, B):  # pragma: no cover - compiled
    """Solve ``A X = B`` (``A`` n x n, ``B`` n x m) by Gaussian elimination with partial pivoting.

    Returns ``(X, ok)``; ``ok`` is False on an exactly zero pivot (singular ``A``). Inputs are not
    modified. Multipliers that are exactly zero are skipped, so the sparsity of an elimination
    template is exploited for free (faster than LAPACK's dgesv through numba, to the same accuracy;
    measured in ``notes/kernels.md``).
    """
    n, m = A.shape[0], B.shape[1]
    U = A.copy()
    X = B.copy()
    for k in range(n):
        p = k
        big = abs(U[k, k])
        for i in range(k + 1, n):
            if abs(U[i, k]) > big:
                big = abs(U[i, k])
                p = i
        if big == 0.0:
            return X, False
        if p != k:
            for j in range(k, n):
                U[k, j], U[p, j] = U[p, j], U[k, j]
            for j in range(m):
                X[k, j], X[p, j] = X[p, j], X[k, j]
        inv = 1.0 / U[k, k]
        for i in range(k + 1, n):
            f = U[i, k] * inv
            if f != 0.0:
                for j in range(k + 1, n):
                    U[i, j] -= f * U[k, j]
                for j in range(m):
                    X[i, j] -= f * X[k, j]
    for k in range(n - 1, -1, -1):
        inv = 1.0 / U[k, k]
        for j in range(m):
            X[k, j] *= inv
        for i in range(k):
            f = U[i, k]
            if f != 0.0:
                for j in range(m):
                    X[i, j] -= f * X[k, j]
    return X, True


@jit
def null_vector(A):  # pragma: no cover - compiled
    """A unit vector ``v`` with ``A v ~ 0`` for a (numerically) singular square ``A`` -- e.g.
    ``M - lambda I`` at an eigenvalue ``lambda`` of ``M``: one step of inverse iteration.

    Gaussian elimination with partial pivoting; a zero pivot is replaced by ``eps |A|`` (where the
    null direction shows), then ``U v = (1, ..., 1)`` is back-substituted and normalised. For a
    simple eigenvalue known to rounding this gives the eigenvector to rounding (LAPACK's dhsein
    does the same).
    """
    n = A.shape[0]
    U = A.copy()
    scale = 0.0
    for i in range(n):
        for j in range(n):
            scale = max(scale, abs(U[i, j]))
    tiny = 2.2e-16 * max(scale, 1e-300)
    for k in range(n):
        p = k
        for i in range(k + 1, n):
            if abs(U[i, k]) > abs(U[p, k]):
                p = i
        if p != k:
            for j in range(k, n):
                U[k, j], U[p, j] = U[p, j], U[k, j]
        if abs(U[k, k]) < tiny:
            U[k, k] = tiny
        for i in range(k + 1, n):
            f = U[i, k] / U[k, k]
            if f != 0.0:
                for j in range(k + 1, n):
                    U[i, j] -= f * U[k, j]
    v = np.ones(n)
    for i in range(n - 1, -1, -1):
        acc = v[i]
        for j in range(i + 1, n):
            acc -= U[i, j] * v[j]
        v[i] = acc / U[i, i]
    return v / np.sqrt(np.sum(v * v))


@jit
def mm3(A, B):  # pragma: no cover - compiled
    """``A @ B`` for 3x3 matrices, inline (numba's ``@`` calls BLAS, costly at this size)."""
    C = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            C[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]
    return C


@jit
def mv3(A, x):  # pragma: no cover - compiled
    """``A @ x`` for a 3x3 matrix and a 3-vector, inline."""
    y = np.empty(3)
    for i in range(3):
        y[i] = A[i, 0] * x[0] + A[i, 1] * x[1] + A[i, 2] * x[2]
    return y


@jit
def svals3(X):  # pragma: no cover - compiled
    """Singular values (3,), descending, of an (S, 3) matrix (zero padded for S < 3).

    One-sided Jacobi (Hestenes): rotate column pairs until they are orthogonal; the column norms
    are then the singular values, each to high *relative* accuracy (so a ratio like 1e-12 between
    the smallest and the largest is resolved, unlike from the eigenvalues of ``X' X``).
    """
    S = X.shape[0]
    U = X.copy()
    for _ in range(60):
        rotated = False
        for p, q in ((0, 1), (0, 2), (1, 2)):
            a, b, c = 0.0, 0.0, 0.0
            for i in range(S):
                a += U[i, p] * U[i, p]
                b += U[i, q] * U[i, q]
                c += U[i, p] * U[i, q]
            if c == 0.0 or abs(c) <= 1e-16 * np.sqrt(a * b):
                continue
            rotated = True
            zeta = (b - a) / (2.0 * c)
            t = (1.0 if zeta >= 0 else -1.0) / (abs(zeta) + np.sqrt(1.0 + zeta * zeta))
            cs = 1.0 / np.sqrt(1.0 + t * t)
            sn = cs * t
            for i in range(S):
                up, uq = U[i, p], U[i, q]
                U[i, p] = cs * up - sn * uq
                U[i, q] = sn * up + cs * uq
        if not rotated:
            break
    sv = np.zeros(3)
    for j in range(3):
        acc = 0.0
        for i in range(S):
            acc += U[i, j] * U[i, j]
        sv[j] = np.sqrt(acc)
    return np.sort(sv)[::-1].copy()


@jit
def eigh3(A):  # pragma: no cover - compiled
    """Eigen-decomposition of a symmetric 3x3 matrix by cyclic Jacobi rotations.

    Returns ``(w, V)``: eigenvalues ascending (3,) and orthonormal eigenvectors as columns (3, 3),
    like ``numpy.linalg.eigh`` (to rounding; an eigenvector's sign may differ). Scaled by the
    largest entry first (a power of two: exact; no overflow or underflow at any scale); an off-diagonal entry is zeroed
    once it cannot change its diagonal ones (``|a_pq| <= eps (|a_pp| + |a_qq|)``), so equal
    eigenvalues converge too. Accurate to a few ulps of the largest eigenvalue; no LAPACK call
    (faster for one small matrix).
    """
    scale = 0.0
    for i in range(3):
        for j in range(3):
            scale = max(scale, abs(A[i, j]))
    V = np.eye(3)
    if scale == 0.0 or not np.isfinite(scale):
        return np.array([A[0, 0], A[1, 1], A[2, 2]]) * (1.0 if scale == 0.0 else np.nan), V
    scale = 2.0 ** np.floor(np.log2(scale))  # a power of two: scaling is exact
    a = A / scale
    for _ in range(30):
        rotated = False
        for p, q in ((0, 1), (0, 2), (1, 2)):
            apq = a[p, q]
            if apq == 0.0:
                continue
            if abs(apq) <= 2.2e-16 * (abs(a[p, p]) + abs(a[q, q])) or abs(apq) < 1e-300:
                a[p, q] = a[q, p] = 0.0
                continue
            rotated = True
            theta = (a[q, q] - a[p, p]) / (2.0 * apq)
            t = (1.0 if theta >= 0 else -1.0) / (abs(theta) + np.sqrt(theta * theta + 1.0))
            c = 1.0 / np.sqrt(t * t + 1.0)
            s = t * c
            for k in range(3):  # a <- J' a J on columns p, q, then rows
                akp, akq = a[k, p], a[k, q]
                a[k, p] = c * akp - s * akq
                a[k, q] = s * akp + c * akq
            for k in range(3):
                apk, aqk = a[p, k], a[q, k]
                a[p, k] = c * apk - s * aqk
                a[q, k] = s * apk + c * aqk
            for k in range(3):
                vkp, vkq = V[k, p], V[k, q]
                V[k, p] = c * vkp - s * vkq
                V[k, q] = s * vkp + c * vkq
        if not rotated:
            break
    w = np.array([a[0, 0], a[1, 1], a[2, 2]]) * scale
    order = np.argsort(w)
    return w[order], V[:, order].copy()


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


# ---------------------------------------------------------------------------- abs_pol candidates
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
def _cross3(u0, u1, u2, v0, v1, v2):  # pragma: no cover - compiled
    """``u x v`` on scalars (no allocation in inner loops)."""
    return u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0


@jit
def velocity_residuals_jacobian(a0, m0, es, h, tau, x, geometric):  # pragma: no cover - compiled
    """Residuals (E,) and Jacobian (E, 6) of :func:`eventgeom.solvers.vel_opt` at ``x = (omega, v)``.

    ``a0 = R0 d_s``, ``m0 = R0 m_s + t0 x a0`` (S, 3) per slice; event ``e`` at time ``tau_e`` sees
    ``l = Q m0 + tau v x (Q a0)``, ``Q = exp([omega tau]x)``; residual ``h . l / |l_xy|``
    (``geometric``) or ``h . l``. Jacobian as documented in :mod:`eventgeom.solvers.vel_opt`.
    """
    E = es.shape[0]
    v0, v1, v2 = x[3], x[4], x[5]
    r = np.empty(E)
    J = np.empty((E, 6))
    phi = np.empty(3)
    for e in range(E):
        s, te = es[e], tau[e]
        p0, p1, p2 = x[0] * te, x[1] * te, x[2] * te
        phi[0], phi[1], phi[2] = p0, p1, p2
        ca, cb, cg = _so3_coeffs(phi)
        # Q u = u + ca (phi x u) + cb phi x (phi x u)
        u0, u1, u2 = a0[s, 0], a0[s, 1], a0[s, 2]
        q0, q1, q2 = _cross3(p0, p1, p2, u0, u1, u2)
        w0, w1, w2 = _cross3(p0, p1, p2, q0, q1, q2)
        A0, A1, A2 = u0 + ca * q0 + cb * w0, u1 + ca * q1 + cb * w1, u2 + ca * q2 + cb * w2
        u0, u1, u2 = m0[s, 0], m0[s, 1], m0[s, 2]
        q0, q1, q2 = _cross3(p0, p1, p2, u0, u1, u2)
        w0, w1, w2 = _cross3(p0, p1, p2, q0, q1, q2)
        M0, M1, M2 = u0 + ca * q0 + cb * w0, u1 + ca * q1 + cb * w1, u2 + ca * q2 + cb * w2
        c0, c1, c2 = _cross3(v0, v1, v2, A0, A1, A2)
        l0, l1, l2 = M0 + te * c0, M1 + te * c1, M2 + te * c2
        hl = h[e, 0] * l0 + h[e, 1] * l1 + h[e, 2] * l2
        if geometric:
            s2 = l0 * l0 + l1 * l1
            sq = np.sqrt(s2)
            r[e] = hl / sq
            f = hl / (s2 * sq)
            g0, g1, g2 = h[e, 0] / sq - f * l0, h[e, 1] / sq - f * l1, h[e, 2] / sq
        else:
            r[e] = hl
            g0, g1, g2 = h[e, 0], h[e, 1], h[e, 2]
        # row = g x Qm + tau (g x v) x Qa; J_omega = -tau J_l(phi)' row; J_v = -tau g x Qa
        x0, x1, x2 = _cross3(g0, g1, g2, M0, M1, M2)
        y0, y1, y2 = _cross3(g0, g1, g2, v0, v1, v2)
        z0, z1, z2 = _cross3(y0, y1, y2, A0, A1, A2)
        o0, o1, o2 = x0 + te * z0, x1 + te * z1, x2 + te * z2
        q0, q1, q2 = _cross3(p0, p1, p2, o0, o1, o2)
        w0, w1, w2 = _cross3(p0, p1, p2, q0, q1, q2)
        J[e, 0] = -te * (o0 - cb * q0 + cg * w0)
        J[e, 1] = -te * (o1 - cb * q1 + cg * w1)
        J[e, 2] = -te * (o2 - cb * q2 + cg * w2)
        ga0, ga1, ga2 = _cross3(g0, g1, g2, A0, A1, A2)
        J[e, 3] = -te * ga0
        J[e, 4] = -te * ga1
        J[e, 5] = -te * ga2
    return r, J
