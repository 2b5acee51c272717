"""Run time shared by the generated elimination-template solvers in :mod:`eventgeom.solvers._gen`.

Hand-written and problem independent: the generated modules hold only the problem-specific parts
(coefficient code, index arrays, quotient basis, extraction indices) in a :class:`Template` and call
:meth:`Template.solve`. Everything is vectorised over a leading batch axis.

Method (see ``notes/elimination-templates.md``): for each instance the template matrices are filled
by flat index arrays, ``C0.ravel()[c0_idx] = c[c0_src]`` and likewise ``C1``; ``X = C0^-1 C1``;
the action matrix ``M`` (``M b(x) = x_a b(x)`` on the quotient basis ``b``) has unit rows where
``x_a b_j`` is a basis monomial and rows ``-X[red_x]`` elsewhere; its eigenvectors are ``b(x)`` at
the solutions, so ``x_k = v[sol_num[k]] / v[sol_den]``. Optionally the real roots get guarded Newton
steps on the original equations.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["Template"]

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
        C0, C1 = self.matrices(c)
        try:
            X = np.linalg.solve(C0, C1)
        except np.linalg.LinAlgError:
            X = np.full(C1.shape, np.nan)
            for k in range(C0.shape[0]):  # fallback only when the batched solve hits a singular C0
                try:
                    X[k] = np.linalg.solve(C0[k], C1[k])
                except np.linalg.LinAlgError:
                    pass
        M = np.repeat(self._M0[None], c.shape[0], axis=0)
        M[:, self.red_rows, :] = -X[:, self.red_x, :]
        return M

    def solve(self, data, coefficients: Callable[[NDArray[np.float64]], NDArray[np.float64]]
              ) -> NDArray[np.complex128]:
        """All solutions ``(..., N, n_unknowns)`` (complex; NaN for a singular instance)."""
        data = self.check_data(data)
        batch = data.shape[:-1]
        c = coefficients(data.reshape(-1, self.n_data))
        M = self.action_matrix(c)
        ok = np.isfinite(M).all(axis=(1, 2))
        if not ok.all():
            M[~ok] = 0.0
        V = np.linalg.eig(M).eigenvectors
        with np.errstate(divide="ignore", invalid="ignore"):
            x = V[:, self.sol_num, :] / V[:, self.sol_den, None, :]
        x[~ok] = np.nan
        x = np.swapaxes(x, 1, 2)
        if self.newton_steps:
            x = self.newton(c, x, self.newton_steps)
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
        """``steps`` guarded Newton iterations, in real arithmetic, on the real roots (``Im x == 0``).

        Only the real roots are gathered and iterated; a step is kept only where it lowers ``|F|``;
        complex roots are returned unchanged.
        """
        real = np.isfinite(x).all(axis=-1) & (x.imag == 0).all(axis=-1)
        inst, root = np.nonzero(real)
        if inst.size == 0:
            return x
        FcT = self.coefficient_table(c[inst])  # (K, T, n_eq)
        xr = x.real[inst, root][:, None, :]  # (K, 1, nv)
        F, Jf = self.equations(FcT, xr)
        r = np.sqrt(np.sum(F * F, axis=-1))  # |F| (as np.linalg.norm, without its overhead)
        for step in range(steps):
            try:
                dx = np.linalg.solve(Jf, F[..., None])[..., 0]
            except np.linalg.LinAlgError:
                dx = (np.linalg.pinv(Jf) @ F[..., None])[..., 0]
            xn = xr - dx
            more = step + 1 < steps
            Fn, Jn = self.equations(FcT, xn, jacobian=more)
            rn = np.sqrt(np.sum(Fn * Fn, axis=-1))
            better = rn < r
            xr = np.where(better[..., None], xn, xr)
            if more:
                F = np.where(better[..., None], Fn, F)
                Jf = np.where(better[..., None, None], Jn, Jf)
                r = np.where(better, rn, r)
        out = x.copy()
        out[inst, root] = xr[:, 0, :]
        return out
