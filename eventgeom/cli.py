"""Command line: ``python -m eventgeom demo | sweep | realdata ...``.

Sub-commands other than ``demo`` live beside the code they run and are wired in through a
``register_cli(subparsers)`` function of their module. User errors (bad arguments, an output
folder that cannot be written, missing data) print one line to stderr and exit with status 2;
argument types for sub-commands: :func:`positive_int`, :func:`nonnegative_int`,
:func:`positive_float`, :func:`nonnegative_float`, :func:`writable_dir`.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .simulate import REFERENCE_PROTOCOL

__all__ = ["main", "build_parser", "run_demo", "positive_int", "nonnegative_int", "positive_float",
           "nonnegative_float", "writable_dir", "check_writable_dir", "UserError"]


# ------------------------------------------------------------------------------- user errors
class UserError(Exception):
    """A mistake in the command line or its environment: reported in one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    """``argparse`` with one-line errors (``prog: error: message``) and exit status 2."""

    def error(self, message: str) -> Any:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def _number(kind: type, text: str, ok: Callable[[Any], bool], what: str) -> Any:
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, found {text!r}") from None
    if not ok(value):
        raise argparse.ArgumentTypeError(f"expected {what}, found {text!r}")
    return value


def positive_int(text: str) -> int:
    """``argparse`` type: an integer >= 1."""
    return _number(int, text, lambda v: v >= 1, "an integer >= 1")


def nonnegative_int(text: str) -> int:
    """``argparse`` type: an integer >= 0 (e.g. a seed)."""
    return _number(int, text, lambda v: v >= 0, "an integer >= 0")


def positive_float(text: str) -> float:
    """``argparse`` type: a finite number > 0."""
    return _number(float, text, lambda v: np.isfinite(v) and v > 0, "a finite number > 0")


def nonnegative_float(text: str) -> float:
    """``argparse`` type: a finite number >= 0."""
    return _number(float, text, lambda v: np.isfinite(v) and v >= 0, "a finite number >= 0")


def check_writable_dir(path: Any, name: str = "--out") -> str:
    """Create folder ``path`` if needed and check a file can be written in it.

    Raises
    ------
    UserError
        Naming ``name`` and the reason.
    """
    p = os.fspath(path)
    try:
        os.makedirs(p, exist_ok=True)
        tempfile.TemporaryFile(dir=p).close()
    except OSError as exc:
        raise UserError(f"{name} {p!r} is not a writable folder ({exc.strerror or exc})") from None
    return p


def writable_dir(text: str) -> str:
    """``argparse`` type: a folder that exists or can be created, and can be written."""
    try:
        return check_writable_dir(text, "folder")
    except UserError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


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


#: The scene of the demo's second part: the reference protocol's noise (1 px, 1 ms) and size.
NOISY = dict(REFERENCE_PROTOCOL)


def run_demo(args: argparse.Namespace) -> int:
    """Simulate one scene, run every solver, print ground truth vs estimates; then the same solvers
    on a scene with the reference protocol's noise (:data:`NOISY`)."""
    from . import simulate, solvers

    rng = np.random.default_rng(args.seed)
    kw = dict(n_lines=args.lines, n_samples=args.samples, n_events=args.events, max_time=args.max_time,
              pixel_noise=args.pixel_noise, time_noise=args.time_noise, normal_fit=args.normal_fit)
    if args.scene == "reference":
        scene = simulate.reference_scene(rng, plucker=args.plucker, **kw)
    else:
        scene = simulate.async_scene(rng, **kw)
    print(f"eventgeom demo: {args.scene} scene, seed {args.seed}: {len(scene.lines)} lines, "
          f"{scene.obs.windows.size} windows, {scene.obs.n_events} events, pixel noise "
          f"{args.pixel_noise} px, time noise {args.time_noise * 1e3:g} ms, normals '{args.normal_fit}'")
    if not solvers.kernels_cached():
        print("(first run here: compiling the solvers' kernels with numba, about 30 s; cached for next time)",
              flush=True)
    _demo_tables(scene, args.repeat)
    noisy = simulate.reference_scene(np.random.default_rng(args.seed), normal_fit=args.normal_fit,
                                     plucker=args.plucker, **NOISY)
    print(f"\n== The same solvers with the reference protocol's noise: {NOISY['pixel_noise']:g} px, "
          f"{NOISY['time_noise'] * 1e3:g} ms; {NOISY['n_lines']} lines, {NOISY['n_events']} events per line and "
          f"window, {NOISY['n_samples']} windows over {NOISY['max_time']:g} s (seed {args.seed}) ==")
    print("What real data looks like: errors are now set by the noise, not by the solvers' arithmetic.")
    repeat_noisy = min(args.repeat, 5)  # larger problems: fewer timing calls keep the demo fast
    _demo_tables(noisy, repeat_noisy)
    print("\nErrors: rotation = largest angle between corresponding columns (the reference's), "
          "t = |t - t^|/|t|, velocities = |x - x^|/(|x| + |x^|). Times: median of "
          f"{args.repeat} calls ({repeat_noisy} on the noisy scene).")
    return 0


