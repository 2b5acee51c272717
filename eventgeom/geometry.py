"""Rotations, poses and velocities.

Conventions
-----------
* A :class:`Pose` maps world to camera: ``X_c = R X_w + t`` (``R = R_cw``, ``t = t_cw``).
* A :class:`Velocity` holds the angular velocity ``omega`` (rad/s) and linear velocity ``v``
  (m/s) of the constant-velocity model about a reference time ``t0`` (absolute seconds, default
  0), with ``tau = t - t0`` and ``(R0, t_0)`` the pose at ``t0``::

      R(tau) = exp([omega]x tau) R0,     t(tau) = exp([omega]x tau) t_0 + v tau.

* :class:`Pose` and :class:`Velocity` store read-only float64 copies of their arrays.
* Cayley parameters ``s`` give ``R = ((1 - s's) I + 2[s]x + 2 s s') / (1 + s's)``; the
  unnormalised ``R~(s)`` is the numerator. Cayley cannot represent 180-degree rotations.
* Functions accept leading batch dimensions (``...``) where their docstring says so.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from ._checks import as_array, frozen

__all__ = [
    "skew", "unskew", "cross3", "so3_exp", "so3_coeffs", "so3_rotate", "so3_left_jacobian_T_apply", "so3_log",
    "so3_left_jacobian", "cayley_to_R",
    "cayley_unnormalised", "R_to_cayley", "rot_zyx", "project_to_SO3", "Pose", "Velocity",
]

Array = NDArray[np.float64]


def skew(w: Any) -> Array:
    """Cross-product matrix ``[w]x`` with ``[w]x a = w x a``.

    Parameters
    ----------
    w : array-like, shape (..., 3)

    Returns
    -------
    W : ndarray, shape (..., 3, 3)
    """
    w = as_array(w, "w", (3,), batch=True, finite=False)
    W = np.zeros(w.shape[:-1] + (3, 3))
    W[..., 0, 1], W[..., 0, 2] = -w[..., 2], w[..., 1]
    W[..., 1, 0], W[..., 1, 2] = w[..., 2], -w[..., 0]
    W[..., 2, 0], W[..., 2, 1] = -w[..., 1], w[..., 0]
    return W


def unskew(W: Any) -> Array:
    """Inverse of :func:`skew` (antisymmetric part), shape (..., 3, 3) -> (..., 3)."""
    W = as_array(W, "W", (3, 3), batch=True, finite=False)
    return 0.5 * np.stack([W[..., 2, 1] - W[..., 1, 2], W[..., 0, 2] - W[..., 2, 0],
                           W[..., 1, 0] - W[..., 0, 1]], axis=-1)


def so3_exp(phi: Any) -> Array:
    """Rodrigues' formula ``exp([phi]x)``, exact to machine precision near zero.

    Parameters
    ----------
    phi : array-like, shape (..., 3)
        Rotation vectors (axis times angle, radians).

    Returns
    -------
    R : ndarray, shape (..., 3, 3)
    """
    phi = as_array(phi, "phi", (3,), batch=True, finite=False)
    th2 = np.sum(phi * phi, axis=-1)[..., None, None]
    th = np.sqrt(th2)
    small = th2 < 1e-8
    ths = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th2 / 6.0 + th2 * th2 / 120.0, np.sin(ths) / ths)
    b = np.where(small, 0.5 - th2 / 24.0 + th2 * th2 / 720.0, (1.0 - np.cos(ths)) / ths**2)
    K = skew(phi)
    return np.eye(3) + a * K + b * (K @ K)


def cross3(a: Array, b: Array) -> Array:
    """``a x b`` for float arrays of shape (..., 3) (broadcast); a fast unchecked ``np.cross``."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def so3_coeffs(phi: Array) -> tuple[Array, Array, Array]:
    """``sin(th)/th, (1 - cos th)/th^2, (th - sin th)/th^3`` of rotation vectors (..., 3) -> 3 x (...).

    Taylor series (to th^8, error < 1e-17) below ``th^2 = 1e-2``, closed forms above: exact and
    vectorised without branches per element.
    """
    shape = phi.shape[:-1]
    th2 = np.einsum("...i,...i->...", phi, phi).reshape(-1)
    x = th2
    a = 1.0 - x / 6.0 * (1.0 - x / 20.0 * (1.0 - x / 42.0 * (1.0 - x / 72.0)))
    b = 0.5 * (1.0 - x / 12.0 * (1.0 - x / 30.0 * (1.0 - x / 56.0 * (1.0 - x / 90.0))))
    g = (1.0 - x / 20.0 * (1.0 - x / 42.0 * (1.0 - x / 72.0 * (1.0 - x / 110.0)))) / 6.0
    big = th2 >= 1e-2
    if np.any(big):
        tb2 = th2[big]
        tb = np.sqrt(tb2)
        sb = np.sin(tb)
        a[big] = sb / tb
        b[big] = (1.0 - np.cos(tb)) / tb2
        g[big] = (tb - sb) / (tb2 * tb)
    return a.reshape(shape), b.reshape(shape), g.reshape(shape)


