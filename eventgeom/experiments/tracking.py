"""Tracker evaluation on the raw-event simulator: seeded runs, the per-window floor, blackouts, figures.

:func:`simulate_run` (map, trajectory, events with truth), :func:`track_run` (one run -> per-window
DataFrame with the tracker's and the floor's errors), :func:`tracking_runs` (many seeded runs, 3D and
planar maps, cached on disk), :func:`summarize` (one row per run), :func:`blackout_runs`
(re-acquisition after a gap with no events), :func:`plot_tracking_error`, :func:`plot_error_vs_speed`.
The floor of a window: the joint least-squares pose and velocity started from the truth on the
truly-labelled events of that window (true associations, the same slicing and event-plane fits).
Errors: geodesic rotation (deg) and camera-centre distance (map unit) at each window's middle.
Measurements: ``notes/tracking.md``.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..camera import PinholeCamera
from ..frontend import Association, build_observations
from ..frontend._associate import STATUS_ASSIGNED, STATUS_CLUTTER
from ..geometry import so3_log
from ..linemap import LineMap
from ..simulate import EventStream, event_stream, random_line_map, random_trajectory
from ..tracking import Track, TrackOptions, track
from ..tracking._refine import refine

__all__ = ["CAMERA", "simulate_run", "track_run", "tracking_runs", "summarize", "blackout_runs",
           "plot_tracking_error", "plot_error_vs_speed", "floor_errors"]

#: The evaluation camera: 640 x 480, f = 500 px, radial distortion.
CAMERA = PinholeCamera.from_params(500.0, 500.0, 319.5, 239.5, 640, 480, dist=(-0.1, 0.02, 0.0, 0.0, 0.0))
T0 = 100.0  # absolute clock of the simulated runs (s)
SMOOTHING = 1e-3  # s: the true velocity of a window (the trajectory's, smoothed as the front-end's tests)
DIVERGED_DEG = 5.0  # a reported pose this far off (deg) counts as a divergence


def simulate_run(seed: int, kind: str = "3d", duration: float = 1.0, max_speed: float = 300.0, *, n_lines: int = 12,
                 threshold_px: float = 4.0, pixel_noise: float = 1.0, clutter: float = 0.2,
                 blackout: tuple[float, float] | None = None) -> tuple[LineMap, Any, EventStream]:
    """A seeded map (``"3d"`` or ``"planar"``), a random trajectory peaking at ``max_speed`` deg/s from
    ``T0`` for ``duration`` s, and its events (``threshold_px`` px of normal motion per event, pixel
    noise, ``clutter`` fraction of uniform events); ``blackout = (start, length)`` (s after ``T0``)
    removes every event in that gap."""
    rng = np.random.default_rng(seed)
    m = random_line_map(rng, n_lines, kind)
    tr = random_trajectory(rng, duration, max_speed, look_at=m, t0=T0)
    s = event_stream(rng, m, tr, CAMERA, pixel_noise=pixel_noise, clutter_fraction=clutter, threshold_px=threshold_px)
    if blackout is not None:
        a, b = T0 + blackout[0], T0 + blackout[0] + blackout[1]
        s = s.select((s.events.t < a) | (s.events.t >= b))
    return m, tr, s


def _rot_err(R_true: np.ndarray, R: np.ndarray) -> np.ndarray:
    out = np.full(len(R), np.nan)
    ok = np.all(np.isfinite(R.reshape(len(R), -1)), axis=1)
    if ok.any():
        out[ok] = np.degrees(np.linalg.norm(so3_log(R[ok] @ np.transpose(R_true[ok], (0, 2, 1))), axis=1))
    return out


def _centre(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    return -np.einsum("nji,nj->ni", R, t)


def floor_errors(stream: EventStream, camera: PinholeCamera, line_map: LineMap, trajectory: Any,
                 starts: np.ndarray, ends: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per window ``[starts, ends)``: rotation (deg) and camera-centre errors of the least-squares floor.

    The floor: true associations (the simulator's labels), the front-end's slicing and event-plane
    fits, then the joint refinement (plain least squares, no prior) started from the true pose and
    velocity at the window's middle. NaN where the window's true events do not fix a pose."""
    rot, cen = np.full(len(starts), np.nan), np.full(len(starts), np.nan)
    t = stream.events.t
    i0s, i1s = np.searchsorted(t, starts), np.searchsorted(t, ends)
    lo, hi = trajectory.time_range
    f = 0.5 * (camera.fx + camera.fy)
    for k, (a, b, i0, i1) in enumerate(zip(starts, ends, i0s, i1s)):
        c = 0.5 * (a + b)
        if i1 - i0 < 20 or not (lo <= c <= hi):
            continue
        sub = stream.select(np.arange(i0, i1))
        lab = sub.line_index
        st = np.where(lab >= 0, STATUS_ASSIGNED, STATUS_CLUTTER).astype(np.int8)
        assoc = Association(lab.astype(np.int64), np.zeros(len(lab)), st, {"events": len(lab)}, float(c),
                            np.zeros((1, len(line_map))), ())
        obs, rep = build_observations(sub.events, camera, line_map, assoc, t0=float(c))
        if not rep.ok or np.unique(obs.slice_line).size < 3:
            continue
        pose, vel = trajectory.pose_at(c), trajectory.velocity_at(c, smoothing=SMOOTHING)
        try:
            p, _, _, _ = refine(line_map.lines, obs, pose, vel, float(c), focal=f, loss_scale_px=1e6)
        except ValueError:
            continue
        rot[k] = float(np.degrees(np.linalg.norm(so3_log(p.R @ pose.R.T))))
        cen[k] = float(np.linalg.norm(p.center - pose.center))
    return rot, cen


