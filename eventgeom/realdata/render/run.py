"""Render events along the real trajectory: adaptive steps, :func:`render_events`, files and CLI.

Render steps are adaptive: each base interval is split so that no probe pixel moves more than
``max_displacement_px`` per step (:func:`step_times`). :func:`render_to_dir` writes ``events.txt``
(ECD format) with sidecars ``events.json`` / ``README.md`` saying what the file is; the texture is
built from the map itself, with its camera offset, like the events.
``python -m eventgeom realdata render --start 0 --end 60 --out DIR``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ...camera import PinholeCamera
from ...io import EcdRecording, EventArray, write_events
from .model import LABEL, Array, EventRenderer, RenderParams, render_trajectory
from .texture import PlaneTexture, TextureParams, as_plane, build_texture, cached_texture, ray_plane

if TYPE_CHECKING:
    from .model import Wall

__all__ = ["step_times", "render_events", "render_to_dir", "register_cli"]


def _probe_pixels(camera: PinholeCamera, nx: int = 9, ny: int = 7) -> Array:
    """A grid of sensor pixels (nx * ny, 2) including the corners (the fastest-moving points)."""
    u = np.linspace(0.0, camera.width - 1.0, nx)
    v = np.linspace(0.0, camera.height - 1.0, ny)
    uu, vv = np.meshgrid(u, v)
    return np.column_stack([uu.ravel(), vv.ravel()])


def step_times(rec: EcdRecording, wall_plane_or_map: Wall, start: float, end: float,
               params: RenderParams | None = None) -> Array:
    """Adaptive render-step times in ``[start, end]`` (both included), increasing.

    On a base grid of spacing ``params.base_step`` the largest displacement of a grid of probe
    pixels (lifted onto the wall at one base time, reprojected with distortion at the next) is
    measured from the interpolated ground truth; each base interval is split evenly into
    ``ceil(displacement / params.max_displacement_px)`` steps.

    Returns
    -------
    ndarray, shape (K,)
    """
    params = params or RenderParams()
    start, end = _check_range(rec, start, end)
    traj = render_trajectory(rec, wall_plane_or_map, params)
    return _step_times(traj, rec.camera, as_plane(wall_plane_or_map), start, end, params)


def _step_times(traj: Any, cam: PinholeCamera, plane: tuple[Array, float], start: float, end: float,
                params: RenderParams) -> Array:
    n, d = plane
    nb = max(1, int(math.ceil((end - start) / params.base_step)))
    tb = np.linspace(start, end, nb + 1)
    R, t = traj.poses_at(tb)
    R, t = np.asarray(R, float), np.asarray(t, float)
    uv = _probe_pixels(cam)
    X = ray_plane(R, t, cam.pixels_to_bearings(uv), n, d)  # (nb+1, P, 3)
    Xc = np.einsum("nij,nmj->nmi", R[1:], X[:-1]) + t[1:, None, :]
    Xc[..., 2] = np.maximum(Xc[..., 2], 1e-9)
    disp = np.linalg.norm(cam.project(Xc) - uv[None], axis=-1).max(axis=1)  # (nb,)
    n_sub = np.maximum(1, np.ceil(disp / params.max_displacement_px)).astype(np.int64)
    k = np.repeat(np.arange(nb), n_sub)
    j = np.arange(k.size) - np.repeat(np.cumsum(n_sub) - n_sub, n_sub)
    ts = tb[k] + (tb[k + 1] - tb[k]) * (j / n_sub[k])
    return np.append(ts, end)


def _check_range(rec: EcdRecording, start: float, end: float) -> tuple[float, float]:
    """Clip ``[start, end]`` to the ground truth's time range; raise if nothing is left."""
    start, end = float(start), float(end)
    if not (math.isfinite(start) and math.isfinite(end)):
        raise ValueError(f"start and end must be finite, found start={start!r}, end={end!r}")
    lo, hi = (float(x) for x in rec.trajectory.time_range)
    s, e = max(start, lo), min(end, hi)
    if not e > s:
        raise ValueError(f"[start, end] = [{start}, {end}] s does not overlap the ground truth's "
                         f"time range [{lo}, {hi}] s")
    return s, e


def _as_rng(rng: Any) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or isinstance(rng, (int, np.integer)):
        return np.random.default_rng(rng)
    raise ValueError(f"rng must be a numpy Generator, an int seed or None, found {type(rng).__name__}")


