"""Stage 3: the quotient-ring basis (standard monomials) and the solution count."""

from __future__ import annotations

import itertools
import time

from .monomials import divides, grevlex_key
from .result import GeneratorResult

__all__ = ["quotient_basis"]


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
