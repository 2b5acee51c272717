"""Planar line maps: every pose solver exact noise-free, never the mirror under noise, at the floor.

Scenes from :func:`eventgeom.simulate.planar_scene`: lines on one plane seen head-on to oblique, the
plane placed in a random world frame (a rotation and an origin metres away, as a motion-capture frame).
"""

from __future__ import annotations

import numpy as np
import pytest

from eventgeom import DegenerateError, Lines3D
from eventgeom.metrics import geodesic_error_deg, rotation_error_deg
from eventgeom.simulate import planar_scene
from eventgeom.solvers import abs_lin, abs_pol, abs_pol_minimal, refine_pose
from eventgeom.solvers._planar import fit_plane, mirrored


def _scene(seed, **kw):
    rng = np.random.default_rng(seed)
    kw.setdefault("view_angle_deg", float(rng.uniform(0.0, 75.0)))
    kw.setdefault("n_lines", int(rng.integers(4, 16)))
    return planar_scene(rng, **kw)


def test_planar_scene_is_planar_in_a_world_frame_of_its_own():
    for seed in range(20):
        sc = _scene(seed, pixel_noise=0.0, world_offset=7.0)
        P = sc.segments.reshape(-1, 3)
        pl = fit_plane(sc.lines, np.arange(len(sc.lines)))
        # the planarity is the square root of a 3x3 scatter's smallest eigenvalue: resolved to ~sqrt(eps)
        assert np.max(np.abs(P @ pl.normal - pl.offset)) < 1e-9 and pl.planarity < 1e-7
        assert abs(np.linalg.norm(pl.center) - 7.0) < 3.0  # the plane is far from the world origin
        sc = _scene(seed, pixel_noise=0.0, off_plane=0.002)
        pl = fit_plane(sc.lines, np.arange(len(sc.lines)))
        assert 1e-5 < pl.planarity < 0.02


def test_noise_free_every_pose_solver_exact_on_500_planar_scenes():
    worst = {"abs_lin": 0.0, "abs_pol": 0.0, "abs_pol_minimal": 0.0}
    for seed in range(500):
        sc = _scene(seed, pixel_noise=0.0, n_samples=1)
        w0 = sc.obs.window(0)
        for name, p in (("abs_lin", abs_lin(sc.lines, w0, refine=False)[0]), ("abs_pol", abs_pol(sc.lines, w0)[0])):
            worst[name] = max(worst[name], geodesic_error_deg(sc.pose.R, p.R))
        # three coplanar lines: several exact poses (mirror pairs); the truth is among them
        sub = w0.subset(w0.lines_used[:3])
        errs = [geodesic_error_deg(sc.pose.R, p.R) for p in abs_pol_minimal(sc.lines, sub)]
        worst["abs_pol_minimal"] = max(worst["abs_pol_minimal"], min(errs))
    assert max(worst.values()) < 1e-6, worst


@pytest.mark.parametrize("off_plane", [0.0, 0.0005])
def test_one_pixel_never_the_mirror_and_at_the_floor(off_plane):
    """1 px, exactly and nearly planar (0.5 mm off-plane scatter): no result > 10 deg; refined poses at the
    least-squares floor (LM started from the truth)."""
    errs = {"abs_lin": [], "abs_pol": []}
    floor = []
    for seed in range(150):
        sc = _scene(1000 + seed, pixel_noise=1.0, n_samples=1, off_plane=off_plane,
                    n_lines=int(np.random.default_rng(seed).integers(6, 16)))
        w0 = sc.obs.window(0)
        errs["abs_lin"].append(rotation_error_deg(sc.pose.R, abs_lin(sc.lines, w0)[0].R))
        errs["abs_pol"].append(rotation_error_deg(sc.pose.R, abs_pol(sc.lines, w0, refine=True)[0].R))
        floor.append(rotation_error_deg(sc.pose.R, refine_pose(sc.lines, w0, sc.pose).R))
    f = np.median(floor)
    for name, e in errs.items():
        e = np.asarray(e)
        assert e.max() < 10, (name, e.max())
        # same trials: the median within 5 % of the floor's (the estimates converge to the same minimum)
        assert np.median(e) <= 1.05 * f, (name, np.median(e), f)


def test_few_planar_lines_are_solved_or_flagged():
    """4-5 coplanar lines at 1 px: abs_pol (global) is never > 10 deg off; abs_lin's linear estimate is
    poorly conditioned there and says so (never a silent wrong pose)."""
    bad_pol = 0
    for seed in range(80):
        sc = _scene(3000 + seed, pixel_noise=1.0, n_samples=1, n_lines=4 + seed % 2)
        w0 = sc.obs.window(0)
        p, info = abs_lin(sc.lines, w0, return_info=True)
        assert not info.reliable and any("coplanar lines" in r for r in info.reasons)
        q, info = abs_pol(sc.lines, w0, refine=True, return_info=True)
        e = rotation_error_deg(sc.pose.R, q[0].R)
        bad_pol += e > 10 and info.reliable
    assert bad_pol == 0


def test_abs_pol_carries_the_mirror_and_ranks_by_cheirality():
    """R and R Rot_N(180 deg) have the same orthogonality residuals on a planar map: both are candidates,
    the mirror (camera behind the plane, every event behind it) ranks after the truth."""
    from eventgeom.solvers._common import front_fractions

    for seed in range(30):
        sc = _scene(seed, pixel_noise=0.5, n_samples=1, n_lines=8)
        w0 = sc.obs.window(0)
        poses = abs_pol(sc.lines, w0)
        Rs = np.stack([p.R for p in poses])
        N = fit_plane(sc.lines, w0.lines_used).normal
        M = mirrored(poses[0].R[None], N)[0]
        # the mirror of the best is a candidate (polished on its own: equal up to the noise), behind the camera
        k = int(np.argmin(np.linalg.norm(Rs - M, axis=(1, 2))))
        assert k > 0 and np.linalg.norm(Rs[k] - M) < 0.05
        fr = front_fractions(sc.lines, w0, Rs, np.stack([p.t for p in poses]))
        assert fr[0] == 1.0 and fr[k] < 0.5 and rotation_error_deg(sc.pose.R, poses[0].R) < 5


def test_planar_results_do_not_depend_on_the_world_frame():
    """The same scene expressed in another world frame (rotation, origin 100 units away, unit x 10)."""
    rng = np.random.default_rng(7)
    for seed in range(10):
        sc = _scene(seed, pixel_noise=1.0, n_samples=1, n_lines=10)
        w0 = sc.obs.window(0)
        q = rng.normal(size=4)
        from scipy.spatial.transform import Rotation

        Q = Rotation.from_quat(q / np.linalg.norm(q)).as_matrix()
        o = rng.normal(size=3) * 100 / np.sqrt(3)
        k = 10.0
        seg = k * (sc.segments @ Q.T + o)
        lines2 = Lines3D.from_endpoints(seg[:, 0], seg[:, 1])
        for f in (abs_lin, lambda L, o: abs_pol(L, o, refine=True)):
            p1, p2 = f(sc.lines, w0)[0], f(lines2, w0)[0]
            # X_c = R X + t = R Q' (X2 / k - o) + t
            assert geodesic_error_deg(p1.R @ Q.T, p2.R) < 1e-6


def test_planar_minimum_and_degenerate_planar_maps():
    sc = _scene(11, pixel_noise=0.0, n_samples=1, n_lines=6)
    w0 = sc.obs.window(0)
    with pytest.raises(DegenerateError, match="at least 4 distinct lines"):
        abs_lin(sc.lines, w0.subset(w0.lines_used[:3]))
    p = abs_lin(sc.lines, w0.subset(w0.lines_used[:4]), refine=False)[0]
    assert geodesic_error_deg(sc.pose.R, p.R) < 1e-6
    # four lines through one point of the plane: the line homography is not determined
    rng = np.random.default_rng(0)
    ang = rng.uniform(0, np.pi, 4)
    P = np.stack([np.cos(ang), np.sin(ang), np.zeros(4)], 1) * 0.5
    seg = np.stack([-P, P], 1) + np.array([0.0, 0.0, 0.0])
    from eventgeom.geometry import Pose, Velocity
    from eventgeom.simulate import scene_from_segments

    pose = Pose(np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, 2.0]))
    sc = scene_from_segments(rng, seg, pose, Velocity.zero(), np.zeros(1), n_events=10)
    with pytest.raises(DegenerateError):
        abs_lin(sc.lines, sc.obs)
