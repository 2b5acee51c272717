"""``abs_pol_normalised``: stationary points of the *normalised* orthogonality cost (a study).

``abs_pol`` minimises the unnormalised cost ``g(s) = sum_i (n_i' R~(s) d_i)^2 = v(s)' A v(s)``;
the true orthogonality cost of the unit rotation ``R = R~(s) / (1 + s's)`` is

    f(s) = g(s) / (1 + s's)^2 .

Its gradient vanishes where ``(1 + s's) dg/ds_k - 4 g s_k = 0`` (three quintics). That system is
*not* zero-dimensional: on the complex cone ``1 + s's = 0`` it reduces to ``g s_k = 0``, so the
whole curve ``{1 + s's = 0, g = 0}`` is a spurious solution component. A lower-degree form without
it comes from the quaternion view: ``R~(s)`` is the quaternion rotation of ``q = (s, 1)``
(unnormalised), so ``g(s) = F(s, 1)`` for the quartic form ``F(q) = sum_i (n_i' R(q) d_i)^2`` and
the critical points of ``f`` are the eigenvectors ``grad F(q) = lambda q`` of ``F`` on S^3. With
``q_4 = 1``, ``lambda = dF/dq_4 = 4 g - s . grad g`` (Euler), so

    E_k(s) = dg/ds_k - s_k (4 g(s) - s . grad g(s)) = 0,      k = 1, 2, 3,

three *quartics* (the quartic part of ``g`` cancels in ``4 g - s . grad g``, which is a cubic).
Away from ``1 + s's = 0`` they are equivalent to the quintics above. A generic quartic form in
four variables has ``((4 - 1)^4 - 1) / (4 - 2) = 40`` eigenvector classes (Cartwright-Sturmfels),
so up to 40 solutions versus 27 for ``abs_pol``; :func:`derivations.autogen.run` confirms the
count over Z_p for our special (sum-of-squares) quartic.

Data: the same 55 entries ``A[np.triu_indices(10)]`` as ``abs_pol`` (same ``pack``).
"""

from __future__ import annotations

from functools import cache

import numpy as np
import sympy as sp

from . import abs_pol as _ap
from .problem import Problem

__all__ = ["equations", "quintic_equations", "problem", "pack", "cost"]

S = _ap.S
pack = _ap.pack


def cost() -> sp.Expr:
    """The unnormalised quartic ``g(s) = v(s)' A v(s)`` (the normalised cost is ``g / (1 + s's)^2``)."""
    return _ap.cost()


def equations() -> tuple[sp.Expr, ...]:
    """``E_k = dg/ds_k - s_k (4 g - s . grad g)`` for ``k = 1, 2, 3`` (three quartics)."""
    g = cost()
    grad = [sp.diff(g, x) for x in S]
    lam = sp.expand(4 * g - sum(x * gx for x, gx in zip(S, grad)))
    return tuple(sp.expand(gx - x * lam) for x, gx in zip(S, grad))


def quintic_equations() -> tuple[sp.Expr, ...]:
    """The direct form ``(1 + s's) dg/ds_k - 4 g s_k`` (positive-dimensional: see module doc)."""
    g = cost()
    ss = sum(x * x for x in S)
    return tuple(sp.expand((1 + ss) * sp.diff(g, x) - 4 * g * x) for x in S)


def _sample(rng: np.random.Generator, n_slices: int = 10) -> tuple[np.ndarray, np.ndarray]:
    n, d, s = _ap.random_slices(rng, n_slices)
    return pack(n, d), s


@cache
def problem() -> Problem:
    """The :class:`~derivations.problems.Problem` ``abs_pol_normalised`` (study; not generated into ``_gen/``)."""
    base = _ap.problem()
    return Problem(
        name="abs_pol_normalised",
        title=("Cayley rotation s: stationary points of sum_i (n_i' R~(s) d_i)^2 / (1 + s's)^2 "
               "(three quartics)."),
        description=(
            "Three quartics ``E_k = dg/ds_k - s_k (4 g - s . grad g) = 0`` with\n"
            "``g(s) = v(s)' A v(s)`` (up to 40 complex solutions): the critical points of the\n"
            "normalised cost ``g / (1 + s's)^2`` (the true orthogonality cost of ``R(s)``).\n"
            "Data: the 55 entries ``A[np.triu_indices(10)]`` as in ``abs_pol``."
        ),
        source="derivations.problems.abs_pol_normalised",
        unknowns=S,
        data=base.data,
        equations=equations(),
        pack=pack,
        integer_geometry=base.integer_geometry,
        sample=_sample,
    )
