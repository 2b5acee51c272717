"""Tests of the abs_pol wrappers (eventgeom.solvers.abs_pol) on the generated cores.

Instances: the reference generator re-expressed in a rotated world frame so that the camera
rotation is uniformly random or within 1 degree of 180 degrees (see ``_instance``).
"""

from __future__ import annotations

import importlib

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from scipy.stats import binom

from eventgeom import DegenerateError, Lines3D, Observations, Pose, solvers
from eventgeom.geometry import R_to_cayley, so3_exp
from eventgeom.metrics import geodesic_error_deg, rotation_error_deg, translation_error_pct
from eventgeom.simulate import reference_scene
from eventgeom.solvers import _common

ap = importlib.import_module("eventgeom.solvers._abs_pol")  # the wrapper module


def _rot(rng: np.random.Generator, near180: bool) -> np.ndarray:
    if not near180:
        return Rotation.random(random_state=rng).as_matrix()
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return so3_exp(axis * (np.pi - np.radians(rng.uniform(0.0, 1.0))))


def _instance(rng: np.random.Generator, n_lines: int, R_target: np.ndarray | None = None,
              near180: bool = False, pixel_noise: float = 0.0, n_events: int = 3
              ) -> tuple[Lines3D, Observations, Pose]:
    """Window 0 of a reference scene in a world frame where the camera rotation is ``R_target``."""
    sc = reference_scene(rng, n_lines=n_lines, n_samples=1, n_events=n_events, pixel_noise=pixel_noise)
    R_t = _rot(rng, near180) if R_target is None else R_target
    W = R_t.T @ sc.pose.R  # X_w' = W X_w keeps the camera frame: R' = R W' = R_t
    lines = Lines3D(sc.lines.d @ W.T, sc.lines.m @ W.T)
    return lines, sc.obs.window(0), Pose(R_t, sc.pose.t)


def _rad(R_true: np.ndarray, R_est: np.ndarray) -> float:
    return float(np.radians(geodesic_error_deg(R_true, R_est)))


# ------------------------------------------------------------------ noise-free statistics
def test_noise_free_stability_abs_pol_and_minimal() -> None:
    """The stability statistics on 500 instances (the benchmark runs 10,000), 20 % within 1 degree of
    180 degrees. Targets: median log10 error <= -10 and < 0.1 % above 1e-6 rad; minimal solver
    finds the true pose in >= 99.9 %. With 500 instances "< 0.1 %" allows 0 failures in
    expectation; we allow at most 1 (0.2 %) for abs_pol and 1 for the minimal solver."""
    rng = np.random.default_rng(20260314)
    n = 500
    err, found = np.empty(n), np.zeros(n, bool)
    for i in range(n):
        near = i % 5 == 0
        lines, obs, pose = _instance(rng, int(rng.integers(4, 13)), near180=near)
        err[i] = _rad(pose.R, ap.abs_pol(lines, obs)[0].R)
        lines3, obs3, pose3 = _instance(rng, 3, near180=near)
        sols = ap.abs_pol_minimal(lines3, obs3)
        ok = [_rad(pose3.R, p.R) <= 1e-6
              and np.linalg.norm(p.t - pose3.t) <= 1e-6 * np.linalg.norm(pose3.t) for p in sols]
        found[i] = any(ok)
    log_err = np.log10(np.maximum(err, 1e-17))
    assert np.median(log_err) <= -10.0
    assert np.median(log_err[::5]) <= -10.0  # the near-180 ones alone
    assert np.count_nonzero(err > 1e-6) <= 1
    assert np.count_nonzero(~found) <= 1


