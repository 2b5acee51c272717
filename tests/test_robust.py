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


# trials per outlier fraction and the lowest success rate accepted: the rates measured on 1000 trials
# (notes/robust.md) are 99.3 / 98.5 / 88.5 % at 30 / 50 / 70 % wrong with the default confidence (the
# oracle's 99.3 / 98.6 / 88.6 %); each bound is >= 3 binomial standard deviations of its trial count below them
CASES = [(0.0, 15, 0.93), (0.3, 80, 0.95), (0.5, 80, 0.93), (0.7, 40, 0.70)]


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


# ---------------------------------------------------------------------------- compiled search pieces
def _three_slices(rng: np.random.Generator, n: int):
    """``n`` noise-free three-slice problems: unit directions ``d`` (n, 3, 3), normals ``N`` (n, 3, 3)
    with ``N_i . (R d_i) = 0``, and the rotations ``R`` (n, 3, 3)."""
    from scipy.spatial.transform import Rotation

    R = Rotation.random(n, random_state=int(rng.integers(1 << 30))).as_matrix()
    d = rng.normal(size=(n, 3, 3))
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    a = np.einsum("bij,bkj->bki", R, d)
    N = np.cross(a, rng.normal(size=(n, 3, 3)))
    N /= np.linalg.norm(N, axis=-1, keepdims=True)
    return d, N, R


def test_p3l_rotations_exact_on_noise_free_samples():
    from eventgeom.solvers._abs_pol_batch import abs_pol_minimal_rotations

    rng = np.random.default_rng(11)
    n = 3000
    d, N, Rt = _three_slices(rng, n)
    lines = Lines3D(d.reshape(-1, 3), np.cross(rng.normal(size=(3 * n, 3)), d.reshape(-1, 3)))
    obs = Observations(np.arange(3 * n), np.zeros(3 * n), N.reshape(-1, 3), np.zeros(3 * n, int),
                       np.zeros(0, int), np.zeros((0, 3)), np.zeros(0))
    R, cnt = abs_pol_minimal_rotations(lines, obs, np.arange(3 * n).reshape(n, 3))
    assert cnt.max() <= 8 and np.all(cnt % 2 == 0)  # real roots of a real degree-8 polynomial: even
    err = np.array([np.min(np.linalg.norm(R[b, :cnt[b]] - Rt[b], axis=(1, 2))) if cnt[b] else np.inf
                    for b in range(n)])
    # the true rotation is among the roots (a miss: a root pair too close to separate, ~1 in 10^4)
    assert np.mean(err < 1e-8) >= 0.999, np.sort(err)[-5:]
    res = [np.abs(np.einsum("ij,kjl,il->ki", N[b], R[b, :cnt[b]], d[b])).max() for b in range(n) if cnt[b]]
    assert np.percentile(res, 99.5) < 1e-9  # every root solves the three equations
    orth = np.abs(np.einsum("bkij,bklj->bkil", R, R) - np.eye(3))[np.arange(8)[None] < cnt[:, None]].max()
    assert orth < 1e-12
    # three parallel lines: the rotation about their direction is free, no isolated solution
    dpar = np.repeat(d[:1, :1], 3, axis=1)
    lines_p = Lines3D(dpar[0], np.cross(rng.normal(size=(3, 3)), dpar[0]))
    Np = np.cross(dpar[0] @ Rt[0].T, rng.normal(size=(3, 3)))
    obs_p = Observations(np.arange(3), np.zeros(3), Np / np.linalg.norm(Np, axis=1)[:, None], np.zeros(3, int),
                         np.zeros(0, int), np.zeros((0, 3)), np.zeros(0))
    _, cp = abs_pol_minimal_rotations(lines_p, obs_p, np.array([[0, 1, 2]]))
    assert cp[0] == 0


