"""abs_lin, vel_lin, vel_opt: exactness, minimal data, invariances, bad input."""

import numpy as np
import pytest

from eventgeom import DegenerateError, Lines3D, Observations, Pose, Velocity
from eventgeom.constraints import collinearity_rows, orthogonality_rows
from eventgeom.geometry import so3_exp
from eventgeom.metrics import rotation_error_deg, translation_error_pct, velocity_error_pct
from eventgeom.simulate import async_scene, reference_scene, scene_from_segments
from eventgeom.solvers import abs_lin, vel_lin, vel_opt

CONFIGS = [
    dict(n_lines=6, n_samples=10, n_events=2, max_time=0.01),  # the demo: abs_lin's minimum
    dict(n_lines=7, n_samples=3, n_events=5, max_time=0.05),
    dict(n_lines=20, n_samples=20, n_events=15, max_time=0.1),  # the reference protocol, noise free
    dict(n_lines=3, n_samples=2, n_events=2, max_time=0.02),  # velocity minimum
]


@pytest.mark.parametrize("cfg", CONFIGS[:3])
def test_abs_lin_noise_free_is_exact(cfg):
    rng = np.random.default_rng(100 + cfg["n_lines"])
    er, et, er0 = [], [], []
    for _ in range(70):
        sc = reference_scene(rng, **cfg)
        w0 = sc.obs.window(0)
        p = abs_lin(sc.lines, w0)[0]
        q = abs_lin(sc.lines, w0, refine=False)[0]
        er.append(rotation_error_deg(sc.pose.R, p.R))
        et.append(translation_error_pct(sc.pose.t, p.t))
        er0.append(rotation_error_deg(sc.pose.R, q.R))
    assert max(er) < 1e-6 and max(et) < 1e-6
    assert np.median(er0) < 1e-8  # the linear solution alone is exact to rounding


@pytest.mark.parametrize("cfg", CONFIGS[1:])
def test_vel_opt_noise_free_is_exact_and_vel_lin_first_order(cfg):
    rng = np.random.default_rng(200 + cfg["n_lines"])
    ew, ev, lw, cond = [], [], [], []
    for _ in range(70):
        sc = reference_scene(rng, **cfg)
        sol, info = vel_opt(sc.lines, sc.obs, sc.pose, return_info=True)
        ew.append(velocity_error_pct(sc.velocity.omega, sol[0].omega))
        ev.append(velocity_error_pct(sc.velocity.v, sol[0].v))
        cond.append(info.condition)
        lw.append(velocity_error_pct(sc.velocity.omega, vel_lin(sc.lines, sc.obs, sc.pose)[0].omega))
    err = np.maximum(ew, ev)
    if cfg["n_lines"] > 3:
        assert err.max() < 1e-6
    else:
        # the minimum (6 equations, 6 unknowns) is sometimes badly conditioned (a second window
        # very close to t0): rounding of 1e-16 times the reported condition number, in percent,
        # with a 100x margin
        assert np.median(err) < 1e-8
        assert np.all(err < np.maximum(1e-6, 1e-12 * np.array(cond)))
    assert np.median(lw) > 1e-6  # vel_lin is not exact: its first-order bias


def test_vel_lin_bias_is_first_order_in_time():
    med = []
    for max_time in (0.1, 0.01, 0.001):
        rng = np.random.default_rng(7)
        errs = []
        for _ in range(40):
            sc = reference_scene(rng, n_lines=10, n_samples=10, n_events=4, max_time=max_time)
            s = vel_lin(sc.lines, sc.obs, sc.pose)[0]
            errs.append(velocity_error_pct(sc.velocity.omega, s.omega))
        med.append(np.median(errs))
    # first-order bias: ~10x smaller for a 10x shorter span (same scenes: same seeds)
    assert 5 < med[0] / med[1] < 20 and 5 < med[1] / med[2] < 20, med


