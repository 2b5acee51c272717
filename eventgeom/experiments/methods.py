"""The methods a sweep runs, by name: the solvers through a small registry, and the baselines.

A solver that is not importable is recorded as ``missing`` (:class:`MissingSolver`); pose methods
(:data:`POSE_METHODS`) get the first window, velocity methods (:data:`VELOCITY_METHODS`) every window and the
true or the estimated pose.
"""

from __future__ import annotations

import functools
import inspect
import zlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..geometry import Pose


# ---------------------------------------------------------------------------------- registry
class MissingSolver(ImportError):
    """A registered solver is not importable (not written yet, or an optional package is absent)."""


#: Solvers that live in a module of another name.
def get_solver(name: str) -> Callable[..., Any]:
    """The solver ``name`` of the registry :data:`eventgeom.solvers.SOLVERS`.

    Raises
    ------
    MissingSolver
        If it is not registered.
    """
    from ..solvers import SOLVERS

    if name not in SOLVERS:
        raise MissingSolver(f"solver {name!r} is not available in eventgeom.solvers (registered: {sorted(SOLVERS)})")
    return SOLVERS[name].fn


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

