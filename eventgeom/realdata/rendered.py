"""The tracker on *rendered events along the real trajectory* (never real events), scored exactly.

:func:`read_rendered` reads a folder written by ``python -m eventgeom realdata render`` (it refuses one whose
sidecar does not say "rendered") with the renderer's own trajectory (the smoothed ground truth with the map's
camera offset: the poses the events were made from). :func:`track_rendered` runs :func:`eventgeom.track` from
the true pose at the first window and scores every window against that trajectory (rotation in degrees,
camera centre in cm, ω and v in % of the true ones, angular speed); :func:`speed_bins` summarises per speed bin
and :func:`fig_rendered_track` draws error against time and against speed. Poses map world to camera.
Measurements: ``notes/realdata-rendered.md``.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..io import EcdRecording, EventArray, Trajectory

__all__ = ["RenderedStream", "read_rendered", "track_rendered", "speed_bins", "fig_rendered_track",
           "SPEED_EDGES", "RENDERED_LABEL"]

Array = NDArray[np.float64]

#: What every rendered folder, table and figure is called.
RENDERED_LABEL = "rendered events along the real trajectory"
#: Angular-speed bin edges (deg/s) of :func:`speed_bins`.
SPEED_EDGES = (0.0, 50.0, 100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 1000.0)


@dataclass(frozen=True)
class RenderedStream:
    """Rendered events with the trajectory they were rendered along.

    Attributes
    ----------
    events : EventArray
        Sensor pixels, absolute seconds (the recording's clock).
    trajectory : Trajectory
        The renderer's poses (world to camera through :meth:`~eventgeom.io.Trajectory.poses_at`).
    meta : dict
        The sidecar ``events.json`` (render parameters, seed, wall plane, camera offset).
    """

    events: EventArray
    trajectory: Trajectory
    meta: dict


def read_rendered(folder: str | Path, rec: EcdRecording, wmap: Any, *, t_start: float | None = None,
                  t_end: float | None = None) -> RenderedStream:
    """Read ``folder/events.txt`` (optionally ``[t_start, t_end)``) and rebuild the renderer's trajectory.

    Raises
    ------
    FileNotFoundError
        No ``events.txt`` or ``events.json`` in ``folder``.
    ValueError
        The sidecar does not label the events as rendered, or its camera offset differs from the map's.
    """
    from ..io.ecd import read_events
    from .render.model import RenderParams, render_trajectory

    folder = Path(folder)
    side = folder / "events.json"
    if not side.is_file() or not (folder / "events.txt").is_file():
        raise FileNotFoundError(f"{folder}: no events.txt + events.json (write them with `python -m eventgeom "
                                "realdata render --out DIR`)")
    meta = json.loads(side.read_text())
    if meta.get("label") != RENDERED_LABEL:
        raise ValueError(f"{side}: label {meta.get('label')!r} is not {RENDERED_LABEL!r}; refusing to score "
                         "events of unknown origin against the renderer's trajectory")
    off = np.asarray(meta.get("camera_offset_m", np.zeros(3)), float)
    if not np.allclose(off, np.asarray(getattr(wmap, "camera_offset", np.zeros(3)), float), atol=1e-9):
        raise ValueError(f"{side}: rendered with camera offset {off.tolist()}, the map has "
                         f"{np.asarray(wmap.camera_offset).tolist()}: not the same map")
    smoothing = float(meta.get("render_params", {}).get("pose_smoothing", RenderParams().pose_smoothing))
    traj = render_trajectory(rec, wmap, RenderParams(pose_smoothing=smoothing))
    ev = read_events(folder / "events.txt", t_start=t_start, t_end=t_end)
    return RenderedStream(ev, traj, meta)


def _rel_pct(x: Array, ref: Array) -> Array:
    return 100.0 * np.linalg.norm(x - ref, axis=1) / np.maximum(np.linalg.norm(ref, axis=1), 1e-12)


def track_rendered(stream: RenderedStream, camera: Any, line_map: Any, window: float, *, options: Any = None,
                   progress: bool = False) -> tuple[Any, Any]:
    """:func:`eventgeom.track` over ``stream`` from the renderer's pose and velocity at the first event.

    Returns
    -------
    track : Track
    table : DataFrame
        One row per window: ``time`` (s), ``status`` (tracked, reinitialised, coasting, lost), ``reason`` (the
        track's whole status), ``method``, ``n_events``, ``n_used``, ``n_lines``,
        ``speed_deg_s`` (the renderer's angular speed), ``rot_deg``, ``centre_cm`` (camera-centre error),
        ``omega_pct``, ``v_pct`` (against the renderer's velocity), ``elapsed_s``; errors NaN where lost.
        ``table.attrs``: ``events``, ``cpu_s``, ``wall_s``, ``events_per_s`` (CPU), ``label``.
    """
    import pandas as pd

    from .. import track
    from .pipeline import pose_errors

    ev = stream.events
    if len(ev) == 0:
        raise ValueError("track_rendered: no events in the stream")
    traj = stream.trajectory
    t_first = float(ev.t[0])
    cpu, wall = time.process_time(), time.perf_counter()
    tr = track(ev, camera, line_map, initial_pose=traj.pose_at(t_first),
               initial_velocity=traj.velocity_at(t_first, smoothing=0.01), window=window, options=options,
               progress=progress, t_start=t_first)
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    ts = np.asarray(tr.times, float)
    lo, hi = traj.time_range
    inside = (ts >= lo) & (ts <= hi)
    n = ts.size
    rot, cen, wp, vp, speed = (np.full(n, np.nan) for _ in range(5))
    if inside.any():
        tin = ts[inside]
        Rg, tg = traj.poses_at(tin)
        rot[inside], cen[inside] = pose_errors(tr.R[inside], tr.t[inside], Rg, tg)
        wg, vg = traj.velocities_at(tin, smoothing=0.01)
        wp[inside], vp[inside] = _rel_pct(tr.omega[inside], wg), _rel_pct(tr.v[inside], vg)
        speed[inside] = traj.angular_speed_deg(tin, half_window=0.005)
    table = pd.DataFrame(dict(time=ts, status=[s.split(":")[0] for s in tr.status], reason=list(tr.status),
                              method=list(tr.method),
                              n_events=tr.n_events, n_used=tr.n_used, n_lines=tr.n_lines, speed_deg_s=speed,
                              rot_deg=rot, centre_cm=cen, omega_pct=wp, v_pct=vp, elapsed_s=tr.elapsed_s))
    table.attrs.update(events=len(ev), cpu_s=cpu, wall_s=wall, events_per_s=len(ev) / max(cpu, 1e-9),
                       label=RENDERED_LABEL, window=float(window))
    return tr, table


def speed_bins(table: Any, edges: tuple[float, ...] = SPEED_EDGES) -> Any:
    """Per angular-speed bin: windows, medians of ``rot_deg``, ``centre_cm``, ``omega_pct``, ``v_pct`` (over the
    windows with a pose), the fraction of windows tracked (a measured pose), and of gross failures (> 5 deg)."""
    import pandas as pd

    rows = []
    for a, b in zip(edges[:-1], edges[1:]):
        g = table[(table["speed_deg_s"] >= a) & (table["speed_deg_s"] < b)]
        if not len(g):
            continue
        has = g["rot_deg"].notna()
        rows.append(dict(speed=f"{a:.0f}-{b:.0f}", windows=len(g), tracked=float(np.mean(g["status"] != "lost")),
                         measured=float(np.mean(g["method"].isin(("local", "robust", "cold start")))),
                         rot_deg=float(g.loc[has, "rot_deg"].median()) if has.any() else np.nan,
                         centre_cm=float(g.loc[has, "centre_cm"].median()) if has.any() else np.nan,
                         omega_pct=float(g.loc[has, "omega_pct"].median()) if has.any() else np.nan,
                         v_pct=float(g.loc[has, "v_pct"].median()) if has.any() else np.nan,
                         gross=float(np.mean(g.loc[has, "rot_deg"] > 5.0)) if has.any() else np.nan))
    return pd.DataFrame(rows).set_index("speed") if rows else pd.DataFrame()


def fig_rendered_track(table: Any) -> Any:
    """Rotation and camera-centre error against time (with the angular speed) and against speed."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(15, 3.8))
    t = table["time"].to_numpy()
    ax[0].plot(t, table["rot_deg"], ".", ms=2, label="rotation error (deg)")
    ax[0].plot(t, table["centre_cm"], ".", ms=2, label="camera-centre error (cm)")
    ax[0].set_yscale("log")
    ax[0].set_xlabel("time (s)")
    ax[0].legend(loc="upper left", fontsize=8)
    tw = ax[0].twinx()
    tw.plot(t, table["speed_deg_s"], "k-", lw=0.5, alpha=0.4)
    tw.set_ylabel("angular speed (deg/s)")
    for k, (col, lab) in enumerate((("rot_deg", "rotation error (deg)"), ("centre_cm", "camera-centre error (cm)"))):
        a = ax[1 + k]
        a.plot(table["speed_deg_s"], table[col], ".", ms=2, alpha=0.5)
        a.set_yscale("log")
        a.set_xlabel("angular speed (deg/s)")
        a.set_ylabel(lab)
    at = table.attrs
    med_ms = 1e3 * float(np.median(np.diff(t))) if len(t) > 1 else np.nan
    fig.suptitle(f"tracker on {RENDERED_LABEL} (NOT real events): {at.get('events', 0):,} events, windows "
                 f"<= {1e3 * at.get('window', np.nan):.0f} ms (median {med_ms:.1f} ms), median "
                 f"{table['n_lines'].median():.0f} lines and {table['n_used'].median():.0f} events used per window",
                 fontsize=10)
    fig.tight_layout()
    return fig
