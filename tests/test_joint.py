"""refine_pose_velocity: Jacobian, exactness, accuracy against the independent estimates, robust losses,
time offsets, the returned info, bad input."""

import numpy as np
import pytest

from eventgeom import DegenerateError, Pose, Velocity
from eventgeom.geometry import so3_exp
from eventgeom.metrics import rotation_error_deg, translation_error_pct, velocity_error_pct
from eventgeom.simulate import REFERENCE_PROTOCOL, reference_scene
from eventgeom.solvers import abs_pol, vel_lin, vel_opt
from eventgeom.solvers._joint import _jk, _offset_map, refine_pose_velocity

SMALL = dict(n_lines=8, n_samples=6, n_events=6, max_time=0.1)
FOCAL = 800.0  # reference camera


def _errors(sc, p, v):
    return [rotation_error_deg(sc.pose.R, p.R), translation_error_pct(sc.pose.t, p.t),
            velocity_error_pct(sc.velocity.omega, v.omega), velocity_error_pct(sc.velocity.v, v.v)]


def test_jacobian_matches_finite_differences():
    rng = np.random.default_rng(1)
    sc = reference_scene(rng, pixel_noise=1.0, **SMALL)
    o, L = sc.obs, sc.lines
    off = rng.normal(0.0, 1e-3, o.n_slices)
    x = np.concatenate([rng.normal(0.0, 0.1, 3), sc.pose.t, 10 * sc.velocity.omega, sc.velocity.v])
    args = (L.d, L.m, o.slice_line, o.slice_normal, o.event_slice, o.event_bearing, o.event_tau, o.slice_tau)
    kern = _jk().joint_residuals_jacobian
    for w in (0.0, 0.3):  # with and without the orthogonality rows
        r, J, dT = kern(*args, off, sc.pose.R, x, w)
        assert r.shape == (o.n_events + (o.n_slices if w else 0),)
        eps = 1e-6
        Jn = np.stack([(kern(*args, off, sc.pose.R, x + eps * e, w)[0] - kern(*args, off, sc.pose.R, x - eps * e, w)[0])
                       / (2 * eps) for e in np.eye(12)], axis=1)
        dTn = (kern(*args, off + eps, sc.pose.R, x, w)[0] - kern(*args, off - eps, sc.pose.R, x, w)[0]) / (2 * eps)
        # central differences: truncation ~eps^2, rounding ~1e-16 / eps relative to the entries
        assert np.all(np.abs(J - Jn) <= 1e-6 * np.abs(J).max(axis=0))
        assert np.all(np.abs(dT - dTn) <= 1e-6 * np.abs(dT).max())


@pytest.mark.parametrize("time_offsets", [False, True])
def test_noise_free_recovers_the_truth_from_a_perturbed_start(time_offsets):
    rng = np.random.default_rng(2)
    for _ in range(5):
        sc = reference_scene(rng, **SMALL)
        start = Pose(so3_exp(rng.normal(0.0, 0.02, 3)) @ sc.pose.R, sc.pose.t + rng.normal(0.0, 0.05, 3))
        v0 = Velocity(sc.velocity.omega * 1.3, sc.velocity.v * 0.8)
        p, v, info = refine_pose_velocity(sc.lines, sc.obs, start, v0, time_offsets=time_offsets,
                                          return_info=True)
        er = _errors(sc, p, v)
        assert max(er) < 1e-6, er
        assert np.all(np.abs(info.detail["time_offsets"]) < 1e-9)
        assert info.costs[0] < 1e-20


def test_time_offsets_recover_the_window_jitter():
    """Exact pixels, 1 ms window-time jitter: the offsets are the jitter (negated) but for its mean and
    linear trend, which the model cannot observe (a common scaling of the times exactly, a common shift
    to first order: hence a 1 % tolerance), and the cost drops by orders of magnitude."""
    rng = np.random.default_rng(3)
    sc = reference_scene(rng, time_noise=1e-3, **SMALL)
    o = sc.obs
    p, v, info = refine_pose_velocity(sc.lines, o, sc.pose, sc.velocity, time_offsets=True, return_info=True)
    wins = o.windows
    jitter = np.array([o.slice_time[o.slice_window == k][0] for k in wins]) - sc.window_times
    B = _offset_map(o, o.t0)  # per slice: the basis of the observable offsets
    Bw = np.stack([B[o.slice_window == k][0] for k in wins])
    expected = -Bw @ (Bw.T @ jitter)
    assert np.max(np.abs(info.detail["time_offsets"] - expected)) < 0.02 * np.max(np.abs(expected))
    assert np.max(np.abs(jitter)) > 5e-4  # the test is not vacuous
    _, _, plain = refine_pose_velocity(sc.lines, o, sc.pose, sc.velocity, return_info=True)
    assert info.costs[0] < 1e-4 * plain.costs[0]


def test_joint_beats_the_independent_estimates_on_the_protocol():
    """20 protocol scenes (1 px, 1 ms), started from abs_pol on window 0 and vel_lin. The joint
    refinement reaches the optimum that LM from the truth reaches (the floor), and its median omega
    error is about half the independent pipeline's (3 vs 6 %, notes/joint.md): a gap far beyond the
    sampling spread of a median of 20 (~30 % relative)."""
    ind, joint, floor = [], [], []
    for i in range(20):
        sc = reference_scene(np.random.default_rng([4, i]), **REFERENCE_PROTOCOL)
        L, o = sc.lines, sc.obs
        p0 = abs_pol(L, o.window(0), refine=True)[0]
        ind.append(_errors(sc, p0, vel_opt(L, o, p0)[0]))
        joint.append(_errors(sc, *refine_pose_velocity(L, o, p0, vel_lin(L, o, p0)[0])))
        floor.append(_errors(sc, *refine_pose_velocity(L, o, sc.pose, sc.velocity)))
    ind, joint, floor = map(np.array, (ind, joint, floor))
    assert np.allclose(joint, floor, rtol=1e-3, atol=1e-6)  # same optimum from what a user has
    med_i, med_j = np.median(ind, axis=0), np.median(joint, axis=0)
    assert med_j[0] < 0.7 * med_i[0]  # rotation
    assert med_j[2] < 0.7 * med_i[2]  # omega
    assert med_j[3] < med_i[3]  # v
    assert med_j[2] < 4.5 and med_j[3] < 1.2  # floors 3.2 / 0.74 % over 60 trials


def test_robust_loss_resists_wrong_events():
    """10 % of the events displaced by 10-30 px: the plain loss degrades, Huber / Cauchy at 2 px stay
    near the clean result."""
    rng = np.random.default_rng(5)
    res = {k: [] for k in ("clean", "linear", "huber", "cauchy")}
    for _ in range(6):
        sc = reference_scene(rng, n_lines=12, n_samples=8, n_events=10, max_time=0.1, pixel_noise=1.0)
        L, o = sc.lines, sc.obs
        res["clean"].append(_errors(sc, *refine_pose_velocity(L, o, sc.pose, sc.velocity))[2])
        bad = rng.random(o.n_events) < 0.1
        h = o.event_bearing.copy()
        ang = rng.uniform(0, 2 * np.pi, bad.sum())
        h[bad, :2] += rng.uniform(10, 30, bad.sum())[:, None] / FOCAL * np.stack([np.cos(ang), np.sin(ang)], 1)
        ob = type(o)(o.slice_line, o.slice_time, o.slice_normal, o.slice_window, o.event_slice, h, o.event_time)
        for loss in ("linear", "huber", "cauchy"):
            p, v = refine_pose_velocity(L, ob, sc.pose, sc.velocity, loss=loss, loss_scale_px=2.0, focal=FOCAL)
            res[loss].append(_errors(sc, p, v)[2])
    med = {k: float(np.median(a)) for k, a in res.items()}
    assert med["linear"] > 2 * med["clean"], med
    assert med["huber"] < 1.5 * med["clean"] and med["cauchy"] < 1.5 * med["clean"], med


def test_info_fields_and_noise_estimate():
    sc = reference_scene(np.random.default_rng(6), **REFERENCE_PROTOCOL)
    L, o = sc.lines, sc.obs
    p0 = abs_pol(L, o.window(0), refine=True)[0]
    p, v, info = refine_pose_velocity(L, o, p0, vel_lin(L, o, p0)[0], focal=FOCAL, return_info=True)
    C = info.detail["covariance"]
    assert C.shape == (12, 12) and np.allclose(C, C.T) and np.linalg.eigvalsh(C)[0] > 0
    # 6000 events: the residual RMS estimates the 1 px noise to ~1 % (std 1 / sqrt(2 E)); 1 ms time noise adds
    assert 0.97 < info.detail["sigma_px"] < 1.1
    assert info.reliable and info.reasons == ()
    assert info.detail["front"] == 1.0
    _, _, info2 = refine_pose_velocity(L, o, p, v, focal=FOCAL, sigma_px=2.0, return_info=True)
    # the same J'J scaled by the given noise; LM restarted at the optimum moves it by ~1e-10 relative, which
    # changes the smallest entries of J'J at the 1e-8 level: compare relative to the matrix's scale
    want = C * (2.0 / info.detail["sigma_px"]) ** 2
    assert np.allclose(info2.detail["covariance"], want, rtol=1e-6, atol=1e-9 * np.abs(want).max())


def test_bad_input():
    sc = reference_scene(np.random.default_rng(7), **SMALL)
    L, o, p, v = sc.lines, sc.obs, sc.pose, sc.velocity
    with pytest.raises(ValueError, match="loss"):
        refine_pose_velocity(L, o, p, v, loss="tukey")
    with pytest.raises(ValueError, match="focal"):
        refine_pose_velocity(L, o, p, v, loss="huber")
    with pytest.raises(ValueError, match="loss_scale_px"):
        refine_pose_velocity(L, o, p, v, loss="huber", focal=FOCAL, loss_scale_px=-1.0)
    with pytest.raises(TypeError, match="velocity"):
        refine_pose_velocity(L, o, p, np.zeros(6))
    with pytest.raises(ValueError, match="t0"):
        refine_pose_velocity(L, o, p, v, t0=1e6)
    with pytest.raises(DegenerateError):
        refine_pose_velocity(L, o.subset([0, 1]), p, v)


def test_figures_return_figures():
    import pandas as pd
    from matplotlib.figure import Figure

    from eventgeom.experiments.joint import joint_vs_independent_figure, nees_figure

    rng = np.random.default_rng(8)
    acc = pd.DataFrame([dict(trial=i, method=m, rot_deg=rng.gamma(2, s), trans_pct=rng.gamma(2, s),
                             omega_pct=rng.gamma(2, 10 * s), v_pct=rng.gamma(2, s))
                        for i in range(15) for m, s in (("independent", 0.05), ("joint", 0.025), ("floor", 0.025))])
    fig = joint_vs_independent_figure(acc)
    assert isinstance(fig, Figure) and len(fig.axes) == 4
    assert [t.get_text() for t in fig.axes[0].get_xticklabels()] == ["independent", "joint", "floor"]
    nd = pd.DataFrame([dict(estimate=e, dof=k, noise_px=px, nees=rng.chisquare(k))
                       for e, k in (("pose", 6), ("velocity", 6), ("joint", 12)) for px in (0.5, 1.0)
                       for _ in range(30)])
    fig = nees_figure(nd)
    assert isinstance(fig, Figure) and len(fig.axes) == 3
    with pytest.raises(ValueError, match="nees"):
        nees_figure(nd.drop(columns="nees"))


def test_undetermined_velocity_is_not_reliable():
    """4 lines, 3 windows within 10 ms at 1 px: the velocity's 1-sigma is most of its size (measured 85 %),
    far beyond the verdict's 10 %."""
    sc = reference_scene(np.random.default_rng(9), n_lines=4, n_samples=3, n_events=5, max_time=0.01,
                         pixel_noise=1.0)
    _, _, info = refine_pose_velocity(sc.lines, sc.obs, sc.pose, sc.velocity, return_info=True)
    assert not info.reliable and info.detail["rel_std"] > 0.3
    assert any(r.startswith("uncertainty") for r in info.reasons)
