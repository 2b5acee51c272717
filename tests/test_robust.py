"""eventgeom.robust: the RANSAC driver, robust pose and robust velocity on the reference protocol."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from eventgeom import DegenerateError, Lines3D, Observations, Pose
from eventgeom.metrics import rotation_error_deg, translation_error_pct, velocity_error_pct
from eventgeom.robust import PoseEstimator, RansacOptions, estimate_pose, estimate_velocity
from eventgeom.robust._ransac import dynamic_iterations
from eventgeom.simulate import reference_scene
from eventgeom.solvers import vel_opt
from eventgeom.solvers._common import pose_residuals

F = 800.0  # the reference camera's focal length (pixels)


def _scene(rng: np.random.Generator):
    return reference_scene(rng, n_lines=20, n_samples=20, n_events=15, max_time=0.1, pixel_noise=1.0,
                           time_noise=1e-3)


def corrupt(rng: np.random.Generator, obs: Observations, n_lines: int, frac: float) -> tuple[Observations, np.ndarray]:
    """``obs`` with a fraction ``frac`` of its slices given a random other line; and the truth mask."""
    S = obs.n_slices
    bad = rng.choice(S, int(round(frac * S)), replace=False)
    sl = obs.slice_line.copy()
    sl[bad] = (sl[bad] + rng.integers(1, n_lines, bad.size)) % n_lines
    good = np.ones(S, bool)
    good[bad] = False
    return Observations(sl, obs.slice_time, obs.slice_normal, obs.slice_window, obs.event_slice,
                        obs.event_bearing, obs.event_time, obs.t0), good


@pytest.fixture(scope="module")
def scenes():
    rng = np.random.default_rng(20261217)
    return [_scene(rng) for _ in range(80)]


# trials per outlier fraction and the lowest success rate accepted: the rates measured on 300 trials
# (notes/robust.md) are 99.7 / 96.7 / 88 % at 30 / 50 / 70 % wrong (the oracle's); each bound is >= 3
# binomial standard deviations of its trial count below them
CASES = [(0.0, 15, 0.93), (0.3, 80, 0.95), (0.5, 80, 0.90), (0.7, 40, 0.70)]


@pytest.mark.parametrize("frac,n,min_rate", CASES)
def test_pose_success_and_no_false_found(scenes, frac, n, min_rate):
    rng = np.random.default_rng(int(100 * frac) + 1)
    ok = wrong_found = 0
    prec, rec = [], []
    for sc in scenes[:n]:
        obs, good = corrupt(rng, sc.obs.window(0), 20, frac)
        res = estimate_pose(sc.lines, obs, focal=F, rng=rng)
        if not res.found:
            assert res.reason and res.inliers.sum() == 0
            continue
        er = rotation_error_deg(sc.pose.R, res.model.R)
        et = translation_error_pct(sc.pose.t, res.model.t)
        ok += er <= 1.0 and et <= 2.0
        wrong_found += er > 5.0
        prec.append(np.sum(res.inliers & good) / res.inliers.sum())
        rec.append(np.sum(res.inliers & good) / good.sum())
        assert res.event_inliers.shape == (obs.n_events,)
        assert not np.any(res.event_inliers & ~res.inliers[obs.event_slice])
    assert wrong_found == 0
    assert ok / n >= min_rate, f"success {ok}/{n} at {frac:.0%} wrong"
    # the inlier masks match the truth: wrong slices almost never accepted, right ones almost never lost
    assert np.mean(prec) >= 0.98 and np.mean(rec) >= 0.95, (np.mean(prec), np.mean(rec))


def test_all_outliers_not_found(scenes):
    rng = np.random.default_rng(5)
    for sc in scenes[:10]:
        obs, good = corrupt(rng, sc.obs.window(0), 20, 1.0)
        assert not good.any()
        res = estimate_pose(sc.lines, obs, focal=F, rng=rng)
        if res.found:  # a wrong-line consensus must not pass as a pose
            pytest.fail(f"all-outlier input gave a pose {rotation_error_deg(sc.pose.R, res.model.R):.1f} deg off")
        assert res.model is None and res.reason and res.score == np.inf


def test_prior_scored_first(scenes):
    rng = np.random.default_rng(6)
    sc = scenes[0]
    obs, _ = corrupt(rng, sc.obs.window(0), 20, 0.7)
    # one sample only: at 70 % wrong it is almost never all-inlier, so only the prior can give the pose
    opt = RansacOptions(max_iterations=1, min_iterations=1, batch_size=1)
    res = estimate_pose(sc.lines, obs, focal=F, prior=sc.pose, rng=rng, options=opt)
    assert res.found and np.isfinite(res.detail["prior_score"])
    assert rotation_error_deg(sc.pose.R, res.model.R) < 1.0
    assert res.score <= res.detail["prior_score"]  # LO from the prior never makes it worse


def test_deterministic_with_seed(scenes):
    sc = scenes[1]
    obs, _ = corrupt(np.random.default_rng(7), sc.obs.window(0), 20, 0.5)
    a = estimate_pose(sc.lines, obs, focal=F, rng=np.random.default_rng(3))
    b = estimate_pose(sc.lines, obs, focal=F, rng=np.random.default_rng(3))
    c, d = estimate_pose(sc.lines, obs, focal=F), estimate_pose(sc.lines, obs, focal=F)
    for x, y in ((a, b), (c, d)):
        assert np.array_equal(x.model.R, y.model.R) and np.array_equal(x.inliers, y.inliers)
        assert x.iterations == y.iterations and x.score == y.score


def test_scoring_matches_solver_residuals(scenes):
    """The compiled pixel distances are the solvers' pose residuals times the focal length."""
    sc = scenes[2]
    obs = sc.obs.window(0)
    est = PoseEstimator(sc.lines, obs, 3.0, F)
    r2, ev, sl = est.event_inliers((sc.pose.R, sc.pose.t))
    ref = pose_residuals(sc.lines, obs, sc.pose.R, sc.pose.t, 0.0)[: obs.n_events] * F
    np.testing.assert_allclose(np.sqrt(r2), np.abs(ref), rtol=1e-9, atol=1e-9)
    assert sl.all()  # 1 px noise, 3 px threshold: every slice of the truth is an inlier
    # a pose turned by 180 degrees about the optical axis puts the lines elsewhere; one mirrored
    # through the camera centre (R -> -R is not a rotation; use t -> -t with the points behind) fails cheirality
    behind = Pose(sc.pose.R, -sc.pose.t - 2 * sc.pose.R @ sc.lines.closest_points().mean(axis=0))
    s_true, _ = est.score_model((sc.pose.R, sc.pose.t))
    s_behind, inl = est.score_model((behind.R, behind.t))
    assert s_behind > s_true and inl.sum() < obs.n_slices // 2


