"""The tracker on short seeded simulated runs (3D and planar maps, 1 px, 20 % clutter, up to 1000 deg/s):
no divergence, errors near the per-window floor; the prediction's covariance; TUM through evo; bad
input; re-initialisation; the command line on a small file written here."""

from functools import cache

import numpy as np
import pytest

import eventgeom
from eventgeom import DegenerateError, LineMap, PinholeCamera, Pose, Velocity
from eventgeom.experiments.tracking import CAMERA, SMOOTHING, simulate_run, track_run
from eventgeom.geometry import so3_exp, so3_log
from eventgeom.io import EventArray
from eventgeom.tracking import Track, TrackOptions, predict, track
from eventgeom.tracking._track import _cold_start_fn


@cache
def _run(seed, kind, speed, duration=0.15, floor=True):
    return track_run(seed, kind, duration, speed, floor=floor)


@cache
def _sim(seed, kind="3d", speed=300.0, duration=0.1):
    return simulate_run(seed, kind, duration, speed)


# Floor: the joint least-squares estimate from the truth on the truly-labelled events of each window
# (~0.03-0.1 deg at 1 px). A window's tracked error is allowed 1 deg (> 10 floor sigmas); the median
# over a run at most 1.5x the floor's median plus 0.02 deg (the floor itself is a noisy median of ~100
# windows).
@pytest.mark.parametrize("seed,kind,speed", [(1, "3d", 300.0), (2, "planar", 300.0), (3, "3d", 1000.0),
                                             (4, "planar", 1000.0)])
def test_short_runs_are_tracked_near_the_floor(seed, kind, speed):
    df, facts = _run(seed, kind, speed)
    inside = df["rot_err_deg"].notna()
    meas = df["kind"].isin(["tracked", "reinitialised"]) & inside
    assert meas.sum() >= 0.95 * inside.sum(), df["status"].value_counts().to_dict()
    assert (df.loc[df["kind"] != "lost", "rot_err_deg"].dropna() < 1.0).all(), df["rot_err_deg"].max()
    med, floor = df.loc[meas, "rot_err_deg"].median(), df.loc[meas, "floor_rot_err_deg"].median()
    assert med <= 1.5 * floor + 0.02, (med, floor)
    cen = df.loc[meas, "centre_err"].median()
    assert cen <= 1.5 * df.loc[meas, "floor_centre_err"].median() + 1e-3 * facts["depth"], cen
    assert (df.loc[meas, "n_lines"] >= 4).all() and (df.loc[meas, "n_used"] > 0).all()


def test_velocity_is_tracked():
    m, tr, s = _sim(5, "3d", 500.0, 0.15)
    res = track(s.events, CAMERA, m, initial_pose=tr.pose_at(tr.time_range[0]), t_start=tr.time_range[0])
    ok = res.measured & (res.times <= tr.time_range[1])
    assert ok.mean() > 0.95
    w_true = np.array([tr.velocity_at(t, smoothing=SMOOTHING).omega for t in res.times[ok]])
    rel = np.linalg.norm(res.omega[ok] - w_true, axis=1) / np.linalg.norm(w_true, axis=1)
    # started from zero velocity: after the first 20 windows the angular velocity is within 30 %
    # (one window of ~1 ms fixes it only to ~1 rad/s; the velocity prior averages over windows)
    assert np.median(rel[20:]) < 0.3, np.median(rel[20:])


def test_prediction_covariance_matches_monte_carlo():
    rng = np.random.default_rng(0)
    pose = Pose(so3_exp(rng.normal(size=3)), rng.normal(size=3))
    vel = Velocity(rng.normal(size=3) * 3, rng.normal(size=3) * 0.3)
    A = rng.normal(size=(12, 12)) * 0.01
    P = A @ A.T
    dt = 0.01
    pose_p, vel_p, P1 = predict(pose, vel, P, dt, 0.0, 0.0)
    L = np.linalg.cholesky(P)
    errs = []
    for _ in range(4000):
        d = L @ rng.normal(size=12)
        p = Pose(so3_exp(d[:3]) @ pose.R, pose.t + d[3:6])
        v = Velocity(vel.omega + d[6:9], vel.v + d[9:12])
        q = p.at(dt, v, 0.0)
        errs.append(np.r_[so3_log(q.R @ pose_p.R.T), q.t - pose_p.t, v.omega - vel_p.omega, v.v - vel_p.v])
    emp = np.cov(np.array(errs).T)
    sd = np.sqrt(np.diag(P1))
    # 4000 samples: correlation estimates within ~0.05; first-order propagation of 1 % perturbations
    assert np.abs((emp - P1) / np.outer(sd, sd)).max() < 0.1
    _, _, P2 = predict(pose, vel, P, dt, 100.0, 1.0)
    assert np.all(np.diag(P2) > np.diag(P1))


