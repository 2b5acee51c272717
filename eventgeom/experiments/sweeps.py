"""Monte Carlo sweeps of the reference's simulation protocol: the runner.

Protocol: :func:`eventgeom.simulate.reference_scene` (20 lines, 20 windows, 15 events per line per window,
``max_time`` 0.1 s, 1 px, 1 ms), one variable changed at a time (:data:`SWEEPS`, defined in :mod:`.studies`;
methods in :mod:`.methods`, the ``sweep`` sub-command in :mod:`.sweep_cli`). Pose methods get
``scene.obs.window(0)``; velocity methods get every window and the true pose, and again (``vel_lin@est``,
``vel_opt@est``) the pose estimated from window 0 (column ``pose_src``). Errors are the reference's metrics
(:mod:`eventgeom.metrics`): rotation in degrees, translation and velocities in %.

Entry points: :func:`run_trial`, :func:`run_sweep` (rows cached in ``OUT/<name>/trials.csv`` with a
``meta.json``; ``redraw=True`` only redraws), :func:`load_results`, :func:`summary`, :func:`measure_runtime`.
A missing solver is recorded as ``status="missing"``, one that raises as ``status="fail:<ExceptionName>"``
with NaN errors. Each trial draws from :func:`trial_rng` (a ``SeedSequence`` of the seed, the sweep's name,
the setting and the trial), so results do not depend on the backend, the number of workers or the order
(only ``time_us`` does). More: ``notes/sweeps.md``.
"""

from __future__ import annotations

import json
import os
import time
import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import DegenerateError
from ..geometry import Velocity
from ..metrics import rotation_error_deg, translation_error_pct, velocity_error_pct
from .methods import (  # noqa: F401
    ALL_METHODS,
    EST_POSE_SOURCES,
    POSE_METHODS,
    VELOCITY_METHODS,
    Method,
    MissingSolver,
    _info_call,
    _Trial,
    available_methods,
    get_solver,
)
from .studies import (  # noqa: F401
    COLUMNS,
    DEFAULTS,
    EXTRA_SWEEPS,
    MAIN_SWEEPS,
    SCHEMA_VERSION,
    SWEEPS,
    Sweep,
    _get_sweep,
    default_trials,
    fast_mode,
    trial_rng,
)

__all__ = ["Sweep", "SWEEPS", "EXTRA_SWEEPS", "MAIN_SWEEPS", "DEFAULTS", "POSE_METHODS",
           "VELOCITY_METHODS", "MissingSolver", "get_solver", "available_methods", "trial_rng",
           "run_trial", "run_sweep", "load_results", "fast_mode", "default_trials",
           "COLUMNS", "SCHEMA_VERSION", "measure_runtime", "summary", "RUNTIME_METHODS"]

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

