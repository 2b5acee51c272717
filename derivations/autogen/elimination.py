"""Stages 4-6: action monomial, reducible monomials and the reduced elimination template.

The template is a set of rows ``m * f_i`` (monomial multiples of the equations). Its columns are
split into *excessive* monomials ``E``, *reducible* monomials ``R = x B \\ B`` and the quotient
basis ``B``. It is valid when, after eliminating ``E``, every reducible monomial has a row
``r + (combination of B)``: ``rank [C_E C_R] - rank C_E = |R|`` (computed exactly in ``Z_p``).
Rows are then removed greedily (highest multiplier degree first) while the template stays valid,
and monomials no remaining row uses are dropped. When the excessive columns are linearly
dependent (``rank C_E < |E|``) only a spanning subset (Z_p pivot columns) is kept, which makes
``C0 = [C_E C_R]`` square; the entries of the other excessive monomials are simply not filled.
"""

from __future__ import annotations

import time

import numpy as np

from . import modp
from .monomials import Monomial, divides, grevlex_key, monomials_upto, mul
from .result import GeneratorResult

__all__ = ["reducible_monomials", "template", "verify", "zp_matrix"]


def reducible_monomials(basis: list[Monomial], action: int) -> list[Monomial]:
    """``x_action * B \\ B``, grevlex descending."""
    nv = len(basis[0])
    x = tuple(int(k == action) for k in range(nv))
    Bset = set(basis)
    R = {mul(x, b) for b in basis} - Bset
    return sorted(R, key=grevlex_key, reverse=True)


def zp_matrix(res: GeneratorResult, rows: list[tuple[int, Monomial]], columns: list[Monomial],
              ignore: frozenset[Monomial] | set[Monomial] = frozenset()) -> np.ndarray:
    """Template rows ``m * f_i`` of ``res``'s ``Z_p`` equations on ``columns`` (:func:`.modp.template_matrix`)."""
    return modp.template_matrix(res.zp_equations, rows, columns, ignore)


def _support(res: GeneratorResult, rows: list[tuple[int, Monomial]]) -> set[Monomial]:
    return {mul(m, mono) for i, m in rows for mono in res.sym_coeffs[i]}


def _valid(M: np.ndarray, nE: int, nR: int, p: int) -> bool:
    return modp.rank(M[:, : nE + nR], p) - modp.rank(M[:, :nE], p) == nR


def _build(res: GeneratorResult, action: int) -> dict:
    p, opts = res.options.prime, res.options
    nv = len(res.problem.unknowns)
    B = res.basis
    R = reducible_monomials(B, action)
    degs = [max(sum(m) for m in f) for f in res.sym_coeffs]
    D = max(sum(m) for m in R) + opts.extra_degree
    while True:
        if D > opts.max_degree:
            raise RuntimeError(f"no valid template up to degree {opts.max_degree}")
        rows = [(i, m) for i in range(len(degs)) for m in monomials_upto(D - degs[i], nv)]
        supp = _support(res, rows)
        E = sorted(supp - set(R) - set(B), key=grevlex_key, reverse=True)
        if set(R) <= supp:
            M = zp_matrix(res, rows, E + R + B)
            if _valid(M, len(E), len(R), p):
                break
        D += 1
    initial = M.shape
    if opts.reduce_rows:
        # try to drop rows with the highest multiplier degree first (deterministic order)
        order = sorted(range(len(rows)), key=lambda r: (sum(rows[r][1]), grevlex_key(rows[r][1]), rows[r][0]),
                       reverse=True)
        keep = np.ones(len(rows), dtype=bool)
        for r in order:
            keep[r] = False
            if not _valid(M[keep], len(E), len(R), p):
                keep[r] = True
        rows = [rw for rw, k in zip(rows, keep) if k]
        supp = _support(res, rows)
        E = [m for m in E if m in supp]
    # C_E may have dependent columns (more excessive monomials than rank): keep a spanning subset
    # (the Z_p pivot columns). For generic data the dropped columns stay in the span of the kept
    # ones, so eliminating the kept ones eliminates them too and C0 = [C_E' C_R] is square.
    dropped: list[Monomial] = []
    ME = zp_matrix(res, rows, E + R + B)[:, : len(E)]
    if modp.rank(ME, p) < len(E):
        _, piv = modp.rref(ME, p)
        dropped = [m for j, m in enumerate(E) if j not in set(piv)]
        E = [E[j] for j in piv]
    return {"action": action, "reducible": R, "degree": D, "initial_shape": initial, "rows": rows,
            "excessive": E, "dropped": dropped}