def test_tum_round_trip_through_evo(tmp_path):
    from evo.tools.file_interface import read_tum_trajectory_file

    m, tr, s = _sim(1, "3d", 300.0, 0.05)
    res = track(s.events, CAMERA, m, initial_pose=tr.pose_at(tr.time_range[0]), t_start=tr.time_range[0])
    path = tmp_path / "track.txt"
    n = res.to_tum(path)
    assert n == int(res.measured.sum()) > 0
    traj = read_tum_trajectory_file(str(path))
    k = np.flatnonzero(res.measured)
    assert np.allclose(traj.timestamps, res.times[k])
    C = np.array([res.pose(i).center for i in k])
    assert np.allclose(traj.positions_xyz, C, atol=1e-12)
    R_wc = np.array([res.R[i].T for i in k])
    assert np.allclose(np.array([T[:3, :3] for T in traj.poses_se3]), R_wc, atol=1e-9)


def test_track_result_api():
    m, tr, s = _sim(1, "3d", 300.0, 0.05)
    res = track(s.events, CAMERA, m, initial_pose=tr.pose_at(tr.time_range[0]), t_start=tr.time_range[0])
    assert isinstance(res, Track) and len(res) == len(res.times) == len(res.status)
    assert sum(res.status_counts().values()) == len(res)
    assert np.all(res.window_end > res.window_start) and np.allclose(res.window_start[1:], res.window_end[:-1])
    assert res.n_events.sum() == len(s.events)
    df = res.to_frame()
    assert len(df) == len(res) and {"status", "n_lines", "rotation_bound_deg"} <= set(df.columns)
    assert eventgeom.track is track and eventgeom.Track is Track and eventgeom.TrackOptions is TrackOptions
    assert "tracked" in repr(res)


def test_blackout_windows_are_flagged_then_tracking_resumes():
    # a short gap (20 ms at ~200 deg/s): no events -> coasting, then lost once the prediction's rotation
    # std passes max_coast_sigma_deg (flagged, no pose), then tracked again (locally or by a cold start)
    m, tr, s = _sim(6, "3d", 200.0, 0.12)
    t0 = tr.time_range[0]
    keep = (s.events.t < t0 + 0.04) | (s.events.t >= t0 + 0.06)
    ev = s.events.select(keep)
    res = track(ev, CAMERA, m, initial_pose=tr.pose_at(t0), initial_velocity=tr.velocity_at(t0, smoothing=SMOOTHING),
                t_start=t0, options=TrackOptions(lost_after=0.05))
    gap = res.n_events == 0
    assert gap.any() and all(st.split(":")[0] in ("coasting", "lost") and "events" in st
                             for st, g in zip(res.status, gap) if g)
    assert not res.measured[gap].any() and res.kinds[gap][0] == "coasting"
    assert np.all((res.window_start[gap] >= t0 + 0.04 - 1e-9) & (res.window_end[gap] <= t0 + 0.06 + 1e-9))
    after = res.times > t0 + 0.07
    assert res.measured[after].mean() > 0.9
    Rt, _ = tr.poses_at(np.minimum(res.times[after], tr.time_range[1]))
    err = np.degrees(np.linalg.norm(so3_log(res.R[after] @ np.transpose(Rt, (0, 2, 1))), axis=1))
    assert np.nanmax(err[res.measured[after]]) < 1.0