def so3_rotate(phi: Array, x: Array, coeffs: tuple[Array, Array, Array] | None = None) -> Array:
    """``exp([phi]x) x`` without forming matrices (vector Rodrigues), shapes (..., 3) broadcast.

    Unchecked fast path for inner loops: pass float arrays of matching trailing shape; pass
    ``coeffs = so3_coeffs(phi)`` to reuse them across several vectors.
    """
    a, b, _ = so3_coeffs(phi) if coeffs is None else coeffs
    px = cross3(phi, x)
    return x + a[..., None] * px + b[..., None] * cross3(phi, px)


def so3_left_jacobian_T_apply(phi: Array, u: Array, coeffs: tuple[Array, Array, Array] | None = None) -> Array:
    """``J_l(phi)' u`` without forming matrices, shapes (..., 3) broadcast (unchecked fast path).

    ``J_l = I + b [phi]x + g [phi]x^2`` so ``J_l' u = u - b phi x u + g phi x (phi x u)``.
    """
    _, b, g = so3_coeffs(phi) if coeffs is None else coeffs
    pu = cross3(phi, u)
    return u - b[..., None] * pu + g[..., None] * cross3(phi, pu)


def so3_left_jacobian(phi: Any) -> Array:
    """Left Jacobian ``J_l(phi)`` of SO(3): ``exp([phi + d]x) ~ exp([J_l(phi) d]x) exp([phi]x)``.

    Parameters
    ----------
    phi : array-like, shape (..., 3)

    Returns
    -------
    J : ndarray, shape (..., 3, 3)
    """
    phi = as_array(phi, "phi", (3,), batch=True, finite=False)
    th2 = np.sum(phi * phi, axis=-1)[..., None, None]
    th = np.sqrt(th2)
    small = th2 < 1e-6
    ths = np.where(small, 1.0, th)
    a = np.where(small, 0.5 - th2 / 24.0 + th2 * th2 / 720.0, (1.0 - np.cos(ths)) / ths**2)
    b = np.where(small, 1.0 / 6.0 - th2 / 120.0 + th2 * th2 / 5040.0,
                 (ths - np.sin(ths)) / ths**3)
    K = skew(phi)
    return np.eye(3) + a * K + b * (K @ K)


def so3_log(R: Any) -> Array:
    """Rotation vector of ``R`` (inverse of :func:`so3_exp`), robust up to and at 180 degrees.

    Parameters
    ----------
    R : array-like, shape (..., 3, 3)

    Returns
    -------
    phi : ndarray, shape (..., 3), with ``|phi| <= pi``.
    """
    R = as_array(R, "R", (3, 3), batch=True)
    flat = R.reshape(-1, 3, 3)
    out = Rotation.from_matrix(flat).as_rotvec()
    return out.reshape(R.shape[:-2] + (3,))


def project_to_SO3(M: Any) -> Array:
    """Nearest rotation (Frobenius norm) to ``M``, shape (..., 3, 3), via the SVD."""
    M = as_array(M, "M", (3, 3), batch=True)
    U, _, Vt = np.linalg.svd(M)
    D = np.ones(M.shape[:-2] + (3,))
    D[..., 2] = np.sign(np.linalg.det(U @ Vt))
    return (U * D[..., None, :]) @ Vt


