"""Real events vs rendered events: rates, polarity balance, per-pixel counts, and a figure.

:func:`compare_streams` returns the statistics over the two streams' common time range;
:func:`comparison_figure` draws them. The rendered stream is :data:`~.model.LABEL`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ...camera import PinholeCamera
from ...io import EventArray
from .model import LABEL, Array

__all__ = ["compare_streams", "summary", "comparison_figure"]


def _event_image(ev: Any, width: int, height: int) -> Array:
    img = np.zeros(height * width)
    np.add.at(img, np.asarray(ev.y, np.int64) * width + np.asarray(ev.x, np.int64), 1.0)
    return img.reshape(height, width)


def compare_streams(real: EventArray, rendered: EventArray, camera: PinholeCamera,
                    t_range: tuple[float, float] | None = None, bin_width: float = 0.02,
                    blur_px: float = 2.0) -> dict[str, Any]:
    """Compare a real event stream with a rendered one over their common time range.

    Parameters
    ----------
    real, rendered : EventArray
        Sorted events (sensor pixels). ``rendered`` is *rendered events along the real
        trajectory*.
    camera : PinholeCamera
        Sensor size.
    t_range : (float, float), optional
        Window compared (both ends included); default the overlap of the two streams' time spans.
    bin_width : float
        Seconds per bin of the event-rate curves.
    blur_px : float
        Gaussian sigma (pixels) applied to both per-pixel count images before comparing them
        spatially (sub-pixel placement of an edge is not the point).

    Returns
    -------
    dict
        Scalars: ``t_start, t_end, n_real, n_rendered, rate_real, rate_rendered`` (events/s),
        ``rate_ratio`` (rendered / real), ``rate_corr`` (Pearson correlation of the binned rate
        curves), ``on_fraction_real, on_fraction_rendered``, ``on_fraction_diff`` (rendered - real),
        ``spatial_corr`` (Pearson correlation of the blurred count images), ``spatial_tv``
        (total-variation distance of the blurred, normalised count images, 0 = same, 1 =
        disjoint), ``active_px_real, active_px_rendered`` (pixels with at least one event),
        ``events_per_active_px_real, events_per_active_px_rendered``, ``centroid_shift_px``.
        Arrays: ``bin_edges`` (B+1,), ``rate_real_t, rate_rendered_t`` (B,) events/s,
        ``on_fraction_real_t, on_fraction_rendered_t`` (B,) (NaN where a bin is empty),
        ``image_real, image_rendered`` (H, W) per-pixel counts.

    Raises
    ------
    ValueError
        If the window is empty or has no real or no rendered event.
    """
    from scipy.ndimage import gaussian_filter

    if camera.width is None or camera.height is None:
        raise ValueError("camera must have a width and a height")
    if t_range is None:
        if len(real) == 0 or len(rendered) == 0:
            raise ValueError(f"need events in both streams, found {len(real)} real and {len(rendered)} rendered")
        t_range = (max(float(real.t[0]), float(rendered.t[0])), min(float(real.t[-1]), float(rendered.t[-1])))
    t0, t1 = float(t_range[0]), float(t_range[1])
    if not t1 > t0:
        raise ValueError(f"t_range must be an increasing pair, found {t_range}")
    if not bin_width > 0:
        raise ValueError(f"bin_width must be positive, found {bin_width!r}")
    a = real.between(t0, float(np.nextafter(t1, np.inf)))  # [t0, t1], both ends included
    b = rendered.between(t0, float(np.nextafter(t1, np.inf)))
    if len(a) == 0 or len(b) == 0:
        raise ValueError(f"no events in [{t0}, {t1}] s: {len(a)} real, {len(b)} rendered")
    W, H = camera.width, camera.height
    nb = max(1, int(round((t1 - t0) / bin_width)))
    edges = np.linspace(t0, t1, nb + 1)
    width = np.diff(edges)
    ra = np.histogram(a.t, edges)[0]
    rb = np.histogram(b.t, edges)[0]
    pa = np.histogram(a.t, edges, weights=a.p.astype(float))[0]
    pb = np.histogram(b.t, edges, weights=b.p.astype(float))[0]
    with np.errstate(invalid="ignore", divide="ignore"):
        on_a = np.where(ra > 0, pa / ra, np.nan)
        on_b = np.where(rb > 0, pb / rb, np.nan)
    ia, ib = _event_image(a, W, H), _event_image(b, W, H)
    ga = gaussian_filter(ia, blur_px) if blur_px > 0 else ia
    gb = gaussian_filter(ib, blur_px) if blur_px > 0 else ib
    na, nbn = ga / ga.sum(), gb / gb.sum()
    yy, xx = np.mgrid[0:H, 0:W]
    ca = np.array([(ia * xx).sum(), (ia * yy).sum()]) / ia.sum()
    cb = np.array([(ib * xx).sum(), (ib * yy).sum()]) / ib.sum()

    def corr(u: Array, v: Array) -> float:
        u, v = u.ravel() - u.mean(), v.ravel() - v.mean()
        den = float(np.sqrt((u * u).sum() * (v * v).sum()))
        return float((u * v).sum() / den) if den > 0 else float("nan")

    dur = t1 - t0
    act_a, act_b = int(np.count_nonzero(ia)), int(np.count_nonzero(ib))
    return {
        "label": f"real events vs {LABEL}",
        "t_start": t0, "t_end": t1,
        "n_real": len(a), "n_rendered": len(b),
        "rate_real": len(a) / dur, "rate_rendered": len(b) / dur,
        "rate_ratio": len(b) / len(a),
        "rate_corr": corr(ra / width, rb / width),
        "on_fraction_real": float(a.p.mean()), "on_fraction_rendered": float(b.p.mean()),
        "on_fraction_diff": float(b.p.mean() - a.p.mean()),
        "spatial_corr": corr(ga, gb),
        "spatial_tv": float(0.5 * np.abs(na - nbn).sum()),
        "active_px_real": act_a, "active_px_rendered": act_b,
        "events_per_active_px_real": len(a) / max(act_a, 1),
        "events_per_active_px_rendered": len(b) / max(act_b, 1),
        "centroid_shift_px": float(np.linalg.norm(cb - ca)),
        "bin_edges": edges, "rate_real_t": ra / width, "rate_rendered_t": rb / width,
        "on_fraction_real_t": on_a, "on_fraction_rendered_t": on_b,
        "image_real": ia, "image_rendered": ib,
    }


def summary(stats: dict[str, Any]) -> dict[str, Any]:
    """The scalar entries of :func:`compare_streams`'s result (for a table)."""
    return {k: v for k, v in stats.items() if np.ndim(v) == 0}


