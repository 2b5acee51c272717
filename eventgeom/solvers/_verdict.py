"""Whether a pose can be trusted: the rule a user excludes results by.

A pose is *reliable* unless one of these holds (each adds a reason to ``SolveInfo.reasons``):

* ``cheirality``: fewer than :data:`~._common.MIN_FRONT` of its events lie in front of the camera;
* ``residual``: its events' RMS distance to their projected lines exceeds :data:`RESIDUAL_MAX` times
  the event noise estimated from the event-plane fits (the data disagree with the pose);
* ``rotation bound`` / ``translation bound``: the 3-sigma bound of its covariance
  ``sigma^2 (J'J)^-1`` (``J``: every event's distance in the left perturbation ``R <- exp([d]x) R``
  and ``t``; ``sigma^2`` the larger of the residual and plane-fit noise estimates) exceeds
  :data:`ROTATION_BOUND_DEG` degrees, or that of the camera centre exceeds :data:`TRANSLATION_BOUND_REL`
  times the distance to the lines (near-degenerate geometry: parallel, concurrent, or coplanar with the
  camera centre).

Measurements behind the bounds: ``notes/reliability.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..geometry import Pose
from ..lines import Lines3D
from ..observations import Observations

__all__ = ["Verdict", "pose_verdict", "noise_reasons", "bound_reasons", "fit_noise", "event_depth", "RESIDUAL_MAX",
           "ROTATION_BOUND_DEG", "TRANSLATION_BOUND_REL"]

Array = NDArray[np.float64]

#: Largest plausible ratio of the pose's RMS event distance to the plane fits' noise estimate.
RESIDUAL_MAX = 3.0
#: Largest 3-sigma rotation bound (degrees) of a reliable pose.
ROTATION_BOUND_DEG = 2.0
#: Largest 3-sigma translation bound of a reliable pose, relative to the distance to the lines.
TRANSLATION_BOUND_REL = 0.1
#: Noise floor (normalised coordinates): below it the data are treated as noise-free.
SIGMA_FLOOR = 1e-9


@dataclass(frozen=True)
class Verdict:
    """Reliability of one pose (see the module docstring).

    Attributes
    ----------
    reliable : bool
    reasons : tuple of str
        Empty when reliable.
    covariance : ndarray, shape (6, 6)
        Of ``(delta, t)`` (left rotation perturbation in radians, translation in world units).
    sigma : float
        Event noise used, normalised coordinates (multiply by the focal length for pixels).
    rotation_bound_deg, translation_bound : float
        3-sigma bounds of the rotation (degrees) and of the camera centre (world units; ``inf`` when the
        geometry does not determine the pose).
    front : float
        Fraction of events in front of the camera.
    residual_ratio : float
        Pose RMS distance over the plane fits' noise (``nan`` without an estimate).
    depth : float
        Median distance of the events' points from the camera (:func:`event_depth`).
    """

    reliable: bool
    reasons: tuple[str, ...]
    covariance: Array
    sigma: float
    rotation_bound_deg: float
    translation_bound: float
    front: float
    residual_ratio: float
    depth: float


def fit_noise(obs: Observations) -> tuple[float, float]:
    """Event noise from the event-plane fits: ``(sigma^2, dof)``.

    ``sigma^2 = sum_e (h_e . n_s / |n_s,xy|)^2 / sum_s (k_s - 2)`` in normalised coordinates^2 (each
    slice's line has two parameters); ``dof = 0`` (and ``nan``) when no slice has 3 or more events.
    """
    n = obs.slice_normal[obs.event_slice]
    dist = np.einsum("ei,ei->e", obs.event_bearing, n) / np.hypot(n[:, 0], n[:, 1])
    dof = float(np.sum(np.maximum(obs.events_per_slice() - 2, 0)))
    if dof <= 0:
        return float("nan"), 0.0
    return float(dist @ dist / dof), dof


def event_depth(lines: Lines3D, obs: Observations, pose: Pose) -> float:
    """Median distance from the camera centre to the events' points on their lines (world units).

    The point of line ``l = R m + [t]x R d`` seen along ``h`` is ``lambda h`` with
    ``lambda = l . (h x a) / |h x a|^2``, ``a = R d``."""
    a = (lines.d[obs.slice_line] @ pose.R.T)[obs.event_slice]
    b = (lines.m[obs.slice_line] @ pose.R.T)[obs.event_slice]
    h = obs.event_bearing
    l = b + np.cross(pose.t, a)
    hxa = np.cross(h, a)
    lam = np.einsum("ei,ei->e", l, hxa) / np.maximum(np.einsum("ei,ei->e", hxa, hxa), 1e-300)
    return float(np.median(np.abs(lam) * np.linalg.norm(h, axis=1)))


def noise_reasons(front: float, s2_pose: float, s2_fit: float, dof_fit: float) -> tuple[list[str], float, float]:
    """The cheirality and residual reasons (module docstring) and ``(reasons, ratio, sigma^2)``, ``sigma^2`` the
    noise the covariance uses (the larger of the pose's and the plane fits' estimates)."""
    from ._common import MIN_FRONT

    reasons = []
    if not front >= MIN_FRONT:
        reasons.append(f"cheirality: {100 * (1 - front):.0f} % of the events are behind the camera")
    ratio = float("nan")
    if dof_fit > 0:
        ratio = float(np.sqrt(s2_pose / max(s2_fit, SIGMA_FLOOR**2)))
        if ratio > RESIDUAL_MAX and s2_pose > SIGMA_FLOOR**2:
            reasons.append(f"residual: the events lie {ratio:.1f} times farther from the projected lines than "
                           f"the event-plane fits' noise")
    return reasons, ratio, max(s2_pose, s2_fit if dof_fit > 0 else 0.0, SIGMA_FLOOR**2)


def bound_reasons(rotation_bound_deg: float, translation_bound: float, depth: float) -> list[str]:
    """The rotation and translation bound reasons (module docstring) of 3-sigma bounds at ``depth``."""
    reasons = []
    if not rotation_bound_deg <= ROTATION_BOUND_DEG:
        reasons.append(f"rotation bound: 3 sigma = {rotation_bound_deg:.3g} deg > {ROTATION_BOUND_DEG} deg "
                       "(geometry nearly degenerate or too few events)")
    if not translation_bound <= TRANSLATION_BOUND_REL * max(depth, 1e-300):
        reasons.append(f"translation bound: 3 sigma = {translation_bound:.3g} > {TRANSLATION_BOUND_REL} x the "
                       f"distance to the lines ({depth:.3g})")
    return reasons


def pose_verdict(lines: Lines3D, obs: Observations, pose: Pose, front: float) -> Verdict:
    """The verdict of ``pose`` on one instant's observations (module docstring).

    ``front``: its cheirality fraction (from :func:`~._common.pose_scores`)."""
    from ._common import _residuals_jacobian

    r, J = _residuals_jacobian(lines, obs, pose.R, pose.t, 0.0)
    E = obs.n_events
    r, J = r[:E], J[:E]
    s2_fit, dof_fit = fit_noise(obs)
    dof = max(E - 6, 1)
    s2_pose = float(r @ r) / dof
    reasons, ratio, s2 = noise_reasons(front, s2_pose, s2_fit, dof_fit)
    JtJ = J.T @ J
    w, V = np.linalg.eigh(JtJ)
    if not np.all(np.isfinite(w)) or w[0] <= 1e-13 * max(w[-1], 1e-300):
        cov = np.full((6, 6), np.inf)
        rb = tb = float("inf")
    else:
        cov = s2 * (V / w) @ V.T
        rb = float(np.degrees(3.0 * np.sqrt(max(np.linalg.eigvalsh(cov[:3, :3])[-1], 0.0))))
        # camera centre c = -R' t: dc = -R' [t]x delta - R' dt (frame invariant, unlike t's own bound)
        Jc = -pose.R.T @ np.concatenate([np.cross(np.eye(3), pose.t), np.eye(3)], axis=1)  # [t]x, I
        tb = float(3.0 * np.sqrt(max(np.linalg.eigvalsh(Jc @ cov @ Jc.T)[-1], 0.0)))
    depth = event_depth(lines, obs, pose)
    reasons += bound_reasons(rb, tb, depth)
    return Verdict(not reasons, tuple(reasons), cov, float(np.sqrt(s2)), rb, tb, float(front), ratio, depth)
