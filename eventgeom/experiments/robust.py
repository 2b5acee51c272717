"""Studies of the robust pose: success and error against the fraction of wrong slices, beside PoseLib.

:func:`outlier_trials` runs the protocol of ``benchmarks/robust.py`` (reference protocol's first
window: 20 lines, 15 events, 1 px; exactly ``round(f S)`` slices given a random other line) for
:func:`~eventgeom.robust.estimate_pose`, tuned PoseLib and the oracle on the same trials;
:func:`outlier_summary` tabulates it (Wilson intervals), :func:`outlier_figure` plots it, and
:func:`cached` keeps a heavy table on disk. Success: <= 1 deg and <= 2 % translation.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ..metrics import rotation_error_deg, translation_error_pct
from ..observations import Observations

__all__ = ["corrupt", "outlier_trials", "outlier_summary", "outlier_figure", "wilson", "cached",
           "ROBUST_METHODS"]

#: Methods of :func:`outlier_trials`, in plotting order, with colours and labels.
ROBUST_METHODS = {"oracle": ("#7f7f7f", "oracle: abs_pol(refine) on the right slices"),
                  "robust": ("#d62728", "estimate_pose (LO-MSAC)"),
                  "poselib": ("#1f77b4", "PoseLib estimate_absolute_pose_pnpl (4 px, 100 it.)")}


def corrupt(rng: np.random.Generator, obs: Observations, n_lines: int, frac: float) -> tuple[Observations, Any]:
    """``obs`` with exactly ``round(frac S)`` random slices given a random other line, and the right-slice mask (S,)."""
    bad = rng.choice(obs.n_slices, int(round(frac * obs.n_slices)), replace=False)
    sl = obs.slice_line.copy()
    sl[bad] = (sl[bad] + rng.integers(1, n_lines, bad.size)) % n_lines
    good = np.ones(obs.n_slices, bool)
    good[bad] = False
    return Observations(sl, obs.slice_time, obs.slice_normal, obs.slice_window, obs.event_slice,
                        obs.event_bearing, obs.event_time, obs.t0), good


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval (percent) of a binomial rate ``k / n``."""
    if n == 0:
        return float("nan"), float("nan")
    p = k / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return 100 * (c - h), 100 * (c + h)


def outlier_trials(n_trials: int, fractions: Any = (0.0, 0.3, 0.5, 0.7), seed: int = 0,
                   progress: bool = True) -> Any:
    """One row per (trial, fraction, method): ``rot_deg, trans_pct`` (inf when not found), ``found``,
    ``success``, ``wall_ms``, ``cpu_ms`` (process time) and ``samples`` (minimal samples drawn; PoseLib:
    its iterations). Scenes ``reference_scene(default_rng([seed, i]), 20 lines, 20 windows, 15 events,
    1 px, 1 ms)``; the corruption has its own generator, each method its own per trial."""
    import pandas as pd
    from tqdm.auto import tqdm

    from ..robust import estimate_pose
    from ..simulate import reference_scene
    from ..solvers import abs_pol
    from .baselines import poselib_available, poselib_pnpl

    have_pl = poselib_available()
    rows = []
    for i in tqdm(range(n_trials), desc="robust trials", disable=not progress):
        sc = reference_scene(np.random.default_rng([seed, i]), n_lines=20, n_samples=20, n_events=15,
                             max_time=0.1, pixel_noise=1.0, time_noise=1e-3)
        for frac in fractions:
            key = int(round(1000 * frac))
            obs, good = corrupt(np.random.default_rng([seed, i, key, 1]), sc.obs.window(0), len(sc.lines), frac)
            mrng = np.random.default_rng([seed, i, key, 2])
            runs: list[tuple[str, Callable[..., Any], tuple[Any, ...]]] = [
                ("oracle", _oracle, (abs_pol, sc, obs, good)), ("robust", _robust, (estimate_pose, sc, obs, mrng))]
            if have_pl:
                runs.append(("poselib", _pl, (poselib_pnpl, sc, obs, mrng)))
            for name, run, args in runs:
                w, c = time.perf_counter(), time.process_time()
                pose, found, samples = run(*args)
                w, c = time.perf_counter() - w, time.process_time() - c
                er = rotation_error_deg(sc.pose.R, pose.R) if found else np.inf
                et = translation_error_pct(sc.pose.t, pose.t) if found else np.inf
                rows.append(dict(trial=i, frac=frac, method=name, rot_deg=er, trans_pct=et, found=found,
                                 success=bool(er <= 1.0 and et <= 2.0), wall_ms=1e3 * w, cpu_ms=1e3 * c,
                                 samples=samples))
    return pd.DataFrame(rows)


