"""Speed of the raw-event simulator (``eventgeom.simulate.event_stream``): events per second of wall time.

Simulates a random map (3D and planar, ``--lines`` segments) seen by the reference camera
(640 x 480, f = 800) along a random trajectory at ``--speed`` deg/s, with 1 px noise, 20 %
clutter, 10 us timestamp jitter, a 100 us refractory period and 5 hot pixels, long enough for
about ``--events`` events; prints the median over ``--repeat`` runs of the wall time, the events
produced and the rate (M events/s). A first, shorter run loads (or compiles, once per machine)
the simulator's numba loops and is not counted.

Usage::

    python benchmarks/event_stream.py [--repeat 5] [--events 1000000] [--speed 300] [--lines 30]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from eventgeom.simulate import event_stream, random_line_map, random_trajectory, reference_camera

OPTIONS = {"pixel_noise": 1.0, "clutter_fraction": 0.2, "time_jitter": 1e-5, "refractory": 1e-4, "hot_pixels": 5}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--events", type=float, default=1e6, help="target number of events per run")
    ap.add_argument("--speed", type=float, default=300.0, help="peak angular speed, deg/s")
    ap.add_argument("--lines", type=int, default=30)
    args = ap.parse_args(argv)
    cam = reference_camera()
    print(f"event_stream: {args.lines} lines, peak {args.speed:g} deg/s, options {OPTIONS}; median of {args.repeat}")
    print(f"{'map':<8}{'sim. time (s)':>14}{'events':>12}{'wall (s)':>10}{'M events/s':>12}")
    for kind in ("3d", "planar"):
        rng = np.random.default_rng(0)
        m = random_line_map(rng, args.lines, kind)
        tr = random_trajectory(rng, 2.0, args.speed, look_at=m, distance=1.5)
        probe = event_stream(rng, m, tr, cam, t_end=tr.time_range[0] + 0.05, **OPTIONS)  # also compiles
        duration = min(2.0, 0.05 * args.events / max(len(probe), 1))
        t1 = tr.time_range[0] + duration
        walls, counts = [], []
        for r in range(args.repeat):
            rr = np.random.default_rng(r)
            t = time.perf_counter()
            s = event_stream(rr, m, tr, cam, t_end=t1, **OPTIONS)
            walls.append(time.perf_counter() - t)
            counts.append(len(s))
        w, n = float(np.median(walls)), float(np.median(counts))
        print(f"{kind:<8}{duration:>14.4f}{n:>12.0f}{w:>10.3f}{n / w / 1e6:>12.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
