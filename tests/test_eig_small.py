"""The compiled small-matrix eigenvalue solver :func:`eventgeom.solvers._eig_small.eigvals_small`
against LAPACK (``numpy.linalg.eigvals``, ``scipy.linalg.eig``) and against exact eigenvalues.

Eigenvalues come in no particular order, so they are matched as multisets (a minimum-cost
assignment on ``|w_i - w0_j|``). Tolerances are stated relative to a norm of the matrix, or, where
eigenvalues are ill-conditioned (action matrices, companion matrices, ...), per eigenvalue as a
multiple of the first-order bound ``eps |B|_F kappa_i`` of a backward-stable method (``B``: the
balanced matrix, ``kappa_i``: the eigenvalue's condition number from LAPACK's left and right
eigenvectors of ``B``). Every test uses fixed seeds.
"""

from __future__ import annotations

import time

import numba
import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import linear_sum_assignment

from eventgeom.solvers import _eig_small
from eventgeom.solvers._eig_small import eigvals_small
from eventgeom.solvers._gen import abs_pol as gen_abs_pol
from eventgeom.solvers._gen import abs_pol_minimal as gen_abs_pol_minimal

EPS = np.finfo(float).eps
KAPPA_FACTOR = 100.0
"""Allowed multiple of ``eps |B|_F kappa_i``: both methods are backward stable with a small constant
(observed ratios <= 15 over thousands of matrices of every class below, for the sum of both errors)."""


# ============================================================================ helpers
def _eig(A: np.ndarray) -> tuple[np.ndarray, bool]:
    """``eigvals_small(A)`` with the contract checked: shape, dtype, input not modified."""
    A = np.ascontiguousarray(A, dtype=float)
    A0 = A.copy()
    w, ok = eigvals_small(A)
    assert np.array_equal(A, A0, equal_nan=True), "the input was modified"
    assert w.dtype == np.complex128 and w.shape == (A.shape[0],)
    return w, bool(ok)


