"""Speed of the event renderer (``eventgeom.realdata.render``): wall time per simulated second, and 60 s.

Renders one-second windows of ``ecd_shapes_rotation`` at different motion speeds (by default
the slowest, the median, the 90th-percentile and the fastest second by ground-truth rotation
speed) with the default parameters, each ``--repeat`` times, and prints the median wall time
per simulated second, per render step and per million events. The 60 s extrapolation
multiplies the median time per render step by the number of render steps of the whole
sequence (the steps are adaptive, so the cost follows the speed, not the duration), plus the
measured time of writing that many events. Everything it makes is *rendered events along the
real trajectory*, never real events.

Target: the whole 60 s in under 20 minutes.

``--full`` also renders the whole sequence once in memory (no file) and reports its wall time.
The texture is built once (or loaded from the cache, ``eventgeom.realdata.render.cached_texture``) and
not timed.

Usage::

    python benchmarks/render_speed.py [--repeat 3] [--windows 0.5 10 30] [--full]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from eventgeom.io import load_ecd, write_events
from eventgeom.paths import DataNotFoundError
from eventgeom.realdata.render import LABEL, RenderParams, cached_texture, render_events, render_trajectory
from eventgeom.realdata.render.run import _step_times as step_times_of
from eventgeom.realdata.wallmap import load_map


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--windows", type=float, nargs="+", default=None,
                    help="start times (s) of the one-second windows (default: the slowest, the median "
                         "and the fastest second by ground-truth rotation speed, and the 90th percentile)")
    ap.add_argument("--full", action="store_true", help="also render the whole 60 s once")
    args = ap.parse_args(argv)
    try:
        rec = load_ecd()
    except DataNotFoundError as e:
        print(f"skipped: {e}")
        return 0
    plane = load_map()
    params = RenderParams()
    tex = cached_texture(rec, plane)
    traj = render_trajectory(rec, plane, params)
    n, d = plane.plane_n, plane.plane_d
    lo, hi = rec.trajectory.time_range
    print(f"{LABEL} (not real events); default RenderParams, max displacement "
          f"{params.max_displacement_px} px per step; median of {args.repeat}")
    print(f"{'window (s)':>14} {'speed (deg/s)':>13} {'steps':>7} {'events':>9} {'s / sim s':>10} "
          f"{'ms / step':>10} {'s / M events':>12}")
    per_step = []
    per_event = []
    windows = args.windows
    if windows is None:
        starts = np.arange(np.ceil(lo), np.floor(hi) - 1.0)
        sp = np.array([np.median(rec.trajectory.angular_speed_deg(np.linspace(a, a + 1, 25))) for a in starts])
        order = np.argsort(sp)
        windows = [float(starts[order[int(q * (len(order) - 1))]]) for q in (0.0, 0.5, 0.9, 1.0)]
    for w0 in windows:
        s, e = max(w0, lo), min(w0 + 1.0, hi)
        n_steps = step_times_of(traj, rec.camera, (n, d), s, e, params).size - 1
        speed = float(np.median(rec.trajectory.angular_speed_deg(np.linspace(s, e, 50))))
        times = []
        ev = None
        for k in range(args.repeat):
            t0 = time.perf_counter()
            ev = render_events(rec, plane, s, e, params, rng=k, progress=False, texture=tex)
            times.append(time.perf_counter() - t0)
        med = float(np.median(times))
        assert ev is not None
        per_step.append(med / n_steps)
        per_event.append((med, len(ev)))
        print(f"{s:6.2f}-{e:6.2f} {speed:13.0f} {n_steps:7d} {len(ev):9d} {med / (e - s):10.2f} "
              f"{1e3 * med / n_steps:10.3f} {1e6 * med / max(len(ev), 1):12.2f}")
    # extrapolation: all the steps of the sequence at the median cost per step
    all_steps = step_times_of(traj, rec.camera, (n, d), lo, hi, params).size - 1
    ms_step = float(np.median(per_step))
    ev_rate = sum(k for _, k in per_event) / len(per_event)  # events per simulated second, rough
    n_ev_60 = ev_rate * (hi - lo)
    # writing: time write_events on a million events
    m = 1_000_000
    rng = np.random.default_rng(0)
    fake = type("E", (), {})()
    fake.t, fake.x, fake.y = np.sort(rng.uniform(0, 60, m)), rng.integers(0, 240, m), rng.integers(0, 180, m)
    fake.p = rng.integers(0, 2, m)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        write_events(Path(tmp) / "events.txt", fake)
        w_per_m = time.perf_counter() - t0
    est = ms_step * all_steps + w_per_m * n_ev_60 / m
    print(f"\n60 s extrapolation: {all_steps:,} render steps x {1e3 * ms_step:.3f} ms + writing "
          f"~{n_ev_60 / 1e6:.1f} M events ({w_per_m:.2f} s / M) = {est:.0f} s = {est / 60:.1f} min "
          f"(target < 20 min)")
    if args.full:
        t0 = time.perf_counter()
        ev = render_events(rec, plane, lo, hi, params, rng=0, progress=True, texture=tex)
        wall = time.perf_counter() - t0
        print(f"full run [{lo:.3f}, {hi:.3f}] s: {len(ev):,} events in {wall:.0f} s = {wall / 60:.1f} min "
              f"(in memory, not written; target < 20 min)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
