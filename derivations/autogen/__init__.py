"""A Python elimination-template generator (after Larsson et al.'s automatic generator).

:func:`run` applies the stages, each ``stage(result) -> result`` adding to one
:class:`GeneratorResult`: ``zp.instantiate`` (integer data, ``Z_p`` coefficients), ``zp.groebner``
(SymPy, grevlex), ``basis.quotient_basis`` (standard monomials, solution count),
``elimination.template`` and ``elimination.verify`` (expanded, greedily reduced template; exact
rank tests and action matrix checked in ``Z_p``), ``finalise.coefficients`` and
``finalise.finalise`` (fill and read-out index arrays), ``codegen.codegen`` (the module source);
``check.check`` optionally adds residual histograms. Options: :class:`GeneratorOptions`.
Building blocks: :mod:`.monomials`, :mod:`.modp`, :mod:`.loader`; pictures: :mod:`.report`.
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
