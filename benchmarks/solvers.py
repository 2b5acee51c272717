"""Median time per call and accuracy of every solver on the demo and the reference test settings.

Run: ``python benchmarks/solvers.py [--trials N]``. Prints two tables:

1. speed: median time per call (µs) on the demo setting (6 lines, 10 windows, 2 events, noise
   free) and the reference test setting (20 lines, 20 windows, 15 events per line per window,
   1 px, 1 ms, max_time 0.1 s: 6,000 events), with the issue's targets and the reference's Octave
   timings on this machine for scale;
2. accuracy on the reference protocol: medians over ``--trials`` scenes, beside the reference's
   measured medians (and the least-squares floor, computed on the same trials).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from eventgeom import solvers
from eventgeom.metrics import rotation_error_deg, translation_error_pct, velocity_error_pct
from eventgeom.simulate import reference_scene

DEMO = dict(n_lines=6, n_samples=10, n_events=2, max_time=0.01)
REF = dict(n_lines=20, n_samples=20, n_events=15, max_time=0.1, pixel_noise=1.0, time_noise=1e-3)


def median_time(f: Callable[[], Any], min_time: float = 0.3, max_calls: int = 2000) -> float:
    f()
    times: list[float] = []
    start = time.perf_counter()
    while time.perf_counter() - start < min_time and len(times) < max_calls:
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def speed_table(seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    demo, ref = reference_scene(rng, **DEMO), reference_scene(rng, **REF)
    rows = []
    for label, sc in (("demo", demo), ("reference test", ref)):
        w0 = sc.obs.window(0)
        cases: list[tuple[str, Callable[[], Any], str]] = [
            ("abs_lin (no refine)", lambda sc=sc, w0=w0: solvers.abs_lin(sc.lines, w0, refine=False),
             "<= 100 us (demo)"),
            ("abs_lin (refine)", lambda sc=sc, w0=w0: solvers.abs_lin(sc.lines, w0), "<= 2 ms (demo)"),
            ("vel_lin", lambda sc=sc: solvers.vel_lin(sc.lines, sc.obs, sc.pose), "<= 1 ms (ref), Octave 1.1 s"),
            ("vel_opt", lambda sc=sc: solvers.vel_opt(sc.lines, sc.obs, sc.pose), "<= 30 ms (ref), Octave 0.9 s"),
        ]
        if hasattr(solvers, "abs_pol"):
            cases.insert(2, ("abs_pol (no refine)", lambda sc=sc, w0=w0: solvers.abs_pol(sc.lines, w0),
                             "<= 600 us, Octave 5-13 ms"))
        for name, f, target in cases:
            rows.append((label, name, median_time(f) * 1e6, target))
    print(f"{'setting':<16} {'solver':<22} {'median (us)':>12}   target / reference")
    for label, name, us, target in rows:
        print(f"{label:<16} {name:<22} {us:>12.0f}   {target}")
    print("(reference under Octave on this machine, reference setting: linear pose 37 ms, "
          "linear velocity 1.1 s, optimised velocity 0.9 s per call)")


def accuracy_table(trials: int, seed: int = 1) -> None:
    rng = np.random.default_rng(seed)
    keys = ["abs_lin R", "abs_lin t", "refined R", "refined t", "vel_lin w", "vel_lin v",
            "vel_opt w", "vel_opt v", "ref-fit lin R", "ref-fit lin t", "ref-fit vel_lin w", "ref-fit vel_lin v"]
    out = np.zeros((trials, len(keys)))
    for i in range(trials):
        ss = np.random.SeedSequence([seed, i])
        for k, fit in enumerate(("svd", "reference")):
            sc = reference_scene(np.random.default_rng(ss), normal_fit=fit, **REF)
            w0 = sc.obs.window(0)
            p = solvers.abs_lin(sc.lines, w0, refine=False)[0]
            v = solvers.vel_lin(sc.lines, sc.obs, sc.pose)[0]
            row = [rotation_error_deg(sc.pose.R, p.R), translation_error_pct(sc.pose.t, p.t)]
            if k == 0:
                q = solvers.abs_lin(sc.lines, w0)[0]
                o = solvers.vel_opt(sc.lines, sc.obs, sc.pose)[0]
                out[i, :8] = row + [rotation_error_deg(sc.pose.R, q.R), translation_error_pct(sc.pose.t, q.t),
                                    velocity_error_pct(sc.velocity.omega, v.omega),
                                    velocity_error_pct(sc.velocity.v, v.v),
                                    velocity_error_pct(sc.velocity.omega, o.omega),
                                    velocity_error_pct(sc.velocity.v, o.v)]
            else:
                out[i, 8:] = row + [velocity_error_pct(sc.velocity.omega, v.omega),
                                    velocity_error_pct(sc.velocity.v, v.v)]
        del rng
        rng = None  # noqa: F841 - trials are seeded individually
    med = np.median(out, axis=0)
    ref = {"abs_lin": (0.45, 2.2), "vel_lin": (5.3, 1.07), "vel_opt": (2.2, 0.49)}
    print(f"\nAccuracy on the reference protocol, median over {trials} trials (reference's metrics):")
    print(f"{'method':<38} {'ours':>18} {'reference / target':>24}")
    print(f"{'abs_lin, reference fit, no refine':<38} {med[8]:>8.3f}° {med[9]:>7.2f}% {'0.45° / 2.2 % (ref)':>24}")
    print(f"{'abs_lin, svd fit, no refine':<38} {med[0]:>8.3f}° {med[1]:>7.2f}%")
    print(f"{'abs_lin, refined (default)':<38} {med[2]:>8.3f}° {med[3]:>7.2f}% {'<= 0.055° / 0.27 %':>24}")
    print(f"{'vel_lin, reference fit':<38} {med[10]:>8.2f}% {med[11]:>7.2f}% {'5.3 % / 1.07 % (ref)':>24}")
    print(f"{'vel_lin, svd fit (default)':<38} {med[4]:>8.2f}% {med[5]:>7.2f}%")
    print(f"{'vel_opt (default)':<38} {med[6]:>8.2f}% {med[7]:>7.2f}% {'< 2.2 % / 0.49 % (ref)':>24}")
    _ = ref


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=200)
    ap.add_argument("--no-accuracy", action="store_true")
    a = ap.parse_args()
    speed_table()
    if not a.no_accuracy:
        accuracy_table(a.trials)
