"""Monte Carlo sweeps of the reference's simulation protocol, and the ``sweep`` sub-command.

Protocol (the reference's): :func:`eventgeom.simulate.reference_scene` with 20 lines, 20 windows,
15 events per line per window, ``max_time`` 0.1 s, 1 px pixel noise and 1 ms time noise, one
variable changed at a time (:data:`SWEEPS`). In every trial

* pose methods (:data:`POSE_METHODS`) get the first window, ``scene.obs.window(0)``;
* velocity methods (:data:`VELOCITY_METHODS`) get every window and the true pose
  (``vel_lin``, ``vel_opt``, as in the reference) **and**, a second set, the pose estimated by
  ``abs_pol`` from the first window (``vel_lin@est``, ``vel_opt@est``; ``abs_lin`` stands in if
  ``abs_pol`` is not installed, and the ``pose_src`` column says which);
* errors use the reference's metrics (:mod:`eventgeom.metrics`): rotation error in degrees
  (largest angle between corresponding columns), translation error ``|t - t^|/|t|`` in %,
  velocity errors ``|x - x^|/(|x| + |x^|)`` in %.

Solvers are referenced by name through a small registry: a solver that is not importable is
recorded with ``status="missing"`` (and a warning), never crashes the sweep; a solver that raises
(e.g. :class:`~eventgeom.DegenerateError` below its minimum) is recorded with
``status="fail:<ExceptionName>"`` and NaN errors.

Reproducibility: trial ``i`` of setting ``j`` of sweep ``name`` draws everything from
``np.random.default_rng(np.random.SeedSequence((seed, crc32(name)), spawn_key=(j, i)))``, so a
trial's result does not depend on the backend (serial, joblib, Dask), the number of workers or
the order in which trials run — only the ``time_us`` column does.

Raw per-trial rows are cached in ``OUT/<name>/trials.csv`` (one row per trial and method) with a
``meta.json`` describing the run; a later call with the same settings loads them instead of
rerunning, and ``redraw=True`` only redraws the figures from the cache.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import inspect
import json
import os
import time
import warnings
import zlib
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import DegenerateError
from ..geometry import Pose, Velocity
from ..metrics import rotation_error_deg, translation_error_pct, velocity_error_pct
from ..simulate import REFERENCE_PROTOCOL

__all__ = ["Sweep", "SWEEPS", "EXTRA_SWEEPS", "MAIN_SWEEPS", "DEFAULTS", "POSE_METHODS",
           "VELOCITY_METHODS", "MissingSolver", "get_solver", "available_methods", "trial_rng",
           "run_trial", "run_sweep", "load_results", "draw_sweep", "fast_mode", "default_trials",
           "register_cli", "main_sweep", "COLUMNS", "SCHEMA_VERSION", "measure_runtime", "summary",
           "RUNTIME_METHODS"]

SCHEMA_VERSION = 2

#: The reference test setting (keywords of :func:`eventgeom.simulate.reference_scene`).
DEFAULTS: dict[str, Any] = dict(REFERENCE_PROTOCOL)

#: Columns of the per-trial table, in order.
COLUMNS = ["sweep", "setting", "value", "trial", "method", "kind", "pose_src", "rot_deg", "trans_pct",
           "omega_pct", "v_pct", "time_us", "condition", "n_solutions", "reliable", "status"]


def fast_mode() -> bool:
    """True when ``EVENTGEOM_FAST`` is set to a non-empty value other than ``0``."""
    return os.environ.get("EVENTGEOM_FAST", "") not in ("", "0")


# ---------------------------------------------------------------------------------- sweeps
@dataclass(frozen=True)
class Sweep:
    """One study: a scene generator, the parameter that varies and its values.

    Attributes
    ----------
    name : str
        CLI name (``pixel-noise``).
    param : str
        Keyword of the scene generator that varies.
    values : tuple of float
        Its settings.
    label : str
        Axis label.
    display_scale : float
        Multiplier for display (e.g. 1000 for seconds -> ms).
    base : dict
        Fixed keywords (default: :data:`DEFAULTS`).
    scene : str
        ``"reference"`` (:func:`eventgeom.simulate.reference_scene`) or
        ``"degenerate:<kind>"`` (:func:`eventgeom.experiments.degeneracy.degenerate_scene`) or
        ``"planar"`` (:func:`eventgeom.simulate.planar_scene`).
    methods : tuple of str or None
        Methods run (default: all of :data:`POSE_METHODS` and :data:`VELOCITY_METHODS`).
    trials : int
        Default trial count per setting (``fast_trials`` under ``EVENTGEOM_FAST=1``).
    """

    name: str
    param: str
    values: tuple[float, ...]
    label: str
    display_scale: float = 1.0
    base: dict[str, Any] = field(default_factory=lambda: dict(DEFAULTS))
    scene: str = "reference"
    methods: tuple[str, ...] | None = None
    trials: int = 1000
    fast_trials: int = 8
    log_x: bool = False

    def kwargs(self, setting: int) -> dict[str, Any]:
        """Scene keywords of setting ``setting``."""
        kw = dict(self.base)
        v = self.values[setting]
        kw[self.param] = int(v) if self.param.startswith("n_") else float(v)
        return kw

    def display_values(self) -> list[float]:
        return [v * self.display_scale for v in self.values]


_POSE_ONLY = ("abs_lin_ref", "abs_lin_raw", "abs_lin", "abs_pol_raw", "abs_pol", "poselib_pnpl", "plucker_dlt")
_VEL = ("vel_lin", "vel_opt", "vel_lin@est", "vel_opt@est")
#: Methods of the four main sweeps; ``abs_pol_allwin`` only in the pixel-noise sweep (cost).
_MAIN_METHODS = ("abs_lin_ref", "abs_lin_raw", "abs_pol_raw", "abs_lin", "abs_pol", "abs_pol_minimal", "poselib_pnpl",
                 "poselib_p3ll", "plucker_dlt") + _VEL

SWEEPS: dict[str, Sweep] = {
    "pixel-noise": Sweep("pixel-noise", "pixel_noise", (0.1, 0.5, 1.0, 1.5, 2.0, 2.5), "pixel noise (px)",
                         methods=_MAIN_METHODS + ("abs_pol_allwin",)),
    "time-noise": Sweep("time-noise", "time_noise", (1e-3, 5e-3, 10e-3, 15e-3, 20e-3, 25e-3),
                        "time noise (ms)", display_scale=1e3, methods=_MAIN_METHODS),
    "events": Sweep("events", "n_events", (3, 6, 10, 15, 20, 30), "events per line per window",
                    methods=_MAIN_METHODS),
    "lines": Sweep("lines", "n_lines", (3, 6, 10, 15, 20, 30), "number of lines", methods=_MAIN_METHODS),
}
MAIN_SWEEPS = tuple(SWEEPS)

_NOISE_FREE = dict(DEFAULTS, pixel_noise=0.0, time_noise=0.0)
_DEGEN_EPS = (1.0, 0.3, 0.1, 0.03, 0.01, 0.003, 0.001, 0.0)
_DEGEN_BASE = dict(n_lines=10, n_samples=10, n_events=15, max_time=0.1, pixel_noise=1.0, time_noise=1e-3)
_DEGEN_METHODS = _POSE_ONLY + ("vel_lin", "vel_opt")
#: The planar case of the degeneracy study: a planar map in a world frame of its own, head-on to grazing.
_PLANAR_ANGLES = (0.0, 15.0, 30.0, 45.0, 60.0, 70.0, 80.0)
_PLANAR_BASE = dict(_DEGEN_BASE)

#: Studies beyond the paper: noise-free stability, and the degeneracy study.
EXTRA_SWEEPS: dict[str, Sweep] = {
    "stability": Sweep("stability", "pixel_noise", (0.0,), "noise-free", base=_NOISE_FREE,
                       methods=_MAIN_METHODS, trials=1000, fast_trials=40),
    **{f"degeneracy-{k}": Sweep(f"degeneracy-{k}", "eps", _DEGEN_EPS, f"distance from degeneracy ({k})",
                                base=dict(_DEGEN_BASE), scene=f"degenerate:{k}", methods=_DEGEN_METHODS,
                                trials=200, fast_trials=6, log_x=True)
       for k in ("parallel", "concurrent", "coplanar")},
    "degeneracy-planar": Sweep("degeneracy-planar", "view_angle_deg", _PLANAR_ANGLES,
                               "view angle from the plane's normal (deg)", base=dict(_PLANAR_BASE), scene="planar",
                               methods=_DEGEN_METHODS, trials=200, fast_trials=6),
}
SWEEPS.update(EXTRA_SWEEPS)


def default_trials(sweep: Sweep) -> int:
    """The sweep's trial count, reduced under ``EVENTGEOM_FAST=1``."""
    return sweep.fast_trials if fast_mode() else sweep.trials


