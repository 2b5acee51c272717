"""Numerical stability of ``abs_pol`` and ``abs_pol_minimal`` on noise-free random instances.

Instances: :func:`eventgeom.simulate.reference_scene` (window 0, no noise) re-expressed in a
rotated world frame so that the camera rotation ``R_cw`` is any rotation we like: uniformly random,
or (a fraction ``--near180``) within 1 degree of 180 degrees about a random axis -- where the Cayley
parameters of the identity frame are infinite. ``abs_pol`` gets ``4..12`` lines (3 lines are
ambiguous for it: 8 poses fit them exactly), ``abs_pol_minimal`` gets 3.

Reported (targets of issue 3): median log10 rotation error of ``abs_pol`` (radians, geodesic, best
pose by its own cost) <= -10 and fewer than 0.1 % of instances above 1e-6; ``abs_pol_minimal``
returns the true pose (rotation error <= 1e-6 rad and relative translation error <= 1e-6) among its
solutions in >= 99.9 % of instances. A text histogram of the log10 errors is printed.

Usage::

    python benchmarks/stability.py [--n 10000] [--seed 0] [--near180 0.2] [--check]
                                   [--save results/stability.npz]
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from eventgeom import Lines3D, Observations, Pose
from eventgeom.geometry import so3_exp
from eventgeom.metrics import geodesic_error_deg
from eventgeom.simulate import reference_scene
from eventgeom.solvers.abs_pol import abs_pol, abs_pol_minimal

Array = NDArray[np.float64]


def target_rotation(rng: np.random.Generator, near180: bool) -> Array:
    """A uniformly random rotation, or one within 1 degree of 180 degrees about a random axis."""
    if not near180:
        return Rotation.random(random_state=rng).as_matrix()
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return so3_exp(axis * (np.pi - np.radians(rng.uniform(0.0, 1.0))))


def with_rotation(lines: Lines3D, pose: Pose, R_target: Array) -> tuple[Lines3D, Pose]:
    """The same scene in a rotated world frame ``X_w' = W X_w`` with ``W = R_target' R`` so that the
    camera rotation becomes ``R_target`` (``t`` and every camera-frame quantity unchanged)."""
    W = R_target.T @ pose.R
    return Lines3D(lines.d @ W.T, lines.m @ W.T), Pose(R_target, pose.t)


def noise_free_instance(rng: np.random.Generator, n_lines: int, near180: bool, n_events: int = 3
                        ) -> tuple[Lines3D, Observations, Pose]:
    """One noise-free window-0 instance with a chosen kind of rotation (see module docstring)."""
    sc = reference_scene(rng, n_lines=n_lines, n_samples=1, n_events=n_events)
    lines, pose = with_rotation(sc.lines, sc.pose, target_rotation(rng, near180))
    return lines, sc.obs.window(0), pose


@dataclass
class StabilityResult:
    near180: NDArray[np.bool_]          # (N,) instance kind
    log10_err: Array                    # (N,) abs_pol best pose, log10 rotation error (rad)
    log10_terr: Array                   # (N,) abs_pol best pose, log10 relative translation error
    minimal_found: NDArray[np.bool_]    # (N,) abs_pol_minimal returned the true pose
    minimal_log10_err: Array            # (N,) best (closest) minimal solution, log10 rotation error
    n_real: NDArray[np.int64]           # (N,) abs_pol real roots (all frames)
    n_minimal: NDArray[np.int64]        # (N,) abs_pol_minimal distinct real solutions

    def summary(self) -> dict[str, float]:
        e, f = self.log10_err, self.minimal_found
        return {"n": float(e.size), "median_log10_rot_err": float(np.median(e)),
                "frac_above_1e-6": float(np.mean(e > -6)),
                "median_log10_rot_err_near180": float(np.median(e[self.near180])) if self.near180.any()
                else float("nan"),
                "frac_above_1e-6_near180": float(np.mean(e[self.near180] > -6)) if self.near180.any()
                else float("nan"),
                "minimal_found_frac": float(np.mean(f)),
                "minimal_found_frac_near180": float(np.mean(f[self.near180])) if self.near180.any()
                else float("nan"),
                "median_n_real": float(np.median(self.n_real)),
                "median_n_minimal": float(np.median(self.n_minimal))}


def _log10(x: Array) -> Array:
    return np.log10(np.maximum(x, 1e-17))


def instance_pair(seed: int, i: int, near180_frac: float = 0.2
                  ) -> tuple[bool, tuple[Lines3D, Observations, Pose], tuple[Lines3D, Observations, Pose]]:
    """Instance ``i`` of a run with ``seed`` (its own generator, so any instance can be rebuilt):
    ``(near180, abs_pol instance with 4..12 lines, abs_pol_minimal instance with 3 lines)``."""
    rng = np.random.default_rng([seed, i])
    near = bool(rng.uniform() < near180_frac)
    a = noise_free_instance(rng, int(rng.integers(4, 13)), near)
    b = noise_free_instance(rng, 3, near)
    return near, a, b


def run(n: int, seed: int = 0, near180_frac: float = 0.2, progress: bool = False,
        **solver_kw: object) -> StabilityResult:
    """Solve ``n`` random instances with both solvers (see module docstring)."""
    kinds = np.zeros(n, bool)
    le, lt, lm = (np.empty(n) for _ in range(3))
    found = np.zeros(n, bool)
    nr, nm = np.zeros(n, np.int64), np.zeros(n, np.int64)
    it = range(n)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc="stability", mininterval=2.0)
    for i in it:
        kinds[i], (lines, obs, pose), (lines3, obs3, pose3) = instance_pair(seed, i, near180_frac)
        poses, info = abs_pol(lines, obs, return_info=True, **solver_kw)
        le[i] = _log10(np.radians(geodesic_error_deg(pose.R, poses[0].R)))
        lt[i] = _log10(np.linalg.norm(poses[0].t - pose.t) / np.linalg.norm(pose.t))
        nr[i] = info.n_candidates
        sols = abs_pol_minimal(lines3, obs3, **solver_kw)
        er = np.radians([geodesic_error_deg(pose3.R, p.R) for p in sols])
        et = np.array([np.linalg.norm(p.t - pose3.t) for p in sols]) / np.linalg.norm(pose3.t)
        found[i] = bool(np.any((er <= 1e-6) & (et <= 1e-6)))
        lm[i] = _log10(np.min(er))
        nm[i] = len(sols)
    return StabilityResult(kinds, le, lt, found, lm, nr, nm)


def text_histogram(x: Array, lo: float = -17.0, hi: float = 1.0, width: int = 50) -> str:
    """Horizontal text histogram of ``x`` in unit bins over ``[lo, hi]`` (clipped)."""
    edges = np.arange(lo, hi + 1.0)
    cnt, _ = np.histogram(np.clip(x, lo, hi - 1e-9), edges)
    top = max(int(cnt.max()), 1)
    rows = [f"  [{a:+5.0f}, {a + 1:+5.0f})  {c:6d}  " + "#" * int(round(width * c / top))
            for a, c in zip(edges[:-1], cnt)]
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=10000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--near180", type=float, default=0.2, help="fraction within 1 deg of 180 deg")
    ap.add_argument("--check", action="store_true", help="exit 1 if a target is missed")
    ap.add_argument("--save", default=None, help="save raw results (.npz)")
    args = ap.parse_args(argv)
    res = run(args.n, args.seed, args.near180, progress=True)
    s = res.summary()
    print(f"\nabs_pol / abs_pol_minimal stability, {args.n} noise-free instances "
          f"({int(res.near180.sum())} within 1 deg of 180 deg), seed {args.seed}")
    print(f"{'quantity':40s} {'measured':>12s} {'target':>12s}")
    rows = [("abs_pol median log10 rot err (rad)", s["median_log10_rot_err"], "<= -10"),
            ("abs_pol frac > 1e-6 rad", s["frac_above_1e-6"], "< 0.001"),
            ("  near 180: median log10 rot err", s["median_log10_rot_err_near180"], ""),
            ("  near 180: frac > 1e-6", s["frac_above_1e-6_near180"], ""),
            ("abs_pol_minimal true pose found", s["minimal_found_frac"], ">= 0.999"),
            ("  near 180: true pose found", s["minimal_found_frac_near180"], ""),
            ("abs_pol median real roots (all frames)", s["median_n_real"], ""),
            ("abs_pol_minimal median distinct sols", s["median_n_minimal"], "")]
    for name, v, tgt in rows:
        print(f"{name:40s} {v:12.4g} {tgt:>12s}")
    print("\nabs_pol: histogram of log10 rotation error (rad)")
    print(text_histogram(res.log10_err))
    print("\nabs_pol_minimal: histogram of log10 rotation error of the closest solution (rad)")
    print(text_histogram(res.minimal_log10_err))
    if args.save:
        np.savez(args.save, **{k: getattr(res, k) for k in res.__dataclass_fields__})
        print(f"saved {args.save}")
    bad = np.flatnonzero(res.log10_err > -6)
    badm = np.flatnonzero(~res.minimal_found)
    print(f"\ninstances above 1e-6 (abs_pol): {bad[:20].tolist()}; minimal misses: {badm[:20].tolist()} "
          "(rebuild with instance_pair(seed, i))")
    ok = (s["median_log10_rot_err"] <= -10 and s["frac_above_1e-6"] < 1e-3
          and s["minimal_found_frac"] >= 0.999)
    print("\nall targets met" if ok else "\nTARGET MISSED")
    return 0 if (ok or not args.check) else 1


if __name__ == "__main__":
    sys.exit(main())
