"""abs_lin: linear absolute pose from orthogonality ``n.(R d) = 0`` and collinearity
``h.(R m) + h.(E d) = 0`` rows, ``E = [t]x R``.

Method
------
Stack one orthogonality row ``(d (x) n)`` per slice and one collinearity row
``[m (x) h, d (x) h]`` per event into ``M [vec R; vec E] = 0`` (18 unknowns up to scale).
The null vector of ``M`` (right singular vector with the smallest singular value, computed
from the 18 x 18 QR factor of ``M``) holds ``vec R`` and ``vec E``; ``vec R`` is eliminated
(discarded: it is not a rotation under noise) and ``E`` is taken from the null vector. (We
measured the alternative, eliminating ``vec R`` by a Schur complement before the SVD: slightly
less accurate, 0.54 vs 0.51 degrees median on the reference protocol.) ``E`` is decomposed
into its two rotation candidates (``U W V'`` and ``U W' V'``, the twisted pair), ``t`` is
recovered for each by linear least squares on the collinearity rows, and the candidates are
ranked by the pose cost (:mod:`eventgeom.solvers._common`). With ``refine=True`` (default) the
best candidate is polished by Levenberg-Marquardt on every event's point-to-line distance and
the orthogonality residuals.

Minimal data
------------
``vec R, vec E`` has 17 degrees of freedom up to scale. A line seen at one instant contributes
one orthogonality row and two independent collinearity rows (its events lie on one image line:
``h`` spans a 2-D space, whatever the number of events), i.e. 3 equations, so **6 lines** with
**2 events each** (18 >= 17 equations) are needed; 5 lines give 15 < 17 and a null space of
dimension >= 3. More slices of the same lines at the same instant add no independent equation
(noise-free). All slices of ``obs`` are treated as one instant: pass ``obs.window(k)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..constraints import collinearity_rows, orthogonality_rows
from ..errors import DegenerateError
from ..geometry import Pose, cross3
from ..lines import Lines3D
from ..observations import Observations
from ._common import (
    ORTH_WEIGHT,
    SolveInfo,
    check_problem,
    cheirality_order,
    front_fractions,
    pose_condition,
    pose_costs,
    rank_poses,
    refine_pose,
    translations_lsq,
)

__all__ = ["abs_lin", "MIN_LINES"]

MIN_LINES = 6
_W = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def _rotations_from_E(E: np.ndarray) -> np.ndarray:
    """The twisted pair ``U W V'``, ``U W' V'`` (det +1), shape (2, 3, 3)."""
    U, _, Vt = np.linalg.svd(E)
    Rs = U @ np.stack([_W, _W.T]) @ Vt
    return Rs * np.sign(np.linalg.det(Rs))[:, None, None]


def _conditioning_frame(lines: Lines3D, obs: Observations) -> tuple[np.ndarray, float]:
    """Centre ``c`` and scale ``k`` that condition the world frame (Hartley-style, for lines).

    ``c`` is the least-squares meeting point of the observed lines (minimising the summed squared
    distances to them), ``k`` the inverse RMS distance of the lines from ``c``. Both are
    equivariant, so the solution does not depend on where the world origin is or on the unit.
    """
    idx = obs.lines_used
    d = lines.d[idx] / np.linalg.norm(lines.d[idx], axis=1, keepdims=True)
    p = lines.closest_points()[idx]
    P = np.eye(3)[None] - d[:, :, None] * d[:, None, :]
    A, b = P.sum(0), np.einsum("lij,lj->i", P, p)
    lam, V = np.linalg.eigh(A)  # pseudo-inverse: parallel lines leave the common direction free
    inv = np.where(lam > 1e-12 * lam[-1], 1.0 / np.where(lam > 0, lam, 1.0), 0.0)
    c = V @ (inv * (V.T @ b))
    dist = np.linalg.norm(cross3(p - c, d), axis=1)
    rms = float(np.sqrt(np.mean(dist**2)))
    if rms <= 1e-9 * (1.0 + float(np.linalg.norm(c))):
        raise DegenerateError("abs_lin: all lines pass through one point: the pose is not determined")
    return c, 1.0 / rms


