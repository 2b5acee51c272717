"""Figures of the simulation study, drawn from the per-trial tables of :mod:`.sweeps`.

Every function takes pandas DataFrames (columns :data:`eventgeom.experiments.sweeps.COLUMNS`, or
the runtime table of :func:`eventgeom.experiments.sweeps.measure_runtime`) and returns a
:class:`matplotlib.figure.Figure` built without pyplot (no global state; save it with
``fig.savefig``). Failed trials (``status != "ok"``) are left out of the boxes and counted in the
annotations, so a method that fails often is visible as such.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

__all__ = ["METHOD_STYLE", "GROUPS", "sweep_boxplots", "stability_histograms", "runtime_figure",
           "degeneracy_figure", "OCTAVE_MS", "save"]

#: Colour and legend label of each method.
METHOD_STYLE: dict[str, tuple[str, str]] = {
    "abs_lin_ref": ("#08306b", "abs_lin as the reference (paper: linear)"),
    "abs_lin_raw": ("#1f77b4", "abs_lin, conditioned, no refine"),
    "abs_pol_raw": ("#d62728", "abs_pol, no polish (paper: polynomial)"),
    "abs_lin": ("#aec7e8", "abs_lin + refine (default)"),
    "abs_pol": ("#ff9896", "abs_pol + polish"),
    "abs_pol_allwin": ("#9467bd", "abs_pol, no polish, all windows as one instant"),
    "abs_pol_minimal": ("#8c564b", "abs_pol_minimal (3 lines)"),
    "poselib_pnpl": ("#2ca02c", "PoseLib PnL, RANSAC + BA"),
    "poselib_p3ll": ("#98df8a", "PoseLib P3L (3 lines)"),
    "plucker_dlt": ("#7f7f7f", "Plücker DLT"),
    "vel_lin": ("#1f77b4", "vel_lin, true pose"),
    "vel_opt": ("#d62728", "vel_opt, true pose"),
    "vel_lin@est": ("#aec7e8", "vel_lin, estimated pose"),
    "vel_opt@est": ("#ff9896", "vel_opt, estimated pose"),
}

#: Which methods each figure shows.
GROUPS: dict[str, dict[str, Sequence[str]]] = {
    "paper": {"pose": ("abs_lin_ref", "abs_lin_raw", "abs_pol_raw", "abs_lin", "abs_pol"),
              "velocity": ("vel_lin", "vel_opt", "vel_lin@est", "vel_opt@est")},
    "baselines": {"pose": ("abs_lin", "abs_pol", "poselib_pnpl", "plucker_dlt", "abs_pol_allwin",
                           "abs_pol_minimal", "poselib_p3ll")},
}

_METRICS = {"rot_deg": "rotation error (deg)", "trans_pct": "translation error (%)",
            "omega_pct": "angular velocity error (%)", "v_pct": "linear velocity error (%)"}

#: The reference's timings under Octave, ms per call, on the reference test setting (20 lines,
#: 20 windows, 15 events per line per window); the polynomial pose solver takes 5-13 ms
#: (``notes/sweeps.md``).
OCTAVE_MS: dict[str, float | tuple[float, float]] = {"abs_lin_ref": 37.0, "vel_lin": 1100.0, "vel_opt": 900.0,
                                                     "abs_pol_raw": (5.0, 13.0)}
_OCTAVE_LABEL = {"abs_lin_ref": "linear pose", "vel_lin": "linear velocity", "vel_opt": "optimised velocity",
                 "abs_pol_raw": "polynomial pose"}


def _style(m: str) -> tuple[str, str]:
    return METHOD_STYLE.get(m, ("#17becf", m))


def _present(df: Any, methods: Sequence[str]) -> list[str]:
    ok = df[df["status"] == "ok"]
    have = set(ok["method"].unique())
    return [m for m in methods if m in have]


def _boxes(ax: Any, df: Any, methods: Sequence[str], metric: str, xlabels: Sequence[str]) -> None:
    settings = sorted(df["setting"].unique())
    k = max(1, len(methods))
    width = 0.8 / k
    for j, m in enumerate(methods):
        sub = df[df["method"] == m]
        data, pos, fails = [], [], []
        for s in settings:
            rows = sub[sub["setting"] == s]
            vals = rows.loc[rows["status"] == "ok", metric].to_numpy(float)
            vals = vals[np.isfinite(vals)]
            fails.append(0.0 if len(rows) == 0 else 100.0 * (1 - len(vals) / len(rows)))
            data.append(np.maximum(vals, 1e-16) if vals.size else [np.nan])
            pos.append(s + (j - (k - 1) / 2) * width)
        color, label = _style(m)
        bp = ax.boxplot(data, positions=pos, widths=width * 0.85, showfliers=False, patch_artist=True,
                        manage_ticks=False, medianprops=dict(color="black", lw=1))
        for b in bp["boxes"]:
            b.set_facecolor(color)
        ax.plot([], [], "s", color=color, label=label)
        for p, f in zip(pos, fails):
            if f > 0:
                ax.annotate(f"{f:.0f}%", (p, 1.0), xycoords=("data", "axes fraction"), fontsize=6,
                            ha="center", va="bottom", color=color, rotation=90)
    ax.set_yscale("log")
    ax.set_xticks(range(len(settings)))
    ax.set_xticklabels([xlabels[s] for s in settings])
    ax.set_ylabel(_METRICS[metric])
    ax.grid(True, which="major", axis="y", alpha=0.3)


def _fmt(v: float) -> str:
    return f"{v:g}"


def sweep_boxplots(df: Any, sweep: Any = None, group: str = "paper") -> Figure:
    """Box plots (log scale, no fliers) of one sweep, one group of methods side by side per setting.

    Parameters
    ----------
    df : pandas.DataFrame
        Per-trial rows of one sweep.
    sweep : Sweep, optional
        For the axis label and displayed values (default: looked up by name).
    group : {"paper", "baselines"}
        ``paper``: rotation, translation, angular and linear velocity errors of the paper's
        methods (linear vs polynomial pose; linear vs optimised velocity, with the true and the
        estimated pose). ``baselines``: pose errors of ours beside PoseLib and the DLT.
        Numbers at the top of an axis are failure rates (% of trials) of the box below.
    """
    from .studies import SWEEPS
    if group not in GROUPS:
        raise ValueError(f"group must be one of {sorted(GROUPS)}, found {group!r}")
    name = str(df["sweep"].iloc[0])
    sweep = sweep or SWEEPS[name]
    xlabels = [_fmt(v) for v in sweep.display_values()]
    panels: list[tuple[str, list[str]]] = []
    for kind, metrics in (("pose", ("rot_deg", "trans_pct")), ("velocity", ("omega_pct", "v_pct"))):
        ms = _present(df, GROUPS[group].get(kind, ()))
        panels += [(mt, ms) for mt in metrics] if ms else []
    if not panels:
        fig = Figure(figsize=(6, 2))
        fig.text(0.5, 0.5, f"{name}: no method of group {group!r} has results", ha="center")
        return fig
    nrow = (len(panels) + 1) // 2
    fig = Figure(figsize=(12, 4.1 * nrow), layout="constrained")
    subs = np.atleast_1d(fig.subfigures(nrow, 1))
    for r, sub in enumerate(subs):   # one row per kind (pose / velocity), its legend above it
        row = panels[2 * r:2 * r + 2]
        axes = sub.subplots(1, 2, squeeze=False).ravel()
        for ax, (metric, ms) in zip(axes, row):
            _boxes(ax, df, ms, metric, xlabels)
            ax.set_xlabel(sweep.label)
        for ax in axes[len(row):]:
            ax.set_visible(False)
        h, lab = axes[0].get_legend_handles_labels()
        sub.legend(h, lab, loc="outside upper center", ncol=4, fontsize=8, frameon=False)
    n = df["trial"].nunique()
    fig.suptitle(f"{name}: {n} trials per setting ({group})")
    return fig


def stability_histograms(df: Any, bins: int = 60) -> Figure:
    """Histograms of log10 error on noise-free data, every method overlaid (step histograms).

    Noise-free, an exact solver's error is rounding only (about 1e-12 deg and below); ``vel_lin``
    keeps its first-order model bias (it is not exact even without noise) and ``@est`` methods
    inherit the pose error, so their histograms measure model error, not numerics.
    """
    ok = df[df["status"] == "ok"]
    fig = Figure(figsize=(12, 7), layout="constrained")
    axes = fig.subplots(2, 2).ravel()
    for ax, metric in zip(axes, _METRICS):
        kind = "pose" if metric in ("rot_deg", "trans_pct") else "velocity"
        sub = ok[ok["kind"] == kind]
        for m in sub["method"].unique():
            v = sub.loc[sub["method"] == m, metric].to_numpy(float)
            v = np.log10(np.maximum(v[np.isfinite(v)], 1e-17))
            if v.size == 0:
                continue
            color, label = _style(m)
            nfail = int(np.sum((df["method"] == m) & (df["status"] != "ok")))
            ax.hist(v, bins=np.linspace(-17, 3, bins), histtype="step", color=color, lw=1.4,
                    label=f"{label} (median {np.median(v):.1f}" + (f", {nfail} failed)" if nfail else ")"))
        ax.set_xlabel(f"log10 {_METRICS[metric]}")
        ax.set_ylabel("trials")
        ax.legend(fontsize=7)
    fig.suptitle(f"noise-free numerical stability, {df['trial'].nunique()} scenes")
    return fig


def runtime_figure(rt: Any, octave: Mapping[str, Any] | None = None) -> Figure:
    """Median µs per call per solver vs number of lines and vs events per line.

    Parameters
    ----------
    rt : pandas.DataFrame
        Columns ``solver, variable ('lines' | 'events'), value, median_us``.
    octave : dict, optional
        Reference timings in ms (default :data:`OCTAVE_MS`), drawn as markers (a band for the
        polynomial solver) at the reference test setting (20 lines, 15 events).
    """
    octave = OCTAVE_MS if octave is None else octave
    fig = Figure(figsize=(12, 4.2), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, var, xl, ref_x in ((axes[0], "lines", "number of lines (15 events per line per window)", 20),
                               (axes[1], "events", "events per line per window (20 lines)", 15)):
        sub = rt[rt["variable"] == var]
        for s in sub["solver"].unique():
            r = sub[sub["solver"] == s].sort_values("value")
            color, label = _style(s)
            vel = s.startswith("vel")
            ax.plot(r["value"], r["median_us"], "s--" if vel else "o-", color=color, label=label, ms=4)
            ref = octave.get(s)
            if isinstance(ref, tuple):
                ax.fill_between([ref_x - 1, ref_x + 1], ref[0] * 1e3, ref[1] * 1e3, color=color, alpha=0.3)
                ax.annotate(f"Octave {_OCTAVE_LABEL.get(s, s)}", (ref_x + 1.2, ref[1] * 1e3), fontsize=7,
                            color=color)
            elif ref is not None:
                ax.plot([ref_x], [ref * 1e3], "s" if vel else "*", color=color, ms=11, mec="black")
                ax.annotate(f"Octave {_OCTAVE_LABEL.get(s, s)}", (ref_x + 0.8, ref * 1e3), fontsize=7,
                            color="black", va="center")
        ax.set_yscale("log")
        ax.set_xlabel(xl)
        ax.set_ylabel("median CPU time per call (µs)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle("time per call (single-threaded CPU, the machine that ran it); marked: the reference under "
                 "Octave at 20 lines x 20 windows x 15 events")
    return fig


def degeneracy_figure(frames: Mapping[str, Any], methods: Sequence[str] = ("abs_lin", "abs_lin_raw", "abs_lin_ref",
                      "abs_pol", "abs_pol_raw", "poselib_pnpl", "plucker_dlt", "vel_opt")) -> Figure:
    """Error and reported condition number as the lines approach a degenerate configuration.

    Parameters
    ----------
    frames : dict of str to DataFrame
        One per-trial table per degeneracy sweep (``degeneracy-parallel`` ...); its ``value`` is
        the distance ``eps`` from the degenerate configuration (0: exactly degenerate).
    methods : sequence of str
        Methods to draw (those with results).

    Notes
    -----
    Top row: median rotation error (``vel_opt``: angular velocity error, %) with the
    interquartile range; middle row: median condition number reported by each solver's
    ``SolveInfo`` (where it reports one); bottom row: the fraction of results the solver flags
    ``reliable``. ``eps = 0`` is drawn at the left edge, labelled 0. The planar study
    (``degeneracy-planar``) varies the view angle instead, on a linear axis.
    """
    names = list(frames)
    fig = Figure(figsize=(4.3 * len(names), 9.5), layout="constrained")
    axes = fig.subplots(3, len(names), squeeze=False)
    for j, name in enumerate(names):
        df = frames[name]
        planar = name == "degeneracy-planar"
        vals = np.sort(df["value"].unique())
        pos_vals = vals[vals > 0]
        zero_at = pos_vals.min() / 3 if pos_vals.size else 1e-4
        xmap = {v: (v if (v > 0 or planar) else zero_at) for v in vals}
        for m in methods:
            sub = df[df["method"] == m]
            if not len(sub) or not np.any(sub["status"] == "ok"):
                continue
            metric = "omega_pct" if sub["kind"].iloc[0] == "velocity" else "rot_deg"
            xs, med, lo, hi, cond, rel = [], [], [], [], [], []
            for v in vals:
                r = sub[sub["value"] == v]
                e = r.loc[r["status"] == "ok", metric].to_numpy(float)
                e = e[np.isfinite(e)]
                # failures count as infinite error so the median shows when most trials fail
                e = np.concatenate([e, np.full(int(np.sum(r["status"] != "ok")), np.inf)])
                if e.size == 0:
                    continue
                xs.append(xmap[v])
                q = np.percentile(e, [25, 50, 75], method="nearest")  # inf-safe
                lo.append(q[0])
                med.append(q[1])
                hi.append(q[2])
                c = r.loc[r["status"] == "ok", "condition"].to_numpy(float)
                cond.append(np.median(c) if np.any(np.isfinite(c)) else np.nan)
                fl = r.loc[r["status"] == "ok", "reliable"].to_numpy(float) if "reliable" in r else np.zeros(0)
                fl = fl[np.isfinite(fl)]
                rel.append(fl.mean() if fl.size else np.nan)
            color, label = _style(m)
            if metric == "omega_pct":
                color = "black"
            ax = axes[0, j]
            ls = "--" if metric == "omega_pct" else "-"
            ax.plot(xs, np.where(np.isfinite(med), med, np.nan), "o" + ls, color=color, ms=3,
                    label=label + (" [ω %]" if metric == "omega_pct" else ""))
            ax.fill_between(xs, np.where(np.isfinite(lo), lo, np.nan), np.where(np.isfinite(hi), hi, 1e4),
                            color=color, alpha=0.15)
            if np.any(np.isfinite(cond)):
                axes[1, j].plot(xs, cond, "o" + ls, color=color, ms=3, label=label)
            if np.any(np.isfinite(rel)):
                axes[2, j].plot(xs, rel, "o" + ls, color=color, ms=3, label=label)
        for i, ax in enumerate(axes[:, j]):
            if not planar:
                ax.set_xscale("log")
            if i < 2:
                ax.set_yscale("log")
            ticks = [xmap[v] for v in vals]
            ax.set_xticks(ticks)
            ax.set_xticklabels([_fmt(v) for v in vals], fontsize=7, rotation=45)
            ax.minorticks_off()
            ax.grid(True, alpha=0.3)
            if not planar:
                ax.invert_xaxis()
        kind = name.removeprefix("degeneracy-")
        axes[0, j].set_title(f"{kind}: {df['trial'].nunique()} trials")
        axes[0, j].set_ylabel("median rotation error (deg)")
        axes[1, j].set_ylabel("median reported condition number")
        axes[2, j].set_ylabel("fraction flagged reliable")
        axes[2, j].set_ylim(-0.05, 1.05)
        axes[2, j].set_xlabel("view angle (deg) → grazing" if planar else "eps (distance from degeneracy) →0")
    axes[0, 0].legend(fontsize=6)
    if axes[1, 0].get_legend_handles_labels()[0]:
        axes[1, 0].legend(fontsize=6)
    return fig


def save(fig: Figure, path: Any, dpi: int = 110) -> None:
    """Save ``fig`` as PNG, creating the folder."""
    from pathlib import Path
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=dpi, bbox_inches="tight")
