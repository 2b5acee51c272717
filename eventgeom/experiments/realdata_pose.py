"""Figures of the per-window pose on the real events (``eventgeom.realdata.pipeline``; notebook ``21``).

Every function returns a :class:`matplotlib.figure.Figure` (never shows it). Errors are against the
interpolated ground truth with the map's camera offset: rotation in degrees, camera centre in cm. Every
caption names the lines and events used per window (medians). :func:`save_figures` writes
``real_pose_*.png``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..io import EcdRecording
from ..realdata.pipeline import PoseRun, ground_truth_reference
from ..realdata.wallmap import WallMap, project_points

__all__ = ["TARGETS", "fig_events_at_estimate", "fig_error_vs_time", "fig_window_sizes", "tracker_curve",
           "save_figures"]

#: Median targets per window length (ms): (rotation deg, camera centre cm).
TARGETS = {20.0: (0.65, 1.0), 50.0: (0.55, 0.8)}
_COLOURS = {"abs_lin": "tab:blue", "abs_pol": "tab:orange", "refined": "tab:green", "robust": "tab:red",
            "joint": "tab:purple", "tracker": "tab:brown"}


def _used(run: PoseRun, m: int) -> str:
    ok = run.ok[m] if run.ok[m].any() else np.ones(run.t0.size, bool)
    return (f"{np.median(run.lines[m, ok]):.0f} lines, {np.median(run.events[m, ok]):.0f} events per window with a "
            "pose (median)")


def fig_events_at_estimate(rec: EcdRecording, wmap: WallMap, run: PoseRun, method: str = "refined",
                           window: int | None = None) -> Any:
    """The real events of one window (undistorted pixels; red ON, blue OFF) with the map projected at the
    method's estimate (cyan) and at the ground truth (dashed yellow). Default window: the one with an estimate
    that used the most events."""
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    m = run.method_index(method)
    kept = np.flatnonzero(run.ok[m])
    if kept.size == 0:
        raise ValueError(f"method {method!r} has no estimate in this run")
    i = int(kept[np.argmax(run.events[m, kept])]) if window is None else int(window)
    if not run.ok[m, i]:
        raise ValueError(f"window {i} has no estimate of {method!r}")
    ev = rec.events.between(run.t0[i] - run.width / 2, run.t0[i] + run.width / 2)
    cam = rec.camera
    uv = cam.undistort_pixels(np.stack([np.asarray(ev.x, float), np.asarray(ev.y, float)], axis=1))
    seg = wmap.segments[None]
    p_est = project_points(cam.K, run.R[m, i][None], run.t[m, i][None], seg)[0]
    p_gt = project_points(cam.K, run.R_gt[i][None], run.t_gt[i][None], seg)[0]
    fig, ax = plt.subplots(figsize=(6.4, 5.2))
    ax.set_facecolor("0.15")
    on = np.asarray(ev.p) > 0
    ax.scatter(uv[on, 0], uv[on, 1], s=4, c="tab:red", label="ON events")
    ax.scatter(uv[~on, 0], uv[~on, 1], s=4, c="tab:blue", label="OFF events")
    for p, style in ((p_gt, dict(colors="yellow", linestyles="--", linewidths=0.8, label="ground truth")),
                     (p_est, dict(colors="cyan", linewidths=1.0, label=f"{method} estimate"))):
        good = np.all(np.isfinite(p), axis=(1, 2))
        ax.add_collection(LineCollection(p[good], **style))
    ax.set_xlim(-0.5, cam.width - 0.5)
    ax.set_ylim(cam.height - 0.5, -0.5)
    ax.set_aspect("equal")
    ax.legend(loc="lower left", fontsize=7)
    ax.set_title(f"real events {run.t0[i] - run.width / 2:.3f}-{run.t0[i] + run.width / 2:.3f} s "
                 f"({run.association} association, {1000 * run.width:g} ms)\n"
                 f"{method}: {run.rot_deg[m, i]:.2f} deg, {run.centre_cm[m, i]:.2f} cm; "
                 f"{run.lines[m, i]} lines, {run.events[m, i]} events", fontsize=9)
    fig.tight_layout()
    return fig


def fig_error_vs_time(rec: EcdRecording, wmap: WallMap, run: PoseRun, extra: dict[str, Any] | None = None) -> Any:
    """Rotation and camera-centre error per window for each method, beside the ground truth's own
    roughness (its 5 ms jitter) and a pose held still at the first window's ground truth.

    ``extra``: optional ``{label: (times (N,), rot_deg (N,), centre_cm (N,))}`` drawn too (e.g. a tracker).
    """
    import matplotlib.pyplot as plt

    ref = ground_truth_reference(rec.with_camera_offset(wmap.camera_offset), run.t0)
    fig, ax = plt.subplots(1, 2, figsize=(13, 4.2), sharex=True)
    for m, name in enumerate(run.methods):
        ok = run.ok[m]
        c = _COLOURS.get(name)
        ax[0].plot(run.t0[ok], run.rot_deg[m, ok], ".-", color=c, lw=0.8, ms=4,
                   label=f"{name} (median {np.median(run.rot_deg[m, ok]) if ok.any() else np.nan:.2f})")
        ax[1].plot(run.t0[ok], run.centre_cm[m, ok], ".-", color=c, lw=0.8, ms=4,
                   label=f"{name} (median {np.median(run.centre_cm[m, ok]) if ok.any() else np.nan:.2f})")
    for label, (tt, rd, cc) in (extra or {}).items():
        col = _COLOURS.get(label.split(" ")[0], "k")
        ax[0].plot(tt, rd, "s-", color=col, lw=0.8, ms=3, label=f"{label}, {len(tt)} windows with a pose")
        ax[1].plot(tt, cc, "s-", color=col, lw=0.8, ms=3, label=f"{label}, {len(tt)} windows with a pose")
    ax[0].plot(run.t0, ref["jitter_deg"], "k:", lw=1.2, label="ground-truth jitter (5 ms steps)")
    ax[0].plot(run.t0, ref["still_deg"], color="gray", lw=1.5, alpha=0.6, label="pose held still")
    ax[1].plot(run.t0, ref["still_cm"], color="gray", lw=1.5, alpha=0.6, label="pose held still")
    ax[0].set_ylabel("rotation error (deg)")
    ax[0].set_yscale("log")
    ax[1].set_yscale("log")
    ax[1].set_ylabel("camera-centre error (cm)")
    ax[0].set_ylim(bottom=0.01)
    ax[1].set_ylim(bottom=0.05)
    for a in ax:
        a.set_xlabel("time (s)")
        a.set_yscale("log")
        a.grid(alpha=0.3, which="both")
        a.legend(fontsize=7, ncol=2)
    m0 = run.method_index("refined") if "refined" in run.methods else 0
    fig.suptitle(f"Real events, {1000 * run.width:g} ms windows, {run.association} association: error against "
                 f"the motion capture ({_used(run, m0)}; {run.t0.size} windows)", fontsize=10)
    fig.tight_layout()
    return fig


def fig_window_sizes(runs: list[PoseRun]) -> Any:
    """Median rotation and camera-centre error against the window length, per method and association,
    with the targets (crosses) and the lines / events used per window on the axis labels."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullLocator

    fig, ax = plt.subplots(1, 2, figsize=(13, 4.2))
    assocs = sorted({r.association for r in runs}, key=["truth", "frontend", "cold"].index)
    widths = sorted({1000 * r.width for r in runs})
    for a_i, assoc in enumerate(assocs):
        rs = sorted([r for r in runs if r.association == assoc], key=lambda r: r.width)
        for name in rs[0].methods:
            x, rot, cen = [], [], []
            for r in rs:
                m = r.method_index(name)
                ok = r.ok[m]
                x.append(1000 * r.width)
                rot.append(np.median(r.rot_deg[m, ok]) if ok.any() else np.nan)
                cen.append(np.median(r.centre_cm[m, ok]) if ok.any() else np.nan)
            style = ("o-", "s--", "^:")[a_i % 3]
            ax[0].plot(x, rot, style, color=_COLOURS.get(name), label=f"{name}, {assoc}")
            ax[1].plot(x, cen, style, color=_COLOURS.get(name), label=f"{name}, {assoc}")
    for w, (tr, tc) in TARGETS.items():
        ax[0].plot([w], [tr], "kx", ms=10, mew=2)
        ax[1].plot([w], [tc], "kx", ms=10, mew=2)
    r0 = sorted([r for r in runs if r.association == assocs[0]], key=lambda r: r.width)
    labels = []
    for w in widths:
        match = [r for r in r0 if abs(1000 * r.width - w) < 1e-9]
        if match:
            r = match[0]
            m = r.method_index("refined") if "refined" in r.methods else 0
            ok = r.ok[m] if r.ok[m].any() else np.ones(r.t0.size, bool)
            labels.append(f"{w:g} ms\n{np.median(r.lines[m, ok]):.0f} L / {np.median(r.events[m, ok]):.0f} ev")
        else:
            labels.append(f"{w:g} ms")
    for a, yl in zip(ax, ("median rotation error (deg)", "median camera-centre error (cm)")):
        a.set_xscale("log")
        a.set_yscale("log")
        a.xaxis.set_minor_locator(NullLocator())
        a.set_xticks(widths)
        a.set_xticklabels(labels, fontsize=8)
        a.set_ylabel(yl)
        a.grid(alpha=0.3, which="both")
    ax[0].legend(fontsize=7, ncol=2)
    fig.suptitle("Real events: median error per window length (x: targets; lines / events per window of the "
                 f"refined method, {assocs[0]} association)", fontsize=10)
    fig.tight_layout()
    return fig


