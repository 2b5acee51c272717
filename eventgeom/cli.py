"""Command line: ``python -m eventgeom demo | sweep | realdata ...``.

Sub-commands other than ``demo`` live beside the code they run and are wired in through a
``register_cli(subparsers)`` function of their module.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = ["main", "build_parser", "run_demo"]


# ---------------------------------------------------------------------------------------- demo
def _solvers() -> dict[str, Callable[..., Any]]:
    from . import solvers

    return {
        "abs_lin (linear)": lambda L, o: solvers.abs_lin(L, o, refine=False),
        "abs_lin (refined)": lambda L, o: solvers.abs_lin(L, o, refine=True),
        "abs_pol": lambda L, o: solvers.abs_pol(L, o, refine=False),
        "abs_pol (refined)": lambda L, o: solvers.abs_pol(L, o, refine=True),
    }


def _timed(f: Callable[[], Any], repeat: int) -> tuple[Any, float]:
    result = f()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return result, float(np.median(times)) if times else float("nan")


def _vec(x: np.ndarray, prec: int = 5) -> str:
    return "[" + ", ".join(f"{v: .{prec}f}" for v in x) + "]"


def run_demo(args: argparse.Namespace) -> int:
    """Simulate one scene, run every solver, print ground truth vs estimates."""
    from . import simulate, solvers
    from .geometry import so3_log
    from .metrics import rotation_error_deg, translation_error_pct, velocity_error_pct

    rng = np.random.default_rng(args.seed)
    kw = dict(n_lines=args.lines, n_samples=args.samples, n_events=args.events, max_time=args.max_time,
              pixel_noise=args.pixel_noise, time_noise=args.time_noise, normal_fit=args.normal_fit)
    if args.scene == "reference":
        scene = simulate.reference_scene(rng, plucker=args.plucker, **kw)
    else:
        scene = simulate.async_scene(rng, **kw)
    gt, vel = scene.pose, scene.velocity
    w0 = scene.obs.window(0)
    print(f"eventgeom demo: {args.scene} scene, seed {args.seed}: {len(scene.lines)} lines, "
          f"{scene.obs.windows.size} windows, {scene.obs.n_events} events, pixel noise "
          f"{args.pixel_noise} px, time noise {args.time_noise * 1e3:g} ms, normals '{args.normal_fit}'")
    if not solvers.kernels_cached():
        print("(first run here: compiling the solvers' kernels with numba, about 30 s; cached for next time)",
              flush=True)
    print("\nPose at t0 (world to camera; R as rotation vector in degrees), from window 0 "
          f"({w0.n_slices} slices, {w0.n_events} events):")
    head = f"{'solver':<20} {'R (rotvec, deg)':<34} {'t (m)':<34} {'R err (deg)':>11} {'t err (%)':>10} {'time':>10}"
    print(head)
    print("-" * len(head))
    print(f"{'ground truth':<20} {_vec(np.degrees(so3_log(gt.R))):<34} {_vec(gt.t):<34}")
    best_pose = None
    for name, f in _solvers().items():
        try:
            poses, dt = _timed(lambda f=f: f(scene.lines, w0), args.repeat)
        except ValueError as exc:  # DegenerateError included
            print(f"{name:<20} failed: {exc}")
            continue
        p = poses[0]
        if name.startswith("abs_pol (refined)") or (best_pose is None and "refined" in name):
            best_pose = p
        print(f"{name:<20} {_vec(np.degrees(so3_log(p.R))):<34} {_vec(p.t):<34} "
              f"{rotation_error_deg(gt.R, p.R):>11.3e} {translation_error_pct(gt.t, p.t):>10.3e} "
              f"{dt * 1e6:>8.0f}us")
    print("\nVelocity (omega rad/s, v m/s), all windows:")
    head = f"{'solver':<26} {'omega':<34} {'v':<34} {'w err (%)':>10} {'v err (%)':>10} {'time':>10}"
    print(head)
    print("-" * len(head))
    print(f"{'ground truth':<26} {_vec(vel.omega):<34} {_vec(vel.v):<34}")
    poses = [("true pose", gt)] + ([("estimated pose", best_pose)] if best_pose is not None else [])
    for pname, pose in poses:
        for name, f in (("vel_lin", solvers.vel_lin), ("vel_opt", solvers.vel_opt)):
            label = f"{name} ({pname})"
            try:
                sol, dt = _timed(lambda f=f, pose=pose: f(scene.lines, scene.obs, pose), args.repeat)
            except ValueError as exc:
                print(f"{label:<26} failed: {exc}")
                continue
            s = sol[0]
            print(f"{label:<26} {_vec(s.omega):<34} {_vec(s.v):<34} "
                  f"{velocity_error_pct(vel.omega, s.omega):>10.3e} {velocity_error_pct(vel.v, s.v):>10.3e} "
                  f"{dt * 1e6:>8.0f}us")
    print("\nErrors: rotation = largest angle between corresponding columns (the reference's), "
          "t = |t - t^|/|t|, velocities = |x - x^|/(|x| + |x^|). Times: median of "
          f"{args.repeat} calls.")
    return 0


def _add_demo(sub: Any) -> None:
    p = sub.add_parser("demo", help="simulate one scene and run every solver",
                       description="The reference demo done right: one simulated scene, every solver, "
                                   "ground truth vs estimates with errors and timings.")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scene", choices=["reference", "async"], default="reference",
                   help="reference generator or per-event timestamps (async)")
    p.add_argument("--lines", type=int, default=6, help="number of 3D lines")
    p.add_argument("--samples", type=int, default=10, help="number of time windows")
    p.add_argument("--events", type=int, default=2, help="events per line per window")
    p.add_argument("--max-time", type=float, default=0.01, help="time span (s)")
    p.add_argument("--pixel-noise", type=float, default=0.0, help="pixel noise std (px)")
    p.add_argument("--time-noise", type=float, default=0.0, help="time noise std (s)")
    p.add_argument("--normal-fit", choices=["svd", "reference"], default="svd",
                   help="event-plane fit: total least squares (svd) or the reference's polynomial fit")
    p.add_argument("--plucker", choices=["unit", "reference"], default="unit",
                   help="line coordinates: unit directions, or the reference's d = Q - P, m = P x Q")
    p.add_argument("--repeat", type=int, default=20, help="timing repetitions")
    p.set_defaults(func=run_demo)


# ------------------------------------------------------------------------------- registration
def _register(module: str, sub: Any, label: str) -> None:
    """Call ``module.register_cli(sub)``; if the module is unavailable, say why when used."""
    try:
        mod = importlib.import_module(module)
        mod.register_cli(sub)
    except Exception as exc:  # noqa: BLE001 - a broken optional part must not break the demo
        reason = f"{type(exc).__name__}: {exc}"
        p = sub.add_parser(label, help=f"(unavailable: {reason})")

        def unavailable(args: argparse.Namespace, reason: str = reason) -> int:
            print(f"eventgeom: '{label}' is unavailable here: {reason}", file=sys.stderr)
            return 2

        p.set_defaults(func=unavailable)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m eventgeom",
                                     description="Absolute pose and velocity of event cameras from 3D lines.")
    sub = parser.add_subparsers(dest="command", required=True)
    _add_demo(sub)
    _register("eventgeom.experiments.sweeps", sub, "sweep")
    real = sub.add_parser("realdata", help="real recording: line map, event renderer")
    real_sub = real.add_subparsers(dest="realdata_command", required=True)
    _register("eventgeom.wallmap", real_sub, "map")
    _register("eventgeom.render", real_sub, "render")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)