def test_async_events_vel_opt_exact():
    rng = np.random.default_rng(8)
    for _ in range(20):
        sc = async_scene(rng, n_lines=5, n_samples=4, n_events=6, max_time=0.05)
        o = vel_opt(sc.lines, sc.obs, sc.pose)[0]
        assert velocity_error_pct(sc.velocity.omega, o.omega) < 1e-6
        assert velocity_error_pct(sc.velocity.v, o.v) < 1e-6


def test_abs_lin_minimum_by_counting_null_space():
    """6 lines x (1 orthogonality + 2 collinearity) = 18 >= 17: a 1-D null space; 5 lines: >= 3-D."""
    rng = np.random.default_rng(9)
    for n_lines, n_events, null_dim in ((6, 2, 1), (6, 10, 1), (5, 10, 3), (5, 2, 3)):
        sc = reference_scene(rng, n_lines=n_lines, n_samples=1, n_events=n_events)
        M = np.vstack([np.c_[orthogonality_rows(sc.lines, sc.obs), np.zeros((n_lines, 9))],
                       collinearity_rows(sc.lines, sc.obs)])
        sv = np.linalg.svd(M, compute_uv=False)
        sv = np.concatenate([sv, np.zeros(18 - sv.size)])
        assert np.sum(sv < 1e-10 * sv[0]) == null_dim
        # more events of the same line add no independent equation
        assert np.linalg.matrix_rank(M, tol=1e-10 * sv[0]) == min(17, 3 * n_lines)


def test_minimal_data_works_and_just_below_raises():
    rng = np.random.default_rng(10)
    sc = reference_scene(rng, n_lines=6, n_samples=2, n_events=2, max_time=0.02)
    p = abs_lin(sc.lines, sc.obs.window(0))[0]
    assert rotation_error_deg(sc.pose.R, p.R) < 1e-6
    with pytest.raises(DegenerateError, match="at least 6 distinct lines"):
        abs_lin(sc.lines, sc.obs.window(0).subset(range(5)))
    # velocity: 3 lines in 2 windows
    sc = reference_scene(rng, n_lines=3, n_samples=2, n_events=2, max_time=0.02)
    for f in (vel_lin, vel_opt):
        s = f(sc.lines, sc.obs, sc.pose)[0]
        assert velocity_error_pct(sc.velocity.v, s.v) < 1
    assert velocity_error_pct(sc.velocity.omega, vel_opt(sc.lines, sc.obs, sc.pose)[0].omega) < 1e-6
    for f in (vel_lin, vel_opt):
        with pytest.raises(DegenerateError, match="at least 3 distinct lines"):
            f(sc.lines, sc.obs.subset([0, 1]), sc.pose)
        with pytest.raises(DegenerateError, match="other than t0"):
            f(sc.lines, sc.obs.window(0), sc.pose)


def test_permuting_lines_changes_nothing():
    rng = np.random.default_rng(11)
    sc = reference_scene(rng, n_lines=10, n_samples=5, n_events=5, max_time=0.05, pixel_noise=0.5,
                         time_noise=1e-4)
    perm = rng.permutation(10)
    inv = np.argsort(perm)
    lines2 = Lines3D(sc.lines.d[perm], sc.lines.m[perm])
    o = sc.obs
    obs2 = Observations(inv[o.slice_line], o.slice_time, o.slice_normal, o.slice_window, o.event_slice,
                        o.event_bearing, o.event_time)
    p1, p2 = abs_lin(sc.lines, o.window(0))[0], abs_lin(lines2, obs2.window(0))[0]
    np.testing.assert_allclose(p1.R, p2.R, atol=1e-9)
    np.testing.assert_allclose(p1.t, p2.t, atol=1e-9)
    for f in (vel_lin, vel_opt):
        a, b = f(sc.lines, o, sc.pose)[0], f(lines2, obs2, sc.pose)[0]
        np.testing.assert_allclose(a.omega, b.omega, atol=1e-9)
        np.testing.assert_allclose(a.v, b.v, atol=1e-8)


