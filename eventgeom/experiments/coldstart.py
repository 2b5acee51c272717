"""Cold-start study on the raw-event simulator: success, wrong poses and time against map size.

* :func:`coldstart_window` — one seeded window of events of a random map (3D or planar) with its truth;
* :func:`coldstart_trials` — :func:`~eventgeom.frontend.cold_start` on many windows -> DataFrame;
* :func:`wrong_map_trials` — events of one map, cold start with another (must never be found);
* :func:`calibration_candidates` — the verification statistics of every hypothesis verified, right or wrong;
* :func:`plot_coldstart` — success / not found / wrong and time per map size.

Success: found and within 1 deg and 2 % of the camera's distance to the map (2 cm at 1 m). Used by
``benchmarks/coldstart.py`` and ``notes/coldstart.md``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ..camera import PinholeCamera
from ..geometry import Pose, so3_log
from ..io import EventArray
from ..linemap import LineMap

__all__ = ["COLDSTART_CAMERA", "ColdStartWindow", "coldstart_window", "pose_errors", "coldstart_trials",
           "wrong_map_trials", "calibration_candidates", "plot_coldstart"]

#: 640 x 480, f = 500 px, radial distortion (the front-end's benchmark camera).
COLDSTART_CAMERA = PinholeCamera.from_params(500.0, 500.0, 319.5, 239.5, 640, 480, dist=(-0.1, 0.02, 0.0, 0.0, 0.0))


@dataclass(frozen=True)
class ColdStartWindow:
    """A simulated window: ``events`` of ``line_map`` seen by ``camera`` along ``trajectory``."""

    events: EventArray
    camera: PinholeCamera
    line_map: LineMap
    trajectory: Any
    line_index: np.ndarray  # (N,) row of the segment that caused each event, -1 clutter


def coldstart_window(seed: int, n_lines: int, kind: str = "3d", *, speed: float = 200.0, duration: float = 0.01,
                     pixel_noise: float = 1.0, clutter: float = 0.2, camera: PinholeCamera | None = None
                     ) -> ColdStartWindow:
    """Events over ``duration`` s (centred 50 ms into a 100 ms random trajectory at peak ``speed`` deg/s)
    of a random map of ``n_lines`` segments (``kind`` "3d" or "planar", size 1, camera ~1.4 m away),
    ``pixel_noise`` px, ``clutter`` fraction of uniform clutter events."""
    from ..simulate import event_stream, random_line_map, random_trajectory
    cam = camera if camera is not None else COLDSTART_CAMERA
    rng = np.random.default_rng(seed)
    m = random_line_map(rng, n_lines, kind)
    tr = random_trajectory(rng, 0.1, speed, look_at=m, t0=100.0)
    s = event_stream(rng, m, tr, cam, t_start=100.05 - duration / 2, t_end=100.05 + duration / 2,
                     pixel_noise=pixel_noise, clutter_fraction=clutter)
    return ColdStartWindow(s.events, cam, m, tr, s.line_index)


def pose_errors(pose: Pose, truth: Pose, line_map: LineMap) -> tuple[float, float, float]:
    """Rotation error (deg), camera-centre error (map unit) and that error over the true camera's
    distance to the map's centroid."""
    rot = float(np.degrees(np.linalg.norm(so3_log(pose.R @ truth.R.T))))
    c, c_true = -pose.R.T @ pose.t, -truth.R.T @ truth.t
    err = float(np.linalg.norm(c - c_true))
    return rot, err, err / float(np.linalg.norm(c_true - line_map.centroid()))


