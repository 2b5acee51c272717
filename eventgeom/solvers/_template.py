"""Run time shared by the generated elimination-template solvers in :mod:`eventgeom.solvers._gen`.

Hand-written and problem independent: the generated modules hold only the problem-specific parts
(coefficient code, index arrays, quotient basis, extraction indices) in a :class:`Template` and call
:meth:`Template.solve` (data ``(..., n_data)`` -> complex solutions ``(..., N, n_unknowns)``).
Everything is vectorised over a leading batch axis and runs in one compiled loop (:func:`jit`).

Method (``notes/elimination-templates.md``): ``C0`` and ``C1`` are filled by flat index arrays,
``X = C0^-1 C1`` (:func:`~eventgeom.solvers._kernels.lu_solve`); the action matrix ``M`` (``M b(x) =
x_a b(x)`` on the quotient basis ``b``) has unit rows where ``x_a b_j`` is a basis monomial and rows
``-X[red_x]`` elsewhere; its eigenvectors are ``b(x)`` at the solutions, ``x_k = v[sol_num[k]] /
v[sol_den]``. The eigen-solve is LAPACK's dgeev in full, or (``real_tol``, real solutions only) the
eigenvalues by :mod:`eventgeom.solvers._eig_small` and one inverse iteration per real eigenvalue
(:func:`_eigenvector_chains`). Optionally the real roots get guarded Newton steps.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from . import _kernels
from ._eig_small import eigvals_small
from ._kernels import jit

__all__ = ["Template", "jit"]


IntArray = NDArray[np.intp]


@dataclass(frozen=True, eq=False)
class Template:
    """Problem-specific arrays of one generated solver (constructed by the generated module).

    Attributes
    ----------
    n_data, n_unknowns, n_solutions : int
        Lengths of ``data``'s last axis, of a solution, and the number of solutions.
    rows, c0_cols : int
        Shape of ``C0`` (square); ``C1`` is ``rows x n_solutions``.
    c0_idx, c0_src, c1_idx, c1_src : int arrays
        Flat (row-major) positions in ``C0`` / ``C1`` and the coefficient each one takes.
    unit_rows, unit_cols, red_rows, red_x : int arrays
        Action matrix: ``M[unit_rows, unit_cols] = 1`` and ``M[red_rows] = -X[red_x]``.
    sol_num : int array, sol_den : int
        Eigenvector entries of the unknowns and of the monomial ``1``.
    eq_exp : int array (T, n_unknowns)
        Monomials of the equations; ``eq_src`` (n_eq, T) their coefficient indices into ``c``
        (``len(c)`` marks a structural zero).
    newton_steps : int
        Guarded Newton iterations on the real roots (0 disables).
    """

    n_data: int
    n_unknowns: int
    n_solutions: int
    rows: int
    c0_cols: int
    c0_idx: IntArray
    c0_src: IntArray
    c1_idx: IntArray
    c1_src: IntArray
    unit_rows: IntArray
    unit_cols: IntArray
    red_rows: IntArray
    red_x: IntArray
    sol_num: IntArray
    sol_den: int
    eq_exp: IntArray
    eq_src: IntArray
    newton_steps: int = 0

    def __post_init__(self) -> None:
        nv = self.n_unknowns
        object.__setattr__(self, "_eq_dexp", np.maximum(self.eq_exp - 1, 0))
        object.__setattr__(self, "_eq_deg", int(self.eq_exp.max()))
        # gather indices into the power table P (..., nv, deg + 1) for all monomials at once:
        # P[..., _var, eq_exp] = (x_j^e_j) (..., T, nv) and P[..., _var, _eq_dexp] for d/dx_j
        object.__setattr__(self, "_var", np.broadcast_to(np.arange(nv), self.eq_exp.shape))
        object.__setattr__(self, "_own", np.eye(nv, dtype=bool)[None])  # (1, nv, nv): factor k == j
        object.__setattr__(self, "_eq_fexp", self.eq_exp.astype(float))
        # preallocated action-matrix template: unit rows set once, reducible rows filled per call
        M0 = np.zeros((self.n_solutions, self.n_solutions))
        M0[self.unit_rows, self.unit_cols] = 1.0
        object.__setattr__(self, "_M0", M0)
        object.__setattr__(self, "_chain", _eigenvector_chains(self.n_solutions, self.unit_rows, self.unit_cols))
        object.__setattr__(self, "_work", None)

    def _workspace(self) -> NDArray[np.float64]:
        """dgeev workspace for the action matrices (queried once)."""
        if self._work is None:
            object.__setattr__(self, "_work", np.empty(_kernels.eig_work_size(self.n_solutions)))
        return self._work

    # -- input --------------------------------------------------------------------------------------
    def check_data(self, data) -> NDArray[np.float64]:
        """``data`` as a float array of shape (..., n_data), else ``ValueError``."""
        data = np.asarray(data, dtype=float)
        if data.ndim < 1 or data.shape[-1] != self.n_data:
            raise ValueError(f"data must have shape (..., {self.n_data}), found {data.shape}")
        return data

    # -- template -----------------------------------------------------------------------------------
    def matrices(self, c: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``C0 (n, rows, c0_cols)`` and ``C1 (n, rows, n_solutions)`` from coefficients ``c (n, K)``."""
        n = c.shape[0]
        C0 = np.zeros((n, self.rows * self.c0_cols))
        C0[:, self.c0_idx] = c[:, self.c0_src]
        C1 = np.zeros((n, self.rows * self.n_solutions))
        C1[:, self.c1_idx] = c[:, self.c1_src]
        return C0.reshape(n, self.rows, self.c0_cols), C1.reshape(n, self.rows, self.n_solutions)

    def action_matrix(self, c: NDArray[np.float64]) -> NDArray[np.float64]:
        """Action matrices ``(n, N, N)``; an instance with a singular ``C0`` gets NaN."""
        c = np.ascontiguousarray(c, dtype=float)
        return _action_matrices(c, self.c0_idx, self.c0_src, self.c1_idx, self.c1_src, self.rows,
                                self._M0, self.red_rows, self.red_x)

    def solve(self, data, coefficients: Callable[[NDArray[np.float64]], NDArray[np.float64]],
              real_tol: float | None = None, n_fallback: int = 3) -> NDArray[np.complex128]:
        """Solutions ``(..., N, n_unknowns)``, complex.

        ``real_tol=None``: all ``N`` solutions from the eigenvectors of the action matrix (NaN for
        an instance with a singular ``C0``; ``inf`` for a solution at infinity). With a tolerance:
        only the solutions whose action eigenvalue is real to ``|Im| <= real_tol (1 + |lambda|)``
        (or, if none, the ``n_fallback`` most nearly real ones) are computed, from the eigenvalues
        alone and each eigenvector by inverse iteration on the reduced system of
        :func:`_eigenvector_chains` (real arithmetic at ``Re lambda``; faster, ``notes/kernels.md``);
        the others are NaN.
        """
        data = self.check_data(data)
        batch = data.shape[:-1]
        c = np.ascontiguousarray(coefficients(data.reshape(-1, self.n_data)))
        free, power, free_idx = self._chain
        x = _solve_template(c, self.c0_idx, self.c0_src, self.c1_idx, self.c1_src, self.rows, self._M0,
                            self.red_rows, self.red_x, self.sol_num, self.sol_den, free, power, free_idx,
                            -1.0 if real_tol is None else float(real_tol), int(n_fallback), self._workspace())
        if self.newton_steps:
            _newton_real_roots(c, x, self.eq_exp, self.eq_src, self.newton_steps)
        return x.reshape(batch + (self.n_solutions, self.n_unknowns))

    # -- equations ----------------------------------------------------------------------------------
    def coefficient_table(self, c: NDArray[np.float64]) -> NDArray[np.float64]:
        """Equation coefficients ``(n, T, n_eq)`` so that ``F = monomials(x) @ table``."""
        cz = np.concatenate([c, np.zeros(c.shape[:-1] + (1,))], axis=-1)
        return np.swapaxes(cz[:, self.eq_src], -1, -2)

    def equations(self, FcT: NDArray[np.float64], x: NDArray, jacobian: bool = True
                  ) -> tuple[NDArray, NDArray | None]:
        """Equation values ``F (n, N, n_eq)`` and optionally Jacobians ``(n, N, n_eq, nv)`` at ``x (n, N, nv)``."""
        P = np.empty(x.shape + (self._eq_deg + 1,), dtype=x.dtype)  # powers x_j^k
        P[..., 0] = 1.0
        for k in range(1, self._eq_deg + 1):
            P[..., k] = P[..., k - 1] * x
        E = P[..., self._var, self.eq_exp]  # x_j^e_j: (n, N, T, nv)
        if not jacobian:
            return np.prod(E, axis=-1) @ FcT, None
        # row 0: the monomials; row 1 + j: their derivative in x_j (e_j x_j^(e_j - 1) prod_{k != j})
        D = P[..., self._var, self._eq_dexp] * self._eq_fexp  # (n, N, T, nv)
        Q = np.empty(E.shape[:-1] + (1 + E.shape[-1], E.shape[-1]), dtype=E.dtype)  # (n, N, T, 1 + nv, nv)
        Q[..., 0, :] = E
        Q[..., 1:, :] = np.where(self._own, D[..., :, None], E[..., None, :])
        V = np.swapaxes(np.prod(Q, axis=-1), -1, -2) @ FcT[:, None]  # (n, N, 1 + nv, n_eq)
        return V[..., 0, :], np.swapaxes(V[..., 1:, :], -1, -2)

    def evaluate(self, data, x, coefficients: Callable[[NDArray[np.float64]], NDArray[np.float64]]) -> NDArray:
        """The equations at candidate solutions ``x (..., N, nv)`` -> ``(..., N, n_eq)``."""
        data = self.check_data(data)
        x = np.asarray(x)
        c = coefficients(data.reshape(-1, self.n_data))
        F, _ = self.equations(self.coefficient_table(c), x.reshape((c.shape[0],) + x.shape[-2:]),
                              jacobian=False)
        return F.reshape(x.shape[:-1] + F.shape[-1:])

    def newton(self, c: NDArray[np.float64], x: NDArray[np.complex128], steps: int) -> NDArray[np.complex128]:
        """``steps`` guarded Newton iterations, in real arithmetic, on the real roots (``Im x == 0``)
        of ``x (n, N, nv)``: a step is kept only where it lowers ``|F|``; complex roots are
        returned unchanged (a new array)."""
        out = np.array(x, dtype=complex)
        _newton_real_roots(np.ascontiguousarray(c, dtype=float), out, self.eq_exp, self.eq_src, steps)
        return out


