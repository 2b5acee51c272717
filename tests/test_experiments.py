"""Tests of the experiment code: sweeps, caching/redraw, metrics as used, baselines, figures."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure

from eventgeom import DegenerateError
from eventgeom.experiments import baselines, degeneracy, figures, sweep_cli, sweeps
from eventgeom.experiments import methods as experiment_methods
from eventgeom.geometry import rot_zyx
from eventgeom.metrics import rotation_error_deg, translation_error_pct, velocity_error_pct
from eventgeom.simulate import reference_scene
from eventgeom.solvers import pose_cost, rank_poses
from eventgeom.solvers._common import front_fractions

# a small, cheap setting: every method runs in milliseconds
TINY = dict(n_lines=10, n_samples=4, n_events=6, max_time=0.05, pixel_noise=1.0, time_noise=1e-3)
TINY_SWEEP = sweeps.Sweep("tiny-pixel", "pixel_noise", (0.5, 1.5), "pixel noise (px)", base=TINY)
CHEAP = ["abs_lin_raw", "abs_lin", "plucker_dlt", "poselib_p3ll", "vel_lin", "vel_lin@est"]


@pytest.fixture(autouse=True)
def _quiet(monkeypatch: pytest.MonkeyPatch) -> None:
    import warnings
    warnings.filterwarnings("ignore", message="sweep .*: methods not available")


# ------------------------------------------------------------------ metrics, hand-computed
def test_metric_definitions_hand_computed() -> None:
    # 90 deg about z: columns x and y turn by 90 deg, z by 0 -> largest column angle 90
    Rz90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    assert rotation_error_deg(np.eye(3), Rz90) == pytest.approx(90.0, abs=1e-12)
    # about x by 3 deg, then the columns' largest angle is 3 deg
    assert rotation_error_deg(np.eye(3), rot_zyx(0, 0, np.radians(3))) == pytest.approx(3.0, abs=1e-12)
    # |t - t^| / |t| = 5 / 5
    assert translation_error_pct([3.0, 4.0, 0.0], [3.0, 4.0, 5.0]) == pytest.approx(100.0)
    # |x - x^| / (|x| + |x^|): sqrt(2)/2 and 1/3
    assert velocity_error_pct([1.0, 0, 0], [0, 1.0, 0]) == pytest.approx(100 * np.sqrt(2) / 2)
    assert velocity_error_pct([2.0, 0, 0], [1.0, 0, 0]) == pytest.approx(100 / 3)


def test_trial_rows_use_the_reference_metrics() -> None:
    rows = sweeps.run_trial(TINY_SWEEP, 1, 3, methods=["abs_lin_raw", "vel_lin"])
    rng = sweeps.trial_rng(TINY_SWEEP.name, 1, 3)
    scene = reference_scene(rng, **TINY_SWEEP.kwargs(1))
    from eventgeom.solvers import abs_lin, vel_lin
    p = abs_lin(scene.lines, scene.obs.window(0), refine=False)[0]
    v = vel_lin(scene.lines, scene.obs, scene.pose)[0]
    r_pose, r_vel = rows
    assert r_pose["status"] == "ok" and r_vel["status"] == "ok"
    # same scene, same solver, same metric: equal to rounding
    assert r_pose["rot_deg"] == pytest.approx(rotation_error_deg(scene.pose.R, p.R), rel=1e-9)
    assert r_pose["trans_pct"] == pytest.approx(translation_error_pct(scene.pose.t, p.t), rel=1e-9)
    assert r_vel["omega_pct"] == pytest.approx(velocity_error_pct(scene.velocity.omega, v.omega), rel=1e-9)
    assert r_vel["v_pct"] == pytest.approx(velocity_error_pct(scene.velocity.v, v.v), rel=1e-9)
    assert r_pose["value"] == 1.5 and r_pose["trial"] == 3 and r_pose["setting"] == 1


# ------------------------------------------------------------------ sweep definitions and seeding
def test_sweep_definitions_follow_the_protocol() -> None:
    assert sweeps.DEFAULTS == dict(n_lines=20, n_samples=20, n_events=15, max_time=0.1, pixel_noise=1.0,
                                   time_noise=1e-3)
    s = sweeps.SWEEPS
    assert s["pixel-noise"].values == (0.1, 0.5, 1.0, 1.5, 2.0, 2.5)
    assert s["time-noise"].display_values() == pytest.approx([1, 5, 10, 15, 20, 25])
    assert s["events"].values == (3, 6, 10, 15, 20, 30) and s["lines"].values == (3, 6, 10, 15, 20, 30)
    kw = s["lines"].kwargs(0)
    assert kw["n_lines"] == 3 and isinstance(kw["n_lines"], int) and kw["pixel_noise"] == 1.0
    assert s["time-noise"].kwargs(2)["time_noise"] == pytest.approx(0.01)


def test_fast_mode_shrinks_trials(monkeypatch: pytest.MonkeyPatch) -> None:
    sw = sweeps.SWEEPS["pixel-noise"]
    monkeypatch.setenv("EVENTGEOM_FAST", "0")
    assert sweeps.default_trials(sw) == 1000
    monkeypatch.setenv("EVENTGEOM_FAST", "1")
    assert sweeps.default_trials(sw) < 50


def test_trial_rng_depends_on_every_key() -> None:
    a = sweeps.trial_rng("pixel-noise", 2, 7).random(4)
    assert np.array_equal(a, sweeps.trial_rng("pixel-noise", 2, 7).random(4))
    for other in (sweeps.trial_rng("pixel-noise", 2, 8), sweeps.trial_rng("pixel-noise", 3, 7),
                  sweeps.trial_rng("lines", 2, 7), sweeps.trial_rng("pixel-noise", 2, 7, seed=1)):
        assert not np.array_equal(a, other.random(4))


def test_run_trial_rows_and_errors() -> None:
    rows = sweeps.run_trial(TINY_SWEEP, 0, 0, methods=CHEAP)
    assert [r["method"] for r in rows] == CHEAP
    for r in rows:
        assert set(r) == set(sweeps.COLUMNS)
    ok = {r["method"]: r for r in rows if r["status"] == "ok"}
    assert {"abs_lin", "vel_lin"} <= set(ok)
    assert 0 < ok["abs_lin"]["rot_deg"] < 5 and np.isnan(ok["abs_lin"]["omega_pct"])
    assert 0 < ok["vel_lin"]["omega_pct"] < 100 and np.isnan(ok["vel_lin"]["rot_deg"])
    assert ok["vel_lin"]["pose_src"] == "true" and rows[-1]["pose_src"] in sweeps.EST_POSE_SOURCES
    with pytest.raises(ValueError, match="unknown method"):
        sweeps.run_trial(TINY_SWEEP, 0, 0, methods=["nope"])
    with pytest.raises(ValueError, match="setting"):
        sweeps.run_trial(TINY_SWEEP, 5, 0, methods=CHEAP)
    with pytest.raises(ValueError, match="unknown sweep"):
        sweeps.run_trial("no-such-sweep", 0, 0)


def test_failures_and_missing_solvers_are_recorded(monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(sweeps.MissingSolver):
        sweeps.get_solver("no_such_solver")
    fake = sweeps.Method("fake", "pose", "fake", experiment_methods._solver_method("no_such_solver"))
    monkeypatch.setitem(sweeps.POSE_METHODS, "fake", fake)
    monkeypatch.setitem(sweeps.ALL_METHODS, "fake", fake)
    assert sweeps.available_methods(["fake", "abs_lin"]) == {"fake": False, "abs_lin": True}
    # 3 lines: below abs_lin's minimum (6) -> DegenerateError recorded, not raised
    sw = sweeps.Sweep("tiny-lines", "n_lines", (3,), "lines", base=TINY)
    rows = sweeps.run_trial(sw, 0, 0, methods=["fake", "abs_lin", "plucker_dlt", "vel_lin"])
    st = {r["method"]: r["status"] for r in rows}
    assert st == {"fake": "missing", "abs_lin": "fail:DegenerateError", "plucker_dlt": "fail:DegenerateError",
                  "vel_lin": "ok"}
    assert np.isnan(rows[1]["rot_deg"])


# ------------------------------------------------------------------ runner, cache, redraw
def test_run_sweep_shape_and_cache(tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    df = sweeps.run_sweep(TINY_SWEEP, 2, out=tmp_path, backend="serial", methods=CHEAP, progress=False)
    assert list(df.columns) == sweeps.COLUMNS
    assert len(df) == 2 * 2 * len(CHEAP)
    assert sorted(df["setting"].unique()) == [0, 1] and sorted(df["value"].unique()) == [0.5, 1.5]
    assert (df.groupby(["setting", "trial"]).size() == len(CHEAP)).all()
    csv = tmp_path / TINY_SWEEP.name / "trials.csv"
    meta = json.loads((tmp_path / TINY_SWEEP.name / "meta.json").read_text())
    assert csv.exists() and meta["trials"] == 2 and meta["methods"] == CHEAP

    # second call: loaded from the cache, nothing runs
    def boom(*a, **k):
        raise AssertionError("the cached sweep was rerun")
    monkeypatch.setattr(sweeps, "_run_chunk", boom)
    again = sweeps.run_sweep(TINY_SWEEP, 2, out=tmp_path, backend="serial", methods=CHEAP, progress=False)
    cols = [c for c in sweeps.COLUMNS]
    pd.testing.assert_frame_equal(again[cols], df[cols], check_dtype=False)
    # a different trial count is not a cache hit
    with pytest.raises(AssertionError, match="rerun"):
        sweeps.run_sweep(TINY_SWEEP, 3, out=tmp_path, backend="serial", methods=CHEAP, progress=False)


def assert_same_results(a: pd.DataFrame, b: pd.DataFrame) -> None:
    """Equal except for timing: bit-identical for our solvers; PoseLib is not bit-reproducible even
    within one process (its results vary in the last digits between identical calls), so its rows
    are compared to 1e-6 relative."""
    cols = [c for c in sweeps.COLUMNS if c != "time_us"]
    pl = a["method"].str.startswith("poselib").to_numpy()
    pd.testing.assert_frame_equal(a.loc[~pl, cols], b.loc[~pl, cols], check_exact=True)
    pd.testing.assert_frame_equal(a.loc[pl, cols], b.loc[pl, cols], check_exact=False, rtol=1e-6)


def test_joblib_backend_matches_serial() -> None:
    kw = dict(methods=CHEAP, progress=False, chunk=1)
    a = sweeps.run_sweep(TINY_SWEEP, 2, backend="serial", **kw)
    b = sweeps.run_sweep(TINY_SWEEP, 2, backend="joblib", jobs=2, **kw)
    assert_same_results(a, b)


def test_bad_backend_and_trials() -> None:
    with pytest.raises(ValueError, match="backend"):
        sweeps.run_sweep(TINY_SWEEP, 1, backend="mpi", methods=CHEAP, progress=False)
    with pytest.raises(ValueError, match="trials"):
        sweeps.run_sweep(TINY_SWEEP, 0, methods=CHEAP, progress=False)
    with pytest.raises(ValueError, match="scheduler"):
        sweeps.run_sweep(TINY_SWEEP, 1, backend="dask", methods=CHEAP, progress=False)


def _cli(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="command")
    sweep_cli.register_cli(sub)
    return p.parse_args(argv)


def test_cli_redraw_from_cache(tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    import matplotlib
    matplotlib.use("Agg")
    args = _cli(["sweep", "--name", "lines", "--out", str(tmp_path), "--redraw"])
    assert args.func is sweep_cli.main_sweep and args.backend == "joblib" and args.trials is None
    assert sweep_cli.main_sweep(args) == 2           # nothing cached yet: a clear error, no run
    # cache a tiny 'lines' table, then redraw only
    monkeypatch.setitem(sweeps.SWEEPS, "lines", sweeps.Sweep("lines", "n_lines", (6, 10), "number of lines",
                                                             base=TINY, methods=tuple(CHEAP)))
    sweeps.run_sweep("lines", 2, out=tmp_path, backend="serial", progress=False)
    monkeypatch.setattr(sweeps, "_run_chunk", lambda *a, **k: (_ for _ in ()).throw(AssertionError("rerun")))
    assert sweep_cli.main_sweep(args) == 0
    assert (tmp_path / "lines_paper.png").stat().st_size > 1000
    assert (tmp_path / "lines_baselines.png").exists()


# ------------------------------------------------------------------ figures
def test_figures_return_figures(tmp_path) -> None:
    df = sweeps.run_sweep(TINY_SWEEP, 3, backend="serial", methods=CHEAP, progress=False)
    for group in ("paper", "baselines"):
        fig = figures.sweep_boxplots(df, TINY_SWEEP, group=group)
        assert isinstance(fig, Figure)
        axes = [a for a in fig.axes if a.get_visible()]
        assert len(axes) == (4 if group == "paper" else 2)
        assert all(a.get_yscale() == "log" for a in axes)
    with pytest.raises(ValueError, match="group"):
        figures.sweep_boxplots(df, TINY_SWEEP, group="nope")
    st = figures.stability_histograms(df)
    assert len(st.axes) == 4
    rt = pd.DataFrame(dict(solver=["abs_lin", "abs_lin", "vel_opt", "vel_opt"],
                           variable=["lines", "events", "lines", "events"], value=[20, 15, 20, 15],
                           median_us=[1e3, 1e3, 3e4, 3e4]))
    fig = figures.runtime_figure(rt)
    figures.save(fig, tmp_path / "sub" / "rt.png")
    assert (tmp_path / "sub" / "rt.png").stat().st_size > 1000


def test_degeneracy_figure_and_sweep() -> None:
    sw = sweeps.Sweep("degeneracy-parallel", "eps", (1.0, 0.01, 0.0), "eps", base=dict(TINY),
                      scene="degenerate:parallel", methods=("abs_lin_raw", "plucker_dlt", "vel_lin"))
    df = sweeps.run_sweep(sw, 2, backend="serial", progress=False)
    assert len(df) == 3 * 2 * 3
    # exactly parallel: the linear pose solvers must refuse or report a huge condition number
    exact = df[(df["value"] == 0.0) & (df["method"] == "abs_lin_raw")]
    generic = df[(df["value"] == 1.0) & (df["method"] == "abs_lin_raw")]
    assert ((exact["status"] != "ok") | (exact["condition"] > 1e3 * generic["condition"].max())).all()
    assert set(df.loc[df["status"] == "ok", "reliable"].dropna().unique()) <= {0.0, 1.0}
    assert df.loc[(df["method"] == "plucker_dlt") & (df["status"] == "ok"), "reliable"].isna().all()  # no verdict
    fig = figures.degeneracy_figure({sw.name: df})
    assert isinstance(fig, Figure) and len(fig.axes) == 3  # error, condition, fraction reliable


def test_planar_degeneracy_study_and_reliability_summary() -> None:
    """The planar study runs (view angles on a linear axis); the summary scores the verdict per method."""
    sw = sweeps.Sweep("degeneracy-planar", "view_angle_deg", (0.0, 60.0), "view angle", base=dict(TINY),
                      scene="planar", methods=("abs_lin", "abs_pol"))
    df = sweeps.run_sweep(sw, 3, backend="serial", progress=False)
    ok = df[df["status"] == "ok"]
    assert len(ok) == 2 * 3 * 2 and ok["rot_deg"].max() < 10
    rel = degeneracy.reliability_summary({sw.name: df})
    assert set(rel.index) == {"abs_lin", "abs_pol"} and (rel["results"] == 6).all()
    assert ((rel[["reliable", "wrong_but_reliable", "good_but_unreliable"]] >= 0)
            & (rel[["reliable", "wrong_but_reliable", "good_but_unreliable"]] <= 1)).all().all()
    fig = figures.degeneracy_figure({sw.name: df})
    assert fig.axes[0].get_xscale() == "linear"


# ------------------------------------------------------------------ degeneracy scenes
@pytest.mark.parametrize("kind", degeneracy.KINDS)
def test_degenerate_segments_at_eps_zero(kind: str) -> None:
    rng = np.random.default_rng(4)
    seg = degeneracy.degenerate_segments(rng, kind, 0.0, 7)
    assert seg.shape == (7, 2, 3) and np.all(seg[..., 2] > 0)      # in front of the camera
    d = seg[:, 1] - seg[:, 0]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    if kind == "parallel":
        assert np.allclose(np.abs(d @ d[0]), 1.0, atol=1e-12)
    elif kind == "concurrent":
        # all lines through one point: it is at zero distance from every line
        A = np.eye(3)[None] - d[:, :, None] * d[:, None, :]
        P = np.linalg.lstsq(A.reshape(-1, 3), np.einsum("lij,lj->li", A, seg[:, 0]).ravel(), rcond=None)[0]
        dist = np.linalg.norm(np.einsum("lij,lj->li", A, P - seg[:, 0]), axis=1)
        assert dist.max() < 1e-9
    else:
        # every endpoint in one plane through the camera centre (the origin)
        X = seg.reshape(-1, 3)
        assert np.linalg.svd(X, compute_uv=False)[-1] < 1e-9 * np.linalg.norm(X)
    with pytest.raises(ValueError, match="kind"):
        degeneracy.degenerate_segments(rng, "skew", 0.1, 4)
    with pytest.raises(ValueError, match="eps"):
        degeneracy.degenerate_segments(rng, kind, -1.0, 4)


def test_degenerate_scene_is_consistent() -> None:
    rng = np.random.default_rng(5)
    sc = degeneracy.degenerate_scene(rng, "coplanar", 0.5, n_lines=5, n_samples=3, n_events=4,
                                     pixel_noise=0.0, time_noise=0.0)
    # noise-free: every event lies on its line's image at its window's time (h . m_c(t) = 0)
    R_k, t_k = sc.pose.at_times(sc.window_times, sc.velocity)
    o = sc.obs
    w = o.slice_window[o.event_slice]
    li = o.slice_line[o.event_slice]
    d_c = np.einsum("eij,ej->ei", R_k[w], sc.lines.d[li])
    m_c = np.einsum("eij,ej->ei", R_k[w], sc.lines.m[li]) + np.cross(t_k[w], d_c)
    r = np.einsum("ei,ei->e", o.event_bearing, m_c) / np.linalg.norm(m_c, axis=1)
    assert np.abs(r).max() < 1e-12


# ------------------------------------------------------------------ baselines
def _scene(seed: int, noise: float = 0.0, n_lines: int = 12):
    return reference_scene(np.random.default_rng(seed), n_lines=n_lines, n_samples=1, n_events=8,
                           pixel_noise=noise)


def test_plucker_dlt_exact_without_noise() -> None:
    for seed in range(5):
        sc = _scene(seed)
        p = baselines.plucker_dlt(sc.lines, sc.obs)[0]
        assert rotation_error_deg(sc.pose.R, p.R) < 1e-7
        assert translation_error_pct(sc.pose.t, p.t) < 1e-6
    sc = _scene(0, n_lines=8)
    with pytest.raises(DegenerateError, match="9 distinct lines"):
        baselines.plucker_dlt(sc.lines, sc.obs)


def test_event_segments_on_fitted_line() -> None:
    sc = _scene(1, noise=1.0)
    a, b = baselines.event_segments(sc.obs, sc.camera)
    lp = sc.camera.normalized_line_to_pixel_line(sc.obs.slice_normal)
    lp /= np.linalg.norm(lp[:, :2], axis=1, keepdims=True)
    for e in (a, b):
        assert np.abs(np.sum(lp[:, :2] * e, axis=1) + lp[:, 2]).max() < 1e-9   # on the fitted line
    uv = sc.camera.normalized_to_pixels(sc.obs.event_bearing[:, :2], distort=False)
    seg_len = np.linalg.norm(b - a, axis=1)
    # every event projects inside its segment (to rounding)
    t = np.einsum("ij,ij->i", uv - a[sc.obs.event_slice], (b - a)[sc.obs.event_slice]) / seg_len[
        sc.obs.event_slice] ** 2
    assert t.min() > -1e-9 and t.max() < 1 + 1e-9


def test_poselib_baselines_noise_free() -> None:
    pytest.importorskip("poselib")
    for seed in range(3):
        sc = _scene(seed)
        p = baselines.poselib_pnpl(sc.lines, sc.obs, sc.camera)[0]
        assert rotation_error_deg(sc.pose.R, p.R) < 1e-6
        cands = baselines.poselib_p3ll(sc.lines, sc.obs)
        # ranked by the event cost over all lines, the true pose (cost 0) comes first
        assert rotation_error_deg(sc.pose.R, cands[0].R) < 1e-6
        assert pose_cost(sc.lines, sc.obs, sc.pose, orth_weight=0.0) < 1e-20
    with pytest.raises(DegenerateError):
        baselines.poselib_p3ll(sc.lines, sc.obs, slices=[0, 0, 1])


def test_baselines_bad_input() -> None:
    sc = _scene(0)
    with pytest.raises(ValueError, match="lines must be a Lines3D"):
        baselines.plucker_dlt(np.zeros((3, 3)), sc.obs)
    with pytest.raises(ValueError, match="obs must be an Observations"):
        baselines.plucker_dlt(sc.lines, None)


def test_cheirality_ranking_prefers_poses_in_front() -> None:
    from eventgeom import Pose
    sc = _scene(2, n_lines=6)
    # the scene is 5-10 m deep: moving the camera 40 m forward puts every line behind it
    behind = Pose(sc.pose.R, sc.pose.t - [0.0, 0.0, 40.0])
    Rs, ts = np.stack([sc.pose.R, behind.R]), np.stack([sc.pose.t, behind.t])
    np.testing.assert_array_equal(front_fractions(sc.lines, sc.obs, Rs, ts), [1.0, 0.0])
    # the baselines rank with the solvers' ranking: the pose behind the camera last
    ranked, _ = rank_poses(sc.lines, sc.obs, [behind, sc.pose], orth_weight=0.0)
    assert ranked[0] is sc.pose

