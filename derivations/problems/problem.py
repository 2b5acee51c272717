"""The :class:`Problem` record: one zero-dimensional polynomial system with symbolic data."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

__all__ = ["Problem"]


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
    pack : callable
        Geometry to data, dtype-generic: integer arrays give exact integer data (the ``Z_p``
        instance), anything else float64. Its source, with the module constants it reads, is
        copied verbatim into the generated module, so it may use only ``numpy as np``.
    integer_geometry : callable ``(rng) -> tuple of int ndarray``
        Random integer arguments of ``pack`` (a generic point of the problem's data manifold).
    sample : callable ``(rng) -> (data (len(data),), x_true (len(unknowns),))``
        A random noise-free numeric instance and one of its true solutions.
    """

    name: str
    title: str
    description: str
    source: str
    unknowns: tuple[sp.Symbol, ...]
    data: tuple[sp.Symbol, ...]
    equations: tuple[sp.Expr, ...]
    pack: Callable[..., np.ndarray]
    integer_geometry: Callable[[np.random.Generator], tuple[np.ndarray, ...]]
    sample: Callable[[np.random.Generator], tuple[np.ndarray, np.ndarray]]
    extras: dict = field(default_factory=dict)

    def zp_instance(self, rng: np.random.Generator, p: int) -> np.ndarray:
        """Integer data in ``[0, p)``, shape ``(len(data),)``: :attr:`pack` of :attr:`integer_geometry`.

        Raises
        ------
        ValueError
            If ``pack`` does not return integers of shape ``(len(data),)``.
        """
        data = self.pack(*self.integer_geometry(rng))
        if data.shape != (len(self.data),) or data.dtype.kind not in "iu":
            raise ValueError(f"pack of the integer geometry must return ints of shape ({len(self.data)},), "
                             f"found {data.dtype} {data.shape}")
        return np.mod(data, p)
