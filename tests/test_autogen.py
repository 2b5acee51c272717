"""Tests of the elimination-template generator (derivations.autogen) and the problem statements."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from sympy.polys.matrices import DomainMatrix

from derivations.autogen import GeneratorOptions, GeneratorResult, modp, run
from derivations.autogen.basis import quotient_basis
from derivations.autogen.monomials import grevlex_key, monomials_upto
from derivations.autogen.zp import groebner, instantiate
from derivations.constraints import cayley_unnormalised
from derivations.problems import PROBLEMS, get_problem
from derivations.problems import abs_pol as P
from derivations.problems import abs_pol_minimal as PM

PRIME = 30097


@pytest.fixture(scope="module")
def results() -> dict[str, GeneratorResult]:
    return {name: run(get_problem(name)) for name in ("abs_pol", "abs_pol_minimal")}


# --- exact modular linear algebra -------------------------------------------------------------------

@pytest.mark.parametrize("shape", [(6, 9), (9, 6), (12, 12)])
def test_modp_rank_matches_sympy(shape):
    rng = np.random.default_rng(3)
    for k in range(5):
        A = rng.integers(0, PRIME, size=shape)
        # make it rank deficient half of the time: last row = sum of two others
        if k % 2:
            A[-1] = (A[0] + 3 * A[1]) % PRIME
        gf = sp.GF(PRIME)
        want = DomainMatrix([[gf(int(v)) for v in row] for row in A], A.shape, gf).rank()
        assert modp.rank(A, PRIME) == want


def test_modp_rref_is_reduced():
    rng = np.random.default_rng(4)
    A = rng.integers(0, PRIME, size=(7, 10))
    R, piv = modp.rref(A, PRIME)
    assert len(piv) == 7
    assert np.array_equal(R[:, piv], np.eye(7, dtype=np.int64))
    # row space preserved: A = T R for some T, i.e. rank [A; R] == rank R
    assert modp.rank(np.vstack([A, R]), PRIME) == 7


def test_inverse_mod_p():
    for a in (1, 2, 12345, PRIME - 1):
        assert a * modp.inv_mod(a, PRIME) % PRIME == 1


# --- monomials ----------------------------------------------------------------------------------------

def test_grevlex_matches_sympy():
    x = sp.symbols("x1:4")
    monos = monomials_upto(4, 3)
    poly = sp.Poly(sum(sp.Mul(*[v**e for v, e in zip(x, m)]) for m in monos), *x)
    assert [tuple(m) for m in poly.monoms(order="grevlex")] == monos
    assert sorted(monos, key=grevlex_key, reverse=True) == monos


# --- problem statements -------------------------------------------------------------------------------

def test_a_vector_reproduces_constraint():
    n = sp.symbols("n1:4")
    d = sp.symbols("d1:4")
    a = P.a_vector(n, d)
    lhs = (sp.Matrix(n).T * cayley_unnormalised(P.S) * sp.Matrix(d))[0]
    assert sp.expand(lhs - (a.T * sp.Matrix(P.MONOMIALS))[0]) == 0
    w = sp.Matrix([n[j] * d[k] for j in range(3) for k in range(3)])
    assert sp.expand(a - P.K * w) == sp.zeros(10, 1)


def test_cayley_unnormalised_is_scaled_rotation():
    s = sp.Matrix(P.S)
    Rt = cayley_unnormalised(P.S)
    assert sp.expand(Rt.T * Rt - (1 + (s.T * s)[0]) ** 2 * sp.eye(3)) == sp.zeros(3, 3)


def test_pack_cost_equals_sum_of_squares():
    rng = np.random.default_rng(5)
    n, d = rng.standard_normal((7, 3)), rng.standard_normal((7, 3))
    s = rng.standard_normal(3)
    data = P.pack(n, d)
    f = sp.lambdify([P.S, get_problem("abs_pol").data], P.cost())
    Rt = np.array(cayley_unnormalised(P.S).subs(dict(zip(P.S, s))).tolist(), dtype=float)
    want = np.sum(np.einsum("si,ij,sj->s", n, Rt, d) ** 2)
    assert f(s, data) == pytest.approx(want, rel=1e-12)


def test_equations_are_half_gradient():
    prob = get_problem("abs_pol")
    f = P.cost()
    for eq, x in zip(prob.equations, P.S):
        assert sp.expand(eq - sp.diff(f, x) / 2) == 0
        assert sp.Poly(eq, *P.S).total_degree() == 3


def test_samples_are_noise_free():
    rng = np.random.default_rng(6)
    for name in PROBLEMS:
        prob = get_problem(name)
        data, s = prob.sample(rng)
        vals = [float(sp.lambdify([prob.unknowns, prob.data], e)(s, data)) for e in prob.equations]
        # the equations are quartic/quadratic in s with O(1) data: round-off ~ 1e-15 (1 + |s|^2)^2
        assert np.max(np.abs(vals)) < 1e-12 * (1 + s @ s) ** 2


@pytest.mark.parametrize("mod, S", [(P, 12), (PM, 3)])
def test_pack_is_dtype_generic(mod, S):
    # one pack for both: integer slices give exact int64 data, the same numbers as the float path
    rng = np.random.default_rng(8)
    n, d = rng.integers(-40, 41, size=(2, S, 3)), rng.integers(-40, 41, size=(2, S, 3))
    exact = mod.pack(n, d)
    assert exact.dtype == np.int64
    assert np.array_equal(mod.pack(n.astype(float), d.astype(float)), exact)
    # the Z_p instance is that exact data mod p, from the problem's integer geometry
    prob = mod.problem()
    zp = prob.zp_instance(np.random.default_rng(0), PRIME)
    geo = prob.integer_geometry(np.random.default_rng(0))
    assert np.array_equal(zp, np.mod(mod.pack(*geo), PRIME)) and zp.min() >= 0 and zp.max() < PRIME


def test_generated_pack_is_the_problem_pack(results):
    # the generated module carries the problem's pack verbatim (source copied, not restated)
    import inspect

    for name, res in results.items():
        src = inspect.getsource(get_problem(name).pack)
        assert src in res.code
        assert "_PACK_SOURCE" not in res.code


# --- generator stages --------------------------------------------------------------------------------

@pytest.mark.parametrize("name, n_sol", [("abs_pol", 27), ("abs_pol_minimal", 8)])
def test_solution_count(name, n_sol):
    res = GeneratorResult(get_problem(name), GeneratorOptions())
    for stage in (instantiate, groebner, quotient_basis):
        stage(res)
    assert res.n_solutions == n_sol
    assert (0, 0, 0) in res.basis and all(m in res.basis for m in [(1, 0, 0), (0, 1, 0), (0, 0, 1)])
    # Bezout: a complete intersection of degrees d gives prod(d) solutions
    assert n_sol == np.prod([sp.Poly(e, *res.problem.unknowns).total_degree() for e in res.problem.equations])


def test_template_sizes(results):
    # reference implementation: 88 x 88 (C0) + 88 x 27 (C1); ours must be no larger
    rows, c0, c1 = results["abs_pol"].template_shape
    assert rows == c0 and rows <= 88 and c1 == 27
    rows, c0, c1 = results["abs_pol_minimal"].template_shape
    assert rows == c0 and c1 == 8


def test_action_matrix_verified_against_groebner(results):
    # verify() already raised otherwise; check the stored matrix is a genuine companion-like map
    for res in results.values():
        A = res.action_matrix_zp
        assert A.shape == (res.n_solutions,) * 2
        assert np.all((A >= 0) & (A < PRIME))


def test_generation_is_deterministic(results):
    again = run(get_problem("abs_pol_minimal"))
    assert again.code == results["abs_pol_minimal"].code


def test_bad_action_option():
    with pytest.raises(ValueError, match="action"):
        run(get_problem("abs_pol_minimal"), GeneratorOptions(action="q"))


def test_unknown_problem():
    with pytest.raises(ValueError, match="unknown problem"):
        get_problem("nope")


def test_template_pattern_matches_fill_arrays(results):
    from derivations.autogen.report import spy, template_pattern

    res = results["abs_pol_minimal"]
    M = template_pattern(res)
    rows, c0, c1 = res.template_shape
    assert M.shape == (rows, c0 + c1)
    # one True per filled entry (the fill positions are distinct), and C0 carries a full-rank pattern
    assert M.sum() == len(res.c0_idx) + len(res.c1_idx)
    assert M[:, :c0].any(axis=0).all() and M.any(axis=1).all()

    class Axes:  # records the calls spy makes on a matplotlib axes
        def __init__(self):
            self.calls = []

        def __getattr__(self, name):
            return lambda *a, **k: self.calls.append(name)

    ax = Axes()
    assert np.array_equal(spy(res, ax, "minimal"), M) and {"spy", "axvline", "set_title"} <= set(ax.calls)
    with pytest.raises(ValueError, match="coefficients stage"):
        template_pattern(GeneratorResult(res.problem, res.options))


def test_check_reports_histogram():
    from derivations.autogen.check import check

    res = run(get_problem("abs_pol_minimal"), GeneratorOptions(n_check=200))
    check(res)
    assert "template" in res.summary and "median log10" in res.summary
    assert res.residuals["true"].shape == (200,)
    # noise-free minimal problem: the true root is found to 1e-8 in nearly every instance
    assert np.mean(res.residuals["true"] < -8) > 0.97


def test_linear_coefficient_code_matches_cse(results):
    from derivations.autogen.loader import load_module

    lin = run(get_problem("abs_pol"), GeneratorOptions(coefficient_code="linear"))
    assert "_COEFFICIENT_MAP" in lin.code
    a, b = load_module(lin.code), load_module(results["abs_pol"].code)
    data = np.random.default_rng(7).standard_normal((4, 55))
    assert np.array_equal(a.coefficients(data), b.coefficients(data))
    with pytest.raises(ValueError, match="coefficient_code"):
        run(get_problem("abs_pol_minimal"), GeneratorOptions(coefficient_code="fast"))


def test_rectangular_excessive_block_is_reduced():
    # the normalised-cost study problem has dependent excessive columns (rank C_E < |E|)
    if "abs_pol_normalised" not in PROBLEMS:
        pytest.skip("derivations/problems/abs_pol_normalised.py is not present")
    res = run(get_problem("abs_pol_normalised"))
    rows, c0, c1 = res.template_shape
    assert rows == c0 and c1 == res.n_solutions == 40 and res.dropped
