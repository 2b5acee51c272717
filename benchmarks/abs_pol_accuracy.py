"""Accuracy of ``abs_pol`` under the reference protocol (200 trials by default).

Protocol: ``reference_scene(rng, n_lines=20, n_samples=20, n_events=15, max_time=0.1,
pixel_noise=1.0, time_noise=1e-3)``, window 0 (20 slices, 300 events, 1 px noise); errors by the
reference's definitions (:func:`eventgeom.metrics.rotation_error_deg`: largest angle between
corresponding columns; :func:`~eventgeom.metrics.translation_error_pct`). The pose is the solver's
best by its own cost -- never chosen by ground truth.

Targets: ``abs_pol`` without polish at least as accurate as the reference's polynomial
method (median 0.12 deg, 90th percentile 0.29 deg, 0.65 % translation, measured with ground-truth
root choice); with polish ``refine=True`` <= 0.055 deg / 0.27 % (median).

Rows: ``abs_pol`` (default: 2 variance-weighted Gauss-Newton steps of the root polish on the
orthogonality residuals, :mod:`eventgeom.solvers.abs_pol` step 4), ``abs_pol raw roots``
(``polish_steps=0``: the minimiser of the unnormalised Cayley cost),
``abs_pol refine=True`` (:data:`eventgeom.experiments.templates.VARIANTS`; the loop and the table
are :mod:`eventgeom.experiments.templates`, shared with notebook 02).

Usage::

    python benchmarks/abs_pol_accuracy.py [--trials 200] [--seed 0]
                                          [--save results/abs_pol_accuracy.npz]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from eventgeom.experiments.templates import accuracy_table, run_accuracy


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--trials", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--save", default=None)
    args = p.parse_args(argv)
    errs = run_accuracy(args.trials, np.random.default_rng(args.seed), progress=True)
    print(f"\nreference protocol, {args.trials} trials, seed {args.seed} (deg, %)")
    print(accuracy_table(errs))
    if args.save:
        np.savez(args.save, **{k.replace(" ", "_").replace("=", "_"): v for k, v in errs.items()})
        print(f"saved {args.save}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
