"""Studies of the polynomial rotation solvers: noise-free stability, accuracy under the reference
protocol, and any generated core run through the ``abs_pol`` wrapper engine.

Conventions as everywhere: pose world -> camera, ``X_c = R X_w + t``; rotation errors in radians
(stability, geodesic) or degrees (protocol, reference definitions). Entry points:
:func:`run_stability` / :class:`StabilityResult`, :func:`run_accuracy` / :func:`accuracy_table`,
:func:`generated_core`, :func:`solve_with_core`, :func:`main_frame`, :func:`imag_tol`. The scripts
``benchmarks/stability.py`` and ``benchmarks/abs_pol_accuracy.py`` and notebook 02 use these.
"""

from __future__ import annotations

import contextlib
import importlib
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from types import ModuleType

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from ..geometry import Pose, so3_exp
from ..lines import Lines3D
from ..metrics import geodesic_error_deg, rotation_error_deg, translation_error_pct
from ..observations import Observations
from ..simulate import REFERENCE_PROTOCOL, reference_scene
from ..solvers import abs_pol, abs_pol_minimal

__all__ = ["PROTOCOL", "VARIANTS", "TARGETS", "target_rotation", "with_rotation", "noise_free_instance",
           "instance_pair", "StabilityResult", "run_stability", "text_histogram", "run_accuracy",
           "accuracy_table", "generated_core", "solve_with_core", "main_frame", "imag_tol"]

Array = NDArray[np.float64]

PROTOCOL: dict[str, float] = dict(REFERENCE_PROTOCOL)
"""Reference protocol scene (:func:`eventgeom.simulate.reference_scene` keywords); window 0 is solved."""

VARIANTS: dict[str, dict[str, object]] = {
    "abs_pol": {},
    "abs_pol raw roots": {"polish_steps": 0},
    "abs_pol refine=True": {"refine": True},
}
"""Keyword sets of :func:`eventgeom.solvers.abs_pol` compared by :func:`run_accuracy` by default."""

TARGETS: dict[str, tuple[float | None, float | None, float | None]] = {
    "abs_pol": (0.12, 0.29, 0.65), "abs_pol raw roots": (0.12, 0.29, 0.65),
    "abs_pol refine=True": (0.055, None, 0.27)}
"""Targets (median rotation deg, 90th percentile deg, median translation %) per variant."""


# ------------------------------------------------------------------------------- stability
def target_rotation(rng: np.random.Generator, near180: bool) -> Array:
    """A uniformly random rotation (3, 3), or one within 1 degree of 180 degrees about a random axis."""
    if not near180:
        return Rotation.random(random_state=rng).as_matrix()
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return so3_exp(axis * (np.pi - np.radians(rng.uniform(0.0, 1.0))))


def with_rotation(lines: Lines3D, pose: Pose, R_target: Array) -> tuple[Lines3D, Pose]:
    """The same scene in a rotated world frame ``X_w' = W X_w``, ``W = R_target' R``, so that the
    camera rotation becomes ``R_target`` (``t`` and every camera-frame quantity unchanged)."""
    W = R_target.T @ pose.R
    return Lines3D(lines.d @ W.T, lines.m @ W.T), Pose(R_target, pose.t)


def noise_free_instance(rng: np.random.Generator, n_lines: int, near180: bool, n_events: int = 3
                        ) -> tuple[Lines3D, Observations, Pose]:
    """One noise-free window-0 instance ``(lines, obs, pose)`` whose rotation is :func:`target_rotation`."""
    sc = reference_scene(rng, n_lines=n_lines, n_samples=1, n_events=n_events)
    lines, pose = with_rotation(sc.lines, sc.pose, target_rotation(rng, near180))
    return lines, sc.obs.window(0), pose


def instance_pair(seed: int, i: int, near180_frac: float = 0.2
                  ) -> tuple[bool, tuple[Lines3D, Observations, Pose], tuple[Lines3D, Observations, Pose]]:
    """Instance ``i`` of a run with ``seed`` (its own generator, so any instance can be rebuilt):
    ``(near180, abs_pol instance with 4..12 lines, abs_pol_minimal instance with 3 lines)``."""
    rng = np.random.default_rng([seed, i])
    near = bool(rng.uniform() < near180_frac)
    a = noise_free_instance(rng, int(rng.integers(4, 13)), near)
    b = noise_free_instance(rng, 3, near)
    return near, a, b


@dataclass
class StabilityResult:
    """Per-instance results of :func:`run_stability` (all arrays of shape (N,))."""

    near180: NDArray[np.bool_]          # instance kind
    log10_err: Array                    # abs_pol best pose, log10 rotation error (rad)
    log10_terr: Array                   # abs_pol best pose, log10 relative translation error
    minimal_found: NDArray[np.bool_]    # abs_pol_minimal returned the true pose
    minimal_log10_err: Array            # best (closest) minimal solution, log10 rotation error
    n_real: NDArray[np.int64]           # abs_pol real roots (all frames)
    n_minimal: NDArray[np.int64]        # abs_pol_minimal distinct real solutions

    def summary(self) -> dict[str, float]:
        """Medians and fractions of the run (``nan`` for the near-180 entries when there are none)."""
        e, f, near = self.log10_err, self.minimal_found, self.near180
        nan = float("nan")
        return {"n": float(e.size), "median_log10_rot_err": float(np.median(e)),
                "frac_above_1e-6": float(np.mean(e > -6)),
                "median_log10_rot_err_near180": float(np.median(e[near])) if near.any() else nan,
                "frac_above_1e-6_near180": float(np.mean(e[near] > -6)) if near.any() else nan,
                "minimal_found_frac": float(np.mean(f)),
                "minimal_found_frac_near180": float(np.mean(f[near])) if near.any() else nan,
                "median_n_real": float(np.median(self.n_real)),
                "median_n_minimal": float(np.median(self.n_minimal))}