def _get_sweep(name: str | Sweep) -> Sweep:
    if isinstance(name, Sweep):
        return name
    try:
        return SWEEPS[name]
    except KeyError:
        raise ValueError(f"unknown sweep {name!r}; choose from {sorted(SWEEPS)}") from None


def trial_rng(sweep: str, setting: int, trial: int, seed: int = 0) -> np.random.Generator:
    """The generator of one trial, from ``SeedSequence((seed, crc32(sweep)), spawn_key=(setting, trial))``."""
    ss = np.random.SeedSequence((int(seed), zlib.crc32(sweep.encode())), spawn_key=(int(setting), int(trial)))
    return np.random.default_rng(ss)


# ---------------------------------------------------------------------------------- registry
class MissingSolver(ImportError):
    """A registered solver is not importable (not written yet, or an optional package is absent)."""


#: Solvers that live in a module of another name.
_SOLVER_MODULES = {"abs_pol_minimal": "eventgeom.solvers.abs_pol"}


def get_solver(name: str) -> Callable[..., Any]:
    """The solver ``name`` from :mod:`eventgeom.solvers` (package attribute or module of that name).

    Raises
    ------
    MissingSolver
        If neither exists.
    """
    places = [("eventgeom.solvers", name), (f"eventgeom.solvers.{name}", name)]
    if name in _SOLVER_MODULES:
        places.append((_SOLVER_MODULES[name], name))
    for modname, attr in places:
        try:
            mod = importlib.import_module(modname)
        except ImportError:
            continue
        fn = getattr(mod, attr, None)
        if callable(fn):
            return fn
    raise MissingSolver(f"solver {name!r} is not available in eventgeom.solvers")