def _demo_tables(scene: Any, repeat: int) -> None:
    """Print the pose table (window 0) and the velocity table (all windows) of ``scene``."""
    from . import solvers
    from .geometry import so3_log
    from .metrics import rotation_error_deg, translation_error_pct, velocity_error_pct

    gt, vel = scene.pose, scene.velocity
    w0 = scene.obs.window(0)
    print("\nPose at t0 (world to camera; R as rotation vector in degrees), from window 0 "
          f"({w0.n_slices} slices, {w0.n_events} events):")
    head = f"{'solver':<20} {'R (rotvec, deg)':<34} {'t (m)':<34} {'R err (deg)':>11} {'t err (%)':>10} {'time':>10}"
    print(head)
    print("-" * len(head))
    print(f"{'ground truth':<20} {_vec(np.degrees(so3_log(gt.R))):<34} {_vec(gt.t):<34}")
    best_pose = None
    for name, f in _solvers().items():
        try:
            poses, dt = _timed(lambda f=f: f(scene.lines, w0), repeat)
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
                sol, dt = _timed(lambda f=f, pose=pose: f(scene.lines, scene.obs, pose), repeat)
            except ValueError as exc:
                print(f"{label:<26} failed: {exc}")
                continue
            s = sol[0]
            print(f"{label:<26} {_vec(s.omega):<34} {_vec(s.v):<34} "
                  f"{velocity_error_pct(vel.omega, s.omega):>10.3e} {velocity_error_pct(vel.v, s.v):>10.3e} "
                  f"{dt * 1e6:>8.0f}us")


def _add_demo(sub: Any) -> None:
    p = sub.add_parser("demo", help="simulate one scene and run every solver",
                       description="The reference demo done right: one simulated scene, every solver, "
                                   "ground truth vs estimates with errors and timings.")
    p.add_argument("--seed", type=nonnegative_int, default=0)
    p.add_argument("--scene", choices=["reference", "async"], default="reference",
                   help="reference generator or per-event timestamps (async)")
    p.add_argument("--lines", type=positive_int, default=6, help="number of 3D lines")
    p.add_argument("--samples", type=positive_int, default=10, help="number of time windows")
    p.add_argument("--events", type=positive_int, default=2, help="events per line per window")
    p.add_argument("--max-time", type=positive_float, default=0.01, help="time span (s)")
    p.add_argument("--pixel-noise", type=nonnegative_float, default=0.0, help="pixel noise std (px)")
    p.add_argument("--time-noise", type=nonnegative_float, default=0.0, help="time noise std (s)")
    p.add_argument("--normal-fit", choices=["svd", "reference"], default="svd",
                   help="event-plane fit: total least squares (svd) or the reference's polynomial fit")
    p.add_argument("--plucker", choices=["unit", "reference"], default="unit",
                   help="line coordinates: unit directions, or the reference's d = Q - P, m = P x Q")
    p.add_argument("--repeat", type=positive_int, default=20, help="timing repetitions (>= 1)")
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
    parser = _Parser(prog="python -m eventgeom",
                     description="Absolute pose and velocity of event cameras from 3D lines.")
    sub = parser.add_subparsers(dest="command", required=True)
    _add_demo(sub)
    _register("eventgeom.experiments.sweep_cli", sub, "sweep")
    real = sub.add_parser("realdata", help="real recording: line map, event renderer")
    real_sub = real.add_subparsers(dest="realdata_command", required=True)
    _register("eventgeom.realdata.wallmap", real_sub, "map")
    _register("eventgeom.realdata.render", real_sub, "render")
    _register("eventgeom.realdata.track_cli", real_sub, "track")
    _register("eventgeom.realdata.datasets", sub, "data")
    _register("eventgeom.tracking._cli", sub, "track")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; user errors print one line to stderr and return 2 (no traceback)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    prog = f"{parser.prog} {args.command}"
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
    except FileNotFoundError as exc:  # missing data or input files (paths.DataNotFoundError included)
        print(f"{prog}: error: {exc}", file=sys.stderr)
    except PermissionError as exc:
        print(f"{prog}: error: cannot write or read {exc.filename!r}: {exc.strerror}", file=sys.stderr)
    return 2
