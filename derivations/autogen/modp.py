"""Exact linear algebra over ``Z_p`` with NumPy ``int64`` (``p < 2**31`` so products fit)."""

from __future__ import annotations

import numpy as np

from .monomials import Monomial, mul

__all__ = ["rank", "rref", "inv_mod", "template_matrix"]


def inv_mod(a: int, p: int) -> int:
    """Multiplicative inverse of ``a`` modulo the prime ``p``."""
    return pow(int(a) % p, p - 2, p)


def _bring_pivot(R: np.ndarray, r: int, c: int) -> bool:
    """Swap the first row >= ``r`` with a non-zero in column ``c`` into row ``r``; False if none."""
    nz = np.nonzero(R[r:, c])[0]
    if nz.size == 0:
        return False
    k = r + int(nz[0])
    if k != r:
        R[[r, k]] = R[[k, r]]
    return True


def rref(M: np.ndarray, p: int, ncols: int | None = None) -> tuple[np.ndarray, list[int]]:
    """Reduced row echelon form of ``M mod p``, pivoting only in the first ``ncols`` columns.

    Returns
    -------
    R : ndarray of int64, shape of ``M``
    pivots : list of int
        Pivot column of each of the first ``len(pivots)`` rows of ``R``.
    """
    R = np.mod(np.array(M, dtype=np.int64), p)
    m, n = R.shape
    ncols = n if ncols is None else ncols
    pivots: list[int] = []
    r = 0
    for c in range(ncols):
        if r == m:
            break
        if not _bring_pivot(R, r, c):
            continue
        R[r] = (R[r] * inv_mod(R[r, c], p)) % p
        col = R[:, c].copy()
        col[r] = 0
        rows = np.nonzero(col)[0]
        if rows.size:
            R[rows] = (R[rows] - col[rows, None] * R[r]) % p
        pivots.append(c)
        r += 1
    return R, pivots


def rank(M: np.ndarray, p: int) -> int:
    """Rank of ``M mod p`` (forward elimination only)."""
    R = np.mod(np.array(M, dtype=np.int64), p)
    m, n = R.shape
    r = 0
    for c in range(n):
        if r == m:
            break
        if not _bring_pivot(R, r, c):
            continue
        inv = inv_mod(R[r, c], p)
        below = R[r + 1:, c]
        rows = np.nonzero(below)[0] + r + 1
        if rows.size:
            R[rows] = (R[rows] - ((R[rows, c] * inv) % p)[:, None] * R[r]) % p
        r += 1
    return r


def template_matrix(equations: list[dict[Monomial, int]], rows: list[tuple[int, Monomial]],
                    columns: list[Monomial], ignore: frozenset[Monomial] | set[Monomial] = frozenset()
                    ) -> np.ndarray:
    """Template rows ``m * f_i`` in ``Z_p`` on ``columns``, shape ``(len(rows), len(columns))``, int64.

    ``equations[i]`` is ``f_i`` as ``{monomial: coefficient mod p}``; ``rows`` lists the pairs
    ``(i, m)``; products that fall on a monomial in ``ignore`` are skipped.
    """
    col = {c: j for j, c in enumerate(columns)}
    M = np.zeros((len(rows), len(columns)), dtype=np.int64)
    for r, (i, m) in enumerate(rows):
        for mono, v in equations[i].items():
            t = mul(m, mono)
            if t not in ignore:
                M[r, col[t]] = v
    return M