def comparison_figure(real: EventArray, rendered: EventArray, camera: PinholeCamera,
                      stats: dict[str, Any] | None = None, **compare_kw: Any) -> Any:
    """Side-by-side figure: event rate over time, per-pixel counts, polarity balance.

    Parameters
    ----------
    real, rendered : EventArray
        ``rendered`` is *rendered events along the real trajectory*.
    camera : PinholeCamera
    stats : dict, optional
        From :func:`compare_streams` (computed here otherwise, with ``compare_kw``).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    st = stats if stats is not None else compare_streams(real, rendered, camera, **compare_kw)
    fig = plt.figure(figsize=(12, 7.5), layout="constrained")
    gs = fig.add_gridspec(2, 3)
    ax = fig.add_subplot(gs[0, :2])
    e = st["bin_edges"]
    ax.stairs(st["rate_real_t"] / 1e3, e, label=f"real events ({st['n_real']:,})", lw=1.8)
    ax.stairs(st["rate_rendered_t"] / 1e3, e, label=f"{LABEL} ({st['n_rendered']:,})", lw=1.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("event rate (k events/s)")
    ax.set_title(f"event rate: rendered/real = {st['rate_ratio']:.2f}, correlation {st['rate_corr']:.2f}")
    ax.legend(loc="upper left", fontsize=8)
    axp = fig.add_subplot(gs[0, 2])
    mid = 0.5 * (e[1:] + e[:-1])
    axp.plot(mid, st["on_fraction_real_t"], ".-", label="real")
    axp.plot(mid, st["on_fraction_rendered_t"], ".-", label="rendered")
    axp.axhline(st["on_fraction_real"], color="C0", ls=":")
    axp.axhline(st["on_fraction_rendered"], color="C1", ls=":")
    axp.set_ylim(0, 1)
    axp.set_xlabel("time (s)")
    axp.set_ylabel("ON fraction")
    axp.set_title(f"polarity: ON {st['on_fraction_real']:.1%} real, {st['on_fraction_rendered']:.1%} rendered",
                  fontsize=10)
    axp.legend(fontsize=8)
    vmax = max(np.percentile(st["image_real"][st["image_real"] > 0], 99) if st["image_real"].any() else 1, 1)
    for k, (key, name) in enumerate([("image_real", "real events"), ("image_rendered", LABEL)]):
        a = fig.add_subplot(gs[1, k])
        a.imshow(st[key], cmap="magma", vmin=0, vmax=vmax, interpolation="nearest")
        a.set_title(f"{name}: counts per pixel", fontsize=10)
        a.set_axis_off()
    a = fig.add_subplot(gs[1, 2])
    rgb = np.zeros(st["image_real"].shape + (3,))
    rgb[..., 0] = np.clip(st["image_real"] / vmax, 0, 1)
    rgb[..., 1] = np.clip(st["image_rendered"] / vmax, 0, 1)
    a.imshow(rgb, interpolation="nearest")
    a.set_title(f"overlay (red real, green rendered)\nspatial corr {st['spatial_corr']:.2f}, "
                f"TV distance {st['spatial_tv']:.2f}", fontsize=10)
    a.set_axis_off()
    fig.suptitle(f"Real events vs {LABEL} (not real events), "
                 f"[{st['t_start']:.3f}, {st['t_end']:.3f}] s")
    return fig
