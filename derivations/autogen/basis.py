"""Stage 3: monomial helpers and the quotient-ring basis (standard monomials)."""

from __future__ import annotations

import itertools
import time

from .result import GeneratorResult, Monomial

__all__ = ["grevlex_key", "monomials_upto", "divides", "quotient_basis", "mul"]


def grevlex_key(m: Monomial) -> tuple:
    """Sort key, *larger* is greater in grevlex (``x1 > x2 > ...``); sort with ``reverse=True``."""
    return (sum(m), tuple(-e for e in reversed(m)))


def monomials_upto(degree: int, nvars: int) -> list[Monomial]:
    """All monomials of total degree ``<= degree``, grevlex descending."""
    out = [m for m in itertools.product(range(degree + 1), repeat=nvars) if sum(m) <= degree]
    return sorted(out, key=grevlex_key, reverse=True)


def divides(a: Monomial, b: Monomial) -> bool:
    """Whether monomial ``a`` divides ``b``."""
    return all(x <= y for x, y in zip(a, b))


def mul(a: Monomial, b: Monomial) -> Monomial:
    return tuple(x + y for x, y in zip(a, b))


def quotient_basis(res: GeneratorResult) -> GeneratorResult:
    """Standard monomials (not divisible by any leading monomial) and the solution count.

    Raises
    ------
    RuntimeError
        When the ideal is not zero-dimensional (some unknown has no pure power among the leads).
    """
    t0 = time.perf_counter()
    n = len(res.problem.unknowns)
    bounds = []
    for k in range(n):
        pure = [m[k] for m in res.leading if all(e == 0 for j, e in enumerate(m) if j != k)]
        if not pure:
            raise RuntimeError(f"ideal is not zero-dimensional: no leading pure power of unknown {k}")
        bounds.append(min(pure))
    cands = itertools.product(*[range(b) for b in bounds])
    B = [m for m in cands if not any(divides(lm, m) for lm in res.leading)]
    res.basis = sorted(B, key=grevlex_key, reverse=True)
    res.n_solutions = len(res.basis)
    res.timings["quotient_basis"] = time.perf_counter() - t0
    return res