def _log10(x: Array) -> Array:
    return np.log10(np.maximum(x, 1e-17))


def run_stability(n: int, seed: int = 0, near180_frac: float = 0.2, progress: bool = False,
                  **solver_kw: object) -> StabilityResult:
    """Solve ``n`` noise-free instances (:func:`instance_pair`) with ``abs_pol`` and ``abs_pol_minimal``.

    The ``abs_pol`` error is that of its best pose by its own cost; ``abs_pol_minimal`` counts as
    found when a solution is within 1e-6 rad and 1e-6 relative translation of the truth.
    """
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
    return "\n".join(f"  [{a:+5.0f}, {a + 1:+5.0f})  {c:6d}  " + "#" * int(round(width * c / top))
                     for a, c in zip(edges[:-1], cnt))


# ------------------------------------------------------------------------------- accuracy
def run_accuracy(trials: int, rng: np.random.Generator, variants: dict[str, dict[str, object]] | None = None,
                 progress: bool = False) -> dict[str, Array]:
    """Per-trial errors ``{name: (trials, 2)}`` = (rotation deg, translation %) of each variant's best
    pose (by its own cost) on :data:`PROTOCOL` scenes, window 0."""
    variants = VARIANTS if variants is None else variants
    out = {k: np.empty((trials, 2)) for k in variants}
    it = range(trials)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc="protocol", mininterval=2.0)
    for i in it:
        sc = reference_scene(rng, **PROTOCOL)
        obs = sc.obs.window(0)
        for name, kw in variants.items():
            p = abs_pol(sc.lines, obs, **kw)[0]
            out[name][i] = (rotation_error_deg(sc.pose.R, p.R), translation_error_pct(sc.pose.t, p.t))
    return out


def accuracy_table(errs: dict[str, Array]) -> str:
    """Text table: median / 90th percentile rotation error and median translation error per variant."""
    rows = [f"{'solver':28s} {'rot med':>9s} {'rot p90':>9s} {'trans med':>10s}   target (med / p90 / trans)"]
    for k, e in errs.items():
        tgs = " / ".join("-" if x is None else f"{x:g}" for x in TARGETS.get(k, (None, None, None)))
        rows.append(f"{k:28s} {np.median(e[:, 0]):9.4f} {np.percentile(e[:, 0], 90):9.4f} "
                    f"{np.median(e[:, 1]):10.4f}   {tgs}")
    return "\n".join(rows)


# ------------------------------------------------------------------------------- generated cores
def generated_core(name: str) -> ModuleType:
    """The committed generated core ``eventgeom/solvers/_gen/<name>.py`` (``pack``, ``solve``, constants).

    Raises
    ------
    ValueError
        If no such generated module exists.
    """
    try:
        return importlib.import_module(f"eventgeom.solvers._gen.{name}")
    except ModuleNotFoundError as exc:
        raise ValueError(f"name: no generated core {name!r} in eventgeom/solvers/_gen") from exc


def _wrapper() -> ModuleType:
    """The module that implements :func:`eventgeom.solvers.abs_pol` (its engine is reused here)."""
    return sys.modules[abs_pol.__module__]


def imag_tol() -> float:
    """The wrapper's default tolerance for a real root (``solve(data, real_tol)`` of a core)."""
    return float(_wrapper().IMAG_TOL)


def main_frame() -> Array:
    """The wrapper's main pre-rotation ``Q_0`` (3, 3): its core solves for the rotation ``R Q_0'``."""
    return _wrapper()._frames(None)[0]


@contextlib.contextmanager
def _registered(name: str, core: ModuleType) -> Iterator[None]:
    cores = _wrapper()._CORES
    had = cores.get(name)
    cores[name] = core
    try:
        yield
    finally:
        if had is None:
            cores.pop(name, None)
        else:
            cores[name] = had


def solve_with_core(core: ModuleType, lines: Lines3D, obs: Observations, *, polish_steps: int = 0
                    ) -> tuple[Array, Array]:
    """Best pose ``(R (3, 3), t (3,))`` of one window from any generated rotation core in the
    ``abs_pol`` engine (pre-rotation guard, real roots, translation, ranking by the pose cost).

    Parameters
    ----------
    core : module
        A generated module with ``pack(n (..., S, 3), d (..., S, 3))`` and ``solve(data, real_tol,
        n_fallback)`` returning Cayley roots (e.g. one loaded with
        :func:`derivations.autogen.loader.load_module`).
    lines, obs : Lines3D, Observations
        One instant (pass ``obs.window(k)``), as for :func:`eventgeom.solvers.abs_pol`.
    polish_steps : int
        Gauss-Newton steps of the wrapper's root polish (0: the core's raw roots).
    """
    ap = _wrapper()
    name = getattr(core, "__name__", "core") + "#study"
    d, m, n, G = ap._slice_arrays(lines, obs)[:4]
    with _registered(name, core):
        r = ap._engine(name, d[None], m[None], n[None], G[None], w=1.0, frames=ap._frames(None),
                       imag_tol=ap.IMAG_TOL, polish_steps=polish_steps)
    return r.R[0, 0], r.t[0, 0]
