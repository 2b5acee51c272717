"""Typed errors raised by eventgeom."""

from __future__ import annotations

__all__ = ["DegenerateError"]


class DegenerateError(ValueError):
    """Input that is well formed but cannot determine the requested quantity.

    Raised for too few lines, slices or events for a solver's documented minimum,
    parallel or concurrent lines, empty windows, rank-deficient linear systems and
    similar. A subclass of :class:`ValueError`, so ``except ValueError`` catches it.
    """