@pytest.mark.parametrize("eps", [0.0, 1e-9, 1e-5, 1e-3, 1e-2])
def test_exactly_180_degrees_in_the_main_frame(eps: float) -> None:
    """Rotations at (and near) 180 degrees relative to the internal main frame -- where its Cayley
    parameters are infinite -- are solved to full precision: with the root polish, roots up to
    |s| = LARGE_ROOT_POLISHED (1e4; here |s| ~ 2 / eps) in the main frame alone, larger ones by the
    second pass; without the polish the second pass starts at |s| = LARGE_ROOT (100)."""
    rng = np.random.default_rng(7)
    Q0 = ap._frames(None)[0]
    big = eps < 2.0 / ap.LARGE_ROOT_POLISHED
    for _ in range(8):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        R_t = so3_exp(axis * (np.pi - eps)) @ Q0
        lines, obs, pose = _instance(rng, 6, R_target=R_t)
        poses, info = ap.abs_pol(lines, obs, return_info=True)
        assert _rad(pose.R, poses[0].R) < 1e-9
        assert info.detail["second_pass"] == big
        raw, info = ap.abs_pol(lines, obs, return_info=True, polish_steps=0)
        assert info.detail["second_pass"]  # |s| >= 200 > LARGE_ROOT
        assert _rad(pose.R, raw[0].R) < 1e-7
        lines3, obs3, pose3 = _instance(rng, 3, R_target=R_t)
        sols, info3 = ap.abs_pol_minimal(lines3, obs3, return_info=True)
        assert min(_rad(pose3.R, p.R) for p in sols) < 1e-8
        assert info3.detail["second_pass"] or not big


def test_verification_recovers_a_root_lost_by_the_template(monkeypatch: pytest.MonkeyPatch) -> None:
    """If the core loses the true root in the main frame (as the template does on rare
    ill-conditioned instances), the implausible best candidate triggers the second pass."""
    rng = np.random.default_rng(12)
    lines, obs, pose = _instance(rng, 8, pixel_noise=0.3, n_events=6)
    real = ap._core("abs_pol")
    s_true = R_to_cayley(pose.R @ ap._frames(None)[0].T)

    class Lossy:
        pack = staticmethod(real.pack)

        @staticmethod
        def solve(data: np.ndarray, real_tol: float | None = None, n_fallback: int = 3) -> np.ndarray:
            x = np.array(real.solve(data))  # all roots, so that the lost ones stay complex
            if x.shape[1] == 1:  # the main-frame pass: drop every root near the truth
                near = np.linalg.norm(x - s_true, axis=-1) < 0.5
                x[near] = 0.1 + 0.5j  # finite, small, complex: only the verification can notice
            return x

    monkeypatch.setitem(ap._CORES, "abs_pol", Lossy)
    # raw roots (no polish): only the verification can bring the right rotation back
    poses, info = ap.abs_pol(lines, obs, return_info=True, polish_steps=0)
    assert info.detail["second_pass"]
    assert np.degrees(_rad(pose.R, poses[0].R)) < 0.5  # 0.3 px noise: a good estimate, not a wrong root
    lossy_default = ap.abs_pol(lines, obs)[0]  # (here the root polish alone already recovers it)
    monkeypatch.undo()
    ref = ap.abs_pol(lines, obs, polish_steps=0)[0]
    # raw roots minimise the unnormalised cost, which depends on the frame it was solved in:
    # the same minimum up to a second-order shift (5e-5 rad here), far from any other root
    assert _rad(ref.R, poses[0].R) < 1e-3
    assert np.degrees(_rad(pose.R, lossy_default.R)) < 0.5


def test_frames_rng_and_determinism() -> None:
    """Frames from a caller's rng give the same pose (noise-free); the default is deterministic."""
    rng = np.random.default_rng(3)
    lines, obs, pose = _instance(rng, 8)
    a = ap.abs_pol(lines, obs)[0]
    b = ap.abs_pol(lines, obs)[0]
    c = ap.abs_pol(lines, obs, rng=np.random.default_rng(99))[0]
    assert np.array_equal(a.R, b.R) and np.array_equal(a.t, b.t)
    assert _rad(a.R, c.R) < 1e-10 and _rad(pose.R, c.R) < 1e-10
    F = ap._frames(np.random.default_rng(5))
    q = Rotation.from_matrix(F).as_quat()
    assert np.allclose(np.abs(q @ q.T), np.eye(4), atol=1e-12)  # orthonormal quaternions


