"""Velocity solvers on planar line maps (a wall), head-on to oblique, in random world frames: exact
noise-free where observable; at 1 px every large error comes with a large reported uncertainty."""

import numpy as np
import pytest

from eventgeom.metrics import velocity_error_pct
from eventgeom.simulate import planar_scene
from eventgeom.solvers import vel_lin, vel_opt

ANGLES = (0.0, 30.0, 60.0, 80.0)

#: SolveInfo.detail["rel_std"] at or above this flags the velocity as not determined by the data.
FLAG = 0.05


def _scenes(rng, n, **kw):
    out = []
    while len(out) < n:
        try:
            out.append(planar_scene(rng, **kw))
        except ValueError:  # too few segments inside the image for this draw
            continue
    return out


@pytest.mark.parametrize("angle", ANGLES)
@pytest.mark.parametrize("n_lines", [3, 4, 12])
def test_noise_free_planar_velocity(angle, n_lines):
    """vel_opt is exact (measured <= 3e-9 %, checked at 1e-6 %) even with 3 lines of a plane seen head-on;
    vel_lin keeps its first-order bias O(|omega| tau) (measured <= 3.6 %, checked at 6 %), and its
    uncertainty is tiny (noise-free residuals)."""
    rng = np.random.default_rng(70 + int(angle) + n_lines)
    for sc in _scenes(rng, 6, n_lines=n_lines, pixel_noise=0.0, view_angle_deg=angle):
        (s,), info = vel_opt(sc.lines, sc.obs, sc.pose, return_info=True)
        assert velocity_error_pct(sc.velocity.omega, s.omega) < 1e-6
        assert velocity_error_pct(sc.velocity.v, s.v) < 1e-6
        assert info.detail["rel_std"] < 1e-6
        (s,) = vel_lin(sc.lines, sc.obs, sc.pose)
        assert velocity_error_pct(sc.velocity.omega, s.omega) < 6
        assert velocity_error_pct(sc.velocity.v, s.v) < 6


@pytest.mark.parametrize("solver", [vel_opt, vel_lin])
def test_one_pixel_planar_velocity_is_right_or_flagged(solver):
    """1 px, 1 ms on planar scenes from head-on to oblique, 3 to 20 lines: every velocity more than 20 %
    wrong reports rel_std >= FLAG (measured: the smallest rel_std of a > 10 % error is 0.055 over 640
    scenes), and the flag is not always raised: oblique views of 20 lines give rel_std < 0.2 in most
    scenes. For vel_opt the reported 1-sigma is honest: error / sigma has median ~0.9 (checked < 1.5)."""
    rng = np.random.default_rng(80)
    z = []
    for angle in ANGLES:
        for n_lines in (3, 4, 12, 20):
            rels = []
            for sc in _scenes(rng, 5, n_lines=n_lines, pixel_noise=1.0, time_noise=1e-3, view_angle_deg=angle):
                (s,), info = solver(sc.lines, sc.obs, sc.pose, return_info=True)
                err = max(velocity_error_pct(sc.velocity.omega, s.omega), velocity_error_pct(sc.velocity.v, s.v))
                rel = info.detail["rel_std"]
                rels.append(rel)
                assert err <= 20 or rel >= FLAG, (angle, n_lines, err, rel)
                z.append(max(np.linalg.norm(s.omega - sc.velocity.omega) / np.linalg.norm(info.detail["std_omega"]),
                             np.linalg.norm(s.v - sc.velocity.v) / np.linalg.norm(info.detail["std_v"])))
            if n_lines == 3:
                assert np.median(rels) > 0.3, (angle, rels)  # three lines never determine it at 1 px
            if n_lines == 20 and angle >= 60:
                assert np.median(rels) < 0.2, (angle, rels)
    if solver is vel_opt:
        assert np.median(z) < 1.5


def test_head_on_is_the_hard_case():
    """Seen head-on, a plane nearly confuses a rotation about an in-plane axis with a translation along
    the plane: at 1 px and 12 lines vel_opt's omega error is larger head-on than at 60 degrees (measured
    medians 15.6 % vs 3.9 %), and so is its reported rel_std (0.37 vs 0.10)."""
    rng = np.random.default_rng(81)
    med = {}
    for angle in (0.0, 60.0):
        errs, rels = [], []
        for sc in _scenes(rng, 12, n_lines=12, pixel_noise=1.0, time_noise=1e-3, view_angle_deg=angle):
            (s,), info = vel_opt(sc.lines, sc.obs, sc.pose, return_info=True)
            errs.append(velocity_error_pct(sc.velocity.omega, s.omega))
            rels.append(info.detail["rel_std"])
        med[angle] = (np.median(errs), np.median(rels))
    assert med[0.0][0] > med[60.0][0] and med[0.0][1] > med[60.0][1], med


@pytest.mark.parametrize("solver", [vel_opt, vel_lin])
def test_reliable_verdict(solver):
    """SolveInfo.reliable (rel_std < REL_STD_MAX = 0.1): on planar scenes at 1 px no vel_opt result flagged
    reliable is more than 10 % wrong (measured 0 of 123), vel_lin none more than 20 % (0 of 21); on the
    reference protocol's scene (20 lines, 20 windows, 1 px, 1 ms) vel_opt is reliable in >= 85 % of the
    scenes (measured 97 %) and every unreliable result says why."""
    from eventgeom.simulate import reference_scene
    from eventgeom.solvers._vel_lin import REL_STD_MAX

    rng = np.random.default_rng(82)
    bound = 10 if solver is vel_opt else 20
    for angle in ANGLES:
        for n_lines in (4, 12, 20):
            for sc in _scenes(rng, 4, n_lines=n_lines, pixel_noise=1.0, time_noise=1e-3, view_angle_deg=angle):
                (s,), info = solver(sc.lines, sc.obs, sc.pose, return_info=True)
                err = max(velocity_error_pct(sc.velocity.omega, s.omega), velocity_error_pct(sc.velocity.v, s.v))
                assert info.reliable == (info.detail["rel_std"] < REL_STD_MAX)
                assert not info.reliable or err <= bound, (angle, n_lines, err, info.detail["rel_std"])
                assert info.reliable or "uncertainty" in info.reasons[0]
    if solver is vel_opt:
        ok = [vel_opt(sc.lines, sc.obs, sc.pose, return_info=True)[1].reliable
              for sc in (reference_scene(rng, n_lines=20, n_samples=20, n_events=15, max_time=0.1, pixel_noise=1.0,
                                         time_noise=1e-3) for _ in range(20))]
        assert np.mean(ok) >= 0.85
