"""``abs_pol``: rotation from event-plane normals by the stationary points of a quartic cost.

Each slice ``i`` (line direction ``d_i`` in the world, event-plane normal ``n_i`` in the camera)
gives ``n_i' R d_i = 0``; with the unnormalised Cayley rotation ``R~(s) = (1 - s's) I + 2 [s]x +
2 s s'`` (``R = R~ / (1 + s's)``) that is ``a(n_i, d_i)' v(s) = 0``, with :data:`MONOMIALS`
``v(s) = (s1^2, s1 s2, s1 s3, s2^2, s2 s3, s3^2, s1, s2, s3, 1)`` and ``a(n, d) = K kron(n, d)``
(:data:`K` is ``(10, 9)``, ``kron(n, d)[3 j + k] = n_j d_k``). The cost ``v(s)' A v(s)``,
``A = sum_i a_i a_i'``, costs the same for any ``S >= 3`` slices; its half gradient is three
cubics with up to 27 complex roots.

Data layout: ``A[np.triu_indices(10)]`` (55 values, upper triangle row-major); :func:`pack`
builds it (dtype-generic: integer slices give the exact integer data of the ``Z_p`` stage).
Notes: ``notes/elimination-templates.md``.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import sympy as sp

from ..constraints import cayley_unnormalised
from .problem import Problem

__all__ = ["S", "MONOMIALS", "K", "a_vector", "data_symbols", "A_matrix", "cost", "equations", "problem",
           "pack", "random_slices", "integer_slices"]

S = sp.symbols("s1 s2 s3")
s1, s2, s3 = S
MONOMIALS: tuple[sp.Expr, ...] = (s1**2, s1 * s2, s1 * s3, s2**2, s2 * s3, s3**2, s1, s2, s3,
                                  sp.Integer(1))


def a_vector(n, d) -> sp.Matrix:
    """Coefficients ``a`` (10 x 1) with ``n' R~(s) d = a' v(s)`` (``v`` = :data:`MONOMIALS`)."""
    expr = sp.expand((sp.Matrix(n).T * cayley_unnormalised(S) * sp.Matrix(d))[0])
    poly = sp.Poly(expr, *S)
    return sp.Matrix([poly.coeff_monomial(m) for m in MONOMIALS])


@cache
def _K() -> sp.Matrix:
    n = sp.symbols("n1:4")
    d = sp.symbols("d1:4")
    a = a_vector(n, d)
    polys = [sp.Poly(a[r], *n, *d) for r in range(10)]
    return sp.Matrix(10, 9, lambda r, c: polys[r].coeff_monomial(n[c // 3] * d[c % 3]))


K: sp.Matrix = _K()
"""``(10, 9)`` integer matrix with ``a(n, d) = K kron(n, d)``."""

_K = np.array(K.tolist(), dtype=np.int64)
"""(10, 9): a(n, d) = _K @ kron(n, d), so that n' R~(s) d = a' v(s) (exact integers)."""

_K_FLOAT = _K.astype(float)
"""``_K`` as float64 (no cast per call on the float path)."""

_IU_ROW, _IU_COL = np.triu_indices(10)
"""Row and column indices of the upper triangle of a 10 x 10 matrix, row-major."""


def data_symbols() -> tuple[sp.Symbol, ...]:
    """The 55 data symbols ``A_j_k`` (``j <= k``), upper triangle row-major."""
    return tuple(sp.Symbol(f"A{j}_{k}") for j, k in zip(_IU_ROW, _IU_COL))


def A_matrix() -> sp.Matrix:
    """Symmetric 10 x 10 matrix of the data symbols."""
    syms = iter(data_symbols())
    A = sp.zeros(10, 10)
    for j, k in zip(_IU_ROW, _IU_COL):
        A[j, k] = A[k, j] = next(syms)
    return A


def cost() -> sp.Expr:
    """``v(s)' A v(s)`` (quartic in ``s``, linear in the data)."""
    v = sp.Matrix(MONOMIALS)
    return sp.expand((v.T * A_matrix() * v)[0])


def equations() -> tuple[sp.Expr, ...]:
    """``(1/2) d cost / d s_k`` for ``k = 1, 2, 3`` (three cubics)."""
    f = cost()
    return tuple(sp.expand(sp.diff(f, x) / 2) for x in S)


