"""abs_lin: linear absolute pose from orthogonality ``n . (R d) = 0`` and collinearity
``h . (R m) + h . (E d) = 0`` rows, ``E = [t]x R``.

One orthogonality row ``d (x) n`` per slice and one collinearity row ``[m (x) h, d (x) h]`` per event
give ``M [vec R; vec E] = 0``; ``E`` from the null vector (in a conditioned world frame) gives the
twisted pair of rotations, ``t`` by least squares. **6 lines** with 2 events each (a line gives 3
independent equations, 17 unknowns up to scale). For (nearly) planar maps a line homography (**4
coplanar lines**, :mod:`._planar`) adds ``R`` and its mirror. Candidates are ranked by cheirality then
the pose cost; ``refine`` polishes the best of each method by Levenberg-Marquardt. All slices of ``obs``
are one instant (``obs.window(k)``); poses map world to camera. Derivation and measurements:
``notes/abs_lin.md``, ``notes/planar.md``.
"""

from __future__ import annotations

from typing import Any, Literal, overload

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
    drop_unusable,
    pose_condition,
    pose_scores,
    rank_poses,
    refine_pose,
    translations_lsq,
)
from ._planar import MIN_LINES_PLANAR, PLANAR_SEED_TOL, fit_plane, planar_pose
from ._verdict import pose_verdict

__all__ = ["abs_lin", "MIN_LINES", "MIN_LINES_PLANAR"]

MIN_LINES = 6


