"""Figures of the real ``ecd_shapes_rotation`` data with the wall map (notebook ``20_real_data``).

Every function returns a :class:`matplotlib.figure.Figure` (never shows it). Pixels are undistorted
(the ideal pinhole camera with the calibration's ``K``); the map is projected at the interpolated
ground-truth pose (frames at ``+ FRAME_POSE_OFFSET``, events at their own time), moved by the map's
``camera_offset`` (:meth:`eventgeom.io.EcdRecording.with_camera_offset`). Edges drawn in orange have
fewer than ``min_events`` supporting real events (sheet borders, tape); edges in cyan have more.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..io import EcdRecording
from ..realdata.wallmap import (
    FRAME_POSE_OFFSET,
    TARGETS,
    WallMap,
    event_distances,
    frame_poses,
    held_out_errors,
    project_points,
    undistort_frame,
    validate_map,
)

__all__ = ["fig_frames_with_map", "fig_events_with_map", "fig_validation", "event_image"]


def _read(rec: EcdRecording, k: int) -> NDArray[np.uint8]:
    from ..io import read_frame

    return read_frame(rec.image_paths[int(k)])


def _draw_map(ax: Any, p: NDArray, support: NDArray, min_events: int, lw: float = 1.0) -> None:
    """Draw projected segments ``p`` (K, 2, 2) coloured by support."""
    from matplotlib.collections import LineCollection

    ok = np.all(np.isfinite(p), axis=(1, 2))
    strong = ok & (support >= min_events)
    weak = ok & ~strong
    ax.add_collection(LineCollection(p[strong], colors="cyan", linewidths=lw, label=f">= {min_events} events"))
    ax.add_collection(LineCollection(p[weak], colors="orange", linewidths=lw, label=f"< {min_events} events"))


def fig_frames_with_map(rec: EcdRecording, wmap: WallMap, frames: Any, min_events: int = 20, ncols: int = 3,
                        size: float = 3.2) -> Any:
    """Undistorted frames ``frames`` (indices) with the map projected at their ground-truth poses."""
    import matplotlib.pyplot as plt

    frames = np.atleast_1d(np.asarray(frames, dtype=np.int64))
    if frames.size == 0:
        raise ValueError("frames: need at least one frame index, found none")
    recc = rec.with_camera_offset(wmap.camera_offset)
    cam = rec.camera
    R, t = frame_poses(recc, frames)
    p = project_points(cam.K, R, t, np.broadcast_to(wmap.segments[None], (frames.size,) + wmap.segments.shape))
    ncols = min(ncols, frames.size)
    nrows = int(np.ceil(frames.size / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(size * ncols * 4 / 3, size * nrows), squeeze=False)
    for ax in axes.ravel()[frames.size:]:
        ax.axis("off")
    for i, (ax, k) in enumerate(zip(axes.ravel(), frames)):
        ax.imshow(undistort_frame(_read(rec, k), cam), cmap="gray", vmin=0, vmax=255)
        _draw_map(ax, p[i], wmap.support, min_events)
        ax.set_xlim(-0.5, cam.width - 0.5)
        ax.set_ylim(cam.height - 0.5, -0.5)
        ax.set_title(f"frame {k}, t = {rec.image_times[k]:.2f} s", fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    axes.ravel()[0].legend(loc="lower left", fontsize=7)
    fig.suptitle("Undistorted frames, wall map at the ground-truth pose (frame time + "
                 f"{1000 * FRAME_POSE_OFFSET:.0f} ms)", fontsize=10)
    fig.tight_layout()
    return fig


def event_image(rec: EcdRecording, events: Any = None) -> NDArray[np.float64]:
    """Signed event count per undistorted pixel (rounded), shape (height, width): +1 per ON event,
    -1 per OFF event."""
    ev = rec.events if events is None else events
    cam = rec.camera
    uv = cam.undistort_pixels(np.stack([np.asarray(ev.x, float), np.asarray(ev.y, float)], axis=1))
    ij = np.rint(uv).astype(np.int64)
    ok = (ij[:, 0] >= 0) & (ij[:, 0] < cam.width) & (ij[:, 1] >= 0) & (ij[:, 1] < cam.height)
    img = np.zeros((cam.height, cam.width))
    sign = np.where(np.asarray(ev.p)[ok] > 0, 1.0, -1.0)
    np.add.at(img, (ij[ok, 1], ij[ok, 0]), sign)
    return img


def fig_events_with_map(rec: EcdRecording, wmap: WallMap, events: Any = None, min_events: int = 20,
                        time: float | None = None) -> Any:
    """Left: event image of the real slice (undistorted) with the map projected at the ground-truth
    pose at ``time`` (default the middle of the slice). Right: every event coloured by its distance
    to the nearest segment (projected at its own time)."""
    import matplotlib.pyplot as plt

    ev = rec.events if events is None else events
    recc = rec.with_camera_offset(wmap.camera_offset)
    cam = rec.camera
    t_ev = np.asarray(ev.t, float)
    if time is None:
        time = float(0.5 * (t_ev.min() + t_ev.max()))
    lo, hi = rec.trajectory.time_range
    R, t = recc.trajectory.poses_at(np.array([np.clip(time, lo, hi)]))
    p = project_points(cam.K, R, t, wmap.segments[None])[0]
    img = event_image(rec, ev)
    near, _ = event_distances(recc, wmap, ev)
    uv = cam.undistort_pixels(np.stack([np.asarray(ev.x, float), np.asarray(ev.y, float)], axis=1))
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.6))
    v = max(1.0, float(np.percentile(np.abs(img[img != 0]), 95))) if np.any(img) else 1.0
    ax[0].imshow(img, cmap="seismic", vmin=-v, vmax=v)
    _draw_map(ax[0], p, wmap.support, min_events, lw=0.8)
    ax[0].set_title(f"real events {t_ev.min():.2f}-{t_ev.max():.2f} s (red ON, blue OFF), map at t = {time:.2f} s",
                    fontsize=9)
    order = np.argsort(near)
    sc = ax[1].scatter(uv[order, 0], uv[order, 1], s=1.5, c=np.minimum(near[order], 3.0), cmap="viridis_r")
    fig.colorbar(sc, ax=ax[1], label="distance to nearest map segment (px, clipped at 3)")
    ax[1].set_title(f"median {np.median(near):.2f} px, {100 * np.mean(near < 2):.1f} % within 2 px", fontsize=9)
    for a in ax:
        a.set_xlim(-0.5, cam.width - 0.5)
        a.set_ylim(cam.height - 0.5, -0.5)
        a.set_aspect("equal")
    ax[0].legend(loc="lower left", fontsize=7)
    fig.tight_layout()
    return fig


def fig_validation(rec: EcdRecording, wmap: WallMap, held_out_frames: Any = None,
                   validation: dict[str, Any] | None = None) -> Any:
    """Histograms of the held-out frame errors and the real events' distances with the validation
    targets, and each segment's event support."""
    import matplotlib.pyplot as plt

    v = validate_map(rec, wmap, held_out_frames) if validation is None else validation
    recc = rec.with_camera_offset(wmap.camera_offset)
    err, _ = held_out_errors(recc, wmap, v["held_out_frames"])
    near, _ = event_distances(recc, wmap)
    fig, ax = plt.subplots(1, 3, figsize=(14, 3.8))
    bins = np.linspace(0, 4, 41)
    ax[0].hist(np.minimum(err, 4), bins=bins, color="tab:blue")
    ax[0].axvline(v["held_out_median_px"], color="k", label=f"median {v['held_out_median_px']:.2f} px")
    ax[0].axvline(TARGETS["held_out_median_px"], color="r", ls="--", label="target <= 0.80")
    ax[0].set_xlabel("worse endpoint to nearest detected segment (px, clipped at 4)")
    ax[0].set_title(f"held-out frames ({len(v['held_out_frames'])} frames, {v['held_out_n']} segments)",
                    fontsize=9)
    ax[0].legend(fontsize=8)
    ax[1].hist(np.minimum(near, 4), bins=bins, color="tab:green")
    ax[1].axvline(v["events_median_px"], color="k", label=f"median {v['events_median_px']:.2f} px")
    ax[1].axvline(TARGETS["events_median_px"], color="r", ls="--", label="target <= 0.45")
    ax[1].axvline(2.0, color="gray", ls=":", label=f"{100 * v['events_within_2px']:.1f} % within 2 px (>= 92 %)")
    ax[1].set_xlabel("event to nearest projected segment (px, clipped at 4)")
    ax[1].set_title(f"real events, first 0.5 s ({v['n_events']})", fontsize=9)
    ax[1].legend(fontsize=8)
    sup = np.asarray(v["support"])
    order = np.argsort(-sup)
    ax[2].bar(np.arange(sup.size), sup[order], color=np.where(sup[order] >= 20, "tab:cyan", "tab:orange"))
    ax[2].set_xlabel("map segment (sorted)")
    ax[2].set_ylabel("events within 2 px")
    ax[2].set_title(f"event support of the {sup.size} segments", fontsize=9)
    fig.tight_layout()
    return fig
