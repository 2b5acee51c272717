"""Per-window pose on the real events of ``ecd_shapes_rotation`` (skipped without the data).

Bounds come from the measured medians (``notes/realdata-pose.md``: refined 0.60 deg / 0.80 cm with 20 ms
windows and association at the ground truth, 0.73 deg / 0.92 cm with the front-end's association) with
a margin for the few windows tested here; the pose held still and the mirror give errors far above them.
"""

from __future__ import annotations

import numpy as np
import pytest

from eventgeom import Pose
from eventgeom.paths import DataNotFoundError, dataset_dir

try:
    DATA = dataset_dir("ecd_shapes_rotation")
except DataNotFoundError as exc:  # pragma: no cover - depends on the machine
    pytest.skip(f"real recording absent: {exc}", allow_module_level=True)

from eventgeom.io import load_ecd
from eventgeom.realdata import pipeline
from eventgeom.realdata.wallmap import load_map

START, END = 0.1, 0.3  # 10 windows of 20 ms


@pytest.fixture(scope="module")
def rec():
    return load_ecd(DATA)


@pytest.fixture(scope="module")
def wmap():
    return load_map()


@pytest.fixture(scope="module")
def truth_run(rec, wmap):
    return pipeline.run_sequence(rec, wmap, 0.02, association="truth", methods=("refined", "abs_lin"),
                                 start=START, end=END)


@pytest.fixture(scope="module")
def frontend_run(rec, wmap):
    return pipeline.run_sequence(rec, wmap, 0.02, association="frontend", methods=("refined",),
                                 start=START, end=END)