def _candidates(lines: Lines3D, obs: Observations, normalize: bool, w2: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
    """Candidate poses of the 3D and (for planar maps) the planar method: ``Rs, ts, costs, front, detail``."""
    used = obs.lines_used
    ev_per_line = np.bincount(obs.slice_line[obs.event_slice], minlength=len(lines))[used]
    n_lines = int(np.count_nonzero(ev_per_line >= 2))
    plane = fit_plane(lines, used)
    detail: dict[str, Any] = {"planar": plane.is_planar, "planarity": plane.planarity,
                              "plane": (plane.normal, plane.offset), "n_lines": n_lines}
    Rs, ts, costs, front, method = [], [], [], [], []
    why = []
    seed = plane.planarity <= PLANAR_SEED_TOL
    if n_lines >= MIN_LINES:
        status, R3, t3, c3, f3, sv = _kernels.abs_lin_solve(
            lines.d, lines.m, obs.slice_line, obs.slice_normal, obs.event_slice, obs.event_bearing,
            used, bool(normalize), w2)
        detail["singular_values"] = sv
        detail["null_space_condition"] = float(sv[0] / sv[16]) if sv[16] > 0 else float("inf")
        if status == _kernels.CONCURRENT:
            raise DegenerateError("abs_lin: all lines pass through one point: the pose is not determined")
        if status == _kernels.OK:
            fin = np.isfinite(c3)
            Rs.append(R3[fin]), ts.append(t3[fin]), costs.append(c3[fin]), front.append(f3[fin])
            method.append(np.zeros(int(fin.sum()), np.int64))
            if not fin.any():
                why.append("the collinearity rows do not determine the translation (lines concurrent with "
                           "the camera centre?)")
        elif not plane.is_planar:
            why.append("the linear system is rank deficient (null space of dimension > 1): lines parallel, "
                       "concurrent or too few")
    elif not plane.is_planar:
        raise DegenerateError(f"abs_lin needs at least {MIN_LINES} distinct lines with >= 2 events each "
                              f"({MIN_LINES_PLANAR} if they are coplanar); found {n_lines}")
    if plane.is_planar and n_lines < MIN_LINES_PLANAR:
        raise DegenerateError(f"abs_lin needs at least {MIN_LINES_PLANAR} coplanar lines with >= 2 events "
                              f"each; found {n_lines}")
    if seed and n_lines >= MIN_LINES_PLANAR:
        Rp, _, cond = planar_pose(lines, obs, plane)
        detail["planar_condition"] = cond
        if cond <= 1e10:
            tp = translations_lsq(lines, obs, Rp)
            fin = np.all(np.isfinite(tp), axis=1)
            if fin.any():
                cp, fp = pose_scores(lines, obs, Rp[fin], tp[fin], np.sqrt(w2))
                Rs.append(Rp[fin]), ts.append(tp[fin]), costs.append(cp), front.append(fp)
                method.append(np.ones(int(fin.sum()), np.int64))
            elif plane.is_planar:
                why.append("the collinearity rows do not determine the translation")
        elif plane.is_planar:
            why.append(f"the planar line homography is not determined (condition {cond:.3g}): fewer than "
                       f"{MIN_LINES_PLANAR} lines in general position on the plane (three concurrent or parallel?)")
    if not Rs or sum(len(c) for c in costs) == 0:
        raise DegenerateError("abs_lin: " + ("; ".join(why) or "no candidate pose"))
    detail["method"] = np.concatenate(method)
    return (np.concatenate(Rs), np.concatenate(ts), np.concatenate(costs), np.concatenate(front), detail)


@overload
def abs_lin(
    lines: Lines3D, obs: Observations, refine: bool = ..., return_info: Literal[False] = ..., *,
    orth_weight: float = ..., normalize: bool = ...,
) -> list[Pose]: ...


@overload
def abs_lin(
    lines: Lines3D, obs: Observations, refine: bool = ..., *, return_info: Literal[True],
    orth_weight: float = ..., normalize: bool = ...,
) -> tuple[list[Pose], SolveInfo]: ...


def abs_lin(lines: Lines3D, obs: Observations, refine: bool = True, return_info: bool = False,
            orth_weight: float = ORTH_WEIGHT, normalize: bool = True) -> list[Pose] | tuple[list[Pose], SolveInfo]:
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
        condition number is ``detail["null_space_condition"]``), ``reliable`` / ``reasons`` the
        verdict (:mod:`eventgeom.solvers._verdict`); ``detail`` also holds ``planar``,
        ``planarity``, ``plane``, ``dropped_slices`` and the pose ``covariance`` (6, 6).
    orth_weight : float
        Weight of the orthogonality rows in the ranking cost and the polish.
    normalize : bool
        Solve the linear system in a conditioned world frame (origin at the lines' least-squares
        meeting point, unit RMS distance; default), which makes the linear estimate independent of
        the world origin and unit and much more accurate under noise. ``False`` is the reference's
        method as is.

    Returns
    -------
    list of Pose
        The rotation candidates (the twisted pair of ``E``; for planar maps also the planar method's
        pose and its mirror) with their least-squares ``t``, best first by cheirality then pose cost
        (the first one polished when ``refine``). ``(poses, info)`` with ``return_info``.

    Raises
    ------
    DegenerateError
        Fewer than 6 distinct lines with >= 2 events (4 if coplanar), or a system that does not
        determine the pose (e.g. parallel or concurrent lines).
    """
    check_problem(lines, obs, solver="abs_lin", min_lines=MIN_LINES_PLANAR)
    obs, dropped = drop_unusable(obs, "abs_lin")
    if dropped:
        check_problem(lines, obs, solver="abs_lin", min_lines=MIN_LINES_PLANAR)
    w2 = float(orth_weight) ** 2
    Rs, ts, costs, front, detail = _candidates(lines, obs, normalize, w2)
    order = cheirality_order(costs, front)
    poses = [Pose._unchecked(Rs[i], ts[i]) for i in order]
    costs, method = costs[order], detail["method"][order]
    if refine:
        # the best candidate of each method (3D, planar): for nearly planar maps the 3D system is
        # ill-conditioned and the planar one approximate, so either may start in the right basin
        first = [int(np.flatnonzero(method == k)[0]) for k in np.unique(method)]
        for i in first:
            poses[i] = refine_pose(lines, obs, poses[i], orth_weight)
        poses, costs = rank_poses(lines, obs, poses, orth_weight)
    if return_info:
        # the reported condition is the pose's sensitivity to the events (meaningful in every
        # degenerate configuration); the linear system's own conditioning is kept in ``detail``
        f0 = float(pose_scores(lines, obs, poses[0].R[None], poses[0].t[None], orth_weight)[1][0])
        v = pose_verdict(lines, obs, poses[0], f0)
        detail.update(dropped_slices=dropped, covariance=v.covariance, rotation_bound_deg=v.rotation_bound_deg,
                      translation_bound=v.translation_bound, sigma=v.sigma,
                      depth=v.depth)
        reasons = v.reasons
        if detail["planar"] and detail["n_lines"] < MIN_LINES:
            reasons += (f"weak geometry: {detail['n_lines']} coplanar lines; below {MIN_LINES} the planar linear "
                        "estimate is poorly conditioned and its refinement may stop in a wrong minimum (abs_pol "
                        "is global)",)
        return poses, SolveInfo(costs, pose_condition(lines, obs, poses[0]), len(Rs), detail, not reasons,
                                reasons)
    return poses