# ---------------------------------------------------------------------------- compiled kernels
@jit
def _action_matrix(cb, c0_idx, c0_src, c1_idx, c1_src, rows, M0, red_rows, red_x, C0, C1):  # pragma: no cover
    """One instance's action matrix from its coefficients ``cb``: ``M0`` with rows ``red_rows`` set
    to ``-X[red_x]``, ``X = C0^-1 C1``. ``C0``, ``C1``: flat work buffers whose entries outside the
    index arrays are zero. Returns ``(M, ok)``; ``ok`` is False for a singular ``C0``."""
    N = M0.shape[0]
    for i in range(c0_idx.shape[0]):
        C0[c0_idx[i]] = cb[c0_src[i]]
    for i in range(c1_idx.shape[0]):
        C1[c1_idx[i]] = cb[c1_src[i]]
    M = M0.copy()
    X, ok = _kernels.lu_solve(C0.reshape(rows, rows), C1.reshape(rows, N))
    if ok:
        for i in range(red_rows.shape[0]):
            for j in range(N):
                M[red_rows[i], j] = -X[red_x[i], j]
        ok = np.all(np.isfinite(M))
    return M, ok


@jit
def _action_matrices(c, c0_idx, c0_src, c1_idx, c1_src, rows, M0, red_rows, red_x):  # pragma: no cover
    """Action matrices (B, N, N) of every instance (NaN for a singular ``C0``)."""
    B, N = c.shape[0], M0.shape[0]
    out = np.empty((B, N, N))
    C0 = np.zeros(rows * rows)
    C1 = np.zeros(rows * N)
    for b in range(B):
        M, ok = _action_matrix(c[b], c0_idx, c0_src, c1_idx, c1_src, rows, M0, red_rows, red_x, C0, C1)
        out[b] = M
        if not ok:
            out[b] = np.nan
    return out