def test_minimal_solutions_satisfy_the_constraints() -> None:
    """Every returned minimal solution satisfies its three constraints and its events (noise-free:
    the minimal problem's up to 8 poses are all genuine)."""
    rng = np.random.default_rng(11)
    for _ in range(20):
        lines, obs, _pose = _instance(rng, 3)
        sols = ap.abs_pol_minimal(lines, obs)
        assert 1 <= len(sols) <= 8
        for p in sols:
            r = _common.pose_residuals(lines, obs, p.R, p.t)
            assert np.max(np.abs(r)) < 1e-7
            assert np.allclose(p.R.T @ p.R, np.eye(3), atol=1e-12)


# ------------------------------------------------------------------ ranking, translation, info
def test_translation_and_costs_match_common() -> None:
    """Translation equals ``translation_lsq``; costs equal ``pose_cost``; poses sorted by cost."""
    rng = np.random.default_rng(5)
    lines, obs, _ = _instance(rng, 10, pixel_noise=1.0, n_events=8)
    poses, info = ap.abs_pol(lines, obs, return_info=True)
    assert len(poses) == info.costs.size and info.n_candidates >= len(poses)
    assert np.all(np.diff(info.costs) >= 0)
    for p, c in zip(poses, info.costs):
        t, _ = _common.translation_lsq(lines, obs, p.R)
        assert np.allclose(p.t, t, rtol=1e-9, atol=1e-12)
        assert c == pytest.approx(_common.pose_cost(lines, obs, p), rel=1e-7)
    assert np.isfinite(info.condition) and info.condition >= 1.0


def test_refine_does_not_increase_cost_and_helps_under_noise() -> None:
    rng = np.random.default_rng(6)
    e0, e1 = [], []
    for _ in range(10):
        sc = reference_scene(rng, n_lines=20, n_samples=1, n_events=15, pixel_noise=1.0)
        obs = sc.obs.window(0)
        p0 = ap.abs_pol(sc.lines, obs)[0]
        p1, info = ap.abs_pol(sc.lines, obs, refine=True, return_info=True)
        assert _common.pose_cost(sc.lines, obs, p1[0]) <= _common.pose_cost(sc.lines, obs, p0) * (1 + 1e-12)
        assert info.costs[0] == pytest.approx(_common.pose_cost(sc.lines, obs, p1[0]), rel=1e-9)
        e0.append(rotation_error_deg(sc.pose.R, p0.R))
        e1.append(rotation_error_deg(sc.pose.R, p1[0].R))
    assert np.median(e1) < np.median(e0)


def test_batch_matches_single() -> None:
    """abs_pol_batch / abs_pol_minimal_batch on concatenated instances == single calls."""
    rng = np.random.default_rng(8)
    probs = [_instance(rng, 7, pixel_noise=0.5, n_events=5) for _ in range(6)]
    lines_all, big, rows = solvers.stack_problems([(lines, obs) for lines, obs, _ in probs])
    res = solvers.abs_pol_batch(lines_all, big, rows)
    Rb, tb, cb = res.best()
    resm = solvers.abs_pol_minimal_batch(lines_all, big, rows[:, :3])
    for i, (lines, obs, _) in enumerate(probs):
        p, info = ap.abs_pol(lines, obs, return_info=True)
        assert _rad(p[0].R, Rb[i]) < 1e-10 and np.allclose(p[0].t, tb[i], atol=1e-9)
        assert cb[i] == pytest.approx(info.costs[0], rel=1e-6, abs=1e-15)
        sols = ap.abs_pol_minimal(lines, obs.select([0, 1, 2]))
        Rm = resm.R[i][resm.valid[i]]
        assert len(sols) == Rm.shape[0]
        for q in sols:
            assert min(_rad(q.R, R) for R in Rm) < 1e-9