def pack(n, d):
    """Data ``A[triu]`` (..., 55) from event-plane normals and line directions.

    Parameters
    ----------
    n : array-like, shape (..., S, 3)
        Event-plane normals in the camera frame (any scale; unit in practice), ``S >= 3``.
    d : array-like, shape (..., S, 3)
        Line directions in the world frame.

    Returns
    -------
    data : ndarray, shape (..., 55)
        Upper triangle (row-major) of ``A = sum_i a_i a_i'`` with ``a_i = a(n_i, d_i)``; exact
        integers (int64) when both inputs are integer arrays, else float64.
    """
    n = np.asarray(n)
    d = np.asarray(d)
    exact = n.dtype.kind in "iu" and d.dtype.kind in "iu"
    if not exact:
        n, d = n.astype(float, copy=False), d.astype(float, copy=False)
    if n.ndim < 2 or n.shape[-1] != 3 or n.shape[-2] < 3:
        raise ValueError(f"n must have shape (..., S, 3) with S >= 3, found {n.shape}")
    if d.shape != n.shape:
        raise ValueError(f"d must have the shape of n {n.shape}, found {d.shape}")
    w = (n[..., :, None] * d[..., None, :]).reshape(n.shape[:-1] + (9,))
    a = w @ (_K if exact else _K_FLOAT).T
    A = np.swapaxes(a, -1, -2) @ a
    return A[..., _IU_ROW, _IU_COL]


def random_slices(rng: np.random.Generator, n_slices: int, s_true: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Noise-free slices: unit directions ``d (S, 3)`` and unit normals ``n (S, 3)`` with
    ``n' R d = 0`` for ``R`` from ``s_true`` (uniformly random rotation when ``None``).

    Returns ``(n, d, s_true)``.
    """
    if s_true is None:
        q = rng.standard_normal(4)
        q /= np.linalg.norm(q)
        s_true = q[:3] / q[3]
    s = np.asarray(s_true, dtype=float)
    ss = s @ s
    Sx = np.array([[0.0, -s[2], s[1]], [s[2], 0.0, -s[0]], [-s[1], s[0], 0.0]])
    R = ((1 - ss) * np.eye(3) + 2 * Sx + 2 * np.outer(s, s)) / (1 + ss)
    d = rng.standard_normal((n_slices, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    n = np.cross(d @ R.T, rng.standard_normal((n_slices, 3)))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return n, d, s


def integer_slices(rng: np.random.Generator, n_slices: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Random integer normals and directions ``(n, d)``, each ``(n_slices, 3)`` in ``[-40, 40]``
    (generic slices, not noise-free; ``pack`` of them is exact)."""
    n = rng.integers(-40, 41, size=(n_slices, 3))
    d = rng.integers(-40, 41, size=(n_slices, 3))
    return n, d


def _sample(rng: np.random.Generator, n_slices: int = 10) -> tuple[np.ndarray, np.ndarray]:
    n, d, s = random_slices(rng, n_slices)
    return pack(n, d), s


@cache
def problem() -> Problem:
    """The :class:`~derivations.problems.Problem` ``abs_pol``."""
    return Problem(
        name="abs_pol",
        title="Cayley rotation s from sum_i (n_i' R~(s) d_i)^2 -> stationary: grad (v(s)' A v(s)) = 0.",
        description=(
            "Three cubics ``(1/2) d/ds_k v(s)' A v(s) = 0`` (up to 27 complex solutions), with\n"
            "``v(s) = (s1^2, s1 s2, s1 s3, s2^2, s2 s3, s3^2, s1, s2, s3, 1)`` and\n"
            "``A = sum_i a_i a_i'``, ``n_i' R~(s) d_i = a_i' v(s)``,\n"
            "``R~(s) = (1 - s's) I + 2 [s]x + 2 s s'`` (rotation ``R~(s) / (1 + s's)``).\n"
            "Data: the 55 entries ``A[np.triu_indices(10)]`` (upper triangle, row-major);\n"
            "``pack(n, d)`` builds them from ``S >= 3`` slices."
        ),
        source="derivations.problems.abs_pol",
        unknowns=S,
        data=data_symbols(),
        equations=equations(),
        pack=pack,
        integer_geometry=integer_slices,
        sample=_sample,
    )