def test_changing_the_world_frame():
    """Lines moved by G and the pose by G^-1 give the same observations: solutions follow."""
    rng = np.random.default_rng(12)
    sc = reference_scene(rng, n_lines=10, n_samples=5, n_events=5, max_time=0.05, pixel_noise=0.5)
    G = Pose(so3_exp(rng.normal(size=3)), rng.normal(size=3) * 3)  # new world = G(old world)
    seg2 = G.transform(sc.segments.reshape(-1, 3)).reshape(-1, 2, 3)
    lines2 = Lines3D.from_endpoints(seg2[:, 0], seg2[:, 1])
    p1 = abs_lin(sc.lines, sc.obs.window(0))[0]
    p2 = abs_lin(lines2, sc.obs.window(0))[0]
    q = p2.compose(G)  # back to the old world
    np.testing.assert_allclose(q.R, p1.R, atol=1e-8)
    np.testing.assert_allclose(q.t, p1.t, atol=1e-8)
    pose2 = sc.pose.compose(G.inverse())
    for f in (vel_lin, vel_opt):  # velocities are camera-frame quantities: unchanged
        a, b = f(sc.lines, sc.obs, sc.pose)[0], f(lines2, sc.obs, pose2)[0]
        np.testing.assert_allclose(a.omega, b.omega, atol=1e-8)
        np.testing.assert_allclose(a.v, b.v, atol=1e-7)


def _segments(P, Q):
    return np.stack([np.asarray(P, float), np.asarray(Q, float)], axis=1)


def test_degenerate_configurations_raise():
    rng = np.random.default_rng(13)
    pose = Pose(np.eye(3), np.zeros(3))
    vel = Velocity([0.05, -0.03, 0.02], [0.5, 0.2, -0.1])
    times = [0.0, 0.01, 0.02]
    # all parallel lines
    P = np.c_[rng.uniform(-2, 2, (8, 2)), rng.uniform(6, 9, 8)]
    sc = scene_from_segments(rng, _segments(P, P + [0.0, 1.0, 0.0]), pose, vel, times, n_events=4)
    with pytest.raises(DegenerateError):
        abs_lin(sc.lines, sc.obs.window(0))
    # all lines through one point
    c = np.array([0.3, -0.2, 7.0])
    D = rng.normal(size=(8, 3))
    sc = scene_from_segments(rng, _segments(c - D, c + D), pose, vel, times, n_events=4)
    with pytest.raises(DegenerateError):
        abs_lin(sc.lines, sc.obs.window(0))


def test_bad_input_gives_clear_errors(demo_scene):
    sc = demo_scene
    w0 = sc.obs.window(0)
    with pytest.raises(TypeError, match="abs_lin: lines must be a Lines3D"):
        abs_lin(sc.segments, w0)
    with pytest.raises(TypeError, match="obs must be an Observations"):
        vel_lin(sc.lines, {"a": 1}, sc.pose)
    with pytest.raises(TypeError, match="pose must be a Pose"):
        vel_opt(sc.lines, sc.obs, np.eye(4))
    with pytest.raises(TypeError, match="init must be a Velocity"):
        vel_opt(sc.lines, sc.obs, sc.pose, init=np.zeros(6))
    with pytest.raises(ValueError, match="refers to line 5 but lines has only 3"):
        abs_lin(sc.lines.subset([0, 1, 2]), w0)
    with pytest.raises(DegenerateError, match="window 99 is empty"):
        abs_lin(sc.lines, sc.obs.window(99))
    with pytest.raises(DegenerateError, match="no slices"):
        abs_lin(sc.lines, sc.obs.select(np.zeros(sc.obs.n_slices, bool)))
    bad = np.array(w0.event_bearing)
    bad[3, 0] = np.nan
    with pytest.raises(DegenerateError, match="event_bearing contains 1 non-finite"):
        Observations(w0.slice_line, w0.slice_time, w0.slice_normal, w0.slice_window, w0.event_slice, bad,
                     w0.event_time)
    with pytest.raises(DegenerateError, match="zero-length"):
        scene_from_segments(np.random.default_rng(0), np.zeros((6, 2, 3)) + 1.0, sc.pose, sc.velocity, [0.0])
    with pytest.raises(ValueError, match=r"segments must have shape \(N, 2, 3\)"):
        scene_from_segments(np.random.default_rng(0), np.zeros((6, 3)), sc.pose, sc.velocity, [0.0])