def _oracle(abs_pol: Any, sc: Any, obs: Observations, good: Any) -> tuple[Any, bool, int]:
    return abs_pol(sc.lines, obs.select(good), refine=True)[0], True, 0


def _robust(estimate_pose: Any, sc: Any, obs: Observations, rng: np.random.Generator) -> tuple[Any, bool, int]:
    res = estimate_pose(sc.lines, obs, focal=sc.camera.fx, rng=rng)
    return res.model, res.found, res.iterations


def _pl(poselib_pnpl: Any, sc: Any, obs: Observations, rng: np.random.Generator) -> tuple[Any, bool, int]:
    poses, info = poselib_pnpl(sc.lines, obs, sc.camera, max_epipolar_error=4.0, ransac={"max_iterations": 100},
                               seed=int(rng.integers(1 << 30)), return_info=True)
    return poses[0], True, int(info.get("iterations", 0))


def outlier_summary(df: Any) -> Any:
    """Per fraction and method: success % with its 95 % Wilson interval, found %, results > 5 deg
    reported as found, median errors of the found results, median CPU and wall ms per call, median samples."""
    import pandas as pd

    rows = []
    for (frac, method), g in df.groupby(["frac", "method"], sort=True):
        k, n = int(g["success"].sum()), len(g)
        lo, hi = wilson(k, n)
        fin = g[np.isfinite(g["rot_deg"])]
        rows.append(dict(frac=frac, method=method, trials=n, success_pct=100 * k / n, ci_lo=lo, ci_hi=hi,
                         found_pct=100 * g["found"].mean(),
                         found_over_5deg=int((g["found"] & (g["rot_deg"] > 5)).sum()),
                         med_rot_deg=fin["rot_deg"].median(), med_trans_pct=fin["trans_pct"].median(),
                         cpu_ms=g["cpu_ms"].median(), wall_ms=g["wall_ms"].median(), samples=g["samples"].median()))
    return pd.DataFrame(rows)


def outlier_figure(df: Any) -> Figure:
    """Success rate (with 95 % intervals), median rotation error and median CPU time per call against
    the fraction of wrong slices, one line per method."""
    s = outlier_summary(df)
    fig = Figure(figsize=(13, 3.8))
    axs = fig.subplots(1, 3)
    for m, (col, label) in ROBUST_METHODS.items():
        g = s[s["method"] == m]
        if g.empty:
            continue
        x = 100 * g["frac"].to_numpy()
        y = g["success_pct"].to_numpy()
        err = np.clip([y - g["ci_lo"].to_numpy(), g["ci_hi"].to_numpy() - y], 0.0, None)  # rounding at 0 / 100 %
        axs[0].errorbar(x, y, yerr=err, color=col, marker="o", capsize=3, label=label)
        axs[1].plot(x, g["med_rot_deg"], color=col, marker="o", label=label)
        axs[2].plot(x, g["cpu_ms"], color=col, marker="o", label=label)
    axs[0].set(xlabel="wrong slices [%]", ylabel="success (<= 1 deg, <= 2 %) [%]")
    axs[1].set(xlabel="wrong slices [%]", ylabel="median rotation error (found) [deg]")
    axs[2].set(xlabel="wrong slices [%]", ylabel="median CPU time per call [ms]", yscale="log")
    for ax in axs:
        ax.grid(alpha=0.3)
    axs[0].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    return fig


def cached(path: str | Path, compute: Callable[[], Any]) -> Any:
    """The table stored at ``path`` (CSV), else ``compute()`` written there first."""
    import pandas as pd

    path = Path(path)
    if path.is_file():
        return pd.read_csv(path)
    df = compute()
    path.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(path, index=False)
    return df