def abs_lin(lines: Lines3D, obs: Observations, refine: bool = True, return_info: bool = False,
            orth_weight: float = ORTH_WEIGHT, normalize: bool = True) -> Any:
    """Linear absolute pose (R, t) from one instant's slices and events.

    Parameters
    ----------
    lines : Lines3D
        World lines; ``obs.slice_line`` indexes into them.
    obs : Observations
        Slices and events treated as one instant (e.g. ``scene.obs.window(0)``).
    refine : bool
        Polish the best candidate by Levenberg-Marquardt (default True).
    return_info : bool
        Also return a :class:`~eventgeom.solvers.SolveInfo`; its ``condition`` is
        :func:`~eventgeom.solvers._common.pose_condition` of the best pose (the linear system's own
        condition number is ``detail["null_space_condition"]``).
    orth_weight : float
        Weight of the orthogonality rows in the ranking cost and the polish.
    normalize : bool
        Solve the linear system in a conditioned world frame (origin at the lines' least-squares
        meeting point, unit RMS distance; default), which makes the linear estimate independent of
        the world origin and unit and much more accurate under noise (reference protocol, no
        refinement: 0.083 vs 0.49 degrees median). ``False`` is the reference's method as is.

    Returns
    -------
    list of Pose
        Both rotation candidates of ``E`` with their least-squares ``t``, best first by the pose
        cost (the first one polished when ``refine``). ``(poses, info)`` with ``return_info``.

    Raises
    ------
    DegenerateError
        Fewer than 6 distinct lines with >= 2 events, or a rank-deficient system (e.g.
        parallel or concurrent lines).
    """
    check_problem(lines, obs, solver="abs_lin", min_lines=MIN_LINES)
    c, k = _conditioning_frame(lines, obs) if normalize else (np.zeros(3), 1.0)
    lines_n = lines.translated(c).scaled(k) if normalize else lines
    A_o = orthogonality_rows(lines_n, obs)
    A_c = collinearity_rows(lines_n, obs)
    M = np.zeros((A_o.shape[0] + A_c.shape[0], 18))
    M[: A_o.shape[0], :9] = A_o
    M[A_o.shape[0]:] = A_c
    # QR compresses the rows (same right singular vectors), then the SVD of the 18 x 18 factor.
    _, sv, Vt = np.linalg.svd(np.linalg.qr(M, mode="r") if M.shape[0] > 36 else M)
    sv = np.concatenate([sv, np.zeros(18 - sv.size)])
    cond = float(sv[0] / sv[-2]) if sv[-2] > 0 else float("inf")
    if not np.isfinite(cond) or cond > 1e12:
        raise DegenerateError("abs_lin: the linear system is rank deficient (null space of "
                              "dimension > 1): lines parallel, concurrent or too few")
    E = Vt[-1, 9:].reshape(3, 3, order="F")
    Rs = _rotations_from_E(E)
    ts = translations_lsq(lines_n, obs, Rs) / k - Rs @ c  # back to the given world frame
    costs = pose_costs(lines, obs, Rs, ts, orth_weight)
    if not np.any(np.isfinite(costs)):
        raise DegenerateError("abs_lin: the collinearity rows do not determine the translation "
                              "(lines concurrent with the camera centre?)")
    order = cheirality_order(costs, front_fractions(lines, obs, Rs, np.nan_to_num(ts)))
    poses = [Pose._unchecked(Rs[k], ts[k]) for k in order if np.isfinite(costs[k])]
    costs = costs[order][np.isfinite(costs[order])]
    if refine:
        poses[0] = refine_pose(lines, obs, poses[0], orth_weight)
        poses, costs = rank_poses(lines, obs, poses, orth_weight)
    if return_info:
        # the reported condition is the pose's sensitivity to the events (meaningful in every
        # degenerate configuration); the linear system's own conditioning is kept in ``detail``
        pc = pose_condition(lines, obs, poses[0])
        return poses, SolveInfo(costs, pc, 2, {"singular_values": sv, "null_space_condition": cond})
    return poses