def test_real_poly_roots_against_numpy():
    from eventgeom.solvers._numba.p3l import real_poly_roots

    rng = np.random.default_rng(12)
    out = np.empty(8)
    for _ in range(500):
        k = int(rng.integers(0, 5))  # real roots come 8 - 2 k
        c = np.polynomial.polynomial.polyfromroots(rng.normal(size=8 - 2 * k) * 2)
        for _ in range(k):
            z = rng.normal() + 1j * (0.2 + abs(rng.normal()))
            c = np.polynomial.polynomial.polymul(c, [abs(z) ** 2, -2 * z.real, 1])
        c = np.real(c) * rng.uniform(0.1, 10)
        r = np.sort(np.roots(c[::-1]))
        real = np.sort(r[np.abs(r.imag) < 1e-9].real)
        if real.size > 1 and np.min(np.diff(real)) < 1e-3:
            continue  # nearly double roots: separated only to their conditioning
        m = real_poly_roots(c, 8, out)
        assert m == real.size
        np.testing.assert_allclose(np.sort(out[:m]), real, atol=1e-8 * (1 + np.abs(r).max()))


def test_event_score_is_the_per_event_msac(scenes):
    """The compiled search's score (events grouped by slice) is the per-event MSAC of ``score_poses``;
    the slice mask is "more than half of its events within the threshold and in front"."""
    from eventgeom.geometry import so3_exp
    from eventgeom.robust import _kernels

    sc = scenes[4]
    obs, _ = corrupt(np.random.default_rng(13), sc.obs.window(0), 20, 0.3)
    est = PoseEstimator(sc.lines, obs, 3.0, F)
    rng = np.random.default_rng(13)
    for k in range(6):
        R = so3_exp(rng.normal(size=3) * 0.004 * k) @ sc.pose.R
        t = sc.pose.t + rng.normal(size=3) * 0.004 * k
        s, inl = est.score_model((R, t))
        ref, n_ref = _kernels.score_poses(*est._args, R[None], t[None], 9.0, F * F, 0.5)
        np.testing.assert_allclose(s, ref[0], rtol=1e-9)
        assert inl.sum() == n_ref[0]
        r2, front = _kernels.event_residuals(*est._args, R, t, F * F)
        ok = np.bincount(obs.event_slice, weights=(r2 < 9.0) & front, minlength=obs.n_slices)
        assert np.array_equal(inl, ok > 0.5 * est.cnt)
    # the batched scores are the single ones
    Rs = np.stack([so3_exp(rng.normal(size=3) * 0.01) @ sc.pose.R for _ in range(4)])
    ts = sc.pose.t + 0.01 * rng.normal(size=(4, 3))
    sb, nb = est.score_models((Rs, ts))
    for i in range(4):
        s1, inl1 = est.score_model((Rs[i], ts[i]))
        assert sb[i] == s1 and nb[i] == inl1.sum()


def test_verdict_matches_pose_verdict(scenes):
    """The robust layer's verdict (from its J'J) is the solvers' pose_verdict on the inlier slices."""
    from eventgeom.solvers._verdict import pose_verdict

    rng = np.random.default_rng(14)
    n_unreliable = 0
    for i, sc in enumerate(scenes[:12]):
        obs, good = corrupt(rng, sc.obs.window(0), 20, 0.5)
        est = PoseEstimator(sc.lines, obs, 3.0, F)
        keep = good.copy()
        if i % 3 == 0:  # few slices: wide bounds, some not reliable
            keep[np.flatnonzero(good)[4:]] = False
        R, t = est.refine_model((sc.pose.R, sc.pose.t), keep)
        mine = est.verdict((R, t), keep)
        ref = pose_verdict(sc.lines, obs.select(keep), Pose(R, t), 1.0)
        np.testing.assert_allclose(mine["rotation_bound_deg"], ref.rotation_bound_deg, rtol=1e-6)
        np.testing.assert_allclose(mine["translation_bound"], ref.translation_bound, rtol=1e-6)
        np.testing.assert_allclose(mine["covariance"], ref.covariance, rtol=1e-5, atol=1e-14)
        assert mine["reliable"] == ref.reliable, (mine["reasons"], ref.reasons)
        n_unreliable += not ref.reliable
    assert n_unreliable >= 1  # the comparison covers both verdicts


