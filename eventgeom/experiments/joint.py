"""Studies of the joint pose-velocity refinement: :func:`accuracy` (errors against the independent
estimates) and :func:`consistency` (NEES of every covariance) on protocol trials, and their figures
:func:`joint_vs_independent_figure`, :func:`nees_figure`. ``benchmarks/joint.py`` prints them.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ..metrics import rotation_error_deg, translation_error_pct, velocity_error_pct
from ..simulate import REFERENCE_PROTOCOL, reference_scene
from ..solvers import abs_pol, refine_pose, vel_lin, vel_opt
from ..solvers._joint import nees, pose_covariance, refine_pose_velocity, velocity_covariance

__all__ = ["joint_vs_independent_figure", "nees_figure", "JOINT_METHODS", "accuracy", "consistency", "LEVELS"]

#: Methods of the accuracy frame, in plotting order, with colours and labels.
JOINT_METHODS = {"independent": ("#1f77b4", "abs_pol (window 0) + vel_opt"),
                 "joint": ("#d62728", "joint (from abs_pol + vel_lin)"),
                 "joint_offsets": ("#ff7f0e", "joint + window time offsets"),
                 "floor": ("#7f7f7f", "floor: joint LM from the truth"),
                 "floor_offsets": ("#c7c7c7", "floor with time offsets")}

_METRICS = (("rot_deg", "rotation error R(t0) [deg]"), ("trans_pct", "translation error t(t0) [%]"),
            ("omega_pct", "angular velocity error [%]"), ("v_pct", "linear velocity error [%]"))


def _check_columns(df: Any, cols: tuple[str, ...], who: str) -> None:
    missing = [c for c in cols if c not in getattr(df, "columns", ())]
    if missing:
        raise ValueError(f"{who}: df lacks the columns {missing} (found {list(getattr(df, 'columns', []))})")


def joint_vs_independent_figure(df: Any) -> Figure:
    """Box plots (log scale, no fliers) of R, t, omega and v errors per method, the floor's median dashed.

    Parameters
    ----------
    df : pandas.DataFrame
        One row per trial and method: ``method`` (keys of :data:`JOINT_METHODS`; others are drawn in
        grey), ``rot_deg``, ``trans_pct``, ``omega_pct``, ``v_pct``.
    """
    _check_columns(df, ("method",) + tuple(m for m, _ in _METRICS), "joint_vs_independent_figure")
    present = list(dict.fromkeys(df["method"]))
    methods = [m for m in JOINT_METHODS if m in present] + [m for m in present if m not in JOINT_METHODS]
    fig = Figure(figsize=(13, 3.8), layout="constrained")
    axes = fig.subplots(1, len(_METRICS))
    for ax, (metric, label) in zip(axes, _METRICS):
        data = [np.maximum(df.loc[df["method"] == m, metric].to_numpy(float), 1e-16) for m in methods]
        bp = ax.boxplot(data, showfliers=False, patch_artist=True, medianprops=dict(color="black", lw=1))
        for b, m in zip(bp["boxes"], methods):
            b.set_facecolor(JOINT_METHODS.get(m, ("#bbbbbb", m))[0])
        if "floor" in methods:
            ax.axhline(float(np.median(data[methods.index("floor")])), color="k", ls="--", lw=0.8)
        ax.set_yscale("log")
        ax.set_xticks(range(1, len(methods) + 1))
        ax.set_xticklabels(methods, rotation=30, ha="right", fontsize=8)
        ax.set_ylabel(label)
        ax.grid(True, axis="y", which="major", alpha=0.3)
    handles = [axes[0].plot([], [], "s", color=JOINT_METHODS.get(m, ("#bbbbbb", m))[0])[0] for m in methods]
    fig.legend(handles, [JOINT_METHODS.get(m, ("", m))[1] for m in methods], loc="outside lower center",
               ncol=len(methods), fontsize=8, frameon=False)
    n = df.loc[df["method"] == methods[0]].shape[0] if methods else 0
    fig.suptitle(f"Independent vs joint pose-velocity estimates ({n} trials; dashed: the floor's median)",
                 fontsize=10)
    return fig


def nees_figure(df: Any, bins: int = 40) -> Figure:
    """NEES histograms (density) per estimate, one step curve per noise level, against the chi-square pdf.

    Parameters
    ----------
    df : pandas.DataFrame
        One row per trial: ``estimate`` (e.g. pose / velocity / joint), ``dof`` (its chi-square degrees
        of freedom), ``noise_px``, ``nees``; optional ``time_noise_ms`` (levels with time noise are
        labelled so).
    bins : int
        Histogram bins over ``[0, 4 dof]``.
    """
    from scipy.stats import chi2

    _check_columns(df, ("estimate", "dof", "noise_px", "nees"), "nees_figure")
    ests = list(dict.fromkeys(df["estimate"]))
    fig = Figure(figsize=(3.6 * max(len(ests), 1), 3.4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, max(len(ests), 1)))
    tn = df["time_noise_ms"] if "time_noise_ms" in df.columns else np.zeros(len(df))
    levels = list(dict.fromkeys(zip(df["noise_px"], tn)))
    for ax, est in zip(axes, ests):
        sub_mask = (df["estimate"] == est).to_numpy()
        k = int(df.loc[sub_mask, "dof"].iloc[0])
        edges = np.linspace(0.0, 4.0 * k, bins + 1)
        for j, (px, t) in enumerate(levels):  # one colour per noise level across the panels
            m = sub_mask & (df["noise_px"].to_numpy() == px) & (np.asarray(tn) == t)
            vals = df.loc[m, "nees"].to_numpy(float)
            if vals.size == 0:
                continue
            lab = f"{px:g} px" + (f", {t:g} ms" if t else "") + f" (mean {vals.mean():.1f})"
            ax.hist(np.clip(vals, 0.0, edges[-1]), bins=edges, density=True, histtype="step", lw=1.2, label=lab,
                    color=f"C{j}")
        xs = np.linspace(0.0, edges[-1], 200)
        ax.plot(xs, chi2.pdf(xs, k), "k--", lw=1, label=f"chi-square({k})")
        ax.set_title(f"{est} ({k} dof)", fontsize=10)
        ax.set_xlabel("NEES (last bin: all beyond)")
        ax.legend(fontsize=7)
    axes[0].set_ylabel("density")
    return fig


def _errors(sc: Any, p: Any, v: Any) -> dict[str, float]:
    return dict(rot_deg=rotation_error_deg(sc.pose.R, p.R), trans_pct=translation_error_pct(sc.pose.t, p.t),
                omega_pct=velocity_error_pct(sc.velocity.omega, v.omega), v_pct=velocity_error_pct(sc.velocity.v, v.v))


def accuracy(n: int, seed: int = 0, progress: bool = False) -> Any:
    """Independent vs joint estimates on ``n`` protocol trials (``REFERENCE_PROTOCOL``, scene
    ``default_rng([seed, i])``): one row per (trial, method) with ``rot_deg, trans_pct, omega_pct, v_pct, seconds``."""
    import pandas as pd
    from tqdm.auto import tqdm

    rows = []
    for i in tqdm(range(n), desc="joint accuracy", disable=not progress):
        sc = reference_scene(np.random.default_rng([seed, i]), **REFERENCE_PROTOCOL)
        L, o = sc.lines, sc.obs
        t = time.perf_counter()
        p0 = abs_pol(L, o.window(0), refine=True)[0]
        t_pose = time.perf_counter() - t
        t = time.perf_counter()
        vo = vel_opt(L, o, p0)[0]
        secs = t_pose + time.perf_counter() - t
        rows.append(dict(trial=i, method="independent", seconds=secs, **_errors(sc, p0, vo)))
        v0 = vel_lin(L, o, p0)[0]
        for name, start, kw in (("joint", (p0, v0), {}), ("joint_offsets", (p0, v0), dict(time_offsets=True)),
                                ("floor", (sc.pose, sc.velocity), {}),
                                ("floor_offsets", (sc.pose, sc.velocity), dict(time_offsets=True))):
            t = time.perf_counter()
            p, v = refine_pose_velocity(L, o, *start, **kw)
            rows.append(dict(trial=i, method=name, seconds=time.perf_counter() - t, **_errors(sc, p, v)))
    return pd.DataFrame(rows)


#: (pixel noise, window-time noise in seconds) levels of :func:`consistency`.
LEVELS = ((0.5, 0.0), (1.0, 0.0), (2.0, 0.0), (1.0, 1e-3))


def consistency(n: int, seed: int = 1, levels: Any = LEVELS, progress: bool = False) -> Any:
    """NEES of the pose, velocity and joint covariances on ``n`` protocol trials per ``(pixel noise, time
    noise)`` level: one row per (level, trial, estimate) with ``dof`` and ``nees``."""
    import pandas as pd
    from tqdm.auto import tqdm

    rows = []
    proto = {k: v for k, v in REFERENCE_PROTOCOL.items() if k not in ("pixel_noise", "time_noise")}
    for px, tn in levels:
        for i in tqdm(range(n), desc=f"NEES {px:g} px, {1e3 * tn:g} ms", disable=not progress):
            sc = reference_scene(np.random.default_rng([seed, int(10 * px), int(tn * 1e4), i]), pixel_noise=px,
                                 time_noise=tn, **proto)
            L, o = sc.lines, sc.obs
            w0 = o.window(0)
            p = refine_pose(L, w0, sc.pose, orth_weight=0.0)
            base = dict(trial=i, noise_px=px, time_noise_ms=1e3 * tn)
            rows.append(dict(base, estimate="pose", dof=6, nees=nees(pose_covariance(L, w0, p), sc.pose, p)))
            v = vel_opt(L, o, sc.pose)[0]
            rows.append(dict(base, estimate="velocity", dof=6,
                             nees=nees(velocity_covariance(L, o, sc.pose, v), vel_true=sc.velocity, vel_est=v)))
            pj, vj, info = refine_pose_velocity(L, o, p, vel_lin(L, o, p)[0], return_info=True)
            rows.append(dict(base, estimate="joint", dof=12,
                             nees=nees(info.detail["covariance"], sc.pose, pj, sc.velocity, vj)))
            if tn > 0:  # offsets; the window-time noise propagated into the covariance (time_sigma)
                for name, kw in (("joint_offsets", dict(time_offsets=True)), ("joint_time_sigma", dict(time_sigma=tn)),
                                 ("joint_offsets_time_sigma", dict(time_offsets=True, time_sigma=tn))):
                    pj, vj, info = refine_pose_velocity(L, o, p, vel_lin(L, o, p)[0], return_info=True, **kw)
                    rows.append(dict(base, estimate=name, dof=12,
                                     nees=nees(info.detail["covariance"], sc.pose, pj, sc.velocity, vj)))
    return pd.DataFrame(rows)
