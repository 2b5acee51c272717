"""Small dense linear algebra for the compiled kernels: :func:`jit`, 3x3 products, Jacobi ``eigh3`` /
``svals3``, Gaussian elimination :func:`lu_solve`, inverse iteration :func:`null_vector`, LAPACK's dgeev
(:func:`eig_real`), the Levenberg-Marquardt step shared by the refinements (:func:`lm_start`,
:func:`lm_solve`, :func:`lm_update`). Timings and rationale: ``notes/kernels.md``.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import llvmlite.binding as llvm
import numpy as np
from numba import njit, types
from numba.extending import get_cython_function_address

__all__ = ["jit", "mm3", "mv3", "eig_real", "eig_work_size", "lu_solve", "null_vector", "eigh3", "svals3",
           "qr_r", "normal_equations", "lm_start", "lm_solve", "lm_update"]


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


@jit
def qr_r(J):  # pragma: no cover - compiled
    """The triangular factor ``R`` (n, n) of a tall ``J = Q R`` (m, n) by Householder reflections: ``J`` and
    ``R`` have the same singular values and right singular vectors (to rounding, unlike ``J'J``)."""
    m, n = J.shape
    A = J.copy()
    for k in range(n):
        nrm = 0.0
        for i in range(k, m):
            nrm += A[i, k] * A[i, k]
        nrm = np.sqrt(nrm)
        if nrm == 0.0:
            continue
        alpha = -nrm if A[k, k] >= 0 else nrm
        v0 = A[k, k] - alpha
        vv = v0 * v0 + (nrm * nrm - A[k, k] * A[k, k])  # |v|^2 with v = (A[k,k] - alpha, A[k+1:, k])
        A[k, k] = alpha
        if vv == 0.0:
            continue
        for j in range(k + 1, n):
            dot = v0 * A[k, j]
            for i in range(k + 1, m):
                dot += A[i, k] * A[i, j]
            f = 2.0 * dot / vv
            A[k, j] -= f * v0
            for i in range(k + 1, m):
                A[i, j] -= f * A[i, k]
    R = np.zeros((n, n))
    for i in range(n):
        for j in range(i, n):
            R[i, j] = A[i, j]
    return R


# ------------------------------------------------------------------ Levenberg-Marquardt, shared by the refinements
@jit
def normal_equations(J, r):  # pragma: no cover - compiled
    """``(J'J, J'r)`` of a tall ``J`` (m, n) by one pass over its rows (no transposed copy)."""
    m, n = J.shape
    A = np.zeros((n, n))
    g = np.zeros(n)
    for e in range(m):
        for i in range(n):
            ji = J[e, i]
            g[i] += ji * r[e]
            for j in range(i, n):
                A[i, j] += ji * J[e, j]
    for i in range(n):
        for j in range(i):
            A[i, j] = A[j, i]
    return A, g


@jit
def lm_start(J, r):  # pragma: no cover - compiled
    """Levenberg-Marquardt state at the start: ``(A = J'J, g = J'r, ctl = [cost, lambda, nu], scale)``;
    ``scale`` is Marquardt's (the running maximum of ``diag(A)``), ``lambda`` starts at 1e-3."""
    A, g = normal_equations(J, r)
    n = A.shape[0]
    big = 0.0
    for i in range(n):
        big = max(big, A[i, i])
    scale = np.empty(n)
    for i in range(n):
        scale[i] = max(A[i, i], 1e-15 * big, 1e-300)
    return A, g, np.array([r @ r, 1e-3, 2.0]), scale


@jit
def lm_solve(state, x):  # pragma: no cover - compiled
    """The damped step ``(A + lambda diag(scale)) dx = -g``: ``(dx, predicted decrease, ok)``."""
    A, g, ctl, scale = state
    n = A.shape[0]
    M = A.copy()
    rhs = np.empty((n, 1))
    for i in range(n):
        M[i, i] += ctl[1] * scale[i]
        rhs[i, 0] = -g[i]
    sol, ok = lu_solve(M, rhs)
    dx = sol[:, 0].copy()
    pred = 0.0
    for i in range(n):
        pred += dx[i] * (ctl[1] * scale[i] * dx[i] - g[i])
    return dx, pred, ok and np.all(np.isfinite(dx))


@jit
def lm_update(state, x, dx, pred, rn, Jn, tol):  # pragma: no cover - compiled
    """Accept ``x + dx`` (residuals ``rn``, Jacobian ``Jn`` there) if it lowers the cost, update the damping
    (Nielsen) and the state in place; returns ``(x, done)``, done when the step or the relative decrease
    is below ``tol``."""
    A, g, ctl, scale = state
    cn = rn @ rn
    small = np.sqrt(dx @ dx) <= tol * (np.sqrt(x @ x) + tol)
    if np.isfinite(cn) and cn < ctl[0]:
        rho = (ctl[0] - cn) / max(pred, 1e-300)
        done = small or ctl[0] - cn <= tol * ctl[0]
        ctl[0] = cn
        An, gn = normal_equations(Jn, rn)
        A[:, :] = An
        g[:] = gn
        for i in range(A.shape[0]):
            scale[i] = max(scale[i], A[i, i])
        ctl[1] *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
        ctl[2] = 2.0
        return x + dx, done
    ctl[1] *= ctl[2]
    ctl[2] *= 2.0
    return x, small