def _eigenvector_chains(N: int, unit_rows: IntArray, unit_cols: IntArray) -> tuple[IntArray, IntArray, IntArray]:
    """Reduce the eigenvector equations of the action matrix to its reducible rows.

    A unit row ``M[r, c] = 1`` says ``b_c = x_a b_r`` (basis monomial ``c`` is the action variable
    times monomial ``r``), so an eigenvector (``b`` at a solution, eigenvalue ``lambda = x_a``) has
    ``v_c = lambda v_r``. Following these chains back, every entry is ``v_j = lambda^power[j]
    v_free[j]`` for one of the entries not reached by a unit row (``free_idx``, as many as
    reducible rows); the reducible rows then give a square system in those alone.

    Returns ``free`` (N,): position in ``free_idx`` of each entry's chain root; ``power`` (N,);
    ``free_idx`` (F,).
    """
    parent = {int(c): int(r) for r, c in zip(unit_rows, unit_cols)}
    free_idx = np.array([j for j in range(N) if j not in parent], dtype=np.intp)
    pos = {int(j): k for k, j in enumerate(free_idx)}
    free = np.empty(N, dtype=np.intp)
    power = np.empty(N, dtype=np.intp)
    for j in range(N):
        k, r = 0, j
        while r in parent:
            r, k = parent[r], k + 1
        free[j], power[j] = pos[r], k
    return free, power, free_idx


