"""Stages 1-2: a random integer instance in ``Z_p`` and its Gröbner basis (SymPy, grevlex)."""

from __future__ import annotations

import time

import numpy as np
import sympy as sp

from .modp import inv_mod
from .monomials import Monomial
from .result import GeneratorResult

__all__ = ["instantiate", "groebner", "to_mod_p"]


def to_mod_p(x: sp.Expr, p: int) -> int:
    """Exact rational ``x`` as an element of ``Z_p``."""
    q = sp.Rational(x)
    return (int(q.p) * inv_mod(int(q.q), p)) % p


def instantiate(res: GeneratorResult) -> GeneratorResult:
    """Random integer data (seed ``options.seed``); symbolic and ``Z_p`` coefficients per equation."""
    t0 = time.perf_counter()
    prob, p = res.problem, res.options.prime
    rng = np.random.default_rng(res.options.seed)
    res.zp_data = np.asarray(prob.zp_instance(rng, p), dtype=np.int64)
    if res.zp_data.shape != (len(prob.data),):
        raise ValueError(f"zp_instance must return shape ({len(prob.data)},), found {res.zp_data.shape}")
    subs = {s: sp.Integer(int(v)) for s, v in zip(prob.data, res.zp_data)}
    res.sym_coeffs, res.zp_equations = [], []
    for f in prob.equations:
        poly = sp.Poly(sp.expand(f), *prob.unknowns)
        sym = {tuple(m): sp.expand(c) for m, c in zip(poly.monoms(), poly.coeffs())}
        res.sym_coeffs.append(sym)
        zp = {m: to_mod_p(c.xreplace(subs), p) for m, c in sym.items()}
        res.zp_equations.append({m: v for m, v in zp.items() if v})
    res.timings["instantiate"] = time.perf_counter() - t0
    return res


def _as_expr(poly: dict[Monomial, int], gens: tuple[sp.Symbol, ...]) -> sp.Expr:
    return sp.Add(*[c * sp.Mul(*[g**e for g, e in zip(gens, m)]) for m, c in poly.items()])


def groebner(res: GeneratorResult) -> GeneratorResult:
    """Reduced Gröbner basis (grevlex, ``modulus=p``) of the ``Z_p`` instance and its leading monomials."""
    t0 = time.perf_counter()
    gens, p = res.problem.unknowns, res.options.prime
    exprs = [_as_expr(f, gens) for f in res.zp_equations]
    G = sp.groebner(exprs, *gens, order="grevlex", modulus=p)
    res.groebner_basis, res.leading = [], []
    for g in G.exprs:
        poly = sp.Poly(g, *gens, modulus=p)
        monos, coeffs = poly.monoms(order="grevlex"), poly.coeffs(order="grevlex")
        terms = {tuple(m): int(c) % p for m, c in zip(monos, coeffs)}
        res.groebner_basis.append(terms)
        res.leading.append(tuple(poly.monoms(order="grevlex")[0]))
    res.extra["groebner"] = G
    res.timings["groebner"] = time.perf_counter() - t0
    return res