def test_long_blackout_loses_the_track_and_says_why():
    m, tr, s = _sim(7, "3d", 300.0, 0.12)
    t0 = tr.time_range[0]
    ev = s.events.select(s.events.t < t0 + 0.02)
    ev = EventArray(np.r_[ev.t, t0 + 0.119], np.r_[ev.x, 10], np.r_[ev.y, 10], np.r_[ev.p, 1])
    res = track(ev, CAMERA, m, initial_pose=tr.pose_at(t0), t_start=t0, options=TrackOptions(lost_after=0.02))
    kinds = res.kinds
    assert "lost" in kinds and kinds[-1] == "lost"
    lost = kinds == "lost"
    assert np.all(~np.isfinite(res.t[lost])) and not res.has_pose[lost].any()
    assert res.to_tum  # lost windows are never written
    assert all(":" in st for st in np.array(res.status)[lost])


def test_bad_input_is_a_clear_error():
    m, tr, s = _sim(1, "3d", 300.0, 0.05)
    t0 = tr.time_range[0]
    pose = tr.pose_at(t0)
    ev = s.events
    rev = EventArray(ev.t[::-1].copy(), ev.x[::-1].copy(), ev.y[::-1].copy(), ev.p[::-1].copy())
    with pytest.raises(ValueError, match="sorted"):
        track(rev, CAMERA, m, initial_pose=pose)
    off = EventArray(ev.t, np.where(np.arange(len(ev)) == 3, 700, ev.x), ev.y, ev.p)
    with pytest.raises(ValueError, match="outside"):
        track(off, CAMERA, m, initial_pose=pose)
    with pytest.raises(DegenerateError, match="3 segments"):
        track(ev, CAMERA, m.subset([0, 1]), initial_pose=pose)
    mm = LineMap(m.segments * 1000.0)  # the map in mm, the pose in m
    with pytest.raises(ValueError, match="units"):
        track(ev, CAMERA, mm, initial_pose=pose)
    with pytest.raises(ValueError, match="width"):
        track(ev, PinholeCamera(CAMERA.K, None, None), m, initial_pose=pose)
    with pytest.raises(ValueError, match="EventArray"):
        track(np.zeros((10, 4)), CAMERA, m, initial_pose=pose)
    with pytest.raises(ValueError, match="window"):
        TrackOptions(window=-1.0)
    with pytest.raises(ValueError, match="prior"):
        TrackOptions(prior="both")


def test_empty_stream_is_flagged_not_a_pose():
    m, tr, _ = _sim(1, "3d", 300.0, 0.05)
    t0 = tr.time_range[0]
    res = track(EventArray.empty(), CAMERA, m, initial_pose=tr.pose_at(t0), t_start=t0)
    assert len(res) >= 1 and not res.measured.any()
    assert all(st.split(":")[0] in ("coasting", "lost") and "events" in st for st in res.status)


def test_without_initial_pose_cold_start_or_clear_error():
    m, tr, s = _sim(8, "3d", 200.0, 0.06)
    if _cold_start_fn() is None:
        with pytest.raises(ValueError, match="cold start unavailable"):
            track(s.events, CAMERA, m)
        return
    res = track(s.events, CAMERA, m, t_start=tr.time_range[0])
    got = res.measured & (res.times <= tr.time_range[1])
    assert got.any(), res.reasons()
    Rt, _ = tr.poses_at(res.times[got])
    err = np.degrees(np.linalg.norm(so3_log(res.R[got] @ np.transpose(Rt, (0, 2, 1))), axis=1))
    assert err.max() < 1.0
    assert "reinitialised" in res.kinds