@functools.lru_cache(maxsize=256)
def _accepts(fn: Callable[..., Any], kw: str) -> bool:
    """Whether ``fn`` takes keyword ``kw`` (cached: ``inspect.signature`` costs tens of
    microseconds, which would show in :func:`measure_runtime`)."""
    try:
        return kw in inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False


def _refine_kw(fn: Callable[..., Any]) -> str:
    for kw in ("refine", "polish"):
        if _accepts(fn, kw):
            return kw
    raise MissingSolver(f"{getattr(fn, '__name__', fn)} has no refine/polish option")


@dataclass
class _Trial:
    """What every method of one trial sees."""

    scene: Any
    obs0: Any
    rng: np.random.Generator
    poses: dict[str, Pose] = field(default_factory=dict)
    #: Timing run (:func:`measure_runtime`): solvers are called as a user calls them, with their
    #: defaults -- no diagnostics (``return_info``) and no per-method frame generator.
    timing: bool = False
    #: ``SolveInfo.reliable`` of the last call (1.0 / 0.0; NaN when the solver gives no verdict).
    reliable: float = float("nan")

    def method_rng(self, name: str) -> np.random.Generator:
        """A generator of its own for method ``name`` (so methods do not perturb each other)."""
        return np.random.default_rng(np.random.SeedSequence((self.key, zlib.crc32(name.encode()))))

    def call(self, fn: Callable[..., Any], name: str, *args: Any, **kw: Any) -> tuple[list[Any], float, int]:
        """Call solver ``fn`` (registered as ``name``) with diagnostics and its own frame generator
        (if it takes one), or plainly in a timing run; -> (results, condition, n)."""
        self.reliable = float("nan")
        if self.timing:
            res = list(fn(*args, **kw))
            return res, np.nan, len(res)
        if _accepts(fn, "rng"):
            kw["rng"] = self.method_rng(name)
        res, cond, n, self.reliable = _info_call(fn, *args, **kw)
        return res, cond, n

    @property
    def key(self) -> int:
        if not hasattr(self, "_key"):
            self._key = int(self.rng.integers(2**62))
        return self._key


def _info_call(fn: Callable[..., Any], *args: Any, **kw: Any) -> tuple[list[Any], float, int, float]:
    """Call a solver, with ``return_info=True`` if it accepts it; -> (results, condition, n, reliable)
    (``reliable``: 1.0 / 0.0 from ``SolveInfo.reliable``, NaN without a verdict)."""
    if _accepts(fn, "return_info"):
        res, info = fn(*args, return_info=True, **kw)
        cond = float(getattr(info, "condition", np.nan))
        n = int(getattr(info, "n_candidates", len(res)))
        rel = getattr(info, "reliable", None)
        return list(res), cond, n, float("nan") if rel is None else float(bool(rel))
    res = list(fn(*args, **kw))
    return res, np.nan, len(res), float("nan")


def _solver_method(solver: str, *, refine: bool | None = None, all_windows: bool = False,
                   extra: dict[str, Any] | None = None) -> Callable[[_Trial], tuple[list[Any], float, int]]:
    def run(tr: _Trial) -> tuple[list[Any], float, int]:
        fn = get_solver(solver)
        kw: dict[str, Any] = {} if refine is None else {_refine_kw(fn): refine}
        for k, v in (extra or {}).items():
            if not _accepts(fn, k):
                raise MissingSolver(f"{solver} has no option {k!r}")
            kw[k] = v
        obs = tr.scene.obs if all_windows else tr.obs0
        return tr.call(fn, solver, tr.scene.lines, obs, **kw)
    return run


