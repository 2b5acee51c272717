"""Accuracy of ``abs_pol`` under the reference protocol (200 trials by default).

Protocol: ``reference_scene(rng, n_lines=20, n_samples=20, n_events=15, max_time=0.1,
pixel_noise=1.0, time_noise=1e-3)``, window 0 (20 slices, 300 events, 1 px noise); errors by the
reference's definitions (:func:`eventgeom.metrics.rotation_error_deg`: largest angle between
corresponding columns; :func:`~eventgeom.metrics.translation_error_pct`). The pose is the solver's
best by its own cost -- never chosen by ground truth.

Targets (issue 3): ``abs_pol`` without polish at least as accurate as the reference's polynomial
method (median 0.12 deg, 90th percentile 0.29 deg, 0.65 % translation, measured with ground-truth
root choice); with polish ``refine=True`` <= 0.055 deg / 0.27 % (median).

Rows: ``abs_pol`` (default: 2 variance-weighted Gauss-Newton steps of the root polish on the
orthogonality residuals, :mod:`eventgeom.solvers.abs_pol` step 4), ``abs_pol raw roots``
(``polish_steps=0``: the minimiser of the unnormalised Cayley cost),
``abs_pol refine=True``.

Usage::

    python benchmarks/abs_pol_accuracy.py [--trials 200] [--seed 0]
                                          [--save results/abs_pol_accuracy.npz]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from numpy.typing import NDArray

from eventgeom.metrics import rotation_error_deg, translation_error_pct
from eventgeom.simulate import reference_scene
from eventgeom.solvers.abs_pol import abs_pol

PROTOCOL = dict(n_lines=20, n_samples=20, n_events=15, max_time=0.1, pixel_noise=1.0, time_noise=1e-3)
VARIANTS: dict[str, dict[str, object]] = {
    "abs_pol": {},
    "abs_pol raw roots": {"polish_steps": 0},
    "abs_pol refine=True": {"refine": True},
}
TARGETS = {"abs_pol": (0.12, 0.29, 0.65), "abs_pol raw roots": (0.12, 0.29, 0.65),
           "abs_pol refine=True": (0.055, None, 0.27)}


def run(trials: int, rng: np.random.Generator, variants: dict[str, dict[str, object]] | None = None,
        progress: bool = False) -> dict[str, NDArray[np.float64]]:
    """Per-trial errors ``{name: (trials, 2)}`` = (rotation deg, translation %) for each variant."""
    variants = VARIANTS if variants is None else variants
    out = {k: np.empty((trials, 2)) for k in variants}
    it = range(trials)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc="protocol", mininterval=2.0)
    for i in it:
        sc = reference_scene(rng, **PROTOCOL)
        obs = sc.obs.window(0)
        for name, kw in variants.items():
            p = abs_pol(sc.lines, obs, **kw)[0]
            out[name][i] = (rotation_error_deg(sc.pose.R, p.R), translation_error_pct(sc.pose.t, p.t))
    return out


def table(errs: dict[str, NDArray[np.float64]]) -> str:
    rows = [f"{'solver':28s} {'rot med':>9s} {'rot p90':>9s} {'trans med':>10s}   target (med / p90 / trans)"]
    for k, e in errs.items():
        tg = TARGETS.get(k, (None, None, None))
        tgs = " / ".join("-" if x is None else f"{x:g}" for x in tg)
        rows.append(f"{k:28s} {np.median(e[:, 0]):9.4f} {np.percentile(e[:, 0], 90):9.4f} "
                    f"{np.median(e[:, 1]):10.4f}   {tgs}")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--trials", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--save", default=None)
    args = p.parse_args(argv)
    errs = run(args.trials, np.random.default_rng(args.seed), progress=True)
    print(f"\nreference protocol, {args.trials} trials, seed {args.seed} (deg, %)")
    print(table(errs))
    if args.save:
        np.savez(args.save, **{k.replace(" ", "_").replace("=", "_"): v for k, v in errs.items()})
        print(f"saved {args.save}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
