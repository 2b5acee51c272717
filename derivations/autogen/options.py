"""Options of the elimination-template generator (one documented defaults object)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class GeneratorOptions:
    """All knobs of :func:`derivations.autogen.run`, with their defaults.

    Attributes
    ----------
    prime : int
        Characteristic of the finite field ``Z_p`` in which the symbolic stages work.
    seed : int
        Seed of the random integer instance (fixed, so the generated code is deterministic).
    action : str or None
        Name of the unknown whose multiplication matrix is built (e.g. ``"s1"``). ``None`` tries
        every unknown and keeps the smallest template (ties: the first unknown).
    extra_degree : int
        Expand the equations by monomial multiples up to ``degree(reducible) + extra_degree``
        before reducing (the degree is raised automatically until the reduction exists).
    max_degree : int
        Give up (``RuntimeError``) when the expansion degree would exceed this.
    reduce_rows : bool
        Greedily remove template rows (highest multiplier degree first) while every reducible
        monomial still reduces, then drop the monomials (columns) no remaining row uses.
    newton_steps : int
        Newton iterations on the original equations that the generated ``solve`` applies to every
        real root (real arithmetic, vectorised; a step is kept only where it lowers the residual;
        complex roots are left as they are). 0 disables.
    coefficient_code : str
        ``"cse"``: the non-trivial coefficients as ``sympy.cse`` code (one NumPy expression each);
        ``"linear"``: when they are all linear in the data (checked symbolically, else ``"cse"`` is
        used), one exact matrix product ``data @ _COEFFICIENT_MAP.T`` -- identical values, much
        less per-call overhead for a single instance.
    n_check : int
        Random noise-free numeric instances for the residual histogram of the generated solver.
    check_seed : int
        Seed of those numeric instances.
    """

    prime: int = 30097
    seed: int = 0
    action: str | None = None
    extra_degree: int = 0
    max_degree: int = 12
    reduce_rows: bool = True
    newton_steps: int = 1
    coefficient_code: str = "cse"
    n_check: int = 1000
    check_seed: int = 1