def test_degenerate_inputs(scenes):
    sc = scenes[3]
    obs = sc.obs.window(0)
    with pytest.raises(DegenerateError):
        estimate_pose(sc.lines, obs.subset([0, 1]), focal=F)
    with pytest.raises(ValueError, match="focal"):
        estimate_pose(sc.lines, obs, focal=-1.0)
    with pytest.raises(ValueError, match="threshold"):
        RansacOptions(threshold=0.0)
    # parallel and concurrent triples are skipped as degenerate
    d = np.array([[1.0, 0, 0], [1, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    p = np.array([[0.0, 0, 5], [0, 1, 5], [0, 2, 5], [0, 0, 5], [0, 0, 5]])  # lines 0, 3, 4 meet at (0, 0, 5)
    lines = Lines3D(d, np.cross(p, d))
    est = PoseEstimator.__new__(PoseEstimator)
    est.lines = lines
    est.obs = SimpleNamespace(slice_line=np.arange(5))  # slice k sees line k
    est._pair_tables()
    ok = est._nondegenerate(np.array([[0, 1, 2], [0, 3, 4], [1, 3, 4], [0, 1, 3]]))
    assert ok.tolist() == [False, False, True, True]


def test_dynamic_iterations():
    assert dynamic_iterations(20, 20, 3, 0.9999, 10, 1000) == 10
    assert dynamic_iterations(2, 20, 3, 0.9999, 10, 1000) == 1000
    # 6 of 20 inliers: p = 6*5*4 / (20*19*18); log(1e-4) / log(1 - p)
    p = 120 / 6840
    assert dynamic_iterations(6, 20, 3, 0.9999, 10, 1000) == int(np.ceil(np.log(1e-4) / np.log(1 - p)))


def test_velocity_30_percent_wrong_near_clean(scenes):
    rng = np.random.default_rng(8)
    ew, ev = [], []
    for sc in scenes[:8]:
        clean = vel_opt(sc.lines, sc.obs, sc.pose)[0]
        obs, good = corrupt(rng, sc.obs, 20, 0.3)
        res = estimate_velocity(sc.lines, obs, sc.pose, focal=F, rng=rng)
        assert res.found and res.reliable
        assert np.sum(res.inliers & ~good) <= 0.01 * good.size and np.sum(good & ~res.inliers) <= 0.05 * good.sum()
        ew.append(velocity_error_pct(clean.omega, res.model.omega))
        ev.append(velocity_error_pct(clean.v, res.model.v))
    # 70 % of the slices carry the clean estimate's information: its spread about the truth is ~2 % in
    # omega and ~0.5 % in v here, so the two estimates differ by about that
    assert np.median(ew) < 4.0 and np.max(ew) < 10.0, ew
    assert np.median(ev) < 1.0 and np.max(ev) < 3.0, ev