def _row(win: ColdStartWindow, res: Any, **extra: Any) -> dict[str, Any]:
    row = dict(found=res.found, time_ms=1e3 * res.time_s, detections=res.detections, triples=res.triples,
               hypotheses=res.hypotheses, verified=res.verified, n_events=res.n_events,
               explained=res.events_explained, detected_explained=res.detected_explained,
               lines_matched=res.lines_matched, coverage=res.coverage, rot_deg=np.nan, pos_rel=np.nan,
               search_cpu_ms=1e3 * res.detail.get("timing", {}).get("search_verify_cpu", 0.0), reason=res.reason,
               **extra)
    if res.found:
        rot, _, rel = pose_errors(res.pose, win.trajectory.pose_at(res.t0), win.line_map)
        row.update(rot_deg=rot, pos_rel=rel)
    row["right"] = bool(res.found and row["rot_deg"] <= 1.0 and row["pos_rel"] <= 0.02)
    row["wrong"] = bool(res.found and not row["right"])
    return row


def coldstart_trials(n: int, map_sizes: Any = (10, 20, 30, 50), kinds: Any = ("3d", "planar"), fast: bool = False,
                     *, speed: float = 200.0, clutter: float = 0.2, pixel_noise: float = 1.0, seed0: int = 0,
                     options: Any = None, progress: bool = False) -> Any:
    """``n`` seeded trials per (map size, kind): one row each (pandas DataFrame).

    Columns: ``kind, n_lines, seed, found, right, wrong, rot_deg, pos_rel, time_ms, cpu_ms,
    search_cpu_ms, detections, triples, hypotheses, verified, n_events, explained,
    detected_explained, lines_matched, coverage, reason``. ``fast`` caps ``n`` at 3. The first call
    in a process loads the compiled kernels (not counted: one untimed warm-up trial runs first).
    """
    import pandas as pd

    from ..frontend import cold_start
    n = min(int(n), 3) if fast else int(n)
    w = coldstart_window(10_000, 10, "3d")
    cold_start(w.events, w.camera, w.line_map, options=options)  # warm-up
    rows = []
    grid = [(k, L, s) for k in kinds for L in map_sizes for s in range(seed0, seed0 + n)]
    it: Any = grid
    if progress:
        from tqdm.auto import tqdm
        it = tqdm(grid, desc="cold start")
    for kind, L, seed in it:
        win = coldstart_window(seed, L, kind, speed=speed, clutter=clutter, pixel_noise=pixel_noise)
        cpu = time.process_time()
        res = cold_start(win.events, win.camera, win.line_map, rng=np.random.default_rng(seed), options=options)
        rows.append(_row(win, res, kind=kind, n_lines=L, seed=seed, cpu_ms=1e3 * (time.process_time() - cpu)))
    return pd.DataFrame(rows)


def wrong_map_trials(n: int, map_sizes: Any = (10, 20, 50), kinds: Any = ("3d", "planar"), fast: bool = False, *,
                     seed0: int = 0, options: Any = None) -> Any:
    """Events of one random map given with another random map of the same kind and size (and, every
    other trial, clutter only): every row must be ``found == False``. Columns as
    :func:`coldstart_trials` plus ``case`` ("other map" or "clutter only")."""
    import pandas as pd

    from ..frontend import cold_start
    from ..simulate import random_line_map
    n = min(int(n), 3) if fast else int(n)
    rows = []
    for kind in kinds:
        for L in map_sizes:
            for seed in range(seed0, seed0 + n):
                win = coldstart_window(seed, L, kind)
                other = random_line_map(np.random.default_rng(seed + 7_919), L, kind)
                ev, case = win.events, "other map"
                if seed % 2:
                    ev, case = ev.select(np.flatnonzero(win.line_index < 0)), "clutter only"
                res = cold_start(ev, win.camera, other, rng=np.random.default_rng(seed), options=options)
                rows.append(dict(kind=kind, n_lines=L, seed=seed, case=case, found=res.found,
                                 time_ms=1e3 * res.time_s, verified=res.verified, explained=res.events_explained,
                                 detected_explained=res.detected_explained, lines_matched=res.lines_matched,
                                 coverage=res.coverage, reason=res.reason))
    return pd.DataFrame(rows)