def cayley_unnormalised(s: Any) -> Array:
    """``R~(s) = (1 - s's) I + 2[s]x + 2 s s'`` (equals ``(1 + s's) R(s)``), shape (..., 3, 3)."""
    s = as_array(s, "s", (3,), batch=True, finite=False)
    ss = np.sum(s * s, axis=-1)[..., None, None]
    return (1.0 - ss) * np.eye(3) + 2.0 * skew(s) + 2.0 * s[..., :, None] * s[..., None, :]


def cayley_to_R(s: Any) -> Array:
    """Rotation from Cayley parameters, shape (..., 3) -> (..., 3, 3), finite for any finite ``s``.

    Written with ``c = sqrt(1 + s's)`` and ``u = s / c`` (``|u| < 1``):
    ``R = (1 - 2 u'u) I + 2 [u]x / c + 2 u u'``, which neither overflows nor cancels for huge
    parameters (rotations near 180 degrees).
    """
    s = as_array(s, "s", (3,), batch=True, finite=False)
    r = np.max(np.abs(s), axis=-1, keepdims=True)
    r = np.where(r > 1.0, r, 1.0)
    c = r * np.sqrt(np.sum((s / r) ** 2, axis=-1, keepdims=True) + (1.0 / r) ** 2)  # sqrt(1 + s's)
    u = s / c
    uu = np.sum(u * u, axis=-1)[..., None, None]
    return (1.0 - 2.0 * uu) * np.eye(3) + 2.0 * skew(u / c) + 2.0 * u[..., :, None] * u[..., None, :]


def R_to_cayley(R: Any) -> Array:
    """Cayley parameters of ``R``: ``s = axis * tan(angle / 2)``; infinite at 180 degrees.

    Parameters
    ----------
    R : array-like, shape (..., 3, 3)

    Returns
    -------
    s : ndarray, shape (..., 3)
    """
    R = as_array(R, "R", (3, 3), batch=True)
    q = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat()  # x y z w
    with np.errstate(divide="ignore", invalid="ignore"):
        s = q[:, :3] / q[:, 3:4]
    return s.reshape(R.shape[:-2] + (3,))


def rot_zyx(rz: float, ry: float, rx: float) -> Array:
    """``Rz(rz) @ Ry(ry) @ Rx(rx)`` (radians), the reference generator's rotation."""
    cz, sz, cy, sy, cx, sx = np.cos(rz), np.sin(rz), np.cos(ry), np.sin(ry), np.cos(rx), np.sin(rx)
    Rz = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
    return Rz @ Ry @ Rx


