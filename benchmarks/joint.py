"""Joint pose-velocity refinement against the independent estimates, and the covariances' consistency.

Accuracy (``--trials``, default 200): reference protocol (``REFERENCE_PROTOCOL``: 20 lines, 20 windows,
15 events, 1 px, 1 ms window-time noise). Methods: ``independent`` (``abs_pol(obs.window(0),
refine=True)`` then ``vel_opt`` at that pose), ``joint`` (:func:`refine_pose_velocity` from that pose and
``vel_lin``), ``joint_offsets`` (the same with ``time_offsets=True``), ``floor`` (joint LM from the
truth), ``floor_offsets``. Prints median / 90th percentile errors and median time per call.

Consistency (``--nees-trials``, default 500): protocol scenes at 0.5 / 1 / 2 px with exact times (and at
1 px with 1 ms jitter, also with ``time_offsets`` and ``time_sigma``): mean NEES of the pose
(``refine_pose`` on window 0, distances only, :func:`pose_covariance`), the velocity (``vel_opt`` at the
true pose, :func:`velocity_covariance`) and the joint estimate (12), against the 95 % chi-square band
of the mean. ``--jitter-only``: the 1 ms level alone.

``--out DIR`` writes ``joint_accuracy.csv``, ``joint_nees.csv`` and the two figures.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.stats import chi2

from eventgeom.experiments.joint import LEVELS, accuracy, consistency
from eventgeom.simulate import REFERENCE_PROTOCOL, reference_scene
from eventgeom.solvers._joint import refine_pose_velocity


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=200)
    ap.add_argument("--nees-trials", type=int, default=500)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--jitter-only", action="store_true", help="NEES at 1 px with 1 ms window-time noise only")
    a = ap.parse_args()
    refine_pose_velocity(*(lambda s: (s.lines, s.obs, s.pose, s.velocity))(
        reference_scene(np.random.default_rng(0), **REFERENCE_PROTOCOL)))  # compile / load the kernels
    df = accuracy(a.trials)
    if a.trials:
        print(f"accuracy, {a.trials} protocol trials: median (90th percentile)")
    for m, g in df.groupby("method", sort=False) if a.trials else ():
        cells = [f"{k} {g[k].median():.4g} ({g[k].quantile(0.9):.4g})" for k in ("rot_deg", "trans_pct", "omega_pct",
                                                                                  "v_pct")]
        print(f"  {m:14s} " + "  ".join(cells) + f"  time {1e3 * g['seconds'].median():.1f} ms")
    nd = consistency(a.nees_trials, levels=LEVELS[3:] if a.jitter_only else LEVELS)
    print(f"NEES, {a.nees_trials} trials per row: mean [95 % band of the mean]")
    for (px, tn, est), g in nd.groupby(["noise_px", "time_noise_ms", "estimate"], sort=False):
        k, n = int(g["dof"].iloc[0]), len(g)
        lo, hi = chi2.ppf([0.025, 0.975], k * n) / n
        print(f"  {px:g} px, {tn:g} ms  {est:14s} {g['nees'].mean():8.2f}  [{lo:.2f}, {hi:.2f}]  "
              f"median {g['nees'].median():.2f}")
    if a.out is not None:
        from eventgeom.experiments.joint import joint_vs_independent_figure, nees_figure

        a.out.mkdir(parents=True, exist_ok=True)
        nd.to_csv(a.out / "joint_nees.csv", index=False)
        if a.trials:
            df.to_csv(a.out / "joint_accuracy.csv", index=False)
            joint_vs_independent_figure(df).savefig(a.out / "joint_vs_independent.png", dpi=110)
        nees_figure(nd).savefig(a.out / "joint_nees.png", dpi=110)


if __name__ == "__main__":
    main()
