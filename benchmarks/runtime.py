"""Median time per call of every solver vs number of lines and events per line.

Feeds the runtime figure (``results/runtime.csv``, ``results/runtime.png`` and, with
``--docs``, ``docs/figures/runtime.png``). The setting is the reference test setting (20 windows,
1 px, 1 ms noise) with 15 events per line per window while the lines vary and 20 lines while the
events vary. For context, the reference's timings under Octave (``notes/sweeps.md``), per call on
20 lines x 20 windows x 15 events: linear pose 37 ms, linear velocity 1.1 s, optimised velocity
0.9 s; its polynomial pose solver 5-13 ms.

Usage::

    python benchmarks/runtime.py [--repeats 9] [--out results] [--docs]

``EVENTGEOM_FAST=1`` uses 3 repeats and fewer settings. Timings are wall time on the machine that runs
it: read them as orders of magnitude.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # before numpy loads
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

from eventgeom.experiments.figures import OCTAVE_MS, runtime_figure, save  # noqa: E402
from eventgeom.experiments.sweeps import fast_mode, measure_runtime  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--out", default="results")
    ap.add_argument("--docs", action="store_true", help="also write docs/figures/runtime.png")
    args = ap.parse_args(argv)
    fast = fast_mode()
    repeats = args.repeats or (3 if fast else 9)
    lines = (6, 20, 30) if fast else (6, 10, 15, 20, 30)
    events = (3, 15, 30) if fast else (3, 6, 10, 15, 20, 30)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rt = measure_runtime(lines=lines, events=events, repeats=repeats)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rt.to_csv(out / "runtime.csv", index=False)
    table = rt.pivot_table(index=["variable", "value"], columns="solver", values="median_us")
    print(f"median CPU µs per call, single-threaded BLAS ({repeats} calls per point)")
    print(table.round(0).to_string())
    ref = rt[((rt.variable == "lines") & (rt.value == 20))]
    print("\nreference test setting (20 lines, 20 windows, 15 events) vs the reference under Octave:")
    for _, r in ref.iterrows():
        o = OCTAVE_MS.get(str(r.solver))
        if o is None:
            o_txt = ""
        else:
            o_txt = f"  Octave {o[0]:g}-{o[1]:g} ms" if isinstance(o, tuple) else f"  Octave {o:g} ms"
        print(f"  {r.solver:16s} {r.median_us / 1e3:9.3f} ms CPU ({r.wall_us / 1e3:8.3f} ms wall){o_txt}")
    fig = runtime_figure(rt)
    save(fig, out / "runtime.png")
    if args.docs:
        save(fig, Path(__file__).resolve().parents[1] / "docs" / "figures" / "runtime.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
