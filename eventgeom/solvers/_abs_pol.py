"""abs_pol and abs_pol_minimal: absolute pose from event-plane normals, ``n_s . (R d_s) = 0``.

* :func:`abs_pol` finds every stationary point of ``sum_s (n_s' R~(s) d_s)^2`` over the unnormalised
  Cayley rotation ``R~(s) = (1 - s's) I + 2[s]x + 2 s s'`` (three cubics, up to 27 solutions, generated
  template :mod:`._gen.abs_pol`); :func:`abs_pol_minimal` solves ``n_i' R~(s) d_i = 0`` for exactly three
  slices (three quadrics, up to 8, :mod:`._gen.abs_pol_minimal`) -- the sampler of a robust estimator.
* Pipeline (``notes/abs_pol.md``): slice arrays; real roots in a pre-rotated frame (three more frames
  when a root is near 180 degrees, the best candidate fails cheirality or its cost is implausible);
  root polish on the orthogonality residuals (variance-weighted); the mirror ``R Rot_N(180 deg)`` of
  every candidate when the directions are coplanar (planar maps, :mod:`._planar`); least-squares
  translation; ranking by cheirality then the pose cost (:mod:`._common`); optional LM ``refine``.
* All slices of ``obs`` are one instant (pass ``obs.window(k)``); poses map world to camera.
* :func:`abs_pol_batch` / :func:`abs_pol_minimal_batch` solve many slice subsets of one problem at once
  and return arrays (:class:`BatchResult`).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from types import ModuleType
from typing import Any, Literal, overload

import numpy as np
from numpy.typing import NDArray

from ..errors import DegenerateError
from ..geometry import Pose
from ..lines import Lines3D
from ..observations import Observations
from ._common import (
    MIN_ELONGATION,
    MIN_FRONT,
    ORTH_WEIGHT,
    SolveInfo,
    _kernels,  # compiled, imported on first use
    check_problem,
    cheirality_order,
    drop_unusable,
    pose_scores,
    refine_pose,
)
from ._planar import MIRROR_TOL, MIRROR_TOL_MINIMAL
from ._verdict import pose_verdict

__all__ = ["abs_pol", "abs_pol_minimal", "BatchResult"]

Array = NDArray[np.float64]

#: Seed of the internal frame draw (deterministic results when no ``rng`` is passed).
FRAME_SEED = 20260314
#: A root larger than this (complex modulus) or non-finite triggers the second pass (raw roots).
LARGE_ROOT = 100.0
#: The same threshold when the roots are polished (``polish_steps > 0``; module docstring, step 2).
LARGE_ROOT_POLISHED = 1e4
#: Default relative imaginary-part tolerance for real roots.
IMAG_TOL = 1e-6
#: Default Gauss-Newton root-polish steps (abs_pol: reweighted; abs_pol_minimal: Newton).
POLISH_STEPS = 2
POLISH_STEPS_MINIMAL = 2
#: Verification: a best candidate with a mean normalised orthogonality chi^2 above this triggers the
#: second pass (about 1 for the right rotation; module docstring, step 2).
CHI2_REDO = 1000.0
#: Floor of the event-noise variance estimate (normalised coordinates^2): ~1e-7 px at f = 800.
SIGMA2_FLOOR = 1e-20
#: ``refine=True`` polishes the best three candidates except those whose cost exceeds this many
#: times the lowest of them (plus 1e-12 per event, ~1e-3 px: ties of exact poses are all polished):
#: they start far from any better minimum.
REFINE_COST_RATIO = 100.0
#: A best candidate whose pose cost exceeds this many times the plane fits' event noise variance per
#: event is implausible and triggers the second pass (a true pose: about 1).
COST_REDO = 9.0
#: Two candidate rotations closer than this (Frobenius) are one.
DEDUP_TOL = 1e-6

_CORES: dict[str, ModuleType] = {}


def _core(name: str) -> ModuleType:
    """The generated core module ``eventgeom.solvers._gen.<name>`` (imported once)."""
    if name not in _CORES:
        try:
            _CORES[name] = importlib.import_module(f"eventgeom.solvers._gen.{name}")
        except ImportError as exc:  # pragma: no cover - only before generation
            raise ImportError(f"the generated core eventgeom/solvers/_gen/{name}.py is missing; run "
                              "`python -m derivations.generate`") from exc
    return _CORES[name]


# ---------------------------------------------------------------------------- frames
def _quat_to_R(q: Array) -> Array:
    """Rotation matrices of unit quaternions ``(x, y, z, w)``, shape (..., 4) -> (..., 3, 3)."""
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


_FRAME_CACHE: list[Array] = []


def _frames(rng: np.random.Generator | None) -> Array:
    """Four rotations (4, 3, 3) whose unit quaternions are orthonormal in R^4 (main frame first)."""
    if rng is None and _FRAME_CACHE:
        return _FRAME_CACHE[0]
    gen = np.random.default_rng(FRAME_SEED) if rng is None else rng
    Qq, _ = np.linalg.qr(gen.normal(size=(4, 4)))
    out = _quat_to_R(np.ascontiguousarray(Qq.T))
    if rng is None:
        _FRAME_CACHE.append(out)
    return out


# ---------------------------------------------------------------------------- numeric pieces
def _slice_arrays(lines: Lines3D, obs: Observations, pos: NDArray[np.intp] | None = None,
                  with_sv: bool = False) -> tuple[Array, ...]:
    """Per-slice ``d, m, n`` (S, 3), the square root ``G_s`` (S, 3, 3) of the event scatter
    ``G_s' G_s = H_s = sum_e h_e h_e'`` (``G_s = diag(sqrt(eig)) U'``), and a square root ``W_s``
    (S, 3, 2) of the in-plane inverse scatter ``C_s = W_s W_s' = sum_{j=2,3} u_j u_j' / lambda_j``:
    to first order the covariance of a total-least-squares normal is ``sigma^2 C_s``, so
    ``Var(n_s . a) ~ sigma^2 a' C_s a = sigma^2 |W_s' a|^2`` for a direction ``a`` in the event
    plane. Also per slice the total-least-squares fit residual ``sum_e (h_e . n_s)^2`` (S,) and
    its degrees of freedom ``k_s - 2`` (S,) (the event-noise estimate
    ``sigma^2 = sum residual / sum dof`` of the verification, step 2; ``dof + 2`` is the slice's
    event count). Then the singular values (3,) of the directions and of the normals of the slices
    with events (for :func:`_check_geometry`; zeros unless ``with_sv``). ``pos`` (S,): the output
    row of each slice, -1 to skip it (default: all, in order). Compiled:
    :func:`eventgeom.solvers._kernels.pol_slice_arrays`."""
    pos = np.arange(obs.n_slices) if pos is None else pos
    return _kernels.pol_slice_arrays(lines.d, lines.m, obs.slice_line, obs.slice_normal, obs.event_slice,
                                     obs.event_bearing, pos, with_sv)


def _sigma2(resid: Array, dof: Array) -> Array:
    """Event-noise variance from the slices' plane-fit residuals: ``sum resid / sum dof`` over the
    last axis (normalised coordinates^2)."""
    return np.sum(resid, axis=-1) / np.maximum(np.sum(np.maximum(dof, 0.0), axis=-1), 1.0)


# ---------------------------------------------------------------------------- the engine
@dataclass(frozen=True)
class BatchResult:
    """Candidates of a batched solve, best first along axis 1.

    Attributes
    ----------
    R : ndarray, shape (B, K, 3, 3)
        Candidate rotations ``R_cw`` (world to camera).
    t : ndarray, shape (B, K, 3)
        Their least-squares translations.
    cost : ndarray, shape (B, K)
        Pose cost (``inf`` where ``valid`` is False).
    valid : ndarray of bool, shape (B, K)
        Real, distinct candidates; the valid ones come first.
    cond : ndarray, shape (B, K)
        Condition number of each translation system. (``R``, ``t`` and ``cond`` of entries whose
        ``valid`` is False are placeholders, e.g. the identity, zeros and ``inf``.)
    n_real : ndarray of int, shape (B,)
        Real roots before merging duplicates (over all frames and passes).
    second_pass : ndarray of bool, shape (B,)
        Whether the three extra frames were solved (a root near 180 degrees in the main frame).
    """

    R: Array
    t: Array
    cost: Array
    valid: NDArray[np.bool_]
    cond: Array
    n_real: NDArray[np.int64]
    second_pass: NDArray[np.bool_]

    def best(self) -> tuple[Array, Array, Array]:
        """The best candidate of each instance: ``R (B, 3, 3), t (B, 3), cost (B,)``."""
        return self.R[:, 0], self.t[:, 0], self.cost[:, 0]


def _roots(core: ModuleType, n: Array, d: Array, Qs: Array, imag_tol: float | None = None,
           n_fallback: int = 3) -> Array:
    """Cayley roots (B, F, N, 3) of ``R Q_k'`` for frames ``Qs`` (F, 3, 3); n, d (B, S, 3).

    With ``imag_tol`` only the (nearly) real ones (the generated ``solve(data, real_tol)``; NaN
    for the others), else all (complex)."""
    dq = d[:, None] @ np.swapaxes(Qs, -1, -2)  # Q_k d_s: (B, F, S, 3)
    nq = n[:, None].repeat(Qs.shape[0], axis=1)
    return np.asarray(core.solve(core.pack(nq, dq), imag_tol, n_fallback))


def _engine(core_name: str, d: Array, m: Array, n: Array, G: Array, *, w: float, frames: Array,
            imag_tol: float, polish_steps: int, W: Array | None = None, weighted: bool = False,
            sig2: Array | None = None, n_fallback: int = 3, force: bool = False) -> BatchResult:
    """Solve B instances: d, m, n (B, S, 3), G (B, S, 3, 3) scatter roots (zero rows pad slices).

    ``frames`` (4, 3, 3): rotations with orthonormal quaternions; the first is the main frame, the
    other three the second pass (see the module docstring). ``W`` (B, S, 3, 2): square roots of
    the normal covariance shapes ``C_s = W_s W_s'`` (weights of the polish when ``weighted``);
    ``sig2`` (B,): event noise variance estimate; with both, a best candidate whose orthogonality
    residuals are implausibly large for that noise triggers the second pass too (verification,
    module docstring step 2); ``force``: run the second pass for every instance. Steps 3-6 run in the compiled
    :func:`eventgeom.solvers._kernels.pol_candidates`.
    """
    core = _core(core_name)
    B, S = d.shape[:2]
    weighted = weighted and W is not None
    Wk = np.zeros((B, S, 3, 2)) if W is None else np.ascontiguousarray(W, dtype=float)
    # event noise of the instances to verify (module docstring, step 2), -1: no verification
    verify = np.full(B, -1.0) if (W is None or sig2 is None) else np.maximum(sig2, SIGMA2_FLOOR)
    large = LARGE_ROOT_POLISHED if polish_steps > 0 else LARGE_ROOT

    mN, mirror = _mirror_axes(d, MIRROR_TOL if core_name == "abs_pol" else MIRROR_TOL_MINIMAL)

    def candidates(s: Array, idx: NDArray[np.intp] | None, Qs: Array) -> BatchResult:
        sub = (lambda x: x) if idx is None else (lambda x: x[idx])
        return BatchResult(*_kernels.pol_candidates(
            s, Qs, sub(d), sub(m), sub(n), sub(G), sub(Wk), w * w, imag_tol, n_fallback, polish_steps,
            weighted, DEDUP_TOL, large, sub(verify), CHI2_REDO, sub(mN), sub(mirror)))

    s = _roots(core, n, d, frames[:1], imag_tol, n_fallback)  # (B, 1, N, 3); NaN: not real
    res = candidates(s, None, frames[:1])
    bad = res.second_pass | force  # here: which instances need the second pass
    if not bad.any():
        return res
    # second pass for the instances that need it: the main frame's roots plus three more frames
    redo = np.flatnonzero(bad)
    s2 = np.concatenate([s[redo], _roots(core, n[redo], d[redo], frames[1:], imag_tol, n_fallback)], axis=1)
    r2 = candidates(s2, redo, frames)
    K = max(res.R.shape[1], r2.R.shape[1])
    out = BatchResult(np.broadcast_to(np.eye(3), (B, K, 3, 3)).copy(), np.zeros((B, K, 3)),
                      np.full((B, K), np.inf), np.zeros((B, K), bool), np.full((B, K), np.inf),
                      res.n_real.copy(), bad)
    k1 = res.R.shape[1]
    keep = ~bad
    out.R[keep, :k1], out.t[keep, :k1], out.cost[keep, :k1] = res.R[keep], res.t[keep], res.cost[keep]
    out.valid[keep, :k1], out.cond[keep, :k1] = res.valid[keep], res.cond[keep]
    k2 = r2.R.shape[1]
    out.R[redo, :k2], out.t[redo, :k2], out.cost[redo, :k2] = r2.R, r2.t, r2.cost
    out.valid[redo, :k2], out.cond[redo, :k2], out.n_real[redo] = r2.valid, r2.cond, r2.n_real
    return out


def _usable(G: Array) -> NDArray[np.bool_]:
    """:func:`~._common.usable_slices` from the scatter roots ``G`` (S, 3, 3) of :func:`_slice_arrays`:
    ``|G_s,i|^2`` are the scatter's eigenvalues, ascending."""
    lam = np.sum(G * G, axis=2)
    return (lam[:, 1] > MIN_ELONGATION**2 * lam[:, 0]) & (lam[:, 1] > 1e-12 * lam[:, 2])


def _mirror_axes(d: Array, tol: float = 0.1) -> tuple[Array, NDArray[np.bool_]]:
    """Per instance, the normal ``N`` (B, 3) of the best-fit plane of the slices' directions ``d``
    (B, S, 3; zero rows pad) and whether they lie within ``tol`` (RMS sine) of it:
    then ``R`` and ``R Rot_N(180 deg)`` have (nearly) the same orthogonality residuals and both are
    candidates (the mirror pose of a planar map, :mod:`eventgeom.solvers._planar`)."""
    N, rms = _kernels.direction_planes(np.ascontiguousarray(d, dtype=float))
    return N, rms <= tol


# ---------------------------------------------------------------------------- checks
def _check_geometry(sv_d: Array, sv_n: Array, dof: Array, solver: str) -> None:
    """Rotation: at least 3 distinct, not all parallel line directions ``d`` (the rotation about d
    is free otherwise). Translation: the collinearity rows of one line all point along its
    event-plane normal (noise-free), so a line gives one equation in ``t``: the normals ``n`` of
    the slices with events must span R^3. ``sv_d``, ``sv_n`` (3,): singular values of the slices'
    directions and of those normals (zero padded; :func:`eventgeom.solvers._kernels.pol_slice_arrays`);
    ``dof + 2`` the slices' event counts."""
    if sv_d[1] <= 1e-9 * sv_d[0]:
        raise DegenerateError(f"{solver}: all line directions are parallel; the rotation about them "
                              "is not determined")
    if not np.any(dof > -2.0):
        raise DegenerateError(f"{solver}: no events; the translation needs collinearity rows")
    if sv_n[2] <= 1e-9 * sv_n[0]:
        raise DegenerateError(f"{solver}: the collinearity rows give fewer than 3 independent "
                              "equations in t (each line gives one: need >= 3 lines with events whose "
                              "event planes are not all through one direction)")


def _check_common(lines: Any, obs: Any, solver: str, imag_tol: float, polish_steps: int) -> None:
    check_problem(lines, obs, solver=solver, min_lines=3, min_events_per_line=1)
    if not (imag_tol >= 0 and np.isfinite(imag_tol)):
        raise ValueError(f"{solver}: imag_tol must be finite and >= 0, found {imag_tol!r}")
    if int(polish_steps) != polish_steps or polish_steps < 0:
        raise ValueError(f"{solver}: polish_steps must be an integer >= 0, found {polish_steps!r}")


def _checked(lines: Lines3D, obs: Observations, run: Any, w: float, sig2: float) -> tuple[BatchResult, Array]:
    """``run(False)``, and ``run(True)`` (the second pass in every frame) when its best candidate fails
    cheirality or its cost is implausible for the event noise of the plane fits
    ``sig2`` (> :data:`COST_REDO` x ``sigma^2`` per event; negative: unknown): the main frame can lose
    the right root. Returns the result and the front fractions of its valid candidates."""

    def scored(res: BatchResult) -> tuple[BatchResult, Array, Array]:
        k = int(np.count_nonzero(res.valid[0]))
        cost, front = pose_scores(lines, obs, res.R[0, :k], res.t[0, :k], w)
        return res, cost, front

    res, cost, front = scored(run(False))
    if res.second_pass[0]:
        return res, front
    if cost.size == 0:
        return scored(run(True))[::2]
    best = int(cheirality_order(cost, front)[0])
    implausible = sig2 >= 0 and cost[best] > COST_REDO * max(sig2, SIGMA2_FLOOR) * obs.n_events
    if front[best] < MIN_FRONT or implausible:
        return scored(run(True))[::2]
    return res, front


def _finish(lines: Lines3D, obs: Observations, res: BatchResult, front: Array, refine: bool, w: float,
            return_info: bool, solver: str, extra: dict[str, Any]) -> Any:
    valid = res.valid[0]
    k = int(np.count_nonzero(valid))
    if k == 0:
        raise DegenerateError(f"{solver}: no real solution (degenerate input?)")
    Rs, ts, costs, conds = res.R[0, :k], res.t[0, :k], res.cost[0, :k], res.cond[0, :k]
    # cheirality first (events in front of the camera), then the cost (candidates arrive by cost)
    order = cheirality_order(costs, front)
    Rs, ts, costs, conds = Rs[order], ts[order], costs[order], conds[order]
    # orthonormal by construction; each pose views its own rows of these fresh arrays
    unchecked = Pose._unchecked
    poses = [unchecked(Rs[i], ts[i]) for i in range(k)]
    if refine:
        # the best three, but not candidates whose cost is hopeless beside the best one's: LM from
        # a wrong pose spends its whole budget (30 evaluations) and never wins (REFINE_COST_RATIO)
        top = min(3, k)
        limit = REFINE_COST_RATIO * float(np.min(costs[:top])) + 1e-12 * obs.n_events
        allp = [refine_pose(lines, obs, p, w) if (i == 0 or costs[i] <= limit) else p
                for i, p in enumerate(poses[:top])] + poses[top:]
        aR, at = np.stack([p.R for p in allp]), np.stack([p.t for p in allp])
        allc, front = pose_scores(lines, obs, aR, at, w)
        order = cheirality_order(allc, front)  # indices into allp (= conds)
        kept: list[int] = []
        for i in order:  # at most 3 + k poses: drop refinements that converged to the same pose
            if all(np.linalg.norm(allp[i].R - allp[j].R) > DEDUP_TOL
                   or np.linalg.norm(allp[i].t - allp[j].t) > DEDUP_TOL * (1 + np.linalg.norm(allp[j].t))
                   for j in kept):
                kept.append(int(i))
        poses = [allp[i] for i in kept]
        costs = allc[kept]
        conds = conds[kept]
    if not return_info:
        return poses
    f0 = float(pose_scores(lines, obs, poses[0].R[None], poses[0].t[None], w)[1][0])
    v = pose_verdict(lines, obs, poses[0], f0)
    info = SolveInfo(costs=np.asarray(costs, float), condition=float(conds[0]),
                     n_candidates=int(res.n_real[0]),
                     detail={"translation_conditions": np.asarray(conds),
                             "second_pass": bool(res.second_pass[0]), "covariance": v.covariance,
                             "rotation_bound_deg": v.rotation_bound_deg, "translation_bound": v.translation_bound,
                             "sigma": v.sigma, "depth": v.depth, **extra},
                     reliable=v.reliable, reasons=v.reasons)
    return poses, info


# ---------------------------------------------------------------------------- public
@overload
def abs_pol(
    lines: Lines3D, obs: Observations, refine: bool = ..., return_info: Literal[False] = ..., *,
    rng: np.random.Generator | None = ..., weighted: bool = ..., imag_tol: float = ...,
    polish_steps: int = ..., orth_weight: float = ...,
) -> list[Pose]: ...


@overload
def abs_pol(
    lines: Lines3D, obs: Observations, refine: bool = ..., *, return_info: Literal[True],
    rng: np.random.Generator | None = ..., weighted: bool = ..., imag_tol: float = ...,
    polish_steps: int = ..., orth_weight: float = ...,
) -> tuple[list[Pose], SolveInfo]: ...


def abs_pol(lines: Lines3D, obs: Observations, refine: bool = False, return_info: bool = False, *,
            rng: np.random.Generator | None = None, weighted: bool = True,
            imag_tol: float = IMAG_TOL, polish_steps: int = POLISH_STEPS,
            orth_weight: float = ORTH_WEIGHT) -> list[Pose] | tuple[list[Pose], SolveInfo]:
    """Absolute pose from ``S >= 3`` slices of ``>= 3`` lines at one instant (27-solution solver).

    Finds all stationary points of the unnormalised Cayley orthogonality cost
    ``sum_s (n_s' R~(s) d_s)^2`` with the generated template, polishes each real one on the
    (by default variance-weighted) orthogonality residuals, then translation by least squares and
    ranking by the pose cost, as described in the module docstring.

    Parameters
    ----------
    lines : Lines3D
        World lines (L).
    obs : Observations
        Slices of ONE instant (e.g. ``scene.obs.window(0)``): all slices are treated as
        simultaneous; ``obs.slice_normal`` (S, 3) is in the camera frame, events give the
        collinearity rows for ``t``.
    refine : bool, default False
        Levenberg-Marquardt polish of the best candidates on the pose cost (as ``abs_lin``).
    return_info : bool, default False
        Also return a :class:`~eventgeom.solvers._common.SolveInfo` (``costs`` of the returned
        poses, ``condition`` = condition number of the best pose's translation system,
        ``n_candidates`` = real roots over all frames; ``detail``: ``second_pass`` (bool),
        ``translation_conditions`` of every returned pose).
    rng : numpy.random.Generator, optional
        Draws the pre-rotation frames; default: a fixed internal seed (:data:`FRAME_SEED`), so
        results are deterministic.
    imag_tol : float, default 1e-6
        Relative imaginary-part tolerance for real roots.
    weighted : bool, default True
        Weight the orthogonality residuals of the root polish by their inverse variance (module
        docstring, step 4); ``False``: unweighted (the normalised orthogonality cost).
    polish_steps : int, default 2
        Gauss-Newton root-polish steps on the orthogonality residuals (0: raw algebraic roots).
    orth_weight : float
        Weight ``w`` of the orthogonality term of the ranking cost.

    Returns
    -------
    poses : list of Pose
        World-to-camera poses, best first by the pose cost.
    info : SolveInfo
        Only with ``return_info=True``.

    Raises
    ------
    DegenerateError
        Fewer than 3 slices or 3 distinct lines with events, parallel directions, collinearity rows
        of rank < 3 for ``t`` (each line gives one independent equation in ``t``), or no real root.

    Notes
    -----
    With exactly three lines the pose is ambiguous: the minimal problem's up to 8 poses all fit
    the data exactly (see :func:`abs_pol_minimal`), and they are all returned, ranked by cost
    (ties). Four or more lines in general position determine it.
    """
    _check_common(lines, obs, "abs_pol", imag_tol, polish_steps)
    d, m, n, G, W, fres, fdof, sv_d, sv_n = _slice_arrays(lines, obs, with_sv=True)
    dropped = int(np.count_nonzero(~_usable(G)))
    if dropped:  # slices whose events do not determine their plane (usable_slices)
        obs, _ = drop_unusable(obs, "abs_pol")
        _check_common(lines, obs, "abs_pol", imag_tol, polish_steps)
        d, m, n, G, W, fres, fdof, sv_d, sv_n = _slice_arrays(lines, obs, with_sv=True)
    _check_geometry(sv_d, sv_n, fdof, "abs_pol")

    def run(force: bool) -> BatchResult:
        return _engine("abs_pol", d[None], m[None], n[None], G[None], w=orth_weight, frames=_frames(rng),
                       imag_tol=imag_tol, polish_steps=polish_steps, W=W[None], weighted=weighted,
                       sig2=_sigma2(fres, fdof)[None], force=force)

    res, front = _checked(lines, obs, run, orth_weight, float(_sigma2(fres, fdof)) if np.any(fdof > 0) else -1.0)
    return _finish(lines, obs, res, front, refine, orth_weight, return_info, "abs_pol", {"dropped_slices": dropped})


@overload
def abs_pol_minimal(
    lines: Lines3D, obs: Observations, refine: bool = ..., return_info: Literal[False] = ..., *,
    rng: np.random.Generator | None = ..., imag_tol: float = ..., polish_steps: int = ...,
    orth_weight: float = ...,
) -> list[Pose]: ...


@overload
def abs_pol_minimal(
    lines: Lines3D, obs: Observations, refine: bool = ..., *, return_info: Literal[True],
    rng: np.random.Generator | None = ..., imag_tol: float = ..., polish_steps: int = ...,
    orth_weight: float = ...,
) -> tuple[list[Pose], SolveInfo]: ...


def abs_pol_minimal(lines: Lines3D, obs: Observations, refine: bool = False, return_info: bool = False, *,
                    rng: np.random.Generator | None = None,
                    imag_tol: float = IMAG_TOL, polish_steps: int = POLISH_STEPS_MINIMAL,
                    orth_weight: float = ORTH_WEIGHT) -> list[Pose] | tuple[list[Pose], SolveInfo]:
    """Minimal absolute pose from exactly three slices of three distinct lines (up to 8 solutions).

    Solves ``n_i' R~(s) d_i = 0``, ``i = 1..3``; every real solution is returned (each satisfies
    the three orthogonality constraints exactly and, noise-free, its least-squares translation
    fits the events too: the minimal problem has up to 8 genuine poses). Ranked by the pose cost.

    Parameters
    ----------
    lines, obs, refine, return_info, rng, imag_tol, orth_weight
        As :func:`abs_pol`; ``obs`` must hold exactly 3 slices of 3 distinct lines, each with
        events (one instant).
    polish_steps : int, default 2
        Newton steps on the three constraints (frame-free update; no weighting: the system is
        square).

    Returns
    -------
    poses : list of Pose
        Distinct real solutions (at most 8), best first.
    info : SolveInfo
        Only with ``return_info=True``.

    Raises
    ------
    DegenerateError
        Not exactly 3 slices of 3 distinct lines with events, parallel directions, translation rows
        of rank < 3, or no real root.
    """
    _check_common(lines, obs, "abs_pol_minimal", imag_tol, polish_steps)
    if obs.n_slices != 3 or len(set(obs.slice_line.tolist())) != 3:
        raise DegenerateError("abs_pol_minimal needs exactly 3 slices of 3 distinct lines; found "
                              f"{obs.n_slices} slices of {np.unique(obs.slice_line).size} lines")
    d, m, n, G, _, fres, fdof, sv_d, sv_n = _slice_arrays(lines, obs, with_sv=True)
    bad = np.flatnonzero(~_usable(G))
    if bad.size:
        raise DegenerateError(f"abs_pol_minimal: the events of slice(s) {bad.tolist()} do not determine an "
                              "event plane (all at one point, or a line through the camera centre)")
    _check_geometry(sv_d, sv_n, fdof, "abs_pol_minimal")

    def run(force: bool) -> BatchResult:
        return _engine("abs_pol_minimal", d[None], m[None], n[None], G[None], w=orth_weight,
                       frames=_frames(rng), imag_tol=imag_tol, polish_steps=polish_steps, force=force)

    res, front = _checked(lines, obs, run, orth_weight, float(_sigma2(fres, fdof)) if np.any(fdof > 0) else -1.0)
    return _finish(lines, obs, res, front, refine, orth_weight, return_info, "abs_pol_minimal",
                   {"dropped_slices": 0})
