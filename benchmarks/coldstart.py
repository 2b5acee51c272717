"""Cold start (``eventgeom.frontend.cold_start``): success, wrong poses and time against map size.

Seeded windows of the raw-event simulator (640 x 480, f = 500, radial distortion, 1 px noise, 20 %
clutter, 200 deg/s, camera ~1.4 m from a 1 m map; ``eventgeom.experiments.coldstart``), 3D and planar
maps of ``--sizes`` segments, ``--trials`` each. Success: found within 1 deg and 2 % of the distance
(2 cm at 1 m). Then events of one map given with another map, and clutter alone (``--wrong`` trials
per size and kind): never found. Prints per (kind, size): right / found / wrong, median and 90th
percentile wall time and CPU time per attempt, median line triples tried and the CPU time of the
search and verification per triple tried (an upper bound of the search's own cost per triple); the
search's budget is ``--budget`` seconds of wall time, or of CPU time with ``--cpu-clock``
(wall time also counts the time other processes hold the CPU: both are printed). No peer: PoseLib and
OpenCV have no correspondence-free line pose; the per-triple cost is beside ``abs_pol_minimal_batch``'s
per-sample cost measured in the same run. Targets: >= 95 % right, <= 200 ms, 0 wrong.

Usage::

    python benchmarks/coldstart.py [--trials 40] [--wrong 30] [--sizes 10,20,30,50] [--budget 0.2]
                                   [--cpu-clock] [--out results.csv]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from eventgeom.experiments.coldstart import coldstart_trials, wrong_map_trials
from eventgeom.frontend import ColdStartOptions


def _minimal_solver_cost(rng: np.random.Generator, B: int = 320) -> float:
    """CPU seconds per sample of ``abs_pol_minimal_batch`` on B triples of one simulated problem."""
    from eventgeom.simulate import reference_scene
    from eventgeom.solvers import abs_pol_minimal_batch
    sc = reference_scene(rng, n_lines=20, n_events=15, pixel_noise=1.0)
    obs = sc.obs.window(0)
    S = obs.n_slices
    trip = np.stack([rng.choice(S, 3, replace=False) for _ in range(B)])
    lines = sc.lines
    abs_pol_minimal_batch(lines, obs, trip[:8])
    c = time.process_time()
    abs_pol_minimal_batch(lines, obs, trip)
    return (time.process_time() - c) / B


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=40)
    ap.add_argument("--wrong", type=int, default=30)
    ap.add_argument("--sizes", default="10,20,30,50")
    ap.add_argument("--budget", type=float, default=0.2)
    ap.add_argument("--cpu-clock", action="store_true")
    ap.add_argument("--seed0", type=int, default=0)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    sizes = tuple(int(s) for s in args.sizes.split(","))
    opt = ColdStartOptions(time_budget=args.budget, cpu_clock=args.cpu_clock)
    print(f"cold start: {args.trials} trials per (kind, size), budget {args.budget:g} s "
          f"({'CPU' if args.cpu_clock else 'wall'} clock); 1 px, 20 % clutter, 200 deg/s")
    df = coldstart_trials(args.trials, sizes, ("3d", "planar"), seed0=args.seed0, options=opt)
    if args.out:
        df.to_csv(args.out, index=False)
    print(f"{'kind':<7}{'lines':>6}{'right %':>9}{'found %':>9}{'wrong':>7}{'wall ms':>9}{'p90':>7}{'CPU ms':>8}"
          f"{'p90':>7}{'triples':>9}{'us/tri':>8}{'med deg':>9}")
    for (kind, L), g in df.groupby(["kind", "n_lines"]):
        per = 1e3 * g.search_cpu_ms.sum() / max(g.triples.sum(), 1)  # search + verification CPU per triple
        print(f"{kind:<7}{L:>6}{100 * g.right.mean():>9.1f}{100 * g.found.mean():>9.1f}{int(g.wrong.sum()):>7}"
              f"{g.time_ms.median():>9.0f}{np.percentile(g.time_ms, 90):>7.0f}{g.cpu_ms.median():>8.0f}"
              f"{np.percentile(g.cpu_ms, 90):>7.0f}{g.triples.median():>9.0f}{per:>8.2f}"
              f"{g.rot_deg.median():>9.3f}")
    print(f"all: {len(df)} trials, {int(df.wrong.sum())} wrong poses reported as found")
    if args.wrong > 0:
        wdf = wrong_map_trials(args.wrong, sizes, ("3d", "planar"), seed0=args.seed0, options=opt)
        print(f"wrong map / clutter only: {len(wdf)} trials, {int(wdf.found.sum())} found (must be 0); "
              f"median {wdf.time_ms.median():.0f} ms, best statistics reached: detected explained "
              f"{wdf.detected_explained.max():.2f}, coverage {wdf.coverage.max():.2f}")
        if args.out:
            wdf.to_csv(args.out.replace(".csv", "_wrong.csv"), index=False)
    cost = 1e6 * _minimal_solver_cost(np.random.default_rng(1))
    print(f"peer for the hypothesis cost: abs_pol_minimal_batch {cost:.1f} us CPU per sample (B = 320), same run")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