def test_local_optimisation_reaches_the_event_distance_optimum(scenes):
    """The compiled Gauss-Newton ends where scipy's least squares on every event's distance ends."""
    from scipy.optimize import least_squares

    from eventgeom.geometry import so3_exp

    rng = np.random.default_rng(15)
    for sc in scenes[:4]:
        obs = sc.obs.window(0)
        est = PoseEstimator(sc.lines, obs, 3.0, F)
        R0 = so3_exp(rng.normal(size=3) * 0.01) @ sc.pose.R
        t0 = sc.pose.t + 0.01 * rng.normal(size=3)
        R, t = est.refine_model((R0, t0), np.ones(obs.n_slices, bool))

        def fun(x, lines=sc.lines, obs=obs, R0=R0, t0=t0):
            return pose_residuals(lines, obs, so3_exp(x[:3]) @ R0, t0 + x[3:], 0.0)[: obs.n_events]

        x = least_squares(fun, np.zeros(6), method="lm", xtol=1e-14, ftol=1e-14).x
        assert rotation_error_deg(so3_exp(x[:3]) @ R0, R) < 1e-6
        assert translation_error_pct(t0 + x[3:], t) < 1e-5


def test_parallel_lines_skipped_and_not_found():
    """Every triple of parallel lines is skipped (counted); no pose is reported."""
    rng = np.random.default_rng(16)
    sc = _scene(rng)
    obs = sc.obs.window(0)
    d = np.repeat(sc.lines.d[:1], len(sc.lines), axis=0)  # the same direction for every line
    lines = Lines3D(d, np.cross(sc.lines.closest_points(), d))
    res = estimate_pose(lines, obs, focal=F, rng=rng, options=RansacOptions(max_iterations=200))
    assert not res.found and res.reason
    assert res.models_skipped == res.iterations == 200 and res.models_tried == 0


def test_event_order_and_prior_arrays_do_not_matter(scenes):
    """Events need not be grouped by slice; a prior Pose (read-only arrays) is used as given."""
    sc = scenes[5]
    rng = np.random.default_rng(17)
    obs, _ = corrupt(rng, sc.obs.window(0), 20, 0.5)
    perm = rng.permutation(obs.n_events)
    shuffled = Observations(obs.slice_line, obs.slice_time, obs.slice_normal, obs.slice_window,
                            obs.event_slice[perm], obs.event_bearing[perm], obs.event_time[perm], obs.t0)
    a = estimate_pose(sc.lines, obs, focal=F, rng=np.random.default_rng(1))
    b = estimate_pose(sc.lines, shuffled, focal=F, rng=np.random.default_rng(1))
    assert a.found and b.found
    np.testing.assert_allclose(a.model.R, b.model.R, atol=1e-12)
    assert np.array_equal(a.inliers, b.inliers) and np.array_equal(a.event_inliers[perm], b.event_inliers)
    np.testing.assert_allclose(a.score, b.score, rtol=1e-12)
    c = estimate_pose(sc.lines, obs, focal=F, prior=sc.pose, rng=np.random.default_rng(1))
    assert c.found and rotation_error_deg(sc.pose.R, c.model.R) < 1.0