def _iter_render(rec: EcdRecording, wall_plane_or_map: Wall, start: float, end: float, params: RenderParams,
                 rng: np.random.Generator, texture: PlaneTexture | None, progress: bool,
                 chunk_steps: int = 500) -> Any:
    """Yield ``(t, x, y, p)`` chunks of rendered events in time order, then the step count."""
    start, end = _check_range(rec, start, end)
    n, d = as_plane(wall_plane_or_map)
    if texture is None:
        texture = build_texture(rec, wall_plane_or_map, progress=progress)
    traj = render_trajectory(rec, wall_plane_or_map, params)
    ts = _step_times(traj, rec.camera, (n, d), start, end, params)
    renderer = EventRenderer(rec.camera, texture, params, rng)
    R0, t0 = traj.poses_at(ts[:1])
    renderer.reset(ts[0], np.asarray(R0[0]), np.asarray(t0[0]))
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=end - start, unit="sim s", desc=f"rendering ({LABEL})",
                   bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} sim s [{elapsed}<{remaining}]")
    try:
        for i in range(1, ts.size, chunk_steps):
            tc = ts[i:i + chunk_steps]
            R, t = traj.poses_at(tc)
            yield renderer.advance(tc, np.asarray(R), np.asarray(t))
            if bar is not None:
                bar.n = min(float(tc[-1]) - start, bar.total)
                bar.refresh()
    finally:
        if bar is not None:
            bar.close()


def render_events(rec: EcdRecording, wall_plane_or_map: Wall, start: float, end: float,
                  params: RenderParams | None = None, rng: Any = None, progress: bool = True,
                  texture: PlaneTexture | None = None) -> Any:
    """Render events along the real (ground-truth) trajectory over ``[start, end]`` seconds.

    The result is **rendered events along the real trajectory**, not real events (see the
    module docstring for the model).

    Parameters
    ----------
    rec : EcdRecording
        From :func:`eventgeom.io.load_ecd`.
    wall_plane_or_map : (n (3,), d) or WallMap
        The wall plane ``n . X_w = d`` (world frame), e.g. ``wallmap.estimate_wall_plane(rec)``.
    start, end : float
        Seconds on the recording's clock; clipped to ``rec.trajectory.time_range`` (the ground
        truth starts about 22 ms after the first event). No event at ``start`` itself: it sets the
        pixels' reference levels.
    params : RenderParams, optional
    rng : numpy.random.Generator or int or None
        Thresholds, initial references and shot noise; an int seeds a new generator (the same
        seed gives the same events). ``None``: an unseeded generator.
    progress : bool
        tqdm bar over simulated seconds.
    texture : PlaneTexture, optional
        Reuse a texture from :func:`build_texture` (built from the frames otherwise).

    Returns
    -------
    EventArray
        ``t`` (s, sorted, in ``(start, end]``), ``x``, ``y`` (distorted sensor pixels), ``p`` (0/1).

    Raises
    ------
    ValueError
        If ``[start, end]`` misses the ground truth, or on a bad plane / parameters.
    """
    params = params or RenderParams()
    chunks = list(_iter_render(rec, wall_plane_or_map, start, end, params, _as_rng(rng), texture, progress))
    if not chunks:
        return EventArray.empty()
    return EventArray(*(np.concatenate([c[k] for c in chunks]) for k in range(4)))


def _sidecar(params: RenderParams, tex_params: TextureParams, plane: tuple[Array, float], start: float,
             end: float, seed: Any, n_events: int, n_steps: int, wall_s: float, source: str) -> dict[str, Any]:
    n, d = plane
    return {
        "label": LABEL,
        "what": ("RENDERED events along the real trajectory (NOT real events): a planar-wall event renderer "
                 "(texture mosaicked from the APS frames, camera along the interpolated motion-capture ground "
                 "truth, per-pixel log-intensity threshold crossings). Made by eventgeom.realdata.render."),
        "format": "ECD events.txt: one event per line 't x y p' (t seconds, x 0..239, y 0..179 distorted "
                  "sensor pixels, p 1=ON 0=OFF)",
        "source_recording": source,
        "t_start": start, "t_end": end,
        "n_events": int(n_events), "n_render_steps": int(n_steps), "wall_time_s": round(wall_s, 2),
        "seed": seed,
        "wall_plane": {"n": np.asarray(n).tolist(), "d": float(d), "equation": "n . X_world = d"},
        "render_params": dataclasses.asdict(params),
        "texture_params": dataclasses.asdict(tex_params),
    }


