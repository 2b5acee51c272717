"""Numerical stability of ``abs_pol`` and ``abs_pol_minimal`` on noise-free random instances.

Instances: :func:`eventgeom.simulate.reference_scene` (window 0, no noise) re-expressed in a
rotated world frame so that the camera rotation ``R_cw`` is any rotation we like: uniformly random,
or (a fraction ``--near180``) within 1 degree of 180 degrees about a random axis -- where the Cayley
parameters of the identity frame are infinite. ``abs_pol`` gets ``4..12`` lines (3 lines are
ambiguous for it: 8 poses fit them exactly), ``abs_pol_minimal`` gets 3.

Reported (with targets): median log10 rotation error of ``abs_pol`` (radians, geodesic, best
pose by its own cost) <= -10 and fewer than 0.1 % of instances above 1e-6; ``abs_pol_minimal``
returns the true pose (rotation error <= 1e-6 rad and relative translation error <= 1e-6) among its
solutions in >= 99.9 % of instances. A text histogram of the log10 errors is printed. The instance
generator and the loop are :mod:`eventgeom.experiments.templates` (also used by notebook 02).

Usage::

    python benchmarks/stability.py [--n 10000] [--seed 0] [--near180 0.2] [--check]
                                   [--save results/stability.npz]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from eventgeom.experiments.templates import run_stability, text_histogram


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=10000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--near180", type=float, default=0.2, help="fraction within 1 deg of 180 deg")
    ap.add_argument("--check", action="store_true", help="exit 1 if a target is missed")
    ap.add_argument("--save", default=None, help="save raw results (.npz)")
    args = ap.parse_args(argv)
    res = run_stability(args.n, args.seed, args.near180, progress=True)
    s = res.summary()
    print(f"\nabs_pol / abs_pol_minimal stability, {args.n} noise-free instances "
          f"({int(res.near180.sum())} within 1 deg of 180 deg), seed {args.seed}")
    print(f"{'quantity':40s} {'measured':>12s} {'target':>12s}")
    rows = [("abs_pol median log10 rot err (rad)", s["median_log10_rot_err"], "<= -10"),
            ("abs_pol frac > 1e-6 rad", s["frac_above_1e-6"], "< 0.001"),
            ("  near 180: median log10 rot err", s["median_log10_rot_err_near180"], ""),
            ("  near 180: frac > 1e-6", s["frac_above_1e-6_near180"], ""),
            ("abs_pol_minimal true pose found", s["minimal_found_frac"], ">= 0.999"),
            ("  near 180: true pose found", s["minimal_found_frac_near180"], ""),
            ("abs_pol median real roots (all frames)", s["median_n_real"], ""),
            ("abs_pol_minimal median distinct sols", s["median_n_minimal"], "")]
    for name, v, tgt in rows:
        print(f"{name:40s} {v:12.4g} {tgt:>12s}")
    print("\nabs_pol: histogram of log10 rotation error (rad)")
    print(text_histogram(res.log10_err))
    print("\nabs_pol_minimal: histogram of log10 rotation error of the closest solution (rad)")
    print(text_histogram(res.minimal_log10_err))
    if args.save:
        np.savez(args.save, **{k: getattr(res, k) for k in res.__dataclass_fields__})
        print(f"saved {args.save}")
    bad = np.flatnonzero(res.log10_err > -6)
    badm = np.flatnonzero(~res.minimal_found)
    print(f"\ninstances above 1e-6 (abs_pol): {bad[:20].tolist()}; minimal misses: {badm[:20].tolist()} "
          "(rebuild with eventgeom.experiments.templates.instance_pair(seed, i))")
    ok = (s["median_log10_rot_err"] <= -10 and s["frac_above_1e-6"] < 1e-3
          and s["minimal_found_frac"] >= 0.999)
    print("\nall targets met" if ok else "\nTARGET MISSED")
    return 0 if (ok or not args.check) else 1


if __name__ == "__main__":
    sys.exit(main())