def _first_lines(obs: Any, k: int = 3) -> np.ndarray:
    _, first = np.unique(obs.slice_line, return_index=True)
    return obs.slice_line[np.sort(first)[:k]]


def _m_abs_pol_minimal(tr: _Trial) -> tuple[list[Any], float, int]:
    from ..solvers import rank_poses
    fn = get_solver("abs_pol_minimal")
    sub = tr.obs0.subset(_first_lines(tr.obs0))
    res, cond, n = tr.call(fn, "abs_pol_minimal", tr.scene.lines, sub)
    # rank the minimal candidates over every event of the first window, as the solvers rank
    return rank_poses(tr.scene.lines, tr.obs0, list(res), orth_weight=0.0)[0], cond, n


def _m_pnpl(tr: _Trial) -> tuple[list[Any], float, int]:
    from .baselines import poselib_available, poselib_pnpl
    if not poselib_available():
        raise MissingSolver("poselib is not installed")
    seed = int(tr.method_rng("poselib_pnpl").integers(2**31 - 1))
    res, info = poselib_pnpl(tr.scene.lines, tr.obs0, tr.scene.camera, seed=seed, return_info=True)
    return res, np.nan, int(info.get("num_inliers", -1))


def _m_p3ll(tr: _Trial) -> tuple[list[Any], float, int]:
    from .baselines import poselib_available, poselib_p3ll
    if not poselib_available():
        raise MissingSolver("poselib is not installed")
    res = poselib_p3ll(tr.scene.lines, tr.obs0)
    return res, np.nan, len(res)


def _m_dlt(tr: _Trial) -> tuple[list[Any], float, int]:
    from .baselines import plucker_dlt
    return plucker_dlt(tr.scene.lines, tr.obs0), np.nan, 1


@dataclass(frozen=True)
class Method:
    """A registered method: ``run(trial) -> (results best first, condition, n_solutions)``."""

    name: str
    kind: str  # "pose" | "velocity"
    label: str
    run: Callable[[_Trial], tuple[list[Any], float, int]] | None  # pose methods only
    pose: str = "true"  # velocity methods: the true pose or the estimated one ("est")
    solver: str = ""    # velocity methods: solver name, called as solver(lines, obs, pose)


#: Pose methods, all on ``scene.obs.window(0)`` unless the name says otherwise.
POSE_METHODS: dict[str, Method] = {m.name: m for m in [
    Method("abs_lin_ref", "pose", "linear as the reference (no conditioning, no refine)",
           _solver_method("abs_lin", refine=False, extra={"normalize": False})),
    Method("abs_lin_raw", "pose", "linear, conditioned frame (no refine)", _solver_method("abs_lin", refine=False)),
    Method("abs_pol_raw", "pose", "polynomial (no polish)", _solver_method("abs_pol", refine=False)),
    Method("abs_lin", "pose", "linear + refine", _solver_method("abs_lin", refine=True)),
    Method("abs_pol", "pose", "polynomial + polish", _solver_method("abs_pol", refine=True)),
    Method("abs_pol_allwin", "pose", "polynomial (no polish), all windows as one instant",
           _solver_method("abs_pol", refine=False, all_windows=True)),
    Method("abs_pol_minimal", "pose", "polynomial minimal (3 lines)", _m_abs_pol_minimal),
    Method("poselib_pnpl", "pose", "PoseLib PnL (RANSAC+BA)", _m_pnpl),
    Method("poselib_p3ll", "pose", "PoseLib P3L (3 lines)", _m_p3ll),
    Method("plucker_dlt", "pose", "Plücker DLT", _m_dlt),
]}

#: Pose methods whose estimate feeds the ``@est`` velocity set, first available wins.
EST_POSE_SOURCES = ("abs_pol", "abs_lin")


VELOCITY_METHODS: dict[str, Method] = {m.name: m for m in [
    Method("vel_lin", "velocity", "linear velocity (true pose)", None, "true", "vel_lin"),
    Method("vel_opt", "velocity", "optimised velocity (true pose)", None, "true", "vel_opt"),
    Method("vel_lin@est", "velocity", "linear velocity (abs_pol pose)", None, "est", "vel_lin"),
    Method("vel_opt@est", "velocity", "optimised velocity (abs_pol pose)", None, "est",
           "vel_opt"),
]}

ALL_METHODS = {**POSE_METHODS, **VELOCITY_METHODS}