def test_solve_info_reports_conditioning():
    rng = np.random.default_rng(14)
    sc = reference_scene(rng, n_lines=10, n_samples=5, n_events=5, max_time=0.05, pixel_noise=1.0)
    poses, info = abs_lin(sc.lines, sc.obs.window(0), return_info=True)
    assert len(poses) == 2 and info.n_candidates == 2 and info.costs[0] <= info.costs[1]
    assert 1 < info.condition < 1e12
    vs, vinfo = vel_lin(sc.lines, sc.obs, sc.pose, return_info=True)
    assert len(vs) == 1 and np.isfinite(vinfo.condition)
    vs, oinfo = vel_opt(sc.lines, sc.obs, sc.pose, return_info=True)
    assert oinfo.costs[0] <= vinfo.costs[0] * 10 and np.isfinite(oinfo.condition)


def test_linear_pose_is_frame_invariant_only_when_normalized():
    """abs_lin's conditioning frame makes even the unrefined linear estimate frame invariant."""
    rng = np.random.default_rng(15)
    sc = reference_scene(rng, n_lines=12, n_samples=1, n_events=8, pixel_noise=1.0)
    G = Pose(so3_exp(rng.normal(size=3)), rng.normal(size=3) * 20)
    seg2 = G.transform(sc.segments.reshape(-1, 3)).reshape(-1, 2, 3)
    lines2 = Lines3D.from_endpoints(seg2[:, 0], seg2[:, 1])
    p1 = abs_lin(sc.lines, sc.obs, refine=False)[0]
    p2 = abs_lin(lines2, sc.obs, refine=False)[0].compose(G)
    np.testing.assert_allclose(p2.R, p1.R, atol=1e-9)
    np.testing.assert_allclose(p2.t, p1.t, atol=1e-8)
    q1 = abs_lin(sc.lines, sc.obs, refine=False, normalize=False)[0]
    q2 = abs_lin(lines2, sc.obs, refine=False, normalize=False)[0].compose(G)
    assert rotation_error_deg(q1.R, q2.R) > 1e-3  # the reference's method depends on the world frame


def test_cheirality_ranks_poses_with_events_in_front_first():
    from eventgeom.solvers import abs_pol
    from eventgeom.solvers._common import cheirality_order, front_fractions

    rng = np.random.default_rng(16)
    sc = reference_scene(rng, n_lines=8, n_samples=1, n_events=5)
    flip = np.diag([1.0, -1.0, -1.0])  # a camera turned around: every point behind it
    Rs = np.stack([sc.pose.R, flip @ sc.pose.R])
    ts = np.stack([sc.pose.t, flip @ sc.pose.t])
    np.testing.assert_allclose(front_fractions(sc.lines, sc.obs, Rs, ts), [1.0, 0.0])
    assert cheirality_order([1.0, 0.0], [1.0, 0.0]).tolist() == [0, 1]  # in front beats cheaper
    assert cheirality_order([1.0, 0.0], [1.0, 0.995]).tolist() == [1, 0]  # both in front: by cost
    assert cheirality_order([1.0, 0.0], [1.0, 0.9]).tolist() == [0, 1]  # 10 % of events behind: last
    # three lines admit several exact poses: the first returned has every event in front
    for seed in range(20):
        sc = reference_scene(np.random.default_rng([16, seed]), n_lines=3, n_samples=1, n_events=4)
        poses = abs_pol(sc.lines, sc.obs)
        f = front_fractions(sc.lines, sc.obs, np.stack([p.R for p in poses]), np.stack([p.t for p in poses]))
        assert f[0] == 1.0
        assert np.all(np.diff((f < 0.99).astype(int)) >= 0)  # candidates failing cheirality come last
