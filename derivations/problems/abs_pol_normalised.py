"""``abs_pol_normalised``: stationary points of the *normalised* orthogonality cost (a study).

The true cost of the unit rotation is ``f(s) = g(s) / (1 + s's)^2`` with ``abs_pol``'s
``g(s) = v(s)' A v(s)``. Its direct gradient system (three quintics, :func:`quintic_equations`)
carries a spurious curve ``{1 + s's = 0, g = 0}``; the quaternion view (eigenvectors of the
quartic form ``F(q)``, ``q = (s, 1)``) gives three *quartics* without it,

    E_k(s) = dg/ds_k - s_k (4 g(s) - s . grad g(s)) = 0,      k = 1, 2, 3,

with up to 40 solutions (the count of a generic quartic form in four variables; confirmed over
Z_p). Data and ``pack`` as ``abs_pol``. Derivation: ``notes/elimination-templates.md``.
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