def template(res: GeneratorResult) -> GeneratorResult:
    """Choose the action unknown (``options.action`` or the smallest template) and build its template."""
    t0 = time.perf_counter()
    names = [str(x) for x in res.problem.unknowns]
    if res.options.action is None:
        cands = list(range(len(names)))
    else:
        if res.options.action not in names:
            raise ValueError(f"options.action must be one of {names}, found {res.options.action!r}")
        cands = [names.index(res.options.action)]
    best = None
    for a in cands:
        t = _build(res, a)
        shape = (len(t["rows"]), len(t["excessive"]) + len(t["reducible"]), len(res.basis))
        res.action_candidates[names[a]] = shape
        if best is None or shape[0] * shape[1] < best[0]:
            best = (shape[0] * shape[1], t)
    t = best[1]
    res.action = t["action"]
    res.reducible = t["reducible"]
    res.degree = t["degree"]
    res.initial_shape = t["initial_shape"]
    res.rows = sorted(t["rows"], key=lambda r: (-r[0], grevlex_key(r[1])), reverse=True)
    res.excessive = t["excessive"]
    res.dropped = t["dropped"]
    nrows, nc0, _ = res.template_shape
    if nrows != nc0:
        raise RuntimeError(f"template C0 is not square: {nrows} rows x {nc0} columns")
    res.timings["template"] = time.perf_counter() - t0
    return res


def _normal_form(res: GeneratorResult, m: Monomial) -> dict[Monomial, int]:
    """Normal form of monomial ``m`` modulo the Gröbner basis (``Z_p``)."""
    p = res.options.prime
    G = [(g, res.leading[k]) for k, g in enumerate(res.groebner_basis)]
    f: dict[Monomial, int] = {m: 1}
    out: dict[Monomial, int] = {}
    while f:
        lead = max(f, key=grevlex_key)
        c = f.pop(lead)
        for g, lm in G:
            if divides(lm, lead):
                q = tuple(a - b for a, b in zip(lead, lm))
                scale = c * modp.inv_mod(g[lm], p) % p
                for mono, v in g.items():
                    if mono == lm:
                        continue
                    t = mul(q, mono)
                    f[t] = (f.get(t, 0) - scale * v) % p
                    if f[t] == 0:
                        del f[t]
                break
        else:
            out[lead] = c
    return out


def verify(res: GeneratorResult) -> GeneratorResult:
    """Action matrix from the template (exact RREF in ``Z_p``) equals the Gröbner normal forms.

    Raises
    ------
    RuntimeError
        If ``C0`` is singular in ``Z_p`` or the action matrices differ.
    """
    t0 = time.perf_counter()
    p = res.options.prime
    nE, nR, nB = len(res.excessive), len(res.reducible), len(res.basis)
    M = zp_matrix(res, res.rows, res.columns, ignore=set(res.dropped))
    if modp.rank(M[:, : nE + nR], p) != nE + nR:
        raise RuntimeError("C0 is singular in Z_p")
    Rr, piv = modp.rref(M, p, ncols=nE + nR)
    X = Rr[nE: nE + nR, nE + nR:]  # rows of the reducible monomials: r + X_r b = 0
    x = tuple(int(k == res.action) for k in range(len(res.problem.unknowns)))
    bidx = {b: j for j, b in enumerate(res.basis)}
    ridx = {r: j for j, r in enumerate(res.reducible)}
    A_t = np.zeros((nB, nB), dtype=np.int64)
    A_g = np.zeros((nB, nB), dtype=np.int64)
    for j, b in enumerate(res.basis):
        xb = mul(x, b)
        if xb in bidx:
            A_t[j, bidx[xb]] = 1
        else:
            A_t[j] = (-X[ridx[xb]]) % p
        for mono, v in _normal_form(res, xb).items():
            A_g[j, bidx[mono]] = v
    if not np.array_equal(A_t, A_g):
        raise RuntimeError("action matrix from the template differs from the Gröbner normal forms")
    res.action_matrix_zp = A_t
    res.timings["verify"] = time.perf_counter() - t0
    return res