def track_run(seed: int, kind: str = "3d", duration: float = 1.0, max_speed: float = 300.0, *,
              options: TrackOptions | None = None, floor: bool = True, blackout: tuple[float, float] | None = None,
              **sim: Any) -> tuple[Any, dict[str, Any]]:
    """Simulate and track one run from the true initial pose and velocity.

    Returns
    -------
    (DataFrame, dict)
        Per window: ``time`` (s after ``T0``), the :meth:`Track.to_frame` columns, ``speed_deg_s`` (true),
        ``rot_err_deg``, ``centre_err`` (NaN where lost), ``floor_rot_err_deg``, ``floor_centre_err``;
        and run facts: ``events``, ``wall_s``, ``cpu_s`` (of :func:`~eventgeom.track` alone),
        ``events_per_s`` (events / wall), ``seed``, ``kind``, ``max_speed``.
    """
    m, tr, s = simulate_run(seed, kind, duration, max_speed, blackout=blackout, **sim)
    lo, hi = tr.time_range
    w0, c0 = time.perf_counter(), time.process_time()
    res: Track = track(s.events, CAMERA, m, initial_pose=tr.pose_at(lo),
                       initial_velocity=tr.velocity_at(lo, smoothing=SMOOTHING), t_start=lo, options=options,
                       rng=np.random.default_rng(seed))
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    df = res.to_frame()
    inside = (res.times >= lo) & (res.times <= hi)
    tc = np.clip(res.times, lo, hi)
    Rt, tt = tr.poses_at(tc)
    err = _rot_err(Rt, res.R)
    cen = np.linalg.norm(_centre(res.R, res.t) - _centre(Rt, tt), axis=1)
    err[~inside], cen[~inside] = np.nan, np.nan
    df["time"] = res.times - T0
    df["speed_deg_s"] = tr.angular_speed_deg(tc, half_window=1e-3)
    df["rot_err_deg"], df["centre_err"] = err, cen
    if floor:
        fr, fc = floor_errors(s, CAMERA, m, tr, res.window_start, res.window_end)
        fr[~inside], fc[~inside] = np.nan, np.nan
    else:
        fr = fc = np.full(len(res), np.nan)
    df["floor_rot_err_deg"], df["floor_centre_err"] = fr, fc
    df["seed"], df["map"], df["max_speed"] = seed, kind, float(max_speed)
    facts = {"seed": seed, "map": kind, "max_speed": float(max_speed), "events": len(s), "wall_s": wall, "cpu_s": cpu,
             "events_per_s": len(s) / wall if wall > 0 else math.nan, "windows": len(res),
             "depth": float(np.median(np.linalg.norm(m.segments.reshape(-1, 3) - tr.pose_at(lo).center, axis=1)))}
    return df, facts