# ------------------------------------------------------------------ input checks
def test_degenerate_and_bad_input() -> None:
    rng = np.random.default_rng(9)
    lines, obs, _ = _instance(rng, 6)
    with pytest.raises(DegenerateError, match="3 distinct lines"):
        ap.abs_pol(lines, obs.subset([0, 1]))
    with pytest.raises(DegenerateError, match="exactly 3 slices"):
        ap.abs_pol_minimal(lines, obs)
    with pytest.raises(TypeError):
        ap.abs_pol(lines.d, obs)
    with pytest.raises(ValueError, match="polish_steps"):
        ap.abs_pol(lines, obs, polish_steps=-1)
    with pytest.raises(ValueError, match="slices must have shape"):
        solvers.abs_pol_minimal_batch(lines, obs, np.zeros((2, 4), int))
    with pytest.raises(ValueError, match="index into"):
        solvers.abs_pol_batch(lines, obs, np.array([[0, 1, 99]]))
    # parallel lines: rotation about their direction is free
    P = rng.uniform(-1, 1, (5, 3)) + [0, 0, 6]
    par = Lines3D.from_endpoints(P, P + [1.0, 0.0, 0.0])
    n = par.image_lines(Pose.identity())
    h = np.cross(np.repeat(n, 2, axis=0), rng.normal(size=(10, 3)))  # two distinct events per line
    h = h / h[:, 2:]
    o = Observations(np.arange(5), np.zeros(5), n, np.zeros(5, int), np.repeat(np.arange(5), 2), h,
                     np.zeros(10))
    with pytest.raises(DegenerateError, match="parallel"):
        ap.abs_pol(par, o)
    # concurrent lines: every event plane contains the direction to the common point
    X = np.array([0.3, -0.2, 6.0])
    D = rng.normal(size=(5, 3))
    conc = Lines3D.from_endpoints(np.tile(X, (5, 1)), X + D)
    n = conc.image_lines(Pose.identity())
    Xe = np.concatenate([X + 0.3 * D, X - 0.3 * D]).reshape(2, 5, 3).transpose(1, 0, 2).reshape(10, 3)
    o = Observations(np.arange(5), np.zeros(5), n, np.zeros(5, int), np.repeat(np.arange(5), 2),
                     Xe / Xe[:, 2:], np.zeros(10))  # two points of each line
    with pytest.raises(DegenerateError, match="independent equations in t"):
        ap.abs_pol(conc, o)


# ------------------------------------------------------------------ reference protocol (slow)
@pytest.mark.slow
def test_reference_protocol_accuracy() -> None:
    """Under the reference protocol (window 0: 20 lines x 15 events, 1 px, 1 ms) the accuracy
    targets are: without polish median <= 0.12 deg, 90th percentile <= 0.29 deg, translation
    median <= 0.65 %; with ``refine=True`` median <= 0.055 deg and <= 0.27 %.

    Tolerance from the sample size, distribution-free: if a solver's true median error were
    exactly the target, the number of trials below the target would be Binomial(n, 0.5) (for
    the 90th percentile, Binomial(n, 0.9)). We require at least the 0.1 % quantile of that
    distribution, so a solver that meets a target fails this test with probability <= 0.1 %,
    while one whose true median is ~15 % worse than the target (at this n) fails it with
    high probability. (The 200-trial numbers are in ``benchmarks/abs_pol_accuracy.py``.)"""
    rng = np.random.default_rng(2026)
    n = 80
    er, et, fr, ft = (np.empty(n) for _ in range(4))
    for i in range(n):
        sc = reference_scene(rng, n_lines=20, n_samples=20, n_events=15, max_time=0.1,
                             pixel_noise=1.0, time_noise=1e-3)
        obs = sc.obs.window(0)
        p = ap.abs_pol(sc.lines, obs)[0]
        q = ap.abs_pol(sc.lines, obs, refine=True)[0]
        er[i], et[i] = rotation_error_deg(sc.pose.R, p.R), translation_error_pct(sc.pose.t, p.t)
        fr[i], ft[i] = rotation_error_deg(sc.pose.R, q.R), translation_error_pct(sc.pose.t, q.t)
    k50 = binom.ppf(0.001, n, 0.5)
    k90 = binom.ppf(0.001, n, 0.9)
    assert np.count_nonzero(er <= 0.12) >= k50
    assert np.count_nonzero(er <= 0.29) >= k90
    assert np.count_nonzero(et <= 0.65) >= k50
    assert np.count_nonzero(fr <= 0.055) >= k50
    assert np.count_nonzero(ft <= 0.27) >= k50
