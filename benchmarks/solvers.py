"""Median time per call and accuracy of every solver on the demo and the reference test settings.

Run: ``python benchmarks/solvers.py [--trials N]``. Prints two tables:

1. speed: median time per call (µs) on the demo setting (6 lines, 10 windows, 2 events, noise
   free) and the reference test setting (20 lines, 20 windows, 15 events per line per window,
   1 px, 1 ms, max_time 0.1 s: 6,000 events) on the machine that runs it, with the targets and the
   reference's timings under Octave for scale;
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
from eventgeom.simulate import REFERENCE_PROTOCOL, reference_scene

DEMO = dict(n_lines=6, n_samples=10, n_events=2, max_time=0.01)
REF = dict(REFERENCE_PROTOCOL)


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
    print("(the reference's timings under Octave, reference setting: linear pose 37 ms, "
          "linear velocity 1.1 s, optimised velocity 0.9 s per call)")


def _trial(i: int, seed: int) -> list[float]:
    """One reference-protocol trial: errors of every method (same scene for both normal fits)."""
    out: list[float] = []
    # (a) the reference's configuration: unnormalised lines, polynomial normal fit, methods as is
    sc = reference_scene(np.random.default_rng([seed, i]), normal_fit="reference", plucker="reference", **REF)
    w0 = sc.obs.window(0)
    p = solvers.abs_lin(sc.lines, w0, refine=False, normalize=False)[0]
    v = solvers.vel_lin(sc.lines, sc.obs, sc.pose)[0]
    o = solvers.vel_opt(sc.lines, sc.obs, sc.pose, residual="algebraic")[0]
    out += [rotation_error_deg(sc.pose.R, p.R), translation_error_pct(sc.pose.t, p.t),
            velocity_error_pct(sc.velocity.omega, v.omega), velocity_error_pct(sc.velocity.v, v.v),
            velocity_error_pct(sc.velocity.omega, o.omega), velocity_error_pct(sc.velocity.v, o.v)]
    # defaults: unit lines, SVD normals (same random draws)
    sc = reference_scene(np.random.default_rng([seed, i]), **REF)
    w0 = sc.obs.window(0)
    p = solvers.abs_lin(sc.lines, w0, refine=False)[0]
    v = solvers.vel_lin(sc.lines, sc.obs, sc.pose)[0]
    out += [rotation_error_deg(sc.pose.R, p.R), translation_error_pct(sc.pose.t, p.t),
            velocity_error_pct(sc.velocity.omega, v.omega), velocity_error_pct(sc.velocity.v, v.v)]
    q = solvers.abs_lin(sc.lines, w0)[0]
    f = solvers.refine_pose(sc.lines, w0, sc.pose, orth_weight=0.0)  # the floor: LSQ from the truth
    o = solvers.vel_opt(sc.lines, sc.obs, sc.pose)[0]
    of = solvers.vel_opt(sc.lines, sc.obs, sc.pose, init=sc.velocity)[0]
    for a, b in ((q, f),):
        out += [rotation_error_deg(sc.pose.R, a.R), translation_error_pct(sc.pose.t, a.t),
                rotation_error_deg(sc.pose.R, b.R), translation_error_pct(sc.pose.t, b.t)]
    for a in (o, of):
        out += [velocity_error_pct(sc.velocity.omega, a.omega), velocity_error_pct(sc.velocity.v, a.v)]
    return out


def accuracy_table(trials: int, seed: int = 1) -> None:
    med = np.median(np.array([_trial(i, seed) for i in range(trials)]), axis=0)
    rows = [
        ("(a) abs_lin, reference configuration", med[0], med[1], "deg/%", "0.45 / 2.2 (reference)"),
        ("(a) vel_lin, reference configuration", med[2], med[3], "%/%", "5.3 / 1.07 (reference)"),
        ("(a) vel_opt algebraic, reference config.", med[4], med[5], "%/%", "2.2 / 0.49 (reference)"),
        ("abs_lin, no refine (normalized frame)", med[6], med[7], "deg/%", ""),
        ("vel_lin (default)", med[8], med[9], "%/%", ""),
        ("(b, c) abs_lin, refined (default)", med[10], med[11], "deg/%", "<= 0.055 / 0.27; PoseLib 0.061 / 0.31"),
        ("  floor: LSQ of every event from truth", med[12], med[13], "deg/%", "0.049 / 0.24 (other trials)"),
        ("(b) vel_opt (default)", med[14], med[15], "%/%", "< 2.2 / 0.49 (reference)"),
        ("  floor: vel_opt from the truth", med[16], med[17], "%/%", "1.92 / 0.40 (other trials)"),
    ]
    print(f"\nAccuracy on the reference protocol: medians over {trials} trials (the reference's metrics;")
    print("rotation: largest column angle, t: |t - t^|/|t|, velocities: |x - x^|/(|x| + |x^|)).")
    print(f"{'method':<42} {'R or w':>9} {'t or v':>9}  unit    reference / target")
    for name, a, b, unit, ref in rows:
        print(f"{name:<42} {a:>9.4f} {b:>9.4f}  {unit:<7} {ref}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=200)
    ap.add_argument("--no-accuracy", action="store_true")
    a = ap.parse_args()
    speed_table()
    if not a.no_accuracy:
        accuracy_table(a.trials)
