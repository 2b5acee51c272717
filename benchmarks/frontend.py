"""Speed of the front-end (``eventgeom.frontend``): events per second of wall time.

Simulates one window (``--window`` s, default 10 ms) of a random map (3D and planar, ``--lines``
segments) seen by a 640 x 480, f = 500 camera with radial distortion along a random trajectory at
``--speed`` deg/s, 1 px noise and 20 % clutter, and times on it, median over ``--repeat`` runs:

* ``associate`` at the true pose and velocity (one pass, fixed gates);
* ``associate`` from a perturbed prediction with its 6 x 6 covariance (wide gates, then the
  second pass on the refitted lines);
* ``process_window`` (association + slices + robust event planes + Observations), both cases.

A reference column times a compiled loop doing one pixel-table lookup per event (CPU M events/s:
the floor of any per-event pass; it shows how loaded the machine is). Targets: association >= 10 M events/s,
whole front-end >= 2 M events/s. A first run loads (or compiles, once per machine) the numba
loops and is not counted.

Each rate is given for wall time and for CPU time of this process (``time.process_time``: less
sensitive to other jobs on a shared machine). ``--speed`` takes several values (one row each).

Usage::

    python benchmarks/frontend.py [--repeat 7] [--speed 300 1000] [--lines 20] [--window 0.01]
"""

from __future__ import annotations

import argparse
from functools import partial

import numpy as np

from eventgeom import PinholeCamera, Pose, frontend
from eventgeom.experiments.association import median_rate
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--speed", type=float, nargs="+", default=[300.0, 1000.0], help="peak angular speed, deg/s")
    ap.add_argument("--lines", type=int, default=20)
    ap.add_argument("--window", type=float, default=0.01, help="window length, s")
    args = ap.parse_args(argv)
    print(f"frontend: {args.lines} lines, {args.window * 1e3:g} ms windows, 1 px noise, 20 % clutter; median of "
          f"{args.repeat} runs, M events/s as wall / CPU (targets: associate {TARGETS['associate'] / 1e6:g}, "
          f"process_window {TARGETS['process_window'] / 1e6:g})")
    print(f"{'map':<8}{'deg/s':>6}{'events':>9}{'assoc. true':>14}{'assoc. cov':>14}{'window true':>14}"
          f"{'window cov':>14}{'lookup ref':>12}")
    for speed in args.speed:
        for kind in ("3d", "planar"):
            rng = np.random.default_rng(0)
            m = random_line_map(rng, args.lines, kind)
            tr = random_trajectory(rng, 0.2, speed, look_at=m, t0=10.0)
            tm = 10.1
            s = event_stream(rng, m, tr, CAM, t_start=tm - args.window / 2, t_end=tm + args.window / 2,
                             pixel_noise=1.0, clutter_fraction=0.2)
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
            rates = [median_rate(c, n, args.repeat) for c in calls]
            tab = frontend.pixel_table(CAM).uv
            ref = median_rate(partial(_lookup_loop, ev.x, ev.y, tab, CAM.width), n, args.repeat)
            cells = "".join(f"{f'{w / 1e6:.2f} / {c / 1e6:.2f}':>14}" for w, c in rates)
            print(f"{kind:<8}{speed:>6g}{n:>9}{cells}{ref[1] / 1e6:>12.0f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
