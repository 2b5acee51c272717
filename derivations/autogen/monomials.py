"""Monomials as exponent tuples (no dependencies): grevlex order, enumeration, division, product.

A monomial in ``n`` unknowns is a tuple of ``n`` non-negative exponents, e.g. ``(2, 0, 1)`` for
``x1^2 x3``. Grevlex compares the total degree first, then the *last* unknown (smaller exponent is
greater), so ``x1 > x2 > ... > xn``.
"""

from __future__ import annotations

import itertools

__all__ = ["Monomial", "grevlex_key", "monomials_upto", "divides", "mul"]

Monomial = tuple[int, ...]


def grevlex_key(m: Monomial) -> tuple:
    """Sort key, *larger* is greater in grevlex (``x1 > x2 > ...``); sort with ``reverse=True``."""
    return (sum(m), tuple(-e for e in reversed(m)))


def monomials_upto(degree: int, nvars: int) -> list[Monomial]:
    """All monomials of total degree ``<= degree`` in ``nvars`` unknowns, grevlex descending."""
    out = [m for m in itertools.product(range(degree + 1), repeat=nvars) if sum(m) <= degree]
    return sorted(out, key=grevlex_key, reverse=True)


def divides(a: Monomial, b: Monomial) -> bool:
    """Whether monomial ``a`` divides ``b``."""
    return all(x <= y for x, y in zip(a, b))


def mul(a: Monomial, b: Monomial) -> Monomial:
    """The product ``a b`` (exponents added)."""
    return tuple(x + y for x, y in zip(a, b))
