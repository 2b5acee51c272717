"""``abs_pol_minimal``: rotation from exactly three event-plane normals (the minimal case).

Three slices give three quadrics ``n_i' R~(s) d_i = a_i' v(s) = 0`` (``i = 1, 2, 3``) in the
Cayley parameters ``s`` with up to 8 complex common roots; notation, ``v(s)`` and ``a(n, d)``
as in :mod:`derivations.problems.abs_pol`. This is the solver robust estimation samples with.

Data layout: the three a-vectors one after the other, ``data[10 i + k] = a_i[k]`` (30 values).
"""

from __future__ import annotations

from functools import cache

import numpy as np
import sympy as sp

from .abs_pol import _K, _K_FLOAT, MONOMIALS, S, integer_slices, random_slices
from .problem import Problem

__all__ = ["data_symbols", "equations", "problem", "pack"]


def data_symbols() -> tuple[sp.Symbol, ...]:
    """The 30 data symbols ``a{i}_{k}`` (slice ``i`` in 0..2, monomial ``k`` in 0..9)."""
    return tuple(sp.Symbol(f"a{i}_{k}") for i in range(3) for k in range(10))


def equations() -> tuple[sp.Expr, ...]:
    """``a_i' v(s)`` for the three slices (three quadrics)."""
    a = data_symbols()
    return tuple(sp.expand(sum(a[10 * i + k] * MONOMIALS[k] for k in range(10))) for i in range(3))


def pack(n, d):
    """Data (..., 30): the three a-vectors ``a(n_i, d_i)`` one after the other.

    Parameters
    ----------
    n : array-like, shape (..., 3, 3)
        Three event-plane normals (rows) in the camera frame.
    d : array-like, shape (..., 3, 3)
        The three line directions (rows) in the world frame.

    Returns
    -------
    data : ndarray, shape (..., 30)
        Exact integers (int64) when both inputs are integer arrays, else float64.
    """
    n = np.asarray(n)
    d = np.asarray(d)
    exact = n.dtype.kind in "iu" and d.dtype.kind in "iu"
    if not exact:
        n, d = n.astype(float, copy=False), d.astype(float, copy=False)
    if n.ndim < 2 or n.shape[-2:] != (3, 3):
        raise ValueError(f"n must have shape (..., 3, 3), found {n.shape}")
    if d.shape != n.shape:
        raise ValueError(f"d must have the shape of n {n.shape}, found {d.shape}")
    w = (n[..., :, None] * d[..., None, :]).reshape(n.shape[:-1] + (9,))
    return (w @ (_K if exact else _K_FLOAT).T).reshape(n.shape[:-2] + (30,))


def _integer_slices(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    return integer_slices(rng, 3)


def _sample(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    n, d, s = random_slices(rng, 3)
    return pack(n, d), s


@cache
def problem() -> Problem:
    """The :class:`~derivations.problems.Problem` ``abs_pol_minimal``."""
    return Problem(
        name="abs_pol_minimal",
        title="Cayley rotation s from three slices: n_i' R~(s) d_i = 0, i = 1, 2, 3 (three quadrics).",
        description=(
            "Three quadrics ``a_i' v(s) = 0`` (up to 8 complex solutions), with\n"
            "``v(s) = (s1^2, s1 s2, s1 s3, s2^2, s2 s3, s3^2, s1, s2, s3, 1)``,\n"
            "``n_i' R~(s) d_i = a_i' v(s)``, ``R~(s) = (1 - s's) I + 2 [s]x + 2 s s'``.\n"
            "Data: ``data[10 i + k] = a_i[k]`` (30 values); ``pack(n, d)`` builds them."
        ),
        source="derivations.problems.abs_pol_minimal",
        unknowns=S,
        data=data_symbols(),
        equations=equations(),
        pack=pack,
        integer_geometry=_integer_slices,
        sample=_sample,
    )