@dataclass(frozen=True)
class Pose:
    """World-to-camera rigid transform: ``X_c = R X_w + t``.

    Attributes
    ----------
    R : ndarray, shape (3, 3)
        Rotation ``R_cw`` (checked orthonormal with det +1 to 1e-6).
    t : ndarray, shape (3,)
        Translation ``t_cw`` (the world origin in camera coordinates).
    """

    R: Array
    t: Array

    def __post_init__(self) -> None:
        R = as_array(self.R, "R", (3, 3))
        t = as_array(self.t, "t", (3,))
        if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
            raise ValueError("R must be a rotation matrix (R'R = I, det R = +1)")
        object.__setattr__(self, "R", frozen(R, self.R))
        object.__setattr__(self, "t", frozen(t, self.t))

    @classmethod
    def _unchecked(cls, R: Array, t: Array) -> Pose:
        """Internal fast path for solver outputs already known to be valid: C-contiguous float64
        arrays owned by the new pose (no checks, no copies; they are made read-only)."""
        R.setflags(write=False)
        t.setflags(write=False)
        obj = object.__new__(cls)
        object.__setattr__(obj, "R", R)
        object.__setattr__(obj, "t", t)
        return obj

    @classmethod
    def identity(cls) -> Pose:
        return cls(np.eye(3), np.zeros(3))

    @classmethod
    def from_camera_to_world(cls, R_wc: Any, p_w: Any) -> Pose:
        """From the camera's orientation ``R_wc`` and position ``p_w`` in the world
        (``X_w = R_wc X_c + p_w``, the TUM / motion-capture convention)."""
        R_wc = as_array(R_wc, "R_wc", (3, 3))
        p_w = as_array(p_w, "p_w", (3,))
        return cls(R_wc.T, -R_wc.T @ p_w)

    @property
    def center(self) -> Array:
        """Camera centre in the world frame, ``-R' t``, shape (3,)."""
        return -self.R.T @ self.t

    def matrix(self) -> Array:
        """4x4 homogeneous matrix ``[[R, t], [0, 1]]``."""
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.R, self.t
        return T

    def inverse(self) -> Pose:
        """Camera-to-world transform (as a :class:`Pose` object, ``X_w = R' X_c - R' t``)."""
        return Pose(self.R.T, -self.R.T @ self.t)

    def compose(self, other: Pose) -> Pose:
        """``self o other``: first apply ``other``, then ``self``."""
        return Pose(self.R @ other.R, self.R @ other.t + self.t)

    def __matmul__(self, other: Pose) -> Pose:
        return self.compose(other)

    def transform(self, X: Any) -> Array:
        """World points to camera points, shape (..., 3) -> (..., 3)."""
        X = as_array(X, "X", (3,), batch=True)
        return X @ self.R.T + self.t

    def at(self, t: float, velocity: Velocity, t0: float = 0.0) -> Pose:
        """Pose at time ``t`` under the constant-velocity model, ``self`` being the pose at ``t0``.

        Parameters
        ----------
        t : float
            Seconds, on the same clock as ``t0`` (``tau = t - t0`` is formed first, in float64).
        velocity : Velocity
        t0 : float
            Reference time of ``self`` and ``velocity`` (default 0: ``t`` is then ``tau``).
        """
        tau = _tau(np.asarray([t], np.float64), t0, "t")[0]
        Q = so3_exp(velocity.omega * tau)
        return Pose(Q @ self.R, Q @ self.t + velocity.v * tau)

    def at_times(self, t: Any, velocity: Velocity, t0: float = 0.0) -> tuple[Array, Array]:
        """Batched :meth:`at`: rotations (N, 3, 3) and translations (N, 3) at times ``t`` (N,),
        seconds on the clock of ``t0`` (``tau = t - t0`` formed first, in float64)."""
        tau = _tau(as_array(t, "t", (None,), finite=False), t0, "t")
        Q = so3_exp(velocity.omega[None, :] * tau[:, None])
        return Q @ self.R, Q @ self.t + velocity.v[None, :] * tau[:, None]

    def __repr__(self) -> str:
        with np.printoptions(precision=6, suppress=True):
            return f"Pose(R={self.R.tolist()}, t={self.t.tolist()})"


def _tau(t: Array, t0: Any, name: str) -> Array:
    """``t - t0`` (float64), checking that both are finite (errors name ``name`` / ``t0``)."""
    try:
        t0f = float(t0)
    except (TypeError, ValueError):
        raise ValueError(f"t0 must be a number (seconds), found {t0!r}") from None
    if not np.isfinite(t0f):
        raise ValueError(f"t0 must be finite, found {t0!r}")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{name} contains {int(np.count_nonzero(~np.isfinite(t)))} non-finite time(s)")
    return t - t0f


@dataclass(frozen=True)
class Velocity:
    """Constant angular and linear velocity of the camera about a reference time ``t0``.

    Attributes
    ----------
    omega : ndarray, shape (3,)
        Angular velocity (rad/s): ``R(tau) = exp([omega]x tau) R0``.
    v : ndarray, shape (3,)
        Linear velocity (m/s): ``t(tau) = exp([omega]x tau) t0 + v tau``.
    """

    omega: Array
    v: Array

    def __post_init__(self) -> None:
        object.__setattr__(self, "omega", frozen(as_array(self.omega, "omega", (3,)), self.omega))
        object.__setattr__(self, "v", frozen(as_array(self.v, "v", (3,)), self.v))

    @classmethod
    def zero(cls) -> Velocity:
        return cls(np.zeros(3), np.zeros(3))

    def __repr__(self) -> str:
        return f"Velocity(omega={self.omega.tolist()}, v={self.v.tolist()})"
