"""Speed of the front-end (``eventgeom.frontend``): events per second of wall time.

Simulates one window (``--window`` s, default 10 ms) of a random map (3D and planar, ``--lines``
segments) seen by a 640 x 480, f = 500 camera with radial distortion along a random trajectory at
``--speed`` deg/s, 1 px noise and 20 % clutter, and times on it, median over ``--repeat`` runs:

* ``associate`` at the true pose and velocity (one pass, fixed gates);
* ``associate`` from a perturbed prediction with its 6 x 6 covariance (wide gates, then the
  second pass on the refitted lines);
* ``process_window`` (association + slices + robust event planes + Observations), both cases.

A reference line times a compiled loop doing one pixel-table lookup per event (the floor of any
per-event pass; it shows how loaded the machine is). Targets: association >= 10 M events/s,
whole front-end >= 2 M events/s. A first run loads (or compiles, once per machine) the numba
loops and is not counted.

Usage::

    python benchmarks/frontend.py [--repeat 7] [--speed 300] [--lines 20] [--window 0.01]
"""

from __future__ import annotations

import argparse
import time
from functools import partial

import numpy as np

from eventgeom import PinholeCamera, Pose, frontend
from eventgeom.geometry import skew, so3_exp
from eventgeom.simulate import event_stream, random_line_map, random_trajectory
from eventgeom.solvers._kernels import jit

CAM = PinholeCamera.from_params(500.0, 500.0, 319.5, 239.5, 640, 480, dist=(-0.1, 0.02, 0.0, 0.0, 0.0))
TARGETS = {"associate": 10e6, "process_window": 2e6}


@jit
def _lookup_loop(x, y, tab, width):  # pragma: no cover - compiled
    acc = 0.0
    for e in range(x.shape[0]):
        acc += tab[y[e] * width + x[e], 0]
    return acc


def _median_rate(fn, n: int, repeat: int) -> float:
    fn()
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return n / float(np.median(ts))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--speed", type=float, default=300.0, help="peak angular speed, deg/s")
    ap.add_argument("--lines", type=int, default=20)
    ap.add_argument("--window", type=float, default=0.01, help="window length, s")
    args = ap.parse_args(argv)
    print(f"frontend: {args.lines} lines, peak {args.speed:g} deg/s, {args.window * 1e3:g} ms windows, 1 px noise, "
          f"20 % clutter; median of {args.repeat} runs (M events/s; targets: associate "
          f"{TARGETS['associate'] / 1e6:g}, process_window {TARGETS['process_window'] / 1e6:g})")
    print(f"{'map':<8}{'events':>9}{'assoc. true':>13}{'assoc. cov':>12}{'window true':>13}{'window cov':>12}")
    for kind in ("3d", "planar"):
        rng = np.random.default_rng(0)
        m = random_line_map(rng, args.lines, kind)
        tr = random_trajectory(rng, 0.2, args.speed, look_at=m, t0=10.0)
        tm = 10.1
        s = event_stream(rng, m, tr, CAM, t_start=tm - args.window / 2, t_end=tm + args.window / 2, pixel_noise=1.0,
                         clutter_fraction=0.2)
        pose, vel = tr.pose_at(tm), tr.velocity_at(tm, smoothing=1e-3)
        sd = np.r_[np.full(3, np.radians(0.2)), np.full(3, 0.003)]
        J = np.eye(6)
        J[3:, :3] = -skew(pose.t)
        cov = J @ np.diag(sd ** 2) @ J.T
        d = rng.normal(size=6) * sd
        Q = so3_exp(d[:3])
        pred = Pose(Q @ pose.R, Q @ pose.t + d[3:])
        ev, n = s.events, len(s)
        calls = [partial(frontend.associate, ev, CAM, m, pose, vel, t0=tm),
                 partial(frontend.associate, ev, CAM, m, pred, vel, t0=tm, covariance=cov),
                 partial(frontend.process_window, ev, CAM, m, pose, vel, t0=tm),
                 partial(frontend.process_window, ev, CAM, m, pred, vel, t0=tm, covariance=cov)]
        rates = [_median_rate(c, n, args.repeat) for c in calls]
        print(f"{kind:<8}{n:>9}" + "".join(f"{r / 1e6:>{w}.2f}" for r, w in zip(rates, (13, 12, 13, 12))))
        tab = frontend.pixel_table(CAM).uv
        ref = _median_rate(partial(_lookup_loop, ev.x, ev.y, tab, CAM.width), n, args.repeat)
        print(f"{'':<8}{'':>9}  (reference: one compiled pixel-table lookup per event, {ref / 1e6:.0f} M events/s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