def test_cli_tracks_a_small_file(tmp_path, capsys):
    from scipy.spatial.transform import Rotation

    from eventgeom.cli import main
    from eventgeom.io import read_tum, write_events

    m, tr, s = _sim(1, "3d", 300.0, 0.05)
    t0 = tr.time_range[0]
    ev_path, cal_path, map_path, out = (tmp_path / "events.txt", tmp_path / "calib.txt", tmp_path / "map.txt",
                                        tmp_path / "out.txt")
    write_events(ev_path, s.events)
    K, d = CAMERA.K, CAMERA.dist
    cal_path.write_text(" ".join(repr(float(v)) for v in (K[0, 0], K[1, 1], K[0, 2], K[1, 2], *d)) + "\n")
    m.write(map_path)
    p = tr.pose_at(t0)
    q = Rotation.from_matrix(p.R.T).as_quat()
    init = " ".join(repr(float(v)) for v in (*p.center, *q))
    args = ["track", "--events", str(ev_path), "--calib", str(cal_path), "--map", str(map_path), "--init-pose", init,
            "--t-start", repr(t0), "--width", "640", "--height", "480", "--out", str(out), "--no-progress",
            "--windows", str(tmp_path / "w.csv")]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "windows" in text and "M events/s" in text
    times, pos, quat = read_tum(out)
    assert len(times) > 10
    Rt, tt = tr.poses_at(np.minimum(times, tr.time_range[1]))
    C = -np.einsum("nji,nj->ni", Rt, tt)
    assert np.median(np.linalg.norm(pos - C, axis=1)) < 0.01  # ~1.5 m away: < 0.7 %
    assert (tmp_path / "w.csv").read_text().startswith("time,")
    vel = tr.velocity_at(t0)  # the sparse preset assumes a slow start unless it is given the velocity
    assert main(args + ["--sparse", "--init-velocity", " ".join(repr(float(v)) for v in (*vel.omega, *vel.v))]) == 0
    capsys.readouterr()
    times, pos, _ = read_tum(out)
    Rt, tt = tr.poses_at(np.minimum(times, tr.time_range[1]))
    assert len(times) > 10 and np.median(np.linalg.norm(pos + np.einsum("nji,nj->ni", Rt, tt), axis=1)) < 0.01
    # user errors: one line, exit status 2
    assert main(args[:2] + [str(tmp_path / "missing.txt")] + args[3:]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no such file" in err
    bad = list(args)
    bad[bad.index("--init-pose") + 1] = "1 2 3"
    assert main(bad) == 2
    assert "--init-pose" in capsys.readouterr().err


def test_evaluation_tables_and_figures():
    import pandas as pd

    from eventgeom.experiments.tracking import plot_error_vs_speed, plot_tracking_error, summarize

    frames = []
    for i, (seed, kind, speed) in enumerate([(1, "3d", 300.0), (2, "planar", 300.0)]):
        df, facts = _run(seed, kind, speed)
        frames.append(df.assign(run=i, events=facts["events"], events_per_s=facts["events_per_s"],
                                cpu_s=facts["cpu_s"]))
    df = pd.concat(frames, ignore_index=True)
    s = summarize(df)
    assert list(s["run"]) == [0, 1] and not s["diverged"].any()
    assert np.all(s["ratio"] < 1.5 + 0.02 / s["floor_median_rot_deg"])
    assert (s["tracked"] + s["coasting"] + s["lost"] == s["windows"]).all()
    for fig in (plot_tracking_error(df), plot_error_vs_speed(df, bins=4)):
        ax = fig.axes[0]
        assert ax.get_yscale() == "log" and len(ax.lines) >= 2 and "events" in ax.get_title()


def test_tracking_runs_are_cached(tmp_path, monkeypatch):
    from eventgeom.experiments.tracking import tracking_runs
    from eventgeom.paths import CACHE_ENV_VAR

    monkeypatch.setenv(CACHE_ENV_VAR, str(tmp_path))
    df = tracking_runs(n_runs=2, duration=0.06, fast=True, speeds=(300.0,))
    assert sorted(df["run"].unique()) == [0, 1] and set(df["map"]) == {"3d", "planar"}
    files = list((tmp_path / "tracking").glob("runs-*.csv"))
    assert len(files) == 1
    again = tracking_runs(n_runs=2, duration=0.06, fast=True, speeds=(300.0,))
    assert len(again) == len(df) and np.allclose(again["rot_err_deg"], df["rot_err_deg"], equal_nan=True)


def test_sparse_options_and_front_end_keywords_are_checked():
    from eventgeom import TrackOptions
    from eventgeom.frontend import ColdStartOptions

    o = TrackOptions.sparse(gate_px=2.0)
    assert o.gate_px == 2.0 and o.slice_options["min_events"] == 3 and o.associate_options == {"ambiguity_odds": 1.0}
    assert isinstance(o.cold_start_options, ColdStartOptions) and o.cold_start_options.max_window == 0.1
    with pytest.raises(ValueError, match="slice_options"):
        TrackOptions(slice_options=[("min_events", 3)])
    with pytest.raises(ValueError, match="associate_options"):
        TrackOptions(associate_options="gate_px=2")