def _matched_errors(w: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(err, idx)``: ``err[j] = |w[idx[j]] - ref[j]|`` for the best one-to-one matching."""
    C = np.abs(w[:, None] - ref[None, :])
    r, c = linear_sum_assignment(C)
    err = np.empty(len(ref))
    idx = np.empty(len(ref), dtype=np.intp)
    err[c] = C[r, c]
    idx[c] = r
    return err, idx


def _assert_conjugate_pairs(w: np.ndarray) -> None:
    """The eigenvalues of a real matrix as a multiset are closed under conjugation -- exactly:
    a complex pair is read off one standardised 2x2 block (``dlanv2``)."""
    assert np.array_equal(np.sort_complex(w), np.sort_complex(w.conj()))


def _kappa_reference(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """LAPACK eigenvalues ``lam`` of ``A`` and per-eigenvalue tolerances ``KAPPA_FACTOR eps |B|_F
    kappa_i`` (``B`` = ``A`` balanced by scaling, as both solvers do)."""
    B = scipy.linalg.matrix_balance(A, permute=False)[0]
    lam, VL, VR = scipy.linalg.eig(B, left=True, right=True)  # unit-norm columns
    kappa = 1.0 / np.maximum(np.abs(np.sum(VL.conj() * VR, axis=0)), 1e-300)
    return lam, KAPPA_FACTOR * EPS * np.linalg.norm(B) * kappa


def _assert_within_kappa_bound(A: np.ndarray) -> np.ndarray:
    """``eigvals_small(A)`` converges and agrees with LAPACK within the conditioning bound; returns
    the matched errors."""
    w, ok = _eig(A)
    assert ok
    lam, tol = _kappa_reference(A)
    err, _ = _matched_errors(w, lam)
    worst = int(np.argmax(err / tol))
    assert err[worst] <= tol[worst], (err[worst], tol[worst], lam[worst])
    _assert_conjugate_pairs(w)
    return err


def _orthogonal(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.linalg.qr(rng.normal(size=(n, n)))[0]


def _unit(x: np.ndarray) -> np.ndarray:
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


# ============================================================================ random matrices
@pytest.mark.parametrize(("n", "count"), [(1, 300), (2, 500), (3, 500), (8, 500), (27, 250), (40, 150)])
def test_gaussian_matches_numpy(n, count):
    """2200 Gaussian matrices in all: every eigenvalue within 1e-12 |A|_F of numpy's (observed max
    ~1e-14: the worst-conditioned of these eigenvalues still have kappa ~ 100)."""
    rng = np.random.default_rng(100 + n)
    worst = 0.0
    for _ in range(count):
        A = rng.normal(size=(n, n))
        w, ok = _eig(A)
        assert ok
        _assert_conjugate_pairs(w)
        err, _ = _matched_errors(w, np.linalg.eigvals(A))
        worst = max(worst, err.max() / np.linalg.norm(A))
    assert worst <= 1e-12


@pytest.mark.parametrize("n", [8, 27, 40])
def test_badly_scaled_matches_unscaled(n):
    """``D A D^-1`` with ``D = diag(10^U(-6, 6))`` (entries from ~1e-12 to 1e12 times those of
    ``A``): balancing undoes the scaling, so the eigenvalues agree with numpy's for the *unscaled*
    ``A`` to 1e-12 |A| -- without balancing they would be off by ~eps |D A D^-1| ~ 1e-4 |A|."""
    rng = np.random.default_rng(200 + n)
    for _ in range(150):
        A = rng.normal(size=(n, n))
        d = 10.0 ** rng.uniform(-6.0, 6.0, n)
        w, ok = _eig(A * d[:, None] / d[None, :])
        assert ok
        err, _ = _matched_errors(w, np.linalg.eigvals(A))
        assert err.max() <= 1e-12 * np.linalg.norm(A)


def _companion(rng: np.random.Generator, n: int) -> np.ndarray:
    """Companion matrix (``numpy.roots``' form) of a polynomial with Gaussian coefficients."""
    p = rng.normal(size=n + 1)
    C = np.diag(np.ones(n - 1), -1)
    C[0] = -p[1:] / p[0]
    return C


def _unit_rows(rng: np.random.Generator, n: int) -> np.ndarray:
    """Like an action matrix: 40 % of the rows unit rows ``e_c'`` (off the diagonal), the others
    Gaussian with row scales 10^U(-3, 3)."""
    A = rng.normal(size=(n, n)) * 10.0 ** rng.uniform(-3.0, 3.0, (n, 1))
    k = int(0.4 * n)
    for r, c in zip(rng.choice(n, k, replace=False), rng.permutation(n)[:k]):
        A[r] = 0.0
        A[r, c if c != r else (c + 1) % n] = 1.0
    return A


def _equal_blocks(rng: np.random.Generator, n: int) -> np.ndarray:
    """``Q diag(B, B, ..., B, R) Q'``: each eigenvalue of the 2x2..4x4 block ``B`` repeated
    (semisimple), mixed by a random orthogonal ``Q``."""
    m = int(rng.choice([2, 3, 4]))
    k = n // m
    J = np.zeros((n, n))
    Bk = rng.normal(size=(m, m))
    for b in range(k):
        J[b * m:(b + 1) * m, b * m:(b + 1) * m] = Bk
    J[k * m:, k * m:] = rng.normal(size=(n - k * m, n - k * m))
    Q = _orthogonal(rng, n)
    return Q @ J @ Q.T


def _sparse(rng: np.random.Generator, n: int) -> np.ndarray:
    """Gaussian entries with probability 1/4, else 0: often reducible, with repeated (defective)
    zero eigenvalues."""
    return rng.normal(size=(n, n)) * (rng.random((n, n)) < 0.25)


@pytest.mark.parametrize("kind", ["companion", "unit_rows", "equal_blocks", "sparse"])
@pytest.mark.parametrize("n", [8, 27])
def test_structured_within_conditioning(kind, n):
    """Companion matrices (ill-conditioned roots), action-matrix-like unit rows, repeated
    eigenvalues, sparse matrices: agreement with LAPACK within ``KAPPA_FACTOR eps |B| kappa_i``."""
    make = {"companion": _companion, "unit_rows": _unit_rows, "equal_blocks": _equal_blocks,
            "sparse": _sparse}[kind]
    rng = np.random.default_rng(300 + n + len(kind))
    for _ in range(120):
        _assert_within_kappa_bound(make(rng, n))


@pytest.mark.parametrize("n", [2, 8, 27])
def test_tiny_and_huge_matrices(n):
    """Matrices scaled by 1e-250 .. 1e250 (first brought to ~1 by a power of 2, as dgeev does) and
    with one column of subnormal-sized (1e-310) entries: eigenvalues to 1e-12 |A| of numpy's."""
    rng = np.random.default_rng(250 + n)
    for _ in range(40):
        A = rng.normal(size=(n, n))
        ref = np.linalg.eigvals(A)
        for s in (1e-250, 1e-120, 1e120, 1e250):
            w, ok = _eig(A * s)
            assert ok
            err, _ = _matched_errors(w / s, ref)
            assert err.max() <= 1e-12 * np.linalg.norm(A)
        A[:, rng.integers(n)] *= 1e-310
        w, ok = _eig(A)
        assert ok
        err, _ = _matched_errors(w, np.linalg.eigvals(A))
        assert err.max() <= 1e-12 * np.linalg.norm(A)


@pytest.mark.parametrize("n", [8, 27, 40])
def test_clustered_normal(n):
    """Normal matrices (``kappa = 1``) with tight clusters of real eigenvalues and of complex pairs
    (spread 1e-9 around 1 and around 1 +- 1e-9 i .. 1 +- 2e-9 i): every eigenvalue, known exactly,
    to 100 eps |A|."""
    rng = np.random.default_rng(400 + n)
    for _ in range(60):
        J = np.zeros((n, n))
        exact = []
        j = 0
        while j < n:
            a = 1.0 + 1e-9 * rng.normal()
            if j + 1 < n and rng.random() < 0.5:
                b = 1e-9 * rng.uniform(1.0, 2.0)
                J[j:j + 2, j:j + 2] = [[a, b], [-b, a]]
                exact += [complex(a, b), complex(a, -b)]
                j += 2
            else:
                J[j, j] = a
                exact.append(complex(a, 0.0))
                j += 1
        Q = _orthogonal(rng, n)
        A = Q @ J @ Q.T
        w, ok = _eig(A)
        assert ok
        err, _ = _matched_errors(w, np.array(exact))
        assert err.max() <= 100 * EPS * np.linalg.norm(A)


@pytest.mark.parametrize(("n", "m", "tol"), [(8, 2, 1e-6), (27, 2, 1e-6), (8, 3, 3e-5), (27, 3, 3e-5)])
def test_jordan_blocks(n, m, tol):
    """``Q J Q'`` with Jordan blocks of size ``m``: a defective eigenvalue moves by
    ~(eps |A|)^(1/m) under the rounding of any backward-stable method (and of forming ``A``), so
    individual eigenvalues are checked to ``tol |A|`` (observed 1.2e-8 for m = 2, 2.8e-6 for
    m = 3, as numpy), the mean of each cluster -- well-conditioned -- to 1e-10 |A|."""
    rng = np.random.default_rng(500 + 10 * n + m)
    k = n // m
    for _ in range(100):
        lam = rng.permutation(np.linspace(-2.0, 2.0, k) + rng.uniform(-0.1, 0.1, k))  # clusters apart
        J = np.zeros((n, n))
        exact = list(np.repeat(lam, m))
        for b in range(k):
            J[b * m:(b + 1) * m, b * m:(b + 1) * m] = lam[b] * np.eye(m) + np.eye(m, k=1)
        for j in range(k * m, n):
            J[j, j] = 3.0 + j
            exact.append(J[j, j])
        Q = _orthogonal(rng, n)
        A = Q @ J @ Q.T
        w, ok = _eig(A)
        assert ok
        _assert_conjugate_pairs(w)
        nA = np.linalg.norm(A)
        err, idx = _matched_errors(w, np.array(exact, dtype=complex))
        assert err.max() <= tol * nA
        means = w[idx[:k * m]].reshape(k, m).mean(axis=1)
        assert np.abs(means - lam).max() <= 1e-10 * nA


# ============================================================================ special matrices
@pytest.mark.parametrize("n", [2, 3, 8, 27, 40])
def test_hard_cases_for_the_shifts(n):
    """The cyclic permutation (eigenvalues: the n-th roots of unity; the Francis shifts are 0 and
    the iteration stalls without the exceptional shifts) and nilpotent shifts (all eigenvalues 0)."""
    P = np.roll(np.eye(n), 1, axis=0)
    w, ok = _eig(P)
    assert ok
    err, _ = _matched_errors(w, np.exp(2j * np.pi * np.arange(n) / n))
    assert err.max() <= 100 * EPS * n
    for N in (np.eye(n, k=-1), np.eye(n, k=1), np.eye(n, k=-1) + np.eye(n, k=1)):
        w, ok = _eig(N)
        assert ok
        err, _ = _matched_errors(w, np.linalg.eigvals(N))
        assert err.max() <= 1e-6 * n


def test_exact_cases():
    """Zero, identity, diagonal and (permuted) triangular matrices are returned exactly (every
    eigenvalue isolated by a zero row or column); a matrix permuted to block triangular form with
    1x1 diagonal blocks around a full block has those eigenvalues exactly; 2x2 blocks exercise each
    branch of ``dlanv2``."""
    assert _eig(np.zeros((0, 0)))[0].shape == (0,)
    rng = np.random.default_rng(600)
    for n in (1, 2, 5, 8, 27):
        for _ in range(5):
            T = np.triu(rng.normal(size=(n, n)) * 10.0 ** rng.uniform(-5, 5, (n, n)))
            p = rng.permutation(n)
            for A in (np.zeros((n, n)), np.eye(n), np.diag(rng.normal(size=n)), T, T.T, T[p][:, p]):
                w, ok = _eig(A)
                assert ok
                assert np.array_equal(np.sort_complex(w), np.sort_complex(np.diag(A).astype(complex)))
        if n >= 5:  # 2 + 2 isolated eigenvalues around a full (n - 4) x (n - 4) block
            T = np.triu(rng.normal(size=(n, n)))
            T[2:n - 2, 2:n - 2] = rng.normal(size=(n - 4, n - 4))
            p = rng.permutation(n)
            w, ok = _eig(T[p][:, p])
            assert ok
            isolated = np.diag(T)[[0, 1, n - 2, n - 1]]
            assert all(np.any(w == t) for t in isolated)
            err, _ = _matched_errors(w, np.linalg.eigvals(T))
            assert err.max() <= 1e-12 * np.linalg.norm(T)
    cases = {  # matrix -> exact eigenvalues
        ((1.0, 2.0), (0.0, 3.0)): (1, 3),  # c == 0
        ((1.0, 0.0), (2.0, 3.0)): (1, 3),  # b == 0
        ((0.0, 1.0), (-1.0, 0.0)): (1j, -1j),  # a == d, b c < 0: standard form already
        ((2.0, 1.0), (4.0, 2.0)): (0, 4),  # a == d, b c > 0: real
        ((1.0, -5.0), (2.0, 3.0)): (2 + 3j, 2 - 3j),  # a != d, complex
        ((3.0, 1.0), (1.0, 3.0)): (2, 4),  # symmetric
        ((1.0, 1.0), (-1e-20, 1.0)): (1 + 1e-10j, 1 - 1e-10j),  # nearly defective, complex
        ((1.0, 1.0), (0.0, 1.0)): (1, 1),  # Jordan block
        ((1e-300, 1e-300), (-1e-300, 1e-300)): (1e-300 + 1e-300j, 1e-300 - 1e-300j),  # tiny
        ((1e300, 1e300), (-1e300, 1e300)): (1e300 + 1e300j, 1e300 - 1e300j),  # huge
    }
    for A, exact in cases.items():
        w, ok = _eig(np.array(A))
        assert ok
        err, _ = _matched_errors(w, np.array(exact, dtype=complex))
        assert np.all(err <= 4 * EPS * np.abs(np.array(exact))), (A, w)


def test_non_finite_input():
    """A NaN or an infinity: ``ok`` False and NaN eigenvalues, at once (no iteration)."""
    rng = np.random.default_rng(700)
    for n in (1, 8, 27):
        for bad in (np.nan, np.inf, -np.inf):
            A = rng.normal(size=(n, n))
            A[rng.integers(n), rng.integers(n)] = bad
            t = time.perf_counter()
            w, ok = _eig(A)
            assert time.perf_counter() - t < 0.1
            assert not ok
            assert np.all(np.isnan(w))


def test_iteration_cap_reports_failure():
    """``_hqr`` with too small a cap says so (the caller then falls back to LAPACK); with the cap
    of :func:`eigvals_small` the same matrix converges."""
    rng = np.random.default_rng(800)
    H = np.triu(rng.normal(size=(8, 8)), -1)
    wr, wi = np.empty(8), np.empty(8)
    assert not _eig_small._hqr(H.copy(), wr, wi, 2)
    assert _eig_small._hqr(H.copy(), wr, wi, 300)
    err, _ = _matched_errors(wr + 1j * wi, np.linalg.eigvals(H))
    assert err.max() <= 1e-12 * np.linalg.norm(H)


# ============================================================================ action matrices
def _action_matrices(core, S: int, B: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    n = _unit(rng.normal(size=(B, S, 3)))
    d = _unit(rng.normal(size=(B, S, 3)))
    M = core._TEMPLATE.action_matrix(core.coefficients(core.pack(n, d)))
    assert np.all(np.isfinite(M))
    return M


@pytest.mark.parametrize(("core", "S"), [(gen_abs_pol_minimal, 3), (gen_abs_pol, 20)],
                         ids=["abs_pol_minimal", "abs_pol"])
def test_action_matrices(core, S):
    """500 action matrices each (8x8, 27x27 with 11 unit rows; entries spanning up to 1e-21 ..
    1e8): within the conditioning bound of LAPACK's eigenvalues, and 95 % of all eigenvalues within
    1e-12 |A|_F of numpy's (observed 98-100 %; the rest are ill-conditioned, kappa up to ~1e10, and
    there numpy and this solver are equally far from a 60-digit reference)."""
    M = _action_matrices(core, S, 500, 900 + S)
    close = 0
    for A in M:
        err = _assert_within_kappa_bound(A)
        err_np, _ = _matched_errors(_eig(A)[0], np.linalg.eigvals(A))
        close += int(np.sum(err_np <= 1e-12 * np.linalg.norm(A)))
        assert err.shape == err_np.shape
    assert close >= 0.95 * M.shape[0] * M.shape[1]


@numba.njit
def _batch(M):
    w = np.empty((M.shape[0], M.shape[1]), np.complex128)
    ok = np.empty(M.shape[0], np.bool_)
    for b in range(M.shape[0]):
        w[b], ok[b] = eigvals_small(M[b])
    return w, ok


def test_callable_from_compiled_code():
    """Called from a compiled loop (the intended use) it gives what the dispatcher gives."""
    M = _action_matrices(gen_abs_pol, 20, 20, 1000)
    w, ok = _batch(M)
    assert ok.all()
    for b in range(M.shape[0]):
        assert np.array_equal(w[b], eigvals_small(M[b])[0])