def test_pose_errors_of_known_poses():
    rng = np.random.default_rng(0)
    from scipy.spatial.transform import Rotation

    R = Rotation.random(20, random_state=1).as_matrix()
    t = rng.normal(size=(20, 3))
    ang = rng.uniform(0.1, 5.0, 20)
    axis = rng.normal(size=(20, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    dR = Rotation.from_rotvec(np.radians(ang)[:, None] * axis).as_matrix()
    R2 = dR @ R
    c = -np.einsum("nji,nj->ni", R, t)
    shift = rng.normal(size=(20, 3)) * 0.01
    t2 = -np.einsum("nij,nj->ni", R2, c + shift)
    rot, cen = pipeline.pose_errors(R2, t2, R, t)
    np.testing.assert_allclose(rot, ang, atol=1e-6)
    np.testing.assert_allclose(cen, 100 * np.linalg.norm(shift, axis=1), atol=1e-8)


def test_window_starts_stay_inside_events_and_ground_truth(rec):
    lo, hi = rec.trajectory.time_range
    s = pipeline.window_starts(rec.events, (lo, hi), 0.02)
    assert s.size == 23 and s[0] >= lo and s[-1] + 0.02 <= rec.events.t[-1] + 1e-12
    with pytest.raises(ValueError, match="width"):
        pipeline.window_starts(rec.events, (lo, hi), 0.0)


def test_behind_plane_flags_the_mirror(rec, wmap):
    recc = rec.with_camera_offset(wmap.camera_offset)
    P = recc.trajectory.pose_at(0.2)
    assert not pipeline.behind_plane(P, wmap.plane_n, wmap.plane_d)
    c = -P.R.T @ P.t
    n = np.asarray(wmap.plane_n)
    c_m = c - 2 * (n @ c - wmap.plane_d) * n  # reflected through the wall
    assert pipeline.behind_plane(Pose(P.R, -P.R @ c_m), wmap.plane_n, wmap.plane_d)


def test_real_windows_at_truth_association(truth_run, rec, wmap):
    r = truth_run
    assert r.t0.size == 10
    m = r.method_index("refined")
    assert r.ok[m].sum() >= 9 and not r.mirror.any()
    # measured on these 10 windows: median 0.52 deg / 0.70 cm, lines 25-30, events 200-260
    assert np.median(r.rot_deg[m, r.ok[m]]) < 0.9
    assert np.median(r.centre_cm[m, r.ok[m]]) < 1.3
    assert np.median(r.lines[m]) >= 18 and np.median(r.events[m]) >= 150
    ref = pipeline.ground_truth_reference(rec.with_camera_offset(wmap.camera_offset), r.t0)
    assert np.all(ref["vs_smooth_deg"] < 1.5) and np.all(np.isfinite(ref["still_deg"]))
    assert np.nanmax(ref["jitter_deg"]) > 0.05  # the motion capture's own roughness is there to compare


def test_real_windows_with_the_frontend(frontend_run):
    r = frontend_run
    m = r.method_index("refined")
    assert r.ok[m].sum() >= 9 and r.reliable[m].sum() >= 8 and not r.mirror.any()
    assert np.median(r.rot_deg[m, r.ok[m]]) < 1.0
    assert np.median(r.centre_cm[m, r.ok[m]]) < 1.4
    assert np.nanmax(r.rot_deg[m]) < 3.0  # no divergence over the 0.2 s


def test_tum_files_read_by_evo_match_our_errors(truth_run, tmp_path):
    paths = pipeline.write_tum_files(truth_run, tmp_path)
    e = pipeline.evo_errors(paths["refined"], paths["groundtruth"])
    m = truth_run.method_index("refined")
    ok = truth_run.ok[m]
    assert e["matched"] == ok.sum()
    assert e["ape_trans_cm_median"] == pytest.approx(np.median(truth_run.centre_cm[m, ok]), rel=1e-6)
    assert e["ape_rot_deg_median"] == pytest.approx(np.median(truth_run.rot_deg[m, ok]), rel=1e-4)
    assert np.isfinite(e["rpe_trans_cm_rmse"]) and np.isfinite(e["rpe_rot_deg_rmse"])


def test_cli_writes_its_files(tmp_path, capsys):
    from eventgeom.cli import main

    out = tmp_path / "out"
    code = main(["realdata", "track", "--windows", "20", "--methods", "refined", "--association", "truth",
                 "--start", str(START), "--end", str(START + 0.06), "--no-tracker", "--out", str(out)])
    assert code == 0
    for name in ("per_window.csv", "summary.csv", "evo.csv", "real_pose_window_sizes.png",
                 "real_pose_error_truth_20ms.png", "real_pose_events_truth_20ms.png"):
        assert (out / name).is_file(), name
    assert (out / "tum" / "refined_truth_20ms.tum").is_file()
    text = (out / "per_window.csv").read_text().splitlines()
    assert text[0].startswith("association,window_ms,method,t0") and len(text) == 1 + 3


def test_cli_user_errors_exit_2(tmp_path, capsys):
    from eventgeom.cli import main

    assert main(["realdata", "track", "--methods", "nope", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nope" in err[0]
    assert main(["realdata", "track", "--windows", "0", "--out", str(tmp_path)]) == 2
    assert main(["realdata", "track", "--sequence", "poster_6dof", "--out", str(tmp_path)]) == 2
    assert "fetch" in capsys.readouterr().err


def test_tracker_on_the_real_slice_is_scored(rec, wmap):
    """The scoring of the tracker's result (its quality is measured in the notes, not asserted here)."""
    tr = pipeline.run_tracker(rec, wmap, 0.02, start="truth")
    s = tr.summary()
    assert s["tracked"] + s["reinitialised"] + s["coasting"] + s["lost"] == s["windows"] == len(tr.track.times)
    has = np.all(np.isfinite(tr.track.t), axis=1)
    np.testing.assert_array_equal(np.isfinite(tr.rot_deg), has)
    posed = has & np.array([not x.startswith("coasting") for x in tr.track.status])
    if posed.any():
        assert tr.lock_on == pytest.approx(tr.track.window_start[np.argmax(posed)] - tr.track.window_start[0])
    else:
        assert np.isnan(tr.lock_on)
    with pytest.raises(ValueError, match="start"):
        pipeline.run_tracker(rec, wmap, 0.02, start="nowhere")


def test_tracker_follows_the_real_slice_from_the_truth_and_from_nothing(rec, wmap):
    """TrackOptions.sparse() on the real 0.5 s: measured 0.75 deg / 1.03 cm from the truth (no window lost) and
    0.72 deg / 0.91 cm cold (locked on in the first 100 ms window); bounds a little above, as the map's own
    bias (~0.5 deg) dominates."""
    for start, lock in (("truth", 0.0), ("cold", 0.1)):
        tr = pipeline.run_tracker(rec, wmap, 0.02, start=start)
        s = tr.summary()
        assert s["lost"] == 0, (start, s)
        assert tr.lock_on <= lock + 1e-9
        assert np.nanmedian(tr.rot_deg) < 0.85 and np.nanmedian(tr.centre_cm) < 1.2, start
        assert np.nanmax(tr.rot_deg) < 2.5, start


def test_chain_started_by_the_cold_start(rec, wmap):
    r = pipeline.run_sequence(rec, wmap, 0.02, association="cold", methods=("refined",), end=0.3)
    m = r.method_index("refined")
    if np.isnan(r.lock_on):  # the cold start found nothing: then no window may have a pose
        assert not r.ok.any()
        return
    # measured: lock-on after 0.1 s of events, then 0.74 deg / 0.93 cm (median) like the chain from the truth
    before = r.t0 - r.width / 2 < r.t0[0] - r.width / 2 + r.lock_on - 1e-9
    assert not r.ok[m, before].any()
    after = r.ok[m] & ~before
    assert after.sum() >= 0.8 * (~before).sum() and not r.mirror.any()
    assert np.median(r.rot_deg[m, after]) < 1.0 and np.median(r.centre_cm[m, after]) < 1.4


def test_tracker_reacquires_from_the_last_pose_after_a_gap(rec, wmap):
    """100 ms without events in the real slice and a cold start that cannot succeed (a 1 us budget): the track is
    lost, then measured again from its last pose once events return; with the fallback off it stays lost."""
    from eventgeom import TrackOptions, track
    from eventgeom.frontend import ColdStartOptions
    from eventgeom.realdata.wallmap.mapfile import to_linemap

    recc = rec.with_camera_offset(wmap.camera_offset)
    lo, hi = recc.trajectory.time_range
    ev = rec.events.between(lo, hi)
    t0 = float(ev.t[0])
    ev = ev.select((ev.t < t0 + 0.2) | (ev.t >= t0 + 0.3))
    failing = ColdStartOptions(time_budget=1e-6)
    kw = dict(initial_pose=recc.trajectory.pose_at(t0), window=0.02, t_start=t0)
    res = track(ev, rec.camera, to_linemap(wmap), options=TrackOptions.sparse(cold_start_options=failing), **kw)
    kinds = [s.split(":")[0] for s in res.status]
    assert "lost" in kinds and "reinitialised" in kinds
    back = [i for i, k in enumerate(kinds) if k == "reinitialised"]
    assert res.window_end[back[0]] > t0 + 0.3  # its window holds events after the gap
    after = res.measured & (res.times > t0 + 0.3) & (res.times < hi)
    err, _ = pipeline.pose_errors(res.R[after], res.t[after], *recc.trajectory.poses_at(res.times[after]))
    assert after.sum() >= 3 and np.median(err) < 1.0
    off = track(ev, rec.camera, to_linemap(wmap), options=TrackOptions.sparse(cold_start_options=failing,
                                                                                reacquire_within=1e-3), **kw)
    assert "reinitialised" not in [s.split(":")[0] for s in off.status]