def _cache_path(name: str, params: dict[str, Any]) -> Path:
    from ..paths import cache_dir

    key = hashlib.sha1(json.dumps(params, sort_keys=True, default=str).encode()).hexdigest()[:12]
    return cache_dir() / "tracking" / f"{name}-{key}.csv"


def _fast_default(fast: bool | None) -> bool:
    if fast is not None:
        return bool(fast)
    from .sweeps import fast_mode

    return fast_mode()


def tracking_runs(n_runs: int = 20, duration: float = 10.0, fast: bool | None = None, *,
                  speeds: tuple[float, ...] = (300.0, 1000.0), kinds: tuple[str, ...] = ("3d", "planar"),
                  seed0: int = 0, options: TrackOptions | None = None, threshold_px: float = 4.0,
                  cache: bool = True, progress: bool = False) -> Any:
    """``n_runs`` seeded runs cycling over ``kinds`` x ``speeds`` (peak deg/s), per-window rows of all
    (``threshold_px``: px of normal motion per event of the simulator).

    ``fast`` (default :func:`~eventgeom.experiments.sweeps.fast_mode`): 2 runs of 0.3 s. Results are
    cached as CSV under ``paths.cache_dir() / "tracking"`` keyed by the parameters; the run facts are
    in the columns ``events``, ``wall_s``, ``cpu_s``, ``events_per_s`` (repeated on the run's rows)."""
    import pandas as pd

    if _fast_default(fast):
        n_runs, duration = min(n_runs, 2), min(duration, 0.3)
    params = dict(n_runs=n_runs, duration=duration, speeds=list(speeds), kinds=list(kinds), seed0=seed0,
                  options=repr(options), threshold_px=threshold_px, version=1)
    path = _cache_path("runs", params)
    if cache and path.exists():
        return pd.read_csv(path)
    frames = []
    combos = [(k, v) for v in speeds for k in kinds]
    it = range(n_runs)
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(it, desc="tracking runs")
    for i in it:
        kind, speed = combos[i % len(combos)]
        df, facts = track_run(seed0 + i, kind, duration, speed, options=options, threshold_px=threshold_px)
        for key in ("events", "wall_s", "cpu_s", "events_per_s", "depth"):
            df[key] = facts[key]
        df["run"] = i
        frames.append(df)
    out = pd.concat(frames, ignore_index=True)
    if cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        out.to_csv(path, index=False)
    return out


def summarize(df: Any) -> Any:
    """One row per run: windows, tracked / coasting / lost counts, median and 95th-percentile rotation
    error of the measured windows, the floor's median, their ratio, largest reported error, diverged
    (a reported pose > 5 deg off, or the run ending lost), throughput."""
    import pandas as pd

    rows = []
    for run, g in df.groupby("run"):
        meas = g["kind"].isin(["tracked", "reinitialised"])
        e, fl = g.loc[meas, "rot_err_deg"], g.loc[meas, "floor_rot_err_deg"]
        reported = g["kind"] != "lost"
        rows.append({"run": run, "map": g["map"].iloc[0], "max_speed": g["max_speed"].iloc[0],
                     "windows": len(g), "tracked": int(meas.sum()), "coasting": int((g["kind"] == "coasting").sum()),
                     "lost": int((g["kind"] == "lost").sum()), "median_rot_deg": float(e.median()),
                     "p95_rot_deg": float(e.quantile(0.95)), "floor_median_rot_deg": float(fl.median()),
                     "ratio": float(e.median() / fl.median()) if fl.median() > 0 else math.nan,
                     "max_rot_deg": float(g.loc[reported, "rot_err_deg"].max()),
                     "diverged": bool((g.loc[reported, "rot_err_deg"] > DIVERGED_DEG).any()
                                      or g["kind"].iloc[-2:].eq("lost").all()),
                     "events": int(g["events"].iloc[0]) if "events" in g else 0,
                     "events_per_s": float(g["events_per_s"].iloc[0]) if "events_per_s" in g else math.nan,
                     "cpu_s": float(g["cpu_s"].iloc[0]) if "cpu_s" in g else math.nan})
    return pd.DataFrame(rows)


def blackout_runs(n_runs: int = 10, fast: bool | None = None, *, duration: float = 1.0, gap: float = 0.2,
                  start: float = 0.4, max_speed: float = 300.0, options: TrackOptions | None = None,
                  seed0: int = 100) -> Any:
    """Runs with no events for ``gap`` s from ``start`` s: one row per run with ``reacquired`` (a measured
    pose within 1 deg after the gap), ``delay_s`` (middle of the first such window minus the gap's end),
    ``wrong_after`` (reported poses > 5 deg off after the gap) and the status counts."""
    import pandas as pd

    if _fast_default(fast):
        n_runs = min(n_runs, 2)
    rows = []
    for i in range(n_runs):
        kind = ("3d", "planar")[i % 2]
        df, _ = track_run(seed0 + i, kind, duration, max_speed, options=options, floor=False, blackout=(start, gap))
        end = start + gap
        after = df[df["time"] >= end]
        good = after[after["kind"].isin(["tracked", "reinitialised"]) & (after["rot_err_deg"] <= 1.0)]
        delay = float(good["time"].iloc[0] - end) if len(good) else math.nan
        wrong = int(((after["kind"] != "lost") & (after["rot_err_deg"] > DIVERGED_DEG)).sum())
        rows.append({"run": i, "map": kind, "reacquired": bool(len(good)), "delay_s": delay, "wrong_after": wrong,
                     "reinitialised": int((after["kind"] == "reinitialised").sum()),
                     "lost": int((df["kind"] == "lost").sum()), "coasting": int((df["kind"] == "coasting").sum()),
                     "first_status_after": after["status"].iloc[0] if len(after) else ""})
    return pd.DataFrame(rows)


def plot_tracking_error(df: Any, run: int | None = None) -> Any:
    """Rotation error (deg, log) against time of one run (default the first): tracker (measured
    windows), coasting windows, and the per-window floor; the caption counts lines and events per window."""
    from matplotlib.figure import Figure

    run = int(df["run"].iloc[0]) if run is None else run
    g = df[df["run"] == run]
    fig = Figure(figsize=(10, 3.6), layout="constrained")
    ax = fig.subplots()
    meas = g["kind"].isin(["tracked", "reinitialised"])
    ax.semilogy(g.loc[meas, "time"], g.loc[meas, "rot_err_deg"], ".", ms=2, label="tracker")
    co = g["kind"] == "coasting"
    if co.any():
        ax.semilogy(g.loc[co, "time"], g.loc[co, "rot_err_deg"], "x", ms=4, color="tab:orange", label="coasting")
    ax.semilogy(g["time"], g["floor_rot_err_deg"], ".", ms=2, color="0.5", label="floor (true associations)")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("rotation error (deg)")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=8, markerscale=4)
    ax.set_title(f"run {run}: {g['map'].iloc[0]} map, peak {g['max_speed'].iloc[0]:.0f} deg/s; per window median "
                 f"{g['n_lines'].median():.0f} lines, {g['n_used'].median():.0f} of {g['n_events'].median():.0f} "
                 "events used", fontsize=9)
    return fig


def plot_error_vs_speed(df: Any, bins: int = 8) -> Any:
    """Median rotation error (deg) of the measured windows against the true angular speed (binned),
    tracker and floor, per map kind; the caption counts lines and events per window."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 4), layout="constrained")
    ax = fig.subplots()
    meas = df[df["kind"].isin(["tracked", "reinitialised"])]
    edges = np.linspace(0.0, float(np.nanmax(meas["speed_deg_s"])) + 1e-9, bins + 1)
    mid = 0.5 * (edges[:-1] + edges[1:])
    for (kind, g), col in zip(meas.groupby("map"), ("tab:blue", "tab:green", "tab:red")):
        b = np.digitize(g["speed_deg_s"], edges) - 1
        med = [g.loc[b == i, "rot_err_deg"].median() for i in range(bins)]
        flo = [g.loc[b == i, "floor_rot_err_deg"].median() for i in range(bins)]
        ax.plot(mid, med, "o-", color=col, label=f"{kind}: tracker")
        ax.plot(mid, flo, "s--", color=col, alpha=0.6, label=f"{kind}: floor")
    ax.set_yscale("log")
    ax.set_xlabel("true angular speed (deg/s)")
    ax.set_ylabel("median rotation error (deg)")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{df['run'].nunique()} runs; per window median {meas['n_lines'].median():.0f} lines, "
                 f"{meas['n_used'].median():.0f} events used", fontsize=9)
    return fig
