"""Figures of the renderer: its texture, the rendered sequence, events with the map overlaid.

Every figure is labelled :data:`~.model.LABEL` (or "real events") and returned, never shown.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ...camera import PinholeCamera
from ...geometry import Pose
from ...io import EcdRecording, EventArray
from .model import LABEL, RenderParams, render_trajectory
from .texture import PlaneTexture

if TYPE_CHECKING:
    from ..wallmap import WallMap

__all__ = ["texture_figure", "sequence_figure", "event_frame_figure"]


def texture_figure(texture: PlaneTexture) -> Any:
    """The wall texture (metres on the plane) and how many sharp frames saw each texel."""
    import matplotlib.pyplot as plt

    Ht, Wt = texture.image.shape
    ext = (-0.5 * texture.texel_size, (Wt - 0.5) * texture.texel_size,
           (Ht - 0.5) * texture.texel_size, -0.5 * texture.texel_size)
    fig, ax = plt.subplots(1, 2, figsize=(12, 5), layout="constrained")
    im = ax[0].imshow(texture.image, cmap="gray", vmin=0, vmax=1.2, extent=ext)
    ax[0].set_title(f"wall texture from {texture.frame_indices.size} frames (linear intensity, white = 1)",
                    fontsize=10)
    fig.colorbar(im, ax=ax[0], shrink=0.8)
    im = ax[1].imshow(texture.coverage, cmap="viridis", extent=ext)
    ax[1].set_title("sharp frames per texel (0: blurrier frames or inpainted)", fontsize=10)
    fig.colorbar(im, ax=ax[1], shrink=0.8)
    for a in ax:
        a.set_xlabel("e1 (m)")
        a.set_ylabel("e2 (m)")
    fig.suptitle(f"Texture of the wall plane used for the {LABEL}")
    return fig


def sequence_figure(rec: EcdRecording, rendered: EventArray, bin_width: float = 0.05) -> Any:
    """Rendered event rate over time beside the ground-truth rotation speed (and the real slice)."""
    import matplotlib.pyplot as plt

    if len(rendered) == 0:
        raise ValueError("rendered has no events")
    t0, t1 = float(rendered.t[0]), float(rendered.t[-1])
    nb = max(1, int(round((t1 - t0) / bin_width)))
    edges = np.linspace(t0, t1, nb + 1)
    rate = np.histogram(rendered.t, edges)[0] / np.diff(edges)
    fig, ax = plt.subplots(figsize=(12, 4), layout="constrained")
    ax.stairs(rate / 1e3, edges, label=LABEL, color="C1")
    real = rec.events.between(t0, t1)
    if len(real):
        re = edges[edges <= real.t[-1] + bin_width]
        if re.size >= 2:
            ax.stairs(np.histogram(real.t, re)[0] / np.diff(re) / 1e3, re, label="real events", color="C0")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("events (k/s)")
    ax2 = ax.twinx()
    tt = np.linspace(t0, t1, max(50, nb))
    ax2.plot(tt, rec.trajectory.angular_speed_deg(tt), color="k", lw=0.8, alpha=0.6,
             label="ground-truth rotation speed")
    ax2.set_ylabel("rotation speed (deg/s)")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="upper left", fontsize=8)
    ax.set_title(f"{LABEL.capitalize()} (not real events): {len(rendered):,} events over "
                 f"[{t0:.2f}, {t1:.2f}] s")
    return fig


def event_frame_figure(rec: EcdRecording, events: EventArray, t_center: float, window: float = 0.005,
                       wmap: WallMap | None = None, rendered: bool = True, ax: Any = None) -> Any:
    """Events of ``[t_center - window/2, t_center + window/2]`` (ON red, OFF blue, sensor pixels) with
    the map's segments projected (with distortion) at the ground-truth pose of ``t_center``.

    ``rendered`` puts the label *rendered events along the real trajectory* in the title (True) or
    says *real events* (False). Returns the figure.
    """
    import matplotlib.pyplot as plt

    cam: PinholeCamera = rec.camera
    ev = events.between(t_center - window / 2, t_center + window / 2)
    img = np.ones((cam.height, cam.width, 3))
    on = ev.p == 1
    img[ev.y[on], ev.x[on]] = (0.85, 0.1, 0.1)
    img[ev.y[~on], ev.x[~on]] = (0.1, 0.2, 0.9)
    if ax is None:
        fig, ax = plt.subplots(figsize=(6.4, 5), layout="constrained")
    else:
        fig = ax.figure
    ax.imshow(img, interpolation="nearest")
    if wmap is not None and np.asarray(wmap.segments).size:
        traj = render_trajectory(rec, wmap, RenderParams(pose_smoothing=0.0))  # GT (+ map's camera offset)
        R, t = traj.poses_at(np.array([float(np.clip(t_center, *traj.time_range))]))
        pose = Pose(R[0], t[0])
        seg = np.asarray(wmap.segments)
        s = np.linspace(0.0, 1.0, 40)
        X = seg[:, :1, :] + s[None, :, None] * (seg[:, 1:2, :] - seg[:, :1, :])  # (K, 40, 3)
        Xc = pose.transform(X)
        uv = np.where((Xc[..., 2:3] > 1e-6), cam.project(np.where(Xc[..., 2:3] > 1e-6, Xc, 1.0)), np.nan)
        for k in range(uv.shape[0]):
            ax.plot(uv[k, :, 0], uv[k, :, 1], "-", color="limegreen", lw=0.9, alpha=0.9)
    ax.set_xlim(-0.5, cam.width - 0.5)
    ax.set_ylim(cam.height - 0.5, -0.5)
    speed = float(rec.trajectory.angular_speed_deg(np.array([np.clip(t_center, *rec.trajectory.time_range)]))[0])
    what = LABEL if rendered else "real events"
    ax.set_title(f"{what}\n{len(ev):,} events in {1e3 * window:.0f} ms at t = {t_center:.3f} s "
                 f"({speed:.0f} deg/s); map at the GT pose", fontsize=9)
    ax.set_axis_off()
    return fig
