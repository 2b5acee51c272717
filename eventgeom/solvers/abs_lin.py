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

from ..errors import DegenerateError
from ..geometry import Pose
from ..lines import Lines3D
from ..observations import Observations
from ._common import (
    ORTH_WEIGHT,
    SolveInfo,
    _kernels,  # compiled, imported on first use
    check_problem,
    cheirality_order,
    pose_condition,
    rank_poses,
    refine_pose,
)

__all__ = ["abs_lin", "MIN_LINES"]

MIN_LINES = 6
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
    status, Rs, ts, costs, front, sv = _kernels.abs_lin_solve(
        lines.d, lines.m, obs.slice_line, obs.slice_normal, obs.event_slice, obs.event_bearing,
        obs.lines_used, bool(normalize), float(orth_weight) ** 2)
    if status == _kernels.CONCURRENT:
        raise DegenerateError("abs_lin: all lines pass through one point: the pose is not determined")
    cond = float(sv[0] / sv[16]) if sv[16] > 0 else float("inf")
    if status == _kernels.RANK_DEFICIENT:
        raise DegenerateError("abs_lin: the linear system is rank deficient (null space of "
                              "dimension > 1): lines parallel, concurrent or too few")
    fin = np.isfinite(costs)
    if not fin.any():
        raise DegenerateError("abs_lin: the collinearity rows do not determine the translation "
                              "(lines concurrent with the camera centre?)")
    order = [int(i) for i in cheirality_order(costs, front) if fin[i]]
    poses = [Pose._unchecked(Rs[i], ts[i]) for i in order]
    costs = costs[order]
    if refine:
        poses[0] = refine_pose(lines, obs, poses[0], orth_weight)
        poses, costs = rank_poses(lines, obs, poses, orth_weight)
    if return_info:
        # the reported condition is the pose's sensitivity to the events (meaningful in every
        # degenerate configuration); the linear system's own conditioning is kept in ``detail``
        pc = pose_condition(lines, obs, poses[0])
        return poses, SolveInfo(costs, pc, 2, {"singular_values": sv, "null_space_condition": cond})
    return poses
