"""Cold start from raw events (``eventgeom.frontend.cold_start``): the closed-form line-triple pose,
right poses on seeded 3D and planar windows, wrong poses never reported (other map, clutter only),
and bad input."""

import numpy as np
import pytest

from eventgeom import DegenerateError, PinholeCamera, Pose
from eventgeom.experiments.coldstart import COLDSTART_CAMERA, coldstart_window, pose_errors
from eventgeom.frontend import ColdStartOptions, ColdStartResult, cold_start
from eventgeom.frontend._coldstart import _frame_to, _harmonics
from eventgeom.io import EventArray
from eventgeom.linemap import LineMap
from eventgeom.simulate import random_line_map


def _random_pose(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    return R


def test_closed_form_triple_pose_recovers_the_truth():
    """Noise-free: the true pose is among the roots of every generic triple (rotation and translation)."""
    from eventgeom.frontend import _coldstart_kernels as K
    rng = np.random.default_rng(3)
    harm_inv, grid = _harmonics(36)
    Kc = COLDSTART_CAMERA.K
    Kp = np.array([Kc[0, 0], Kc[0, 1], Kc[0, 2], Kc[1, 1], Kc[1, 2]])
    found, n = 0, 200
    for _ in range(n):
        R = _random_pose(rng)
        t = np.array([0.0, 0.0, 3.0]) + rng.normal(scale=0.2, size=3)
        # three segments in front of the camera (camera frame), mapped to the world
        Xc = rng.uniform([-1, -1, 2.5], [1, 1, 4.0], (3, 2, 3))
        Xw = np.einsum("ij,nkj->nki", R.T, Xc - t)
        P, Q = np.ascontiguousarray(Xw[:, 0]), np.ascontiguousarray(Xw[:, 1])
        Dn = (Q - P) / np.linalg.norm(Q - P, axis=1, keepdims=True)
        nrm = np.cross(Xc[:, 0], Xc[:, 1])
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        px = Xc @ Kc.T
        ends = np.ascontiguousarray(px[..., :2] / px[..., 2:])
        Wl = np.stack([_frame_to(d, 0) for d in Dn])
        anchors = np.arange(3)
        out_R, out_t = np.empty((16, 3, 3)), np.empty((16, 3))
        out_m, out_s, out_tri = np.empty(16, np.int64), np.empty(16), np.empty(16, np.int64)
        _, kept, tried = K.search_triples(np.array([[0, 1, 2]]), 0, Wl, Dn, P, Q, _frame_to(nrm[0], 2), nrm,
                                          np.linalg.inv(nrm), anchors, ends, np.ones(3), Kp, 1e-3, 1.0, 1.0,
                                          np.cos(np.radians(1.0)), grid, harm_inv, 0, 100, 16, out_R, out_t, out_m,
                                          out_s, out_tri)
        assert tried <= 8  # a degree-4 trigonometric polynomial: at most 8 real roots
        err = [np.linalg.norm(out_R[k] - R) + np.linalg.norm(out_t[k] - t) for k in range(kept)]
        found += bool(err) and min(err) < 1e-6
    # a root pair closer than the 10 deg grid with no extremum detected can be missed: measured 397 of 400
    assert found >= 0.97 * n, found


@pytest.mark.parametrize("kind,n_lines,seeds", [("3d", 10, range(6)), ("3d", 20, range(3)),
                                                  ("planar", 10, range(6)), ("planar", 20, range(3))])
def test_right_pose_on_simulated_windows(kind, n_lines, seeds):
    """1 px noise, 20 % clutter, 200 deg/s: found within 1 deg and 2 % of the distance."""
    ok = 0
    for seed in seeds:
        w = coldstart_window(seed, n_lines, kind)
        r = cold_start(w.events, w.camera, w.line_map, rng=np.random.default_rng(seed))
        assert isinstance(r, ColdStartResult)
        truth = w.trajectory.pose_at(r.t0)
        assert w.events.t[0] <= r.t0 <= w.events.t[-1]
        if r.found:
            rot, _, rel = pose_errors(r.pose, truth, w.line_map)
            # never wrong: a found pose is right (measured errors: median ~0.1 deg, ~0.2 %)
            assert rot <= 1.0 and rel <= 0.02, (seed, rot, rel)
            assert r.reason == "" and r.lines_matched >= 5 and r.detected_explained >= 0.95
            ok += 1
        else:
            assert r.pose is None and r.reason
    # measured on these seeds: all found; one miss allowed per case
    assert ok >= len(seeds) - 1, ok


@pytest.mark.parametrize("kind", ["3d", "planar"])
def test_wrong_map_and_clutter_only_are_not_found(kind):
    for seed in range(4):
        w = coldstart_window(100 + seed, 12, kind)
        other = random_line_map(np.random.default_rng(500 + seed), 12, kind)
        r = cold_start(w.events, w.camera, other)
        assert not r.found and r.pose is None and "verification" in r.reason, r.reason
        clutter = w.events.select(np.flatnonzero(w.line_index < 0))
        r = cold_start(clutter, w.camera, w.line_map)
        assert not r.found and r.pose is None and r.reason


def test_bad_input():
    w = coldstart_window(7, 10, "3d")
    ev, cam, m = w.events, w.camera, w.line_map
    with pytest.raises(DegenerateError, match="line_map"):
        cold_start(ev, cam, m.subset([0, 1]))
    with pytest.raises(ValueError, match="line_map"):
        cold_start(ev, cam, m.segments)
    unsorted = EventArray(ev.t[::-1].copy(), ev.x[::-1].copy(), ev.y[::-1].copy(), ev.p[::-1].copy())
    with pytest.raises(ValueError, match="sorted"):
        cold_start(unsorted, cam, m)
    small = PinholeCamera.from_params(500.0, 500.0, 159.5, 119.5, 320, 240)
    with pytest.raises(ValueError, match="sensor"):
        cold_start(ev, small, m)
    with pytest.raises(ValueError, match="width"):
        cold_start(ev, PinholeCamera.from_params(500.0, 500.0, 319.5, 239.5), m)
    with pytest.raises(ValueError, match="options"):
        cold_start(ev, cam, m, options={"time_budget": 1.0})
    with pytest.raises(ValueError, match="rng"):
        cold_start(ev, cam, m, rng=0)
    with pytest.raises(ValueError, match="time_budget"):
        ColdStartOptions(time_budget=0.0)
    with pytest.raises(ValueError, match="min_coverage"):
        ColdStartOptions(min_coverage=1.5)
    empty = ev.select(np.zeros(0, np.int64))
    r = cold_start(empty, cam, m)
    assert not r.found and "no events" in r.reason
    gap = EventArray(np.r_[ev.t[:100], ev.t[-100:] + 1.0], np.r_[ev.x[:100], ev.x[-100:]],
                     np.r_[ev.y[:100], ev.y[-100:]], np.r_[ev.p[:100], ev.p[-100:]])
    r = cold_start(gap, cam, m)
    assert not r.found and "middle" in r.reason
    few = ev.select(np.arange(20))
    r = cold_start(few, cam, m)
    assert not r.found and "events" in r.reason
    # a map in millimetres: a monocular camera sees the same image of a 1000x larger scene 1000x further
    # away, so the pose is found in the map's unit (mm), never mixed up with metres
    r = cold_start(ev, cam, LineMap(m.segments * 1000.0))
    truth = w.trajectory.pose_at(r.t0)
    assert r.found
    rot, _, rel = pose_errors(Pose(r.pose.R, r.pose.t / 1000.0), truth, m)
    assert rot <= 1.0 and rel <= 0.02, (rot, rel)


def test_prior_pose_near_the_truth_is_refined_and_a_wrong_one_is_not_trusted():
    from eventgeom.geometry import so3_exp
    w = coldstart_window(21, 30, "3d")
    truth = w.trajectory.pose_at(0.5 * (w.events.t[0] + w.events.t[-1]))
    rng = np.random.default_rng(0)
    Q = so3_exp(np.radians(2.0) * rng.normal(size=3) / np.sqrt(3))
    near = Pose(Q @ truth.R, Q @ truth.t + 0.02 * rng.normal(size=3))
    r = cold_start(w.events, w.camera, w.line_map, prior_pose=near, options=ColdStartOptions(time_budget=1e-3))
    assert r.found and r.triples == 0  # from the prior alone, no search
    rot, _, rel = pose_errors(r.pose, w.trajectory.pose_at(r.t0), w.line_map)
    assert rot <= 1.0 and rel <= 0.02, (rot, rel)
    far = Pose(so3_exp(np.array([0.0, np.pi / 2, 0.0])) @ truth.R, truth.t)
    r = cold_start(w.events, w.camera, w.line_map, prior_pose=far, options=ColdStartOptions(time_budget=1e-3))
    assert not r.found or pose_errors(r.pose, w.trajectory.pose_at(r.t0), w.line_map)[0] <= 1.0
    with pytest.raises(ValueError, match="prior_pose"):
        cold_start(w.events, w.camera, w.line_map, prior_pose=np.eye(4))


def test_study_functions_and_figure():
    import pandas as pd

    from eventgeom.experiments.coldstart import coldstart_trials, plot_coldstart
    df = coldstart_trials(1, (10,), ("3d",), fast=True)
    assert len(df) == 1 and bool(df.right.iloc[0]) and not bool(df.wrong.iloc[0])
    fake = pd.DataFrame(dict(kind=["3d", "3d", "planar"], n_lines=[10, 20, 10], right=[True, False, True],
                             found=[True, False, True], wrong=[False, False, False], time_ms=[50.0, 200.0, 60.0]))
    fig = plot_coldstart(fake)
    assert len(fig.axes) == 2
    with pytest.raises(ValueError, match="time_ms"):
        plot_coldstart(fake.drop(columns="time_ms"))
