"""Stages 7-8: coefficient expressions of the template entries and the finalised index arrays.

Every template entry is a coefficient of one equation, i.e. an expression in the data. The
unique expressions form a coefficient vector ``c``: the data themselves first (``c[:D] = data``),
then the non-trivial expressions. ``C0.ravel()[c0_idx] = c[c0_src]`` (row-major, per instance),
likewise ``C1``. The action matrix ``M`` (``M b(x) = x_action b(x)`` on the quotient basis
``b``) has unit rows ``M[unit_rows, unit_cols] = 1`` where ``x b_j`` is itself a basis monomial,
and rows ``M[red_rows] = -X[red_x]`` with ``X = C0^-1 C1`` elsewhere. The unknowns are read off
the eigenvectors: ``x_k = v[sol_num[k]] / v[sol_den]``.
"""

from __future__ import annotations

import time

import numpy as np
import sympy as sp

from .monomials import Monomial, grevlex_key, mul
from .result import GeneratorResult

__all__ = ["coefficients", "finalise"]


def coefficients(res: GeneratorResult) -> GeneratorResult:
    """Unique coefficient expressions and the flat C0/C1 fill arrays."""
    t0 = time.perf_counter()
    data = list(res.problem.data)
    exprs: list[sp.Expr] = list(data)
    index: dict[sp.Expr, int] = {s: j for j, s in enumerate(data)}
    for sym in res.sym_coeffs:
        for m in sorted(sym, key=grevlex_key, reverse=True):
            e = sym[m]
            if e not in index:
                index[e] = len(exprs)
                exprs.append(e)
    res.coeff_exprs = exprs
    nE, nR, nB = len(res.excessive), len(res.reducible), len(res.basis)
    col0 = {c: j for j, c in enumerate(res.excessive + res.reducible)}
    col1 = {c: j for j, c in enumerate(res.basis)}
    c0: list[tuple[int, int]] = []
    c1: list[tuple[int, int]] = []
    dropped = set(res.dropped)
    for r, (i, m) in enumerate(res.rows):
        for mono, e in res.sym_coeffs[i].items():
            t: Monomial = mul(m, mono)
            if t in dropped:
                continue
            if t in col0:
                c0.append((r * (nE + nR) + col0[t], index[e]))
            else:
                c1.append((r * nB + col1[t], index[e]))
    c0.sort()
    c1.sort()
    res.c0_idx = np.array([a for a, _ in c0], dtype=np.int64)
    res.c0_src = np.array([b for _, b in c0], dtype=np.int64)
    res.c1_idx = np.array([a for a, _ in c1], dtype=np.int64)
    res.c1_src = np.array([b for _, b in c1], dtype=np.int64)
    res.timings["coefficients"] = time.perf_counter() - t0
    return res


def finalise(res: GeneratorResult) -> GeneratorResult:
    """Action-matrix extraction arrays and the eigenvector read-out of the unknowns."""
    t0 = time.perf_counter()
    nv = len(res.problem.unknowns)
    nE = len(res.excessive)
    x = tuple(int(k == res.action) for k in range(nv))
    bidx = {b: j for j, b in enumerate(res.basis)}
    ridx = {r: nE + j for j, r in enumerate(res.reducible)}
    unit_rows, unit_cols, red_rows, red_x = [], [], [], []
    for j, b in enumerate(res.basis):
        xb = mul(x, b)
        if xb in bidx:
            unit_rows.append(j)
            unit_cols.append(bidx[xb])
        else:
            red_rows.append(j)
            red_x.append(ridx[xb])
    res.unit_rows = np.array(unit_rows, dtype=np.int64)
    res.unit_cols = np.array(unit_cols, dtype=np.int64)
    res.red_rows = np.array(red_rows, dtype=np.int64)
    res.red_x = np.array(red_x, dtype=np.int64)
    one = (0,) * nv
    if one not in bidx or any(tuple(int(k == j) for k in range(nv)) not in bidx for j in range(nv)):
        raise RuntimeError("the quotient basis must contain 1 and every unknown to read off solutions")
    res.sol_den = bidx[one]
    res.sol_num = np.array([bidx[tuple(int(k == j) for k in range(nv))] for j in range(nv)], dtype=np.int64)
    index = {e: j for j, e in enumerate(res.coeff_exprs)}
    monos = sorted({m for sym in res.sym_coeffs for m in sym}, key=grevlex_key, reverse=True)
    res.eq_exponents = np.array(monos, dtype=np.int64)
    K = len(res.coeff_exprs)
    res.eq_src = np.array([[index[sym[m]] if m in sym else K for m in monos] for sym in res.sym_coeffs],
                          dtype=np.int64)
    res.timings["finalise"] = time.perf_counter() - t0
    return res
