"""Accuracy on the reference's own protocol (1 px, 1 ms, 20 lines, 15 events, 20 windows, 0.1 s).

Medians over 200 seeded trials. The reference's measured medians (its metrics, 200 trials):
linear pose 0.45 deg / 2.2 %, linear velocity 5.3 % / 1.07 %, optimised velocity 2.2 % / 0.49 %.
The least-squares floor (every event's point-to-line distance, started at the truth) is computed
on the same trials, so "within x % of the floor" does not depend on sampling luck.
"""

import numpy as np
import pytest

from eventgeom.metrics import rotation_error_deg, translation_error_pct, velocity_error_pct
from eventgeom.simulate import reference_scene
from eventgeom.solvers import abs_lin, refine_pose, vel_opt

from .conftest import REF_PROTOCOL

N_TRIALS = 200


@pytest.fixture(scope="module")
def trials():
    rows = []
    for i in range(N_TRIALS):
        sc = reference_scene(np.random.default_rng([77, i]), **REF_PROTOCOL)
        w0 = sc.obs.window(0)
        p = abs_lin(sc.lines, w0)[0]
        floor = refine_pose(sc.lines, w0, sc.pose, orth_weight=0.0)
        o = vel_opt(sc.lines, sc.obs, sc.pose)[0]
        of = vel_opt(sc.lines, sc.obs, sc.pose, init=sc.velocity)[0]
        rows.append([rotation_error_deg(sc.pose.R, p.R), translation_error_pct(sc.pose.t, p.t),
                     rotation_error_deg(sc.pose.R, floor.R), translation_error_pct(sc.pose.t, floor.t),
                     velocity_error_pct(sc.velocity.omega, o.omega), velocity_error_pct(sc.velocity.v, o.v),
                     velocity_error_pct(sc.velocity.omega, of.omega), velocity_error_pct(sc.velocity.v, of.v)])
    return np.median(np.array(rows), axis=0)


@pytest.mark.slow
def test_refined_abs_lin_beats_reference_and_poselib_and_reaches_the_floor(trials):
    rot, tr, rot_floor, tr_floor = trials[:4]
    assert rot < 0.45 and tr < 2.2  # the reference's linear pose
    assert rot < 0.061 and tr < 0.31  # PoseLib's estimate_absolute_pose_pnpl with bundle refinement
    assert rot <= 1.10 * rot_floor and tr <= 1.10 * tr_floor  # within 10 % of the floor, same trials


@pytest.mark.slow
def test_vel_opt_beats_reference_and_reaches_the_floor(trials):
    w, v, w_floor, v_floor = trials[4:]
    assert w < 2.2 and v < 0.49
    assert w <= 1.05 * w_floor and v <= 1.05 * v_floor