def tracker_curve(tr: Any) -> tuple[Any, Any, Any]:
    """``(times, rot_deg, centre_cm)`` of a :class:`~eventgeom.realdata.pipeline.TrackerRun` where it has a pose."""
    ok = np.isfinite(tr.rot_deg)
    return np.asarray(tr.track.times)[ok], tr.rot_deg[ok], tr.centre_cm[ok]


def save_figures(rec: EcdRecording, wmap: WallMap, runs: list[PoseRun], out: Any, dpi: int = 110,
                 trackers: list[Any] | None = None) -> list[Path]:
    """Write ``real_pose_window_sizes.png``, ``real_pose_error_<assoc>_<ms>ms.png`` (with the tracker runs of
    the same window length, if given) and ``real_pose_events_<assoc>_<ms>ms.png`` (the refined estimate) into
    ``out``; returns the paths."""
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []

    def save(fig: Any, name: str) -> None:
        p = out / f"{name}.png"
        fig.savefig(p, dpi=dpi)
        plt.close(fig)
        paths.append(p)

    save(fig_window_sizes(runs), "real_pose_window_sizes")
    for r in runs:
        tag = f"{r.association}_{1000 * r.width:g}ms"
        extra = {f"tracker ({tr.start})": tracker_curve(tr) for tr in (trackers or [])
                 if abs(tr.width - r.width) < 1e-9 and r.association == ("cold" if tr.start == "cold" else "frontend")}
        save(fig_error_vs_time(rec, wmap, r, extra), f"real_pose_error_{tag}")
        method = "refined" if "refined" in r.methods else r.methods[0]
        if r.ok[r.method_index(method)].any():
            save(fig_events_at_estimate(rec, wmap, r, method), f"real_pose_events_{tag}")
    return paths