def calibration_candidates(n: int, map_sizes: Any = (10, 20, 50), kinds: Any = ("3d", "planar"), fast: bool = False,
                           *, other_map: bool = False, time_budget: float = 0.3, seed0: int = 0) -> Any:
    """The raw-event statistics of every hypothesis the search verifies, with acceptance disabled
    (``min_lines`` out of reach, so the search runs for ``time_budget`` CPU seconds per window).

    One row per hypothesis (before refinement, ``matched`` >= 0, and after, ``matched == -1``):
    ``kind, n_lines, seed, explained, detected_explained, lines, coverage, tight`` (the fraction of
    the events on detected segments within half the verification distance), ``rot_deg``, ``pos_rel``
    (against the truth; NaN with ``other_map``: every hypothesis is then wrong), ``right``.
    """
    import pandas as pd

    from ..frontend import ColdStartOptions, cold_start
    from ..simulate import random_line_map
    n = min(int(n), 2) if fast else int(n)
    opt = ColdStartOptions(min_lines=10**9, time_budget=time_budget, cpu_clock=True)
    rows = []
    for kind in kinds:
        for L in map_sizes:
            for seed in range(seed0, seed0 + n):
                win = coldstart_window(seed, L, kind)
                m = random_line_map(np.random.default_rng(seed + 7_919), L, kind) if other_map else win.line_map
                res = cold_start(win.events, win.camera, m, options=opt, return_candidates=True)
                cands = res.detail.get("candidates", np.zeros((0, 7)))
                for st, pose in zip(cands, res.detail.get("candidate_poses", [])):
                    rot = rel = np.nan
                    if not other_map:
                        rot, _, rel = pose_errors(pose, win.trajectory.pose_at(res.t0), win.line_map)
                    rows.append(dict(kind=kind, n_lines=L, seed=seed, explained=st[0], detected_explained=st[1],
                                     lines=int(st[2]), coverage=st[3], matched=int(st[4]), tight=st[6],
                                     rot_deg=rot, pos_rel=rel, right=bool(rot <= 1.0 and rel <= 0.02)))
    return pd.DataFrame(rows)


def plot_coldstart(df: Any) -> Figure:
    """Success / not found / wrong (%) and median and 90th-percentile time (ms) per map size and kind.

    Parameters
    ----------
    df : pandas.DataFrame
        From :func:`coldstart_trials` (columns ``kind, n_lines, right, found, wrong, time_ms``).
    """
    missing = [c for c in ("kind", "n_lines", "right", "found", "wrong", "time_ms") if c not in df.columns]
    if missing:
        raise ValueError(f"plot_coldstart: df lacks the columns {missing}")
    fig = Figure(figsize=(10, 3.8))
    ax1, ax2 = fig.subplots(1, 2)
    colours = {"3d": "#1f77b4", "planar": "#d62728"}
    for kind, g in df.groupby("kind"):
        agg = g.groupby("n_lines").agg(right=("right", "mean"), found=("found", "mean"), wrong=("wrong", "mean"),
                                       t50=("time_ms", "median"), t90=("time_ms", lambda x: np.percentile(x, 90)),
                                       n=("right", "size"))
        c = colours.get(kind, "k")
        ax1.plot(agg.index, 100 * agg.right, "o-", color=c, label=f"{kind}: right")
        ax1.plot(agg.index, 100 * (1 - agg.found), "s--", color=c, alpha=0.6, label=f"{kind}: not found")
        ax1.plot(agg.index, 100 * agg.wrong, "x:", color=c, label=f"{kind}: wrong (found)")
        ax2.plot(agg.index, agg.t50, "o-", color=c, label=f"{kind}: median")
        ax2.plot(agg.index, agg.t90, "^--", color=c, alpha=0.6, label=f"{kind}: 90th pct")
    ax1.axhline(95, color="grey", lw=0.8, ls=":")
    ax1.set(xlabel="map segments", ylabel="% of trials", ylim=(-3, 103),
            title=f"cold start ({int(df.groupby(['kind', 'n_lines']).size().min())}+ trials per point)")
    ax2.axhline(200, color="grey", lw=0.8, ls=":")
    ax2.set(xlabel="map segments", ylabel="wall time per attempt [ms]", yscale="log", title="time")
    for ax in (ax1, ax2):
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig
