"""Covariances of the pose, the velocity and the joint estimate: consistency (NEES against chi-square),
agreement with the pose verdict and vel_opt's uncertainty, bad input."""

import numpy as np
import pytest
from scipy.stats import chi2

from eventgeom import DegenerateError
from eventgeom.simulate import reference_scene
from eventgeom.solvers import abs_pol, refine_pose, vel_lin, vel_opt
from eventgeom.solvers._joint import nees, pose_covariance, refine_pose_velocity, velocity_covariance
from eventgeom.solvers._verdict import pose_verdict

SCENE = dict(n_lines=12, n_samples=6, n_events=12, max_time=0.1)  # noise-free times: the model is exact
N = 80


def _band(k, n, level=0.99):
    """Interval holding the mean of ``n`` chi-square(k) draws with probability ``level``."""
    return chi2.ppf([(1 - level) / 2, (1 + level) / 2], k * n) / n


@pytest.mark.parametrize("px", [0.5, 1.0, 2.0])
def test_nees_is_chi_square(px):
    """Mean NEES over 80 trials per noise level in its 99 % chi-square band (std sqrt(2 k / N): 0.39 for
    6 dof, 0.55 for 12): the pose refined on window 0, vel_opt at the true pose, and the joint
    refinement started from that pose + vel_lin, each with the noise estimated from its residuals."""
    out = {"pose": [], "velocity": [], "joint": []}
    for i in range(N):
        sc = reference_scene(np.random.default_rng([int(10 * px), i]), pixel_noise=px, **SCENE)
        L, o = sc.lines, sc.obs
        w0 = o.window(0)
        p = refine_pose(L, w0, sc.pose, orth_weight=0.0)  # the distances' optimum (abs_pol's polish reaches it)
        out["pose"].append(nees(pose_covariance(L, w0, p), sc.pose, p))
        v = vel_opt(L, o, sc.pose)[0]
        out["velocity"].append(nees(velocity_covariance(L, o, sc.pose, v), vel_true=sc.velocity, vel_est=v))
        pj, vj, info = refine_pose_velocity(L, o, p, vel_lin(L, o, p)[0], return_info=True)
        out["joint"].append(nees(info.detail["covariance"], sc.pose, pj, sc.velocity, vj))
    for name, k in (("pose", 6), ("velocity", 6), ("joint", 12)):
        lo, hi = _band(k, N)
        assert lo < np.mean(out[name]) < hi, (name, np.mean(out[name]), lo, hi)


def test_pose_covariance_is_the_verdicts():
    """The verdict's covariance is sigma^2 (J'J)^-1 with the same Jacobian; only its sigma differs (the
    larger of the residual and plane-fit estimates)."""
    sc = reference_scene(np.random.default_rng(1), pixel_noise=1.0, **SCENE)
    w0 = sc.obs.window(0)
    p = abs_pol(sc.lines, w0, refine=True)[0]
    ver = pose_verdict(sc.lines, w0, p, 1.0)
    C = pose_covariance(sc.lines, w0, p, sigma=ver.sigma)
    assert np.allclose(C, ver.covariance, rtol=1e-9, atol=0)
    C1 = pose_covariance(sc.lines, w0, p)
    assert np.allclose(C1 / C1[0, 0], C / C[0, 0], rtol=1e-9)  # the same matrix up to the noise


def test_velocity_covariance_matches_vel_opt_std():
    sc = reference_scene(np.random.default_rng(2), pixel_noise=1.0, **SCENE)
    v, info = vel_opt(sc.lines, sc.obs, sc.pose, return_info=True)
    C = velocity_covariance(sc.lines, sc.obs, sc.pose, v[0])
    std = np.sqrt(np.diag(C))
    assert np.allclose(std[:3], info.detail["std_omega"], rtol=1e-6)
    assert np.allclose(std[3:], info.detail["std_v"], rtol=1e-6)


def test_covariance_scales_with_given_sigma_and_bad_input():
    sc = reference_scene(np.random.default_rng(3), pixel_noise=1.0, **SCENE)
    L, o = sc.lines, sc.obs
    w0 = o.window(0)
    C1 = pose_covariance(L, w0, sc.pose, sigma=1e-3)
    assert np.allclose(pose_covariance(L, w0, sc.pose, sigma=2e-3), 4 * C1, rtol=1e-12)
    with pytest.raises(ValueError, match="sigma"):
        pose_covariance(L, w0, sc.pose, sigma=-1.0)
    with pytest.raises(TypeError, match="velocity"):
        velocity_covariance(L, o, sc.pose, None)
    with pytest.raises(ValueError, match="shape"):
        nees(np.eye(6), sc.pose, sc.pose, sc.velocity, sc.velocity)
    with pytest.raises(ValueError, match="give"):
        nees(np.eye(6))
    # two lines do not determine a pose
    one = o.window(0).subset([0, 1])
    with pytest.raises(DegenerateError):
        pose_covariance(L, one, sc.pose)


def test_time_sigma_makes_the_joint_covariance_consistent_under_window_jitter():
    """1 ms window-time noise at 1 px: the plain covariance is 3x optimistic in NEES (the time errors
    are not in the residual model); adding their propagation (time_sigma) brings the mean NEES over 80
    trials into its 99 % band (std 0.55). (With the time offsets too: notes/joint.md.)"""
    out = {"plain": [], "time_sigma": []}
    for i in range(N):
        sc = reference_scene(np.random.default_rng([21, i]), pixel_noise=1.0, time_noise=1e-3,
                             **dict(SCENE, n_samples=10))
        L, o = sc.lines, sc.obs
        p = refine_pose(L, o.window(0), sc.pose, orth_weight=0.0)
        v0 = vel_lin(L, o, p)[0]
        for name, kw in (("plain", {}), ("time_sigma", dict(time_sigma=1e-3))):
            pj, vj, info = refine_pose_velocity(L, o, p, v0, return_info=True, **kw)
            out[name].append(nees(info.detail["covariance"], sc.pose, pj, sc.velocity, vj))
    lo, hi = _band(12, N)
    assert np.mean(out["plain"]) > 2 * hi
    assert lo < np.mean(out["time_sigma"]) < hi, {k: np.mean(v) for k, v in out.items()}
