"""Batched entry points of the polynomial pose solvers: many slice subsets of one problem at once.

:func:`abs_pol_batch` / :func:`abs_pol_minimal_batch` (a RANSAC's minimal samples, or independent instances
concatenated by :func:`stack_problems`) return a :class:`~._abs_pol.BatchResult` of arrays instead of
:class:`~eventgeom.Pose` lists; same pipeline as :func:`~._abs_pol.abs_pol` without the per-instance checks
and the LM refinement. :func:`abs_pol_minimal_rotations`: only the rotations of minimal samples (the
three orthogonality equations as one degree-8 polynomial), for a RANSAC that scores them itself.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..lines import Lines3D
from ..observations import Observations
from ._abs_pol import (
    IMAG_TOL,
    ORTH_WEIGHT,
    POLISH_STEPS,
    POLISH_STEPS_MINIMAL,
    BatchResult,
    _engine,
    _frames,
    _sigma2,
    _slice_arrays,
)

__all__ = ["abs_pol_batch", "abs_pol_minimal_batch", "abs_pol_minimal_rotations", "stack_problems"]

Array = NDArray[np.float64]


def _batch_arrays(lines: Lines3D, obs: Observations, slices: Any, k: int | None, solver: str
                  ) -> tuple[Array, Array, Array, Array, Array, Array]:
    if not isinstance(lines, Lines3D) or not isinstance(obs, Observations):
        raise TypeError(f"{solver}: lines must be Lines3D and obs Observations")
    idx = np.asarray(slices)
    if idx.ndim != 2 or (k is not None and idx.shape[1] != k) or idx.shape[1] < 3:
        want = f"(B, {k})" if k is not None else "(B, S) with S >= 3"
        raise ValueError(f"{solver}: slices must have shape {want}, found {idx.shape}")
    if not np.issubdtype(idx.dtype, np.integer):
        raise ValueError(f"{solver}: slices must hold integer slice indices, found dtype {idx.dtype}")
    if idx.size and (idx.min() < 0 or idx.max() >= obs.n_slices):
        raise ValueError(f"{solver}: slices must index into [0, {obs.n_slices}), found range "
                         f"[{idx.min()}, {idx.max()}]")
    if obs.n_slices and obs.slice_line.max() >= len(lines):
        raise ValueError(f"{solver}: obs.slice_line refers to line {int(obs.slice_line.max())} but lines "
                         f"has only {len(lines)}")
    # only the slices some instance uses (a RANSAC samples a few of many), with their events
    used, inv = np.unique(idx, return_inverse=True)
    pos = np.full(obs.n_slices, -1)
    pos[used] = np.arange(used.size)
    d, m, n, G, W, fres, fdof = _slice_arrays(lines, obs, pos)[:7]
    idx = inv.reshape(idx.shape)
    return d[idx], m[idx], n[idx], G[idx], W[idx], _sigma2(fres[idx], fdof[idx])


def stack_problems(problems: Any) -> tuple[Lines3D, Observations, NDArray[np.int64]]:
    """Concatenate independent one-instant problems for the batched entry points.

    Parameters
    ----------
    problems : sequence of (Lines3D, Observations)
        Each with the same number of slices ``S``.

    Returns
    -------
    lines : Lines3D
        All lines (problem ``b``'s line indices offset by the lines before it).
    obs : Observations
        All slices and events, re-indexed.
    slices : ndarray of int, shape (B, S)
        The slice indices of each problem, to pass to :func:`abs_pol_batch` (or their first
        three to :func:`abs_pol_minimal_batch`).
    """
    problems = list(problems)
    if not problems:
        raise ValueError("stack_problems needs at least one (lines, obs) problem")
    counts = {obs.n_slices for _, obs in problems}
    if len(counts) != 1:
        raise ValueError(f"stack_problems needs problems with equal slice counts, found {sorted(counts)}")
    line_off = np.cumsum([0] + [len(lines) for lines, _ in problems[:-1]])
    slice_off = np.cumsum([0] + [obs.n_slices for _, obs in problems[:-1]])
    cat = np.concatenate
    obs = Observations(cat([o.slice_line + k for (_, o), k in zip(problems, line_off)]),
                       cat([o.slice_time for _, o in problems]), cat([o.slice_normal for _, o in problems]),
                       cat([o.slice_window for _, o in problems]),
                       cat([o.event_slice + k for (_, o), k in zip(problems, slice_off)]),
                       cat([o.event_bearing for _, o in problems]), cat([o.event_time for _, o in problems]))
    lines = Lines3D(cat([li.d for li, _ in problems]), cat([li.m for li, _ in problems]),
                    unit=all(li.unit for li, _ in problems))
    S = counts.pop()
    return lines, obs, slice_off[:, None] + np.arange(S)[None, :]


def abs_pol_batch(lines: Lines3D, obs: Observations, slices: Any, *, rng: np.random.Generator | None = None,
                  weighted: bool = True, imag_tol: float = IMAG_TOL, polish_steps: int = POLISH_STEPS,
                  orth_weight: float = ORTH_WEIGHT) -> BatchResult:
    """Batched :func:`abs_pol`: solve ``B`` slice subsets of one problem at once.

    Parameters
    ----------
    lines : Lines3D
    obs : Observations
        One instant. Independent instances can be concatenated into one ``(lines, obs)`` (line
        indices offset per instance) and solved with one row of ``slices`` each.
    slices : array-like of int, shape (B, S), S >= 3
        Slice indices of each instance (equal count per instance).

    rng, weighted, imag_tol, polish_steps, orth_weight
        As :func:`abs_pol`.

    Returns
    -------
    BatchResult
        Arrays of candidates, best first (``.best()`` for the best pose of each instance). No
        degeneracy checks per instance: a degenerate instance shows as ``valid`` all False or a
        huge ``cond``. No ``refine``: polish chosen instances with
        :func:`~eventgeom.solvers._common.refine_pose`.
    """
    d, m, n, G, W, sig2 = _batch_arrays(lines, obs, slices, None, "abs_pol_batch")
    return _engine("abs_pol", d, m, n, G, w=orth_weight, frames=_frames(rng), imag_tol=imag_tol,
                   polish_steps=polish_steps, W=W, weighted=weighted, sig2=sig2)


def abs_pol_minimal_batch(lines: Lines3D, obs: Observations, slices: Any, *,
                          rng: np.random.Generator | None = None,
                          imag_tol: float = IMAG_TOL, polish_steps: int = POLISH_STEPS_MINIMAL,
                          orth_weight: float = ORTH_WEIGHT) -> BatchResult:
    """Batched :func:`abs_pol_minimal` over minimal samples ``slices`` (B, 3) of one problem.

    The RANSAC entry point: every row is a triple of slice indices (of distinct lines); all
    ``B`` samples are solved with one call of the generated core. See :func:`abs_pol_batch`.
    """
    d, m, n, G, _, _ = _batch_arrays(lines, obs, slices, 3, "abs_pol_minimal_batch")
    return _engine("abs_pol_minimal", d, m, n, G, w=orth_weight, frames=_frames(rng),
                   imag_tol=imag_tol, polish_steps=polish_steps)


def abs_pol_minimal_rotations(lines: Lines3D, obs: Observations, slices: Any) -> tuple[Array, NDArray[np.int64]]:
    """Every real rotation of each minimal sample: the cheap core of a RANSAC's hypotheses.

    ``n_s . (R d_s) = 0`` for the three slices of a row of ``slices``, solved as one degree-8
    polynomial (``R = Q_n' Rz(alpha) Rx(beta) Q_d`` meets the first equation; ``beta`` eliminated
    from the other two; real roots by Sturm bisection and Newton,
    :func:`~eventgeom.solvers._numba.p3l.p3l_rotations`). No translation, cost, ranking, polish
    or second pass (see :func:`abs_pol_minimal_batch` for those).

    Parameters
    ----------
    lines : Lines3D
    obs : Observations
        One instant (camera-frame slice normals).
    slices : array-like of int, shape (B, 3)
        Slice indices of each sample (of three distinct lines).

    Returns
    -------
    R : ndarray, shape (B, 8, 3, 3)
        World-to-camera rotations, the first ``count[b]`` of row ``b`` valid (the rest zeros).
    count : ndarray of int, shape (B,)
        Real solutions of each sample (0 to 8; 0 for a degenerate triple, e.g. parallel lines).
    """
    from ._numba.p3l import p3l_rotations_batch  # numba on first use (docs/architecture.md)

    idx = np.asarray(slices)
    _batch_check(lines, obs, idx, "abs_pol_minimal_rotations")
    return p3l_rotations_batch(np.ascontiguousarray(lines.d, dtype=float), np.ascontiguousarray(obs.slice_line),
                               np.ascontiguousarray(obs.slice_normal, dtype=float),
                               np.ascontiguousarray(idx, dtype=np.int64))


def _batch_check(lines: Any, obs: Any, idx: NDArray, solver: str) -> None:
    if not isinstance(lines, Lines3D) or not isinstance(obs, Observations):
        raise TypeError(f"{solver}: lines must be Lines3D and obs Observations")
    if idx.ndim != 2 or idx.shape[1] != 3:
        raise ValueError(f"{solver}: slices must have shape (B, 3), found {idx.shape}")
    if not np.issubdtype(idx.dtype, np.integer):
        raise ValueError(f"{solver}: slices must hold integer slice indices, found dtype {idx.dtype}")
    if idx.size and (idx.min() < 0 or idx.max() >= obs.n_slices):
        raise ValueError(f"{solver}: slices must index into [0, {obs.n_slices}), found range "
                         f"[{idx.min()}, {idx.max()}]")