@jit
def _solve_template(c, c0_idx, c0_src, c1_idx, c1_src, rows, M0, red_rows, red_x, sol_num, sol_den,
                    free, power, free_idx, real_tol, n_fallback, work):  # pragma: no cover - compiled
    """Solutions ``x (B, N, nv)`` of every instance (see :meth:`Template.solve`)."""
    B, N = c.shape[0], M0.shape[0]
    nv, F = sol_num.shape[0], free_idx.shape[0]
    x = np.full((B, N, nv), np.nan + 0j)
    C0 = np.zeros(rows * rows)  # entries outside c0_idx are structural zeros: set once
    C1 = np.zeros(rows * N)
    A = np.empty((F, F))
    lampow = np.empty(N)
    for b in range(B):
        M, ok = _action_matrix(c[b], c0_idx, c0_src, c1_idx, c1_src, rows, M0, red_rows, red_x, C0, C1)
        if not ok:  # singular C0: this instance has no solutions (NaN)
            continue
        ok = False
        if real_tol >= 0:  # eigenvalues only: the compiled QR algorithm, of the transpose (same
            # eigenvalues, ~40x smaller errors on the ill-conditioned ones of these matrices)
            w, ok = eigvals_small(M.T)
        if not ok:
            w, V, info = _kernels.eig_real(M, real_tol < 0, work)
            if info != 0:
                continue
        if real_tol < 0:  # every solution from its eigenvector
            for k in range(N):
                den = V[sol_den, k]
                for j in range(nv):
                    x[b, k, j] = V[sol_num[j], k] / den if den != 0 else np.inf
            continue
        rel = np.empty(N)
        nsel = 0
        for k in range(N):
            rel[k] = abs(w[k].imag) / (1.0 + abs(w[k]))
            if rel[k] <= real_tol:
                nsel += 1
        sel = np.empty(N, dtype=np.bool_)
        if nsel > 0:
            for k in range(N):
                sel[k] = rel[k] <= real_tol
        else:
            sel[:] = False
            for k in np.argsort(rel)[:n_fallback]:
                sel[k] = True
        for k in range(N):
            if not sel[k]:
                continue
            lam = w[k].real
            for j in range(N):
                lampow[j] = lam ** power[j]
            # reducible row r: sum_j M[r, j] v_j - lam v_r = 0 with v_j = lam^power[j] u[free[j]]
            A[:] = 0.0
            for i in range(F):
                r = red_rows[i]
                for j in range(N):
                    A[i, free[j]] += M[r, j] * lampow[j]
                A[i, free[r]] -= lam * lampow[r]
            u = _kernels.null_vector(A)
            den = lampow[sol_den] * u[free[sol_den]]
            for j in range(nv):
                q = sol_num[j]
                x[b, k, j] = lampow[q] * u[free[q]] / den if den != 0 else np.inf
    return x


@jit
def _equations_at(cb, eq_exp, eq_src, x, F, J):  # pragma: no cover - compiled
    """Equations ``F (n_eq,)`` and Jacobian ``J (n_eq, nv)`` at a real point ``x`` (coefficients ``cb``)."""
    T, nv = eq_exp.shape
    K = cb.shape[0]
    F[:] = 0.0
    J[:] = 0.0
    for t in range(T):
        mono = 1.0
        for j in range(nv):
            mono *= x[j] ** eq_exp[t, j]
        for q in range(eq_src.shape[0]):
            src = eq_src[q, t]
            if src >= K:
                continue
            F[q] += cb[src] * mono
            for j in range(nv):
                e = eq_exp[t, j]
                if e == 0:
                    continue
                dm = e * x[j] ** (e - 1)
                for i in range(nv):
                    if i != j:
                        dm *= x[i] ** eq_exp[t, i]
                J[q, j] += cb[src] * dm


@jit
def _newton_real_roots(c, x, eq_exp, eq_src, steps):  # pragma: no cover - compiled
    """Guarded Newton steps on every finite real root of ``x (B, N, nv)``, in place."""
    B, N, nv = x.shape
    n_eq = eq_src.shape[0]
    F = np.empty(n_eq)
    J = np.empty((n_eq, nv))
    Fn = np.empty(n_eq)
    Jn = np.empty((n_eq, nv))
    xr = np.empty(nv)
    for b in range(B):
        cb = c[b]
        for k in range(N):
            real = True
            for j in range(nv):
                v = x[b, k, j]
                if v.imag != 0.0 or not np.isfinite(v.real):
                    real = False
            if not real:
                continue
            for j in range(nv):
                xr[j] = x[b, k, j].real
            _equations_at(cb, eq_exp, eq_src, xr, F, J)
            r = np.sqrt(np.sum(F * F))
            for _ in range(steps):
                try:
                    dx = np.linalg.solve(J, F)
                except Exception:
                    dx = np.linalg.pinv(J) @ F
                xn = xr - dx
                _equations_at(cb, eq_exp, eq_src, xn, Fn, Jn)
                rn = np.sqrt(np.sum(Fn * Fn))
                if rn < r:
                    xr[:] = xn
                    F[:] = Fn
                    J[:] = Jn
                    r = rn
            for j in range(nv):
                x[b, k, j] = xr[j]
