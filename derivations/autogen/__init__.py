"""A Python elimination-template generator (after Larsson et al.'s automatic generator).

Stages (each a function ``stage(result) -> result`` adding to one :class:`GeneratorResult`):

1. :func:`~.zp.instantiate` -- random integer data, the equations' coefficients in ``Z_p``;
2. :func:`~.zp.groebner` -- reduced Gröbner basis (SymPy, grevlex, ``modulus=p``);
3. :func:`~.basis.quotient_basis` -- standard monomials ``B`` and the solution count;
4. :func:`~.elimination.template` -- action unknown, reducible monomials ``x B \\ B``, the
   expanded and then greedily reduced elimination template (exact rank tests in ``Z_p``);
5. :func:`~.elimination.verify` -- the template's action matrix equals the Gröbner normal forms;
6. :func:`~.finalise.coefficients` -- coefficient expressions and C0/C1 fill index arrays;
7. :func:`~.finalise.finalise` -- action-matrix extraction and solution read-out indices;
8. :func:`~.codegen.codegen` -- the Python module source;
9. :func:`~.check.check` (optional) -- log10 residual histograms of the generated solver.

All options live in :class:`GeneratorOptions`. Monomials are exponent tuples
(:mod:`.monomials`); exact ``Z_p`` algebra is :mod:`.modp`; :mod:`.report` draws templates.
See ``notes/elimination-templates.md``.
"""

from __future__ import annotations

from ..problems.problem import Problem
from .basis import quotient_basis
from .check import check
from .codegen import codegen
from .elimination import template, verify
from .finalise import coefficients, finalise
from .options import GeneratorOptions
from .result import GeneratorResult
from .zp import groebner, instantiate

__all__ = ["GeneratorOptions", "GeneratorResult", "run"]

_STAGES = (instantiate, groebner, quotient_basis, template, verify, coefficients, finalise, codegen)


def run(problem: Problem, options: GeneratorOptions | None = None, *, check_solver: bool = False
        ) -> GeneratorResult:
    """Run every stage on ``problem``; with ``check_solver`` also the numerical check.

    Returns
    -------
    GeneratorResult
        ``.code`` holds the generated module; ``.summary`` the check (when run).
    """
    res = GeneratorResult(problem, options or GeneratorOptions())
    for stage in _STAGES:
        stage(res)
    if check_solver:
        check(res)
    return res