def test_compiled_local_optimisation_is_the_driver_loop(scenes):
    """``PoseEstimator.optimise`` (one compiled call) ends where the driver's generic loop of
    ``refine_model`` / ``score_model`` ends: same pose, score, inliers and refinement count."""
    from eventgeom.geometry import so3_exp

    rng = np.random.default_rng(17)
    for sc in scenes[:6]:
        obs, _ = corrupt(rng, sc.obs.window(0), 20, 0.5)
        est = PoseEstimator(sc.lines, obs, 3.0, F)
        model = (so3_exp(rng.normal(size=3) * 0.01) @ sc.pose.R, sc.pose.t + 0.01 * rng.normal(size=3))
        s0, inl0 = est.score_model(model)
        score, inl, ref_model, n_ref = s0, inl0, model, 0
        for _ in range(3):
            if np.unique(obs.slice_line[inl]).size < 3:
                break
            cand = est.refine_model(ref_model, inl)
            n_ref += 1
            s2, inl2 = est.score_model(cand)
            if not s2 < score:
                break
            same = np.array_equal(inl2, inl)
            ref_model, score, inl = cand, s2, inl2
            if same:
                break
        (R, t), s, mask, n = est.optimise(model, 3)
        assert n == n_ref and np.array_equal(mask, inl)
        np.testing.assert_allclose(s, score, rtol=1e-9)
        assert rotation_error_deg(ref_model[0], R) < 1e-9
        assert s <= s0
        _, s_zero, mask_zero, n_zero = est.optimise(model, 0)  # zero rounds: the score only
        assert n_zero == 0 and s_zero == s0 and np.array_equal(mask_zero, inl0)


def test_screen_forms_and_front_check(scenes):
    """The screen's quadratic form decides as ``(n . a)^2 > c cnt |W' a|^2``; the sample front check
    accepts the true pose on right slices and rejects the pose turned half a turn about the optical
    axis's normal (every point behind the camera)."""
    from eventgeom.geometry import so3_exp
    from eventgeom.robust import _search_kernels
    from eventgeom.robust._pose import SCREEN

    rng = np.random.default_rng(18)
    sc = scenes[5]
    obs = sc.obs.window(0)
    est = PoseEstimator(sc.lines, obs, 3.0, F)
    c = SCREEN * 9.0 / F**2
    n_fail = 0
    for _ in range(20):
        R = so3_exp(rng.normal(size=3) * 0.05) @ sc.pose.R
        a = (R @ est.D[est.sl].T).T
        o = np.einsum("si,si->s", est.N, a)
        w = np.einsum("sjq,sj->sq", est.W, a)
        ref = o**2 > c * est.cnt * np.sum(w**2, axis=1)
        mine = np.einsum("si,sij,sj->s", a, est.Q, a) > 0
        assert np.array_equal(ref, mine)
        n_fail += ref.sum()
    assert n_fail > 0  # some slices screened out
    flip = np.diag([-1.0, 1.0, -1.0])  # half a turn about the camera's y axis: z -> -z
    for _ in range(10):
        smp = rng.choice(obs.n_slices, 3, replace=False)
        assert _search_kernels._sample_in_front(sc.pose.R, sc.pose.t, est.D, est.Mo, est.sl, smp, est.hm)
        assert not _search_kernels._sample_in_front(flip @ sc.pose.R, flip @ sc.pose.t, est.D, est.Mo, est.sl, smp,
                                                    est.hm)


def test_dynamic_limit_is_dynamic_iterations():
    from eventgeom.robust._search_kernels import dynamic_limit

    for conf in (0.9, 0.99, 0.9999):
        for n_in in range(0, 21):
            ref = dynamic_iterations(n_in, 20, 3, conf, 16, 1000)
            assert dynamic_limit(n_in, 20, 3, np.log1p(-conf), 16, 1000) == ref


def test_default_confidence_and_override(scenes):
    """Without options the pose search uses :data:`CONFIDENCE`; given options are used as they are."""
    from eventgeom.robust._pose import CONFIDENCE

    sc = scenes[7]
    obs, _ = corrupt(np.random.default_rng(19), sc.obs.window(0), 20, 0.7)
    a = estimate_pose(sc.lines, obs, focal=F, rng=np.random.default_rng(1))
    b = estimate_pose(sc.lines, obs, focal=F, rng=np.random.default_rng(1),
                      options=RansacOptions(confidence=CONFIDENCE))
    c = estimate_pose(sc.lines, obs, focal=F, rng=np.random.default_rng(1), options=RansacOptions(confidence=0.9999))
    assert a.iterations == b.iterations and a.score == b.score
    assert c.iterations > a.iterations
