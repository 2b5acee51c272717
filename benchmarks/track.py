"""The tracker against its targets on the raw-event simulator (``eventgeom.experiments.tracking``).

Seeded runs cycling over 3D / planar maps (12 segments) and peak speeds 300 / 1000 deg/s, 1 px noise,
20 % clutter, ``--threshold`` px of normal motion per event, tracked from the true initial pose and
velocity; per window the tracker's rotation error beside the floor (joint least squares from the truth
on the truly-labelled events of the same window). Then blackout runs: no events for 200 ms, re-acquired
(a measured pose within 1 deg) how long after events resume. Targets: no divergence; median rotation
error <= 1.5x the floor; re-acquired within 100 ms; >= 1 M events/s end to end (wall and CPU time of
``track`` alone, printed side by side: other load inflates the wall time).

Usage::

    python benchmarks/track.py [--runs 20] [--duration 1.0] [--blackout-runs 10] [--out results/track]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pandas as pd

from eventgeom.experiments.tracking import blackout_runs, summarize, tracking_runs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--duration", type=float, default=1.0, help="seconds per run")
    ap.add_argument("--speeds", type=float, nargs="+", default=[300.0, 1000.0])
    ap.add_argument("--threshold", type=float, default=4.0, help="simulator: px of normal motion per event")
    ap.add_argument("--seed0", type=int, default=0)
    ap.add_argument("--blackout-runs", type=int, default=10)
    ap.add_argument("--out", default=None, help="folder for the per-window and per-run CSVs")
    args = ap.parse_args(argv)
    pd.set_option("display.width", 200)
    t0 = time.perf_counter()
    if args.runs > 0:
        df = tracking_runs(args.runs, args.duration, fast=False, speeds=tuple(args.speeds), seed0=args.seed0,
                           threshold_px=args.threshold, cache=False, progress=True)
        summ = summarize(df)
        cols = ["run", "map", "max_speed", "windows", "tracked", "coasting", "lost", "median_rot_deg",
                "floor_median_rot_deg", "ratio", "p95_rot_deg", "max_rot_deg", "diverged", "events", "events_per_s",
                "cpu_s"]
        print(summ[cols].to_string(index=False, float_format=lambda v: f"{v:.4g}"))
        meas = df[df["kind"].isin(["tracked", "reinitialised"])]
        pooled = meas["rot_err_deg"].median() / meas["floor_rot_err_deg"].median()
        cpu_rate = summ["events"] / summ["cpu_s"]
        print(f"\n{len(summ)} runs x {args.duration:g} s: diverged {int(summ['diverged'].sum())}; windows measured "
              f"{100 * meas.shape[0] / len(df):.1f} %; median rotation error / floor: per run median "
              f"{summ['ratio'].median():.3f} (max {summ['ratio'].max():.3f}), pooled {pooled:.3f} (target <= 1.5)")
        for kind, g in summ.groupby("map"):
            print(f"  {kind:7s}: ratio median {g['ratio'].median():.3f}, tracker {g['median_rot_deg'].median():.4f} "
                  f"deg, floor {g['floor_median_rot_deg'].median():.4f} deg")
        print(f"throughput: median {summ['events_per_s'].median() / 1e6:.3f} M events/s wall, "
              f"{np.median(cpu_rate) / 1e6:.3f} M events/s CPU (target 1); events per window median "
              f"{df['n_events'].median():.0f}, ms per window median {1e3 * df['elapsed_s'].median():.2f}")
        if args.out:
            out = Path(args.out)
            out.mkdir(parents=True, exist_ok=True)
            df.to_csv(out / "track_windows.csv", index=False)
            summ.to_csv(out / "track_runs.csv", index=False)
    if args.blackout_runs > 0:
        b = blackout_runs(args.blackout_runs, fast=False)
        print("\nblackout (200 ms without events from 0.4 s, 1 s runs, 300 deg/s peak):")
        print(b.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
        ok = b["reacquired"] & (b["delay_s"] <= 0.1)
        print(f"re-acquired within 100 ms: {int(ok.sum())} / {len(b)}; delay median {1e3 * b['delay_s'].median():.1f} "
              f"ms, max {1e3 * b['delay_s'].max():.1f} ms; wrong poses reported after the gap: "
              f"{int(b['wrong_after'].sum())}")
        if args.out:
            b.to_csv(Path(args.out) / "track_blackout.csv", index=False)
    print(f"\n(total {time.perf_counter() - t0:.0f} s wall)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