def render_to_dir(rec: EcdRecording, wall_plane_or_map: Wall, start: float, end: float, out_dir: str | Path,
                  params: RenderParams | None = None, seed: int | None = 0,
                  texture_params: TextureParams | None = None, progress: bool = True,
                  cache: bool = True) -> dict[str, Any]:
    """Render ``[start, end]`` and write ``out_dir/events.txt`` (ECD format) + sidecars.

    ``events.json`` and ``README.md`` beside the events say that they are **rendered events
    along the real trajectory**, never real events, and record every parameter, the plane, the
    seed, the event count and the wall time. Returns the sidecar dictionary.
    """
    params = params or RenderParams()
    texture_params = texture_params or TextureParams()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plane = as_plane(wall_plane_or_map)
    s, e = _check_range(rec, start, end)
    t_wall = time.perf_counter()
    # the texture from the map itself (its camera offset too), as the events below
    tex = cached_texture(rec, wall_plane_or_map, texture_params, cache=cache, progress=progress)
    ev = render_events(rec, wall_plane_or_map, s, e, params, rng=np.random.default_rng(seed),
                       progress=progress, texture=tex)
    assert isinstance(ev, EventArray)
    write_events(out / "events.txt", ev)
    wall = time.perf_counter() - t_wall
    n_steps = int(step_times(rec, wall_plane_or_map, s, e, params).size - 1)
    meta = _sidecar(params, texture_params, plane, s, e, seed, len(ev), n_steps, wall,
                    str(getattr(rec, "folder", "")))
    off = getattr(wall_plane_or_map, "camera_offset", None)
    meta["camera_offset_m"] = None if off is None else np.asarray(off, float).tolist()
    (out / "events.json").write_text(json.dumps(meta, indent=2) + "\n")
    (out / "README.md").write_text(
        f"# {LABEL.capitalize()} — NOT real events\n\n"
        f"`events.txt` holds {len(ev):,} **{LABEL}** of `{meta['source_recording']}` over "
        f"[{s:.3f}, {e:.3f}] s, made by `eventgeom.realdata.render` (planar wall texture from the frames, camera along "
        f"the interpolated motion-capture ground truth, per-pixel log-intensity threshold crossings). They are "
        f"not measurements of the sensor. Format: ECD `t x y p`. Parameters, plane and seed: `events.json`.\n")
    return meta


def _run_cli(args: Any) -> int:
    import sys

    from ...io import load_ecd
    from ..wallmap import estimate_wall_plane, load_map

    rec = load_ecd(args.data)
    if args.plane is not None:
        plane: Any = (np.array(args.plane[:3]), args.plane[3])
    else:
        try:
            plane = load_map()  # the committed map's plane
        except (FileNotFoundError, ValueError) as exc:
            print(f"no wall map ({exc}); estimating the wall plane from the slow frames ...", file=sys.stderr)
            plane = estimate_wall_plane(rec)
    params = RenderParams(max_displacement_px=args.max_displacement, threshold_on=args.threshold_on,
                          threshold_off=args.threshold_off, shot_noise_rate=args.shot_noise,
                          refractory_period=args.refractory)
    meta = render_to_dir(rec, plane, args.start, args.end, args.out, params, seed=args.seed,
                         progress=not args.no_progress, cache=not args.no_cache)
    print(f"wrote {meta['n_events']:,} {LABEL} (NOT real events) over [{meta['t_start']:.3f}, "
          f"{meta['t_end']:.3f}] s to {Path(args.out) / 'events.txt'} in {meta['wall_time_s']:.1f} s "
          f"({meta['n_render_steps']:,} render steps); sidecar events.json / README.md")
    return 0


def register_cli(subparsers: Any) -> None:
    """Add ``render`` to the ``realdata`` group.

    ``python -m eventgeom realdata render --start 0 --end 60 --out DIR``
    """
    d = RenderParams()
    p = subparsers.add_parser("render", help=f"{LABEL} (ECD events.txt + sidecar; not real events)",
                              description=f"Write {LABEL} (never real events) in the ECD text format.")
    p.add_argument("--start", type=float, default=0.0, help="seconds (clipped to the ground truth)")
    p.add_argument("--end", type=float, default=60.0, help="seconds (clipped to the ground truth)")
    p.add_argument("--out", required=True, help="output folder (events.txt, events.json, README.md)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--data", default=None, help="recording folder (default: eventgeom.dataset_dir())")
    p.add_argument("--plane", type=float, nargs=4, metavar=("NX", "NY", "NZ", "D"), default=None,
                   help="wall plane n.X = d (world); default the committed wall map's plane")
    p.add_argument("--max-displacement", type=float, default=d.max_displacement_px,
                   help="largest pixel displacement per render step")
    p.add_argument("--threshold-on", type=float, default=d.threshold_on)
    p.add_argument("--threshold-off", type=float, default=d.threshold_off)
    p.add_argument("--shot-noise", type=float, default=d.shot_noise_rate, help="Hz per pixel")
    p.add_argument("--refractory", type=float, default=d.refractory_period, help="seconds")
    p.add_argument("--no-cache", action="store_true", help="rebuild the wall texture")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=_run_cli)