def available_methods(methods: Iterable[str] | None = None) -> dict[str, bool]:
    """Which registered methods can run here (solver importable, optional packages present)."""
    from .baselines import poselib_available
    out = {}
    for name in (ALL_METHODS if methods is None else methods):
        if name not in ALL_METHODS:
            raise ValueError(f"unknown method {name!r}; choose from {sorted(ALL_METHODS)}")
        if name.startswith("poselib"):
            ok = poselib_available()
        elif name == "plucker_dlt":
            ok = True
        else:
            base = ALL_METHODS[name].solver or name.split("@")[0]
            for suffix in ("_raw", "_allwin", "_ref"):
                base = base.removesuffix(suffix)
            try:
                fn = get_solver(base)
                ok = True
                if name.endswith(("_raw", "_ref")):
                    _refine_kw(fn)
                if name.endswith("_ref") and not _accepts(fn, "normalize"):
                    ok = False
            except MissingSolver:
                ok = False
        out[name] = ok
    return out


# ---------------------------------------------------------------------------------- one trial
def _make_scene(sweep: Sweep, setting: int, rng: np.random.Generator) -> Any:
    kw = sweep.kwargs(setting)
    if sweep.scene == "reference":
        from ..simulate import reference_scene
        return reference_scene(rng, **kw)
    if sweep.scene.startswith("degenerate:"):
        from .degeneracy import degenerate_scene
        return degenerate_scene(rng, kind=sweep.scene.split(":", 1)[1], **kw)
    if sweep.scene == "planar":
        from ..simulate import planar_scene
        return planar_scene(rng, **kw)
    raise ValueError(f"unknown scene generator {sweep.scene!r}")


def _row(sweep: Sweep, setting: int, trial: int, method: Method, **kw: Any) -> dict[str, Any]:
    row: dict[str, Any] = dict(sweep=sweep.name, setting=setting, value=float(sweep.values[setting]),
                               trial=trial, method=method.name, kind=method.kind, pose_src="",
                               rot_deg=np.nan, trans_pct=np.nan, omega_pct=np.nan, v_pct=np.nan,
                               time_us=np.nan, condition=np.nan, n_solutions=0, reliable=np.nan, status="ok")
    row.update(kw)
    return row


def _status(exc: BaseException) -> str:
    return "missing" if isinstance(exc, MissingSolver) else f"fail:{type(exc).__name__}"


def run_trial(sweep: str | Sweep, setting: int, trial: int, *, seed: int = 0,
              methods: Sequence[str] | None = None, skip: Iterable[str] = ()) -> list[dict[str, Any]]:
    """Run every method on one seeded trial.

    Parameters
    ----------
    sweep : str or Sweep
        A name of :data:`SWEEPS`.
    setting : int
        Index into ``sweep.values``.
    trial : int
        Trial index (with ``sweep`` and ``setting`` it fixes the random stream).
    seed : int
        Global seed.
    methods : sequence of str, optional
        Subset of registered methods (default: ``sweep.methods`` or all).
    skip : iterable of str
        Methods recorded as ``missing`` without trying them (a sweep fixes which solvers are
        available when it starts, so that a solver landing mid-run does not mix the table).

    Returns
    -------
    list of dict
        One row per method with the keys of :data:`COLUMNS`.
    """
    sw = _get_sweep(sweep)
    if not 0 <= setting < len(sw.values):
        raise ValueError(f"setting must be in [0, {len(sw.values)}), found {setting}")
    names = list(methods if methods is not None else (sw.methods or ALL_METHODS))
    for n in names:
        if n not in ALL_METHODS:
            raise ValueError(f"unknown method {n!r}; choose from {sorted(ALL_METHODS)}")
    rng = trial_rng(sw.name, setting, trial, seed)
    scene = _make_scene(sw, setting, rng)
    tr = _Trial(scene, scene.obs.window(0), rng)
    _ = tr.key  # drawn right after the scene, whatever the methods
    rows = []
    vel_names = [n for n in names if ALL_METHODS[n].kind == "velocity"]
    pose_names = [n for n in names if ALL_METHODS[n].kind == "pose"]
    skip = set(skip)
    for n in pose_names:
        m = POSE_METHODS[n]
        if n in skip:
            rows.append(_row(sw, setting, trial, m, status="missing"))
            continue
        t0 = time.perf_counter()
        try:
            assert m.run is not None
            tr.reliable = float("nan")
            res, cond, nsol = m.run(tr)
            dt = (time.perf_counter() - t0) * 1e6
            if not res:
                raise DegenerateError("no solution")
            p = res[0]
            tr.poses[n] = p
            rows.append(_row(sw, setting, trial, m, rot_deg=rotation_error_deg(scene.pose.R, p.R),
                             trans_pct=translation_error_pct(scene.pose.t, p.t), time_us=dt,
                             condition=cond, n_solutions=nsol, reliable=tr.reliable))
        except Exception as exc:  # recorded, never fatal: a failure is a result
            rows.append(_row(sw, setting, trial, m, status=_status(exc)))
    est_src, est_pose = "", None
    if any(ALL_METHODS[n].pose == "est" for n in vel_names):
        # the first *available* source; if it fails in this trial the user has no pose: no fallback
        for s in EST_POSE_SOURCES:
            if s in skip or not available_methods([s])[s]:
                continue
            est_src = s
            if s in tr.poses:
                est_pose = tr.poses[s]
            elif not any(r["method"] == s for r in rows):   # not run as a pose method here: run it now
                try:
                    run = POSE_METHODS[s].run
                    assert run is not None
                    est_pose = run(tr)[0][0]
                except Exception:
                    est_pose = None
            break
    for n in vel_names:
        m = VELOCITY_METHODS[n]
        pose = scene.pose if m.pose == "true" else est_pose
        src = "true" if m.pose == "true" else est_src
        if n in skip:
            rows.append(_row(sw, setting, trial, m, pose_src=src, status="missing"))
            continue
        if pose is None:
            rows.append(_row(sw, setting, trial, m, pose_src=src, status="fail:NoPose"))
            continue
        t0 = time.perf_counter()
        try:
            fn = get_solver(m.solver)
            res, cond, nsol, rel = _info_call(fn, scene.lines, scene.obs, pose)
            dt = (time.perf_counter() - t0) * 1e6
            if not res:
                raise DegenerateError("no solution")
            vel: Velocity = res[0]
            rows.append(_row(sw, setting, trial, m, pose_src=src,
                             omega_pct=velocity_error_pct(scene.velocity.omega, vel.omega),
                             v_pct=velocity_error_pct(scene.velocity.v, vel.v), time_us=dt,
                             condition=cond, n_solutions=nsol, reliable=rel))
        except Exception as exc:
            rows.append(_row(sw, setting, trial, m, pose_src=src, status=_status(exc)))
    return rows


