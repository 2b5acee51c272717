"""The ``sweep`` sub-command: run (or load) sweeps, print medians, draw and save the figures."""

from __future__ import annotations

import argparse
import os
import warnings
from pathlib import Path
from typing import Any

from .sweeps import (
    EXTRA_SWEEPS,
    MAIN_SWEEPS,
    _get_sweep,
    default_trials,
    fast_mode,
    load_results,
    measure_runtime,
    run_sweep,
    summary,
)

__all__ = ["draw_sweep", "main_sweep", "register_cli"]


# ---------------------------------------------------------------------------------- figures
def draw_sweep(df: Any, out: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """Draw every figure of one sweep's table; save PNGs as ``out/<sweep>_<figure>.png``.

    Returns
    -------
    dict of str to matplotlib Figure
    """
    from . import figures
    name = str(df["sweep"].iloc[0])
    sw = _get_sweep(name)
    figs: dict[str, Any] = {}
    if name == "stability":
        figs["stability"] = figures.stability_histograms(df)
    elif name.startswith("degeneracy"):
        figs["degeneracy"] = figures.degeneracy_figure({name: df})
    else:
        figs["paper"] = figures.sweep_boxplots(df, sw)
        figs["baselines"] = figures.sweep_boxplots(df, sw, group="baselines")
    if out is not None:
        Path(out).mkdir(parents=True, exist_ok=True)
        for k, f in figs.items():
            f.savefig(Path(out) / f"{name}_{k}.png", dpi=110, bbox_inches="tight")
    return figs


# ---------------------------------------------------------------------------------- CLI
def main_sweep(args: argparse.Namespace) -> int:
    """``python -m eventgeom sweep``: run (or load) the named sweep(s), print medians, draw PNGs."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if args.name == "all":
        names = list(MAIN_SWEEPS) + list(EXTRA_SWEEPS)
    elif args.name == "runtime":
        names = []
    elif args.name == "degeneracy":
        names = [n for n in EXTRA_SWEEPS if n.startswith("degeneracy")]
    else:
        names = [args.name]
    import sys

    from ..cli import UserError, check_writable_dir

    try:
        out = Path(check_writable_dir(args.out, "--out"))  # before any trial runs
    except UserError as exc:
        print(f"python -m eventgeom sweep: error: {exc}", file=sys.stderr)
        return 2
    frames = {}
    for n in names:
        sw = _get_sweep(n)
        if args.redraw:
            try:
                df = load_results(out, n)
            except FileNotFoundError as exc:
                print(f"python -m eventgeom sweep: error: --redraw: {exc}", file=sys.stderr)
                return 2
        else:
            trials = args.trials if (args.trials is not None and n in MAIN_SWEEPS) else None
            if args.trials is not None and n not in MAIN_SWEEPS:
                trials = max(1, min(default_trials(sw), args.trials))
            df = run_sweep(sw, trials, out=out, backend=args.backend, scheduler=args.scheduler,
                           jobs=args.jobs, seed=args.seed, force=args.force)
            el = df.attrs.get("meta", {}).get("elapsed_s")
            print(f"sweep {n}: {df['trial'].nunique()} trials x {len(sw.values)} settings"
                  + (f" in {el:.1f} s" if el else " (cached)"))
        frames[n] = df
        with _pd_opts():
            print(summary(df).round(4).to_string())
        figs = draw_sweep(df, out)
        for f in figs.values():
            plt.close(f)
    degen = {k: v for k, v in frames.items() if k.startswith("degeneracy")}
    if len(degen) > 1:
        from .figures import degeneracy_figure
        f = degeneracy_figure(degen)
        f.savefig(out / "degeneracy.png", dpi=110, bbox_inches="tight")
        plt.close(f)
    if args.name == "runtime" or (args.name == "all" and args.runtime):
        _runtime_cli(out, args.redraw)
    print(f"figures and per-trial CSVs in {out}/")
    return 0


def _runtime_cli(out: Path, redraw: bool) -> None:
    """Measure (serially, after the sweeps) or reload the runtime table and draw its figure."""
    import matplotlib.pyplot as plt
    import pandas as pd

    from .figures import runtime_figure
    csv = out / "runtime.csv"
    if redraw and csv.exists():
        rt = pd.read_csv(csv)
    else:
        fast = fast_mode()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rt = measure_runtime(lines=(6, 20, 30) if fast else (6, 10, 15, 20, 30),
                                 events=(3, 15, 30) if fast else (3, 6, 10, 15, 20, 30),
                                 repeats=3 if fast else 9)
        out.mkdir(parents=True, exist_ok=True)
        rt.to_csv(csv, index=False)
    with _pd_opts():
        print(rt.pivot_table(index=["variable", "value"], columns="solver", values="median_us").round(0)
              .to_string())
    f = runtime_figure(rt)
    f.savefig(out / "runtime.png", dpi=110, bbox_inches="tight")
    plt.close(f)


class _pd_opts:
    def __enter__(self) -> None:
        import pandas as pd
        self._ctx = pd.option_context("display.width", 160, "display.max_rows", 400)
        self._ctx.__enter__()

    def __exit__(self, *a: Any) -> None:
        self._ctx.__exit__(*a)


def register_cli(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``sweep`` sub-command to ``subparsers`` (from ``ArgumentParser.add_subparsers``)."""
    p = subparsers.add_parser(
        "sweep", help="Monte Carlo sweeps of the simulation study (cached, with figures)",
        description="Run the reference's simulation sweeps (one variable at a time), cache per-trial "
                    "results to OUT/<name>/trials.csv and draw PNG figures. EVENTGEOM_FAST=1 shrinks "
                    "the default trial counts.")
    p.add_argument("--name", required=True,
                   choices=list(MAIN_SWEEPS) + ["all", "degeneracy", "runtime"] + list(EXTRA_SWEEPS),
                   help="a sweep; 'degeneracy' (its three studies); 'runtime' (time per call); 'all' "
                        "(every sweep, the stability and degeneracy studies, then the runtime table)")
    from ..cli import nonnegative_int, positive_int

    def _jobs(text: str) -> int:
        """``--jobs``: a non-zero integer (joblib's convention, -1 all cores)."""
        try:
            n = int(text)
        except ValueError:
            n = 0
        if n == 0:
            raise argparse.ArgumentTypeError(f"expected a non-zero integer (-1: all cores), found {text!r}")
        return n

    p.add_argument("--trials", type=positive_int, default=None,
                   help="trials per setting (default 1000, fewer under EVENTGEOM_FAST=1)")
    p.add_argument("--out", default="results", help="output folder (default results/; checked writable first)")
    p.add_argument("--backend", choices=["joblib", "dask", "serial"], default="joblib")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address for --backend dask")
    p.add_argument("--jobs", type=_jobs, default=-1, help="joblib workers (-1: all cores; not 0)")
    p.add_argument("--seed", type=nonnegative_int, default=0)
    p.add_argument("--redraw", action="store_true", help="only redraw figures from the cached CSVs")
    p.add_argument("--force", action="store_true", help="rerun even if a matching cache exists")
    p.add_argument("--no-runtime", dest="runtime", action="store_false",
                   help="with --name all: skip the runtime measurement")
    p.set_defaults(func=main_sweep)
    return p

