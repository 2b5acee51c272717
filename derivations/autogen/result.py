"""The one inspectable object every generator stage adds to."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sympy as sp

from ..problems.problem import Problem
from .loader import load_module
from .modp import template_matrix
from .monomials import Monomial
from .options import GeneratorOptions


@dataclass
class GeneratorResult:
    """State of one generator run; each stage of :func:`derivations.autogen.run` fills a group.

    Attributes (by stage)
    ---------------------
    problem, options, timings : the inputs and the seconds spent per stage.
    instantiate : ``zp_data`` (int data), ``sym_coeffs`` (per equation ``{monomial: sympy expr}``),
        ``zp_equations`` (per equation ``{monomial: int mod p}``).
    groebner : ``groebner_basis`` (list of ``{monomial: int}``), ``leading`` (leading monomials).
    quotient_basis : ``basis`` (standard monomials, grevlex descending), ``n_solutions``.
    template : ``action`` (index of the unknown), ``reducible`` (``x * B \\ B``), ``degree``
        (expansion degree), ``initial_shape``, ``rows`` (``(equation, multiplier)`` pairs),
        ``excessive`` / ``reducible`` / ``basis`` column monomials, ``dropped`` (excessive
        monomials in the span of the kept ones, not in C0), ``action_candidates``.
    verify : ``action_matrix_zp`` (from the template, checked against Gröbner normal forms).
    coefficients : ``coeff_exprs`` (unique coefficient expressions in the data), and index arrays
        ``c0_idx, c0_src, c1_idx, c1_src`` (flat template positions and coefficient indices).
    finalise : ``unit_rows, unit_cols, red_rows, red_x``, ``sol_num``, ``sol_den``;
        ``eq_exponents`` (T, nv) monomials of the equations and ``eq_src`` (n_eq, T) their
        coefficient indices into ``c`` (``len(c)`` = structural zero), for the Newton polish.
    codegen : ``code`` (the generated module source), ``operation_count``.
    check : ``residuals`` (dict of log10 arrays) and ``summary`` (text).
    """

    problem: Problem
    options: GeneratorOptions
    timings: dict[str, float] = field(default_factory=dict)
    # instantiate
    zp_data: np.ndarray | None = None
    sym_coeffs: list[dict[Monomial, sp.Expr]] = field(default_factory=list)
    zp_equations: list[dict[Monomial, int]] = field(default_factory=list)
    # groebner
    groebner_basis: list[dict[Monomial, int]] = field(default_factory=list)
    leading: list[Monomial] = field(default_factory=list)
    # quotient basis
    basis: list[Monomial] = field(default_factory=list)
    n_solutions: int = 0
    # template
    action: int = -1
    action_candidates: dict[str, tuple[int, int, int]] = field(default_factory=dict)
    reducible: list[Monomial] = field(default_factory=list)
    degree: int = 0
    initial_shape: tuple[int, int] = (0, 0)
    rows: list[tuple[int, Monomial]] = field(default_factory=list)
    excessive: list[Monomial] = field(default_factory=list)
    dropped: list[Monomial] = field(default_factory=list)
    # verify
    action_matrix_zp: np.ndarray | None = None
    # coefficients / finalise
    coeff_exprs: list[sp.Expr] = field(default_factory=list)
    c0_idx: np.ndarray | None = None
    c0_src: np.ndarray | None = None
    c1_idx: np.ndarray | None = None
    c1_src: np.ndarray | None = None
    unit_rows: np.ndarray | None = None
    unit_cols: np.ndarray | None = None
    red_rows: np.ndarray | None = None
    red_x: np.ndarray | None = None
    sol_num: np.ndarray | None = None
    sol_den: int = -1
    eq_exponents: np.ndarray | None = None
    eq_src: np.ndarray | None = None
    # codegen / check
    code: str = ""
    operation_count: int = 0
    residuals: dict[str, np.ndarray] = field(default_factory=dict)
    summary: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def columns(self) -> list[Monomial]:
        """Template columns: excessive, reducible, basis monomials (C0 = first two groups)."""
        return self.excessive + self.reducible + self.basis

    @property
    def template_shape(self) -> tuple[int, int, int]:
        """``(rows, C0 columns, C1 columns)``."""
        return (len(self.rows), len(self.excessive) + len(self.reducible), len(self.basis))

    def zp_template(self) -> np.ndarray:
        """The reduced template in ``Z_p`` (rows x [excessive, reducible, basis]) -- e.g. for a spy plot."""
        return template_matrix(self.zp_equations, self.rows, self.columns, ignore=set(self.dropped))

    def numeric_template(self, data: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``C0`` and ``C1`` of one float instance ``data (D,)`` (uses the generated code)."""
        mod = self.extra.get("module") or load_module(self.code, self.problem.name)
        self.extra["module"] = mod
        c = mod.coefficients(np.asarray(data, dtype=float)[None])
        C0, C1 = mod._TEMPLATE.matrices(c)
        return C0[0], C1[0]

    def monomial_str(self, m: Monomial) -> str:
        """``m`` as a SymPy string in the problem's unknowns (``"1"`` for the constant)."""
        return str(sp.Mul(*[x**e for x, e in zip(self.problem.unknowns, m)]))
