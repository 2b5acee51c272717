"""Speed of ``abs_pol`` / ``abs_pol_minimal``: single calls and batched, median microseconds.

Instances follow the reference protocol (window 0 of
``reference_scene(rng, n_lines=20, n_samples=20, n_events=15, max_time=0.1, pixel_noise=1.0,
time_noise=1e-3)``: 20 slices, 300 events); the minimal solver gets the first three slices.
Batched: ``B`` independent instances concatenated into one ``(lines, obs)`` and solved with
:func:`~eventgeom.solvers.abs_pol.abs_pol_batch` / ``abs_pol_minimal_batch`` (one row of slice
indices per instance); the time reported is per instance.

Targets: ``abs_pol`` <= 600 us single, <= 300 us per instance batched;
``abs_pol_minimal`` <= 100 us single, <= 30 us batched. The machine is shared: each entry is the
median over ``--repeat`` timed calls (after a warm-up) of the wall time (``perf_counter``) and of
the process CPU time (``process_time_ns``, less sensitive to other jobs preempting this one), and
the whole table is the best of ``--rounds`` rounds (the least disturbed one). The targets are
judged on the wall time.

Usage::

    python benchmarks/abs_pol_speed.py [--repeat 200] [--batch 200] [--rounds 3] [--seed 0]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # small matrices; no thread contention on a shared box

import numpy as np  # noqa: E402

from eventgeom import solvers as ap  # noqa: E402
from eventgeom.experiments.templates import PROTOCOL, generated_core, imag_tol  # noqa: E402
from eventgeom.simulate import reference_scene  # noqa: E402
from eventgeom.solvers import stack_problems  # noqa: E402

IMAG_TOL = imag_tol()


def median_us(f: Callable[[], object], repeat: int) -> tuple[float, float]:
    """Median wall and CPU time of ``f()`` in microseconds over ``repeat`` calls (after one warm-up)."""
    f()
    ts = np.empty(repeat)
    cs = np.empty(repeat)
    for i in range(repeat):
        c0 = time.process_time_ns()
        t0 = time.perf_counter()
        f()
        ts[i] = time.perf_counter() - t0
        cs[i] = time.process_time_ns() - c0
    return float(np.median(ts) * 1e6), float(np.median(cs) * 1e-3)


def per(x: tuple[float, float], n: int) -> tuple[float, float]:
    return x[0] / n, x[1] / n


def measure(repeat: int, batch: int, seed: int) -> dict[str, tuple[float, float]]:
    rng = np.random.default_rng(seed)
    probs = []
    for _ in range(max(batch, 8)):
        sc = reference_scene(rng, **PROTOCOL)
        probs.append((sc.lines, sc.obs.window(0)))
    mins = [(lines, obs.select([0, 1, 2])) for lines, obs in probs]
    out: dict[str, tuple[float, float]] = {}
    k = [0]

    def cyc(fun: Callable, items: list) -> Callable[[], object]:
        def g() -> object:
            k[0] = (k[0] + 1) % len(items)
            return fun(*items[k[0]])
        return g

    out["abs_pol single"] = median_us(cyc(ap.abs_pol, probs), repeat)
    out["abs_pol single, refine=True"] = median_us(cyc(lambda a, b: ap.abs_pol(a, b, refine=True), probs),
                                                   max(repeat // 4, 5))
    out["abs_pol_minimal single"] = median_us(cyc(ap.abs_pol_minimal, mins), repeat)
    core, corem = generated_core("abs_pol"), generated_core("abs_pol_minimal")
    lines, obs = probs[0]
    data = core.pack(obs.slice_normal, lines.d[obs.slice_line])
    out["  core abs_pol.solve (1 instance, all roots)"] = median_us(lambda: core.solve(data), repeat)
    out["  core abs_pol.solve (1 instance, real roots)"] = median_us(lambda: core.solve(data, IMAG_TOL), repeat)
    l3, o3 = mins[0]
    data3 = corem.pack(o3.slice_normal, l3.d[o3.slice_line])
    out["  core abs_pol_minimal.solve (1 instance, all roots)"] = median_us(lambda: corem.solve(data3), repeat)
    out["  core abs_pol_minimal.solve (1 instance, real roots)"] = median_us(lambda: corem.solve(data3, IMAG_TOL),
                                                                            repeat)
    nb = max(repeat // 20, 3)
    L, O, rows = stack_problems(probs[:batch])
    out[f"abs_pol_batch per instance (B={batch})"] = per(median_us(lambda: ap.abs_pol_batch(L, O, rows), nb), batch)
    Lm, Om, rowsm = stack_problems(mins[:batch])
    bm = batch * 5
    rowsm_big = np.tile(rowsm, (5, 1))
    out[f"abs_pol_minimal_batch per instance (B={bm})"] = per(median_us(
        lambda: ap.abs_pol_minimal_batch(Lm, Om, rowsm_big), nb), bm)
    datab = core.pack(np.stack([o.slice_normal for _, o in probs[:batch]]),
                      np.stack([li.d[o.slice_line] for li, o in probs[:batch]]))
    out[f"  core abs_pol.solve per instance (B={batch}, real roots)"] = per(
        median_us(lambda: core.solve(datab, IMAG_TOL), nb), batch)
    data3b = corem.pack(np.stack([o.slice_normal for _, o in mins[:batch]] * 5),
                        np.stack([li.d[o.slice_line] for li, o in mins[:batch]] * 5))
    out[f"  core abs_pol_minimal.solve per instance (B={bm}, real roots)"] = per(
        median_us(lambda: corem.solve(data3b, IMAG_TOL), nb), bm)
    return out


TARGETS = {"abs_pol single": 600.0, "abs_pol_minimal single": 100.0}


def target_of(name: str) -> float | None:
    if name.startswith("abs_pol_batch"):
        return 300.0
    if name.startswith("abs_pol_minimal_batch"):
        return 30.0
    return TARGETS.get(name)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--repeat", type=int, default=200)
    p.add_argument("--batch", type=int, default=200)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--check", action="store_true", help="exit 1 if a target is missed")
    args = p.parse_args(argv)
    rounds = [measure(args.repeat, args.batch, args.seed) for _ in range(args.rounds)]
    best = {k: (min(r[k][0] for r in rounds), min(r[k][1] for r in rounds)) for k in rounds[0]}
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"\nabs_pol speed (median us; best of {args.rounds} rounds; numpy {np.__version__}; "
          f"load average {load:.1f} on {os.cpu_count()} cores)")
    print(f"{'entry':60s} {'wall us':>10s} {'cpu us':>10s} {'target':>8s} {'ok':>4s}")
    ok_all = True
    for k, (v, c) in best.items():
        tgt = target_of(k)
        ok = "" if tgt is None else ("yes" if v <= tgt else "NO")
        ok_all &= ok != "NO"
        print(f"{k:60s} {v:10.1f} {c:10.1f} {'' if tgt is None else f'{tgt:.0f}':>8s} {ok:>4s}")
    return 0 if (ok_all or not args.check) else 1


if __name__ == "__main__":
    sys.exit(main())
