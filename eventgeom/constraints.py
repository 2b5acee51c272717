"""The two constraints, numerically: residuals and the linear rows the linear solvers stack.

For slice ``s`` of line ``l`` (``d, m`` world Plücker) and its event bearings ``h``:

* orthogonality: ``n . (R d) = 0``; as a linear form ``(d (x) n) . vec(R)`` with column-major
  ``vec(R) = R.ravel(order="F")``;
* collinearity: ``h . (R m + [t]x R d) = 0``; with ``E = [t]x R`` the linear form
  ``(m (x) h) . vec(R) + (d (x) h) . vec(E)``;
* velocity (constant-velocity model about ``t0``, ``tau = t - t0``, pose ``(R0, t_0)`` at ``t0`` known):
  first-order orthogonality ``n . R0 d + tau omega . ((R0 d) x n) = 0`` (linear in ``omega``) and
  collinearity ``h . Q m_c0 + tau v . ((Q R0 d) x h) = 0`` with ``Q = exp([omega]x tau)`` and
  ``m_c0 = R0 m + [t_0]x R0 d`` (linear in ``v`` for a given ``omega``).

The velocity functions take ``t0`` (absolute seconds; ``None``: ``obs.t0``) and form ``tau = t - t0`` once,
in float64, before any product. ``derivations/constraints.py`` derives each symbolically; a test compares them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .geometry import Pose, cross3, so3_coeffs, so3_rotate
from .lines import Lines3D
from .observations import Observations

__all__ = [
    "orthogonality_residual", "collinearity_residual", "point_line_distance", "orthogonality_rows",
    "collinearity_rows", "omega_rows", "v_rows", "event_image_lines",
]

Array = NDArray[np.float64]


def _line_of_slice(lines: Lines3D, obs: Observations) -> tuple[Array, Array]:
    if obs.n_slices and obs.slice_line.max() >= len(lines):
        raise ValueError(f"obs.slice_line refers to line {obs.slice_line.max()} but lines has "
                         f"{len(lines)} lines")
    return lines.d[obs.slice_line], lines.m[obs.slice_line]


def orthogonality_residual(lines: Lines3D, obs: Observations, R: Any) -> Array:
    """``n_s . (R d_s)`` for every slice, shape (S,)."""
    d, _ = _line_of_slice(lines, obs)
    return np.einsum("si,si->s", obs.slice_normal, d @ np.asarray(R, float).T)


def _image_lines(lines: Lines3D, obs: Observations, R: Array, t: Array) -> Array:
    d, m = _line_of_slice(lines, obs)
    a = d @ R.T
    return m @ R.T + np.cross(t, a)


def collinearity_residual(lines: Lines3D, obs: Observations, R: Any, t: Any) -> Array:
    """Algebraic collinearity ``h_e . (R m + [t]x R d)`` for every event, shape (E,)."""
    l = _image_lines(lines, obs, np.asarray(R, float), np.asarray(t, float))
    return np.einsum("ei,ei->e", obs.event_bearing, l[obs.event_slice])


def point_line_distance(lines: Lines3D, obs: Observations, R: Any, t: Any) -> Array:
    """Signed distance of every event to its projected line, normalised coordinates, shape (E,).

    Multiply by the focal length for pixels. All events are taken at one instant (pose ``R, t``).
    """
    l = _image_lines(lines, obs, np.asarray(R, float), np.asarray(t, float))[obs.event_slice]
    return np.einsum("ei,ei->e", obs.event_bearing, l) / np.hypot(l[:, 0], l[:, 1])


def _taus(obs: Observations, t0: float | None) -> tuple[Array, Array]:
    """``(slice_time - t0, event_time - t0)`` in float64 (``t0=None``: ``obs.t0``)."""
    t = obs.t0 if t0 is None else float(t0)
    if not np.isfinite(t):
        raise ValueError(f"t0 must be finite, found {t0!r}")
    return obs.slice_time - t, obs.event_time - t


def event_image_lines(lines: Lines3D, obs: Observations, pose: Pose, omega: Any, v: Any,
                      t0: float | None = None) -> Array:
    """Image line of every event's line at the event's own time (constant-velocity model about
    ``t0``, ``pose`` at ``t0``; ``t0=None``: ``obs.t0``), shape (E, 3)."""
    st, et = _taus(obs, t0)
    Qa, Qm = _rotated_lines(lines, obs, pose, omega, st, et)
    return Qm + et[:, None] * cross3(np.asarray(v, float)[None, :], Qa)


def _rotated_lines(lines: Lines3D, obs: Observations, pose: Pose, omega: Any, st: Array,
                   et: Array) -> tuple[Array, Array]:
    """Per event: ``Q R0 d`` and ``Q m_c0`` with ``Q = exp([omega]x tau_e)``, shapes (E, 3); ``st``,
    ``et``: slice and event ``tau``.

    When every event carries its slice's time (windows as instants, as in the reference
    generator) the rotations are computed once per slice and gathered.
    """
    d, m = _line_of_slice(lines, obs)
    a0 = d @ pose.R.T
    m0 = m @ pose.R.T + cross3(pose.t[None, :], a0)
    es = obs.event_slice
    w = np.asarray(omega, float)[None, :]
    if np.array_equal(et, st[es]):
        phi = w * st[:, None]
        c = so3_coeffs(phi)
        return so3_rotate(phi, a0, c)[es], so3_rotate(phi, m0, c)[es]
    phi = w * et[:, None]
    c = so3_coeffs(phi)
    return so3_rotate(phi, a0[es], c), so3_rotate(phi, m0[es], c)


def orthogonality_rows(lines: Lines3D, obs: Observations) -> Array:
    """Rows ``(d (x) n)`` with ``row . R.ravel("F") = n . (R d)``, shape (S, 9)."""
    d, _ = _line_of_slice(lines, obs)
    n = obs.slice_normal
    return (d[:, :, None] * n[:, None, :]).reshape(-1, 9)


def collinearity_rows(lines: Lines3D, obs: Observations) -> Array:
    """Rows ``[m (x) h, d (x) h]`` with ``row . [vec R, vec E] = h . (R m + E d)``, shape (E, 18)."""
    d, m = _line_of_slice(lines, obs)
    h = obs.event_bearing
    es = obs.event_slice
    out = np.empty((h.shape[0], 18))
    out[:, :9] = (m[es][:, :, None] * h[:, None, :]).reshape(-1, 9)
    out[:, 9:] = (d[es][:, :, None] * h[:, None, :]).reshape(-1, 9)
    return out


def omega_rows(lines: Lines3D, obs: Observations, pose: Pose, t0: float | None = None) -> tuple[Array, Array]:
    """First-order orthogonality rows in ``omega``: ``A @ omega ~ b``, shapes (S, 3), (S,).

    ``A_s = tau_s (R0 d_s) x n_s`` and ``b_s = -n_s . R0 d_s`` with ``tau_s = slice_time - t0``
    (``t0=None``: ``obs.t0``; ``pose`` is the pose at ``t0``).
    """
    d, _ = _line_of_slice(lines, obs)
    a = d @ pose.R.T
    n = obs.slice_normal
    st, _ = _taus(obs, t0)
    return st[:, None] * np.cross(a, n), -np.einsum("si,si->s", n, a)


def v_rows(lines: Lines3D, obs: Observations, pose: Pose, omega: Any,
           t0: float | None = None) -> tuple[Array, Array]:
    """Collinearity rows in ``v`` for a given ``omega``: ``A @ v ~ b``, shapes (E, 3), (E,).

    ``A_e = tau_e (Q R0 d) x h_e`` and ``b_e = -h_e . Q m_c0``, ``Q = exp([omega]x tau_e)``,
    ``tau_e = event_time - t0`` (``t0=None``: ``obs.t0``; ``pose`` is the pose at ``t0``).
    """
    st, tau = _taus(obs, t0)
    Qa, Qm = _rotated_lines(lines, obs, pose, omega, st, tau)
    h = obs.event_bearing
    return tau[:, None] * cross3(Qa, h), -np.einsum("ei,ei->e", h, Qm)