def _run_chunk(sweep: Sweep, tasks: list[tuple[int, int]], seed: int,
               methods: Sequence[str] | None, skip: Sequence[str] = ()) -> list[dict[str, Any]]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out: list[dict[str, Any]] = []
        for setting, trial in tasks:
            out.extend(run_trial(sweep, setting, trial, seed=seed, methods=methods, skip=skip))
        return out


# ---------------------------------------------------------------------------------- runner
def _chunks(sweep: Sweep, trials: int, chunk: int) -> list[list[tuple[int, int]]]:
    tasks = [(s, i) for s in range(len(sweep.values)) for i in range(trials)]
    return [tasks[k:k + chunk] for k in range(0, len(tasks), chunk)]


def _code_version() -> str:
    """``git describe`` of the checkout (``-dirty`` when modified), or the package version."""
    import subprocess

    from .. import __version__
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty"], capture_output=True, text=True,
                             timeout=5, cwd=Path(__file__).resolve().parent)
        if out.returncode == 0 and out.stdout.strip():
            return f"{__version__}+{out.stdout.strip()}"
    except (OSError, subprocess.SubprocessError):
        pass
    return __version__


_NOT_KEY = ("elapsed_s", "code", "started")


def _meta(sweep: Sweep, trials: int, seed: int, methods: Sequence[str]) -> dict[str, Any]:
    return dict(schema=SCHEMA_VERSION, sweep=sweep.name, param=sweep.param, values=list(sweep.values),
                base=sweep.base, scene=sweep.scene, trials=int(trials), seed=int(seed),
                methods=list(methods), available=available_methods(methods))


def _cache_paths(out: str | os.PathLike[str], name: str) -> tuple[Path, Path]:
    d = Path(out) / name
    return d / "trials.csv", d / "meta.json"


def load_results(out: str | os.PathLike[str], name: str) -> Any:
    """The cached per-trial table (pandas DataFrame) of sweep ``name`` under ``out``.

    Raises
    ------
    FileNotFoundError
        If the sweep was never run into ``out``.
    """
    import pandas as pd
    csv, meta = _cache_paths(out, name)
    if not csv.exists():
        raise FileNotFoundError(f"no cached results for sweep {name!r} at {csv}; run it first")
    df = pd.read_csv(csv, keep_default_na=False, na_values=[""],
                     dtype={"pose_src": str, "status": str, "method": str, "kind": str, "sweep": str})
    for c in ("pose_src", "status"):
        df[c] = df[c].fillna("")
    df.attrs["meta"] = json.loads(meta.read_text()) if meta.exists() else {}
    return df


