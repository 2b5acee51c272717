"""Polynomial problems, each stated once as SymPy expressions.

A :class:`Problem` bundles the unknowns, the data symbols, the equations (polynomials in the
unknowns whose coefficients are polynomials in the data), a sampler of integer instances for the
Z_p stage of :mod:`derivations.autogen`, a sampler of noise-free numeric instances with their true
solution, and the source of the ``pack`` function that the generated module exposes.

Registered problems (:data:`PROBLEMS`):

``abs_pol``
    Stationary points of the orthogonality cost ``sum_i (n_i' R~(s) d_i)^2`` in the Cayley
    parameters ``s`` (three cubics, up to 27 solutions). Data: the 55 unique entries of ``A``.
``abs_pol_minimal``
    Three slices, ``n_i' R~(s) d_i = 0`` for ``i = 1, 2, 3`` (three quadrics, up to 8 solutions).
``abs_pol_normalised`` (study, when its module is present)
    Stationary points of the cost normalised by ``(1 + s's)^2`` (three quartics, 40 solutions).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

__all__ = ["Problem", "PROBLEMS", "get_problem"]


@dataclass(frozen=True)
class Problem:
    """A zero-dimensional polynomial system with symbolic data.

    Attributes
    ----------
    name : str
        Module name of the generated solver (``eventgeom/solvers/_gen/<name>.py``).
    title : str
        One line: the constraint solved (first line of the generated docstring).
    description : str
        Docstring body for the generated module (data layout, conventions).
    source : str
        Dotted module path of the problem statement (written into the banner).
    unknowns : tuple of sympy.Symbol
        The unknowns, in the order of the generated solutions' last axis.
    data : tuple of sympy.Symbol
        Data symbols, in the order of the generated ``solve(data)``'s last axis.
    equations : tuple of sympy.Expr
        Polynomials in ``unknowns`` (coefficients polynomial in ``data``), all zero at a solution.
    zp_instance : callable ``(rng, p) -> ndarray of int, shape (len(data),)``
        A random instance with integer data in ``[0, p)`` drawn from the problem's data manifold.
    sample : callable ``(rng) -> (data (len(data),), x_true (len(unknowns),))``
        A random noise-free numeric instance and one of its true solutions.
    pack_source : str
        Python source (needs only ``numpy as np``) defining ``pack(...)`` that maps geometry to data.
    pack : callable
        The same packing as a NumPy function (used by ``sample`` and the tests).
    """

    name: str
    title: str
    description: str
    source: str
    unknowns: tuple[sp.Symbol, ...]
    data: tuple[sp.Symbol, ...]
    equations: tuple[sp.Expr, ...]
    zp_instance: Callable[[np.random.Generator, int], np.ndarray]
    sample: Callable[[np.random.Generator], tuple[np.ndarray, np.ndarray]]
    pack_source: str
    pack: Callable[..., np.ndarray]
    extras: dict = field(default_factory=dict)


def get_problem(name: str) -> Problem:
    """The registered problem ``name`` (see :data:`PROBLEMS`)."""
    if name not in PROBLEMS:
        raise ValueError(f"name: unknown problem {name!r}; known: {sorted(PROBLEMS)}")
    return PROBLEMS[name]()


def _registry() -> dict[str, Callable[[], Problem]]:
    from . import abs_pol, abs_pol_minimal

    reg = {"abs_pol": abs_pol.problem, "abs_pol_minimal": abs_pol_minimal.problem}
    try:  # the normalised-cost study (its own module; generated on demand, not committed to _gen/)
        from . import abs_pol_normalised
    except ImportError:  # pragma: no cover - optional study problem
        return reg
    reg["abs_pol_normalised"] = abs_pol_normalised.problem
    return reg


PROBLEMS: dict[str, Callable[[], Problem]] = _registry()
