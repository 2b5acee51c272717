"""Polynomial problems, each stated once as SymPy expressions (a :class:`Problem` each).

Registered problems (:data:`PROBLEMS`):

``abs_pol``
    Stationary points of the orthogonality cost ``sum_i (n_i' R~(s) d_i)^2`` in the Cayley
    parameters ``s`` (three cubics, up to 27 solutions). Data: the 55 unique entries of ``A``.
``abs_pol_minimal``
    Three slices, ``n_i' R~(s) d_i = 0`` for ``i = 1, 2, 3`` (three quadrics, up to 8 solutions).
``abs_pol_normalised`` (a study, not generated into ``_gen/``)
    Stationary points of the cost normalised by ``(1 + s's)^2`` (three quartics, 40 solutions).
"""

from __future__ import annotations

from collections.abc import Callable

from . import abs_pol, abs_pol_minimal, abs_pol_normalised
from .problem import Problem

__all__ = ["Problem", "PROBLEMS", "get_problem"]

PROBLEMS: dict[str, Callable[[], Problem]] = {
    "abs_pol": abs_pol.problem,
    "abs_pol_minimal": abs_pol_minimal.problem,
    "abs_pol_normalised": abs_pol_normalised.problem,
}
"""Problem name -> constructor (each cached)."""


def get_problem(name: str) -> Problem:
    """The registered problem ``name`` (see :data:`PROBLEMS`).

    Raises
    ------
    ValueError
        If ``name`` is not registered.
    """
    if name not in PROBLEMS:
        raise ValueError(f"name: unknown problem {name!r}; known: {sorted(PROBLEMS)}")
    return PROBLEMS[name]()