def run_sweep(name: str | Sweep, trials: int | None = None, *, out: str | os.PathLike[str] | None = None,
              backend: str = "joblib", scheduler: str | None = None, client: Any = None, jobs: int = -1,
              seed: int = 0, methods: Sequence[str] | None = None, chunk: int | None = None,
              progress: bool = True, force: bool = False) -> Any:
    """Run (or load from cache) every trial of a sweep.

    Parameters
    ----------
    name : str or Sweep
        A name of :data:`SWEEPS`.
    trials : int, optional
        Trials per setting (default :func:`default_trials`).
    out : path, optional
        Cache folder: results go to ``out/<name>/trials.csv`` and ``meta.json``; when they exist
        with the same settings (trials, values, seed, methods and which solvers are available)
        they are loaded instead of rerun. ``None``: no cache.
    backend : {"joblib", "dask", "serial"}
        ``joblib`` runs chunks of trials in ``jobs`` processes; ``dask`` submits them to a Dask
        distributed cluster at ``scheduler`` (or through ``client``).
    scheduler : str, optional
        Dask scheduler address (``tcp://host:8786``); ignored unless ``backend="dask"``.
    client : distributed.Client, optional
        An existing Dask client (takes precedence over ``scheduler``).
    jobs : int
        joblib workers (``-1``: all cores).
    seed : int
        Global seed (see the module docstring).
    methods : sequence of str, optional
        Methods to run (default: the sweep's).
    chunk : int, optional
        Trials per task (default: about 4 tasks per worker and setting, at most 25).
    progress : bool
        Show a tqdm progress bar.
    force : bool
        Ignore the cache.

    Returns
    -------
    pandas.DataFrame
        Columns :data:`COLUMNS`, sorted by setting, trial and method order.
    """
    import pandas as pd
    from tqdm.auto import tqdm

    sw = _get_sweep(name)
    trials = default_trials(sw) if trials is None else int(trials)
    if trials < 1:
        raise ValueError(f"trials must be >= 1, found {trials}")
    names = list(methods if methods is not None else (sw.methods or ALL_METHODS))
    meta = _meta(sw, trials, seed, names)
    if out is not None and not force:
        csv, mpath = _cache_paths(out, sw.name)
        if csv.exists() and mpath.exists():
            old = json.loads(mpath.read_text())
            if {k: v for k, v in old.items() if k not in _NOT_KEY} == json.loads(json.dumps(meta)):
                if old.get("code") != _code_version():
                    warnings.warn(f"sweep {sw.name}: cached results come from code {old.get('code')}, "
                                  f"this is {_code_version()}; pass force=True (--force) to rerun",
                                  stacklevel=2)
                return load_results(out, sw.name)
    missing = [k for k, ok in meta["available"].items() if not ok]
    if missing:
        warnings.warn(f"sweep {sw.name}: methods not available, recorded as 'missing': {missing}",
                      stacklevel=2)
    if chunk is None:
        chunk = int(max(1, min(25, trials // 4)))
    tasks = _chunks(sw, trials, chunk)
    t_start = time.perf_counter()
    rows: list[dict[str, Any]] = []
    per_trial = max(1, len(names))
    bar = tqdm(total=trials * len(sw.values), desc=f"sweep {sw.name}", unit="trial", disable=not progress)
    try:
        if backend == "serial":
            for t in tasks:
                rows.extend(_run_chunk(sw, t, seed, names, missing))
                bar.update(len(t))
        elif backend == "joblib":
            from joblib import Parallel, delayed
            par = Parallel(n_jobs=jobs, return_as="generator_unordered")
            for res in par(delayed(_run_chunk)(sw, t, seed, names, missing) for t in tasks):
                rows.extend(res)
                bar.update(len(res) // per_trial)
        elif backend == "dask":
            from distributed import Client, as_completed
            own = client is None
            if own:
                if not scheduler:
                    raise ValueError("backend='dask' needs scheduler='tcp://host:port' (or a client)")
                client = Client(scheduler)
            try:
                futs = [client.submit(_run_chunk, sw, t, seed, names, missing, pure=False) for t in tasks]
                for f in as_completed(futs):
                    res = f.result()
                    rows.extend(res)
                    bar.update(len(res) // per_trial)
            finally:
                if own:
                    client.close()
        else:
            raise ValueError(f"backend must be 'joblib', 'dask' or 'serial', found {backend!r}")
    finally:
        bar.close()
    df = pd.DataFrame(rows, columns=COLUMNS)
    order = {n: i for i, n in enumerate(names)}
    df["_o"] = df["method"].map(order)
    df = df.sort_values(["setting", "trial", "_o"], kind="stable").drop(columns="_o").reset_index(drop=True)
    elapsed = time.perf_counter() - t_start
    meta["elapsed_s"] = elapsed
    meta["code"] = _code_version()
    meta["started"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(time.time() - elapsed))
    df.attrs["meta"] = meta
    if out is not None:
        csv, mpath = _cache_paths(out, sw.name)
        csv.parent.mkdir(parents=True, exist_ok=True)
        df.to_csv(csv, index=False)
        mpath.write_text(json.dumps(meta, indent=1))
    return df


def summary(df: Any, stat: str = "median") -> Any:
    """Per setting and method: median (or ``stat``) of each error and the failure rate."""
    g = df.groupby(["value", "method"], sort=False)
    cols = ["rot_deg", "trans_pct", "omega_pct", "v_pct", "time_us"]
    s = g[cols].agg(stat)
    s["fail_pct"] = g["status"].agg(lambda x: 100.0 * np.mean(x != "ok"))
    return s.dropna(axis=1, how="all")


# ---------------------------------------------------------------------------------- runtime
RUNTIME_METHODS = ("abs_lin_ref", "abs_lin_raw", "abs_lin", "abs_pol_raw", "abs_pol", "abs_pol_minimal", "poselib_pnpl",
                   "poselib_p3ll", "plucker_dlt", "vel_lin", "vel_opt")


def measure_runtime(methods: Sequence[str] = RUNTIME_METHODS, lines: Sequence[int] = (6, 10, 15, 20, 30),
                    events: Sequence[int] = (3, 6, 10, 15, 20, 30), repeats: int = 9, seed: int = 0,
                    progress: bool = True) -> Any:
    """Median time per call of each method vs number of lines and vs events per line.

    The setting is the reference test setting (:data:`DEFAULTS`: 20 windows, 1 px, 1 ms) with the
    number of lines (at 15 events per line per window) or of events (at 20 lines) varied. Pose
    methods see the first window, velocity methods every window and the true pose. Each point is
    the median over ``repeats`` calls on ``repeats`` scenes (after one warm-up call). Solvers are
    timed as a user calls them (defaults, no ``return_info`` diagnostics, the solver's fixed
    frames); a method's own data preparation (the minimal method's 3-line subset and its ranking
    over the window's events) is included. Missing or failing methods are left out.

    ``median_us`` is process CPU time (``time.process_time``), which on a shared machine is far
    steadier than wall time (a preempted call loses a whole ~10 ms scheduler slice); run with
    single-threaded BLAS (``benchmarks/runtime.py`` sets ``OMP_NUM_THREADS=1``), otherwise CPU time
    sums over BLAS threads. ``wall_us`` is the wall-clock median.

    Returns
    -------
    pandas.DataFrame
        Columns ``solver, variable ('lines' | 'events'), value, median_us, wall_us, n``.
    """
    import pandas as pd
    from tqdm.auto import tqdm

    from ..simulate import reference_scene
    for n in methods:
        if n not in ALL_METHODS:
            raise ValueError(f"unknown method {n!r}; choose from {sorted(ALL_METHODS)}")
    avail = available_methods(methods)
    jobs = [("lines", v, dict(DEFAULTS, n_lines=int(v))) for v in lines]
    jobs += [("events", v, dict(DEFAULTS, n_events=int(v))) for v in events]
    rows = []
    for var, val, kw in tqdm(jobs, desc="runtime", disable=not progress):
        times: dict[str, list[float]] = {m: [] for m in methods if avail[m]}
        walls: dict[str, list[float]] = {m: [] for m in times}
        for r in range(repeats + 1):
            rng = np.random.default_rng([seed, r, int(val), len(var)])
            scene = reference_scene(rng, **kw)
            tr = _Trial(scene, scene.obs.window(0), rng, timing=True)
            for m in times:
                meth = ALL_METHODS[m]
                try:
                    if meth.kind == "pose":
                        assert meth.run is not None
                        c0, t0 = time.process_time(), time.perf_counter()
                        meth.run(tr)
                    else:
                        fn = get_solver(meth.solver)
                        c0, t0 = time.process_time(), time.perf_counter()
                        fn(scene.lines, scene.obs, scene.pose)
                    dc, dt = time.process_time() - c0, time.perf_counter() - t0
                except Exception:
                    continue
                if r > 0:   # the first call warms caches and imports
                    times[m].append(dc)
                    walls[m].append(dt)
        for m, ts in times.items():
            if ts:
                rows.append(dict(solver=m, variable=var, value=int(val), median_us=float(np.median(ts)) * 1e6,
                                 wall_us=float(np.median(walls[m])) * 1e6, n=len(ts)))
    return pd.DataFrame(rows, columns=["solver", "variable", "value", "median_us", "wall_us", "n"])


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


def _main(argv: Sequence[str] | None = None) -> int:  # pragma: no cover - convenience entry point
    parser = argparse.ArgumentParser(prog="python -m eventgeom.experiments.sweeps")
    sub = parser.add_subparsers(dest="command", required=True)
    register_cli(sub)
    args = parser.parse_args(["sweep", *(argv or [])] if argv is not None else None)
    return int(args.func(args))


if __name__ == "__main__":  # pragma: no cover
    import sys
    raise SystemExit(_main(sys.argv[1:]))

