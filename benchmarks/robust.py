"""Robust pose beside PoseLib: success rate, median errors and time per call at 30/50/70 % wrong slices.

Trials follow the reference protocol's first window (``reference_scene(rng, n_lines=20, n_samples=20,
n_events=15, max_time=0.1, pixel_noise=1.0, time_noise=1e-3).obs.window(0)``: 20 slices, 300 events);
exactly ``round(fraction x 20)`` slices, chosen at random, are given a random other line (drawn from a
generator of their own, so every method sees the same trials whatever it draws). On the same trials:
:func:`eventgeom.robust.estimate_pose` (defaults) and PoseLib's ``estimate_absolute_pose_pnpl`` tuned
(4 px, 100 iterations; :func:`eventgeom.experiments.baselines.poselib_pnpl`), and ours with PoseLib's
sample budget (``rob-100``: ``RansacOptions(max_iterations=100)``) and at confidence 0.9 and 0.9999
(``rob-c.9``, ``rob-c4``; the default is 0.99); beside them the oracle that knows
the right slices (``abs_pol(refine=True)`` on them). Success: <= 1 deg and
<= 2 % translation; a result not found counts as a failure; in brackets the 95 % Wilson interval.
Time: median wall and process-CPU time per call (CPU time is less sensitive to other processes
preempting this one), ours and PoseLib's in the same run, and their ratio. Also the median cost per
sample of the minimal solvers: the full ``abs_pol_minimal_batch`` and the rotations alone
(``abs_pol_minimal_rotations``, what the robust search runs), 32 samples per call.

Usage::

    python benchmarks/robust.py [--trials 300] [--seed 0] [--fractions 0.3 0.5 0.7]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # small matrices: no BLAS threads

import numpy as np  # noqa: E402

from eventgeom.experiments.baselines import poselib_available, poselib_pnpl  # noqa: E402
from eventgeom.experiments.robust import corrupt, wilson  # noqa: E402
from eventgeom.metrics import rotation_error_deg, translation_error_pct  # noqa: E402
from eventgeom.robust import PoseEstimator, RansacOptions, estimate_pose  # noqa: E402
from eventgeom.simulate import reference_scene  # noqa: E402
from eventgeom.solvers import abs_pol, abs_pol_minimal_batch  # noqa: E402
from eventgeom.solvers._abs_pol_batch import abs_pol_minimal_rotations  # noqa: E402

BUDGET_100 = RansacOptions(max_iterations=100)
#: Ours at other confidence levels than the default (the adaptive sample count's setting).
CONFIDENCES = {"rob-c.9": RansacOptions(confidence=0.9), "rob-c4": RansacOptions(confidence=0.9999)}


def timed(fn, *args, **kw):
    w, c = time.perf_counter(), time.process_time()
    out = fn(*args, **kw)
    return out, time.perf_counter() - w, time.process_time() - c


def solver_cost(rng: np.random.Generator, fn, repeat: int = 30) -> tuple[float, float]:
    """Median wall and CPU microseconds per sample of a batched minimal solver (32 samples a call)."""
    sc = reference_scene(rng, n_lines=20, n_samples=2, n_events=15, max_time=0.1, pixel_noise=1.0)
    obs = sc.obs.window(0)
    est = PoseEstimator(sc.lines, obs, 3.0, 800.0)
    s, _ = est.draw_samples(rng, 32)
    fn(sc.lines, obs, s)
    w, c = zip(*(timed(fn, sc.lines, obs, s)[1:] for _ in range(repeat)))
    return 1e6 * float(np.median(w)) / len(s), 1e6 * float(np.median(c)) / len(s)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--fractions", type=float, nargs="+", default=[0.3, 0.5, 0.7])
    args = ap.parse_args()
    have_pl = poselib_available()
    rng = np.random.default_rng(args.seed)
    scenes = [reference_scene(rng, n_lines=20, n_samples=20, n_events=15, max_time=0.1, pixel_noise=1.0,
                              time_noise=1e-3) for _ in range(args.trials)]
    # warm-up (numba kernels load)
    estimate_pose(scenes[0].lines, scenes[0].obs.window(0), focal=800.0)
    for name, fn in (("abs_pol_minimal_batch", abs_pol_minimal_batch),
                     ("abs_pol_minimal_rotations", abs_pol_minimal_rotations)):
        w, c = solver_cost(rng, fn)
        print(f"{name}: {w:.1f} us wall / {c:.1f} us CPU per sample")
    head = (f"{'wrong':>5} {'method':>8} {'success %':>9} {'95 % CI':>13} {'found %':>7} {'>5deg found':>11} "
            f"{'med deg':>8} {'med t %':>7} {'ms wall':>8} {'ms CPU':>7} {'samples':>7}")
    print(head)
    for frac in args.fractions:
        crng = np.random.default_rng([args.seed, int(round(1000 * frac))])
        rows: dict[str, list[tuple[float, float, float, float, bool, int]]] = {
            k: [] for k in ("oracle", "robust", "rob-100", *CONFIDENCES, "poselib")}
        for i, sc in enumerate(scenes):
            obs, good = corrupt(crng, sc.obs.window(0), len(sc.lines), frac)
            mrng = np.random.default_rng([args.seed, int(round(1000 * frac)), i])  # the methods' draws
            # the oracle: abs_pol (refined) on the right slices only
            (p, *_), w, c = timed(abs_pol, sc.lines, obs.select(good), refine=True)
            rows["oracle"].append((rotation_error_deg(sc.pose.R, p.R), translation_error_pct(sc.pose.t, p.t),
                                   w, c, True, 0))
            res, w, c = timed(estimate_pose, sc.lines, obs, focal=sc.camera.fx, rng=mrng)
            if res.found:
                er, et = rotation_error_deg(sc.pose.R, res.model.R), translation_error_pct(sc.pose.t, res.model.t)
            else:
                er = et = np.inf
            rows["robust"].append((er, et, w, c, res.found, res.iterations))
            # the same with PoseLib's sample budget (at most 100 minimal samples)
            res, w, c = timed(estimate_pose, sc.lines, obs, focal=sc.camera.fx, rng=mrng, options=BUDGET_100)
            if res.found:
                er, et = rotation_error_deg(sc.pose.R, res.model.R), translation_error_pct(sc.pose.t, res.model.t)
            else:
                er = et = np.inf
            rows["rob-100"].append((er, et, w, c, res.found, res.iterations))
            for name, opt in CONFIDENCES.items():
                res, w, c = timed(estimate_pose, sc.lines, obs, focal=sc.camera.fx, rng=mrng, options=opt)
                if res.found:
                    er = rotation_error_deg(sc.pose.R, res.model.R)
                    et = translation_error_pct(sc.pose.t, res.model.t)
                else:
                    er = et = np.inf
                rows[name].append((er, et, w, c, res.found, res.iterations))
            if have_pl:
                (poses, info), w, c = timed(poselib_pnpl, sc.lines, obs, sc.camera, max_epipolar_error=4.0,
                                            ransac={"max_iterations": 100}, seed=int(mrng.integers(1 << 30)),
                                            return_info=True)
                p = poses[0]
                rows["poselib"].append((rotation_error_deg(sc.pose.R, p.R), translation_error_pct(sc.pose.t, p.t),
                                        w, c, True, int(info.get("iterations", 0))))
        med = {}
        for name, r in rows.items():
            if not r:
                continue
            a = np.array(r, dtype=float)
            er, et, w, c, found, it = a.T
            ok = (er <= 1.0) & (et <= 2.0)
            fin = np.isfinite(er)
            med[name] = (np.median(w), np.median(c))
            bad = int(np.sum(found.astype(bool) & (er > 5)))
            lo, hi = wilson(int(ok.sum()), len(ok))
            ci = f"[{lo:.1f}, {hi:.1f}]"
            print(f"{frac:>5.0%} {name:>8} {100 * ok.mean():>9.1f} {ci:>13} {100 * found.mean():>7.1f} "
                  f"{bad:>11d} {np.median(er[fin]):>8.3f} {np.median(et[fin]):>7.3f} "
                  f"{1e3 * np.median(w):>8.2f} {1e3 * np.median(c):>7.2f} {np.median(it):>7.0f}")
        if "poselib" in med:
            for name in ("robust", "rob-100", *CONFIDENCES):
                print(f"{'':>5} {'ratio':>8} {name} / poselib time per call: {med[name][0] / med['poselib'][0]:.2f} "
                      f"(wall), {med[name][1] / med['poselib'][1]:.2f} (CPU)")


if __name__ == "__main__":
    main()
