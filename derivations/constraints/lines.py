"""The line constraints, each a function that builds and returns SymPy expressions.

Conventions: ``X_c = R X_w + t``; Plücker ``(d, m)``, ``m = p x d``; bearing ``h = (x, y, 1)``;
constant velocity about ``t0 = 0``: ``R(tau) = exp([omega]x tau) R0``, ``t(tau) = exp(...) t0 + v tau``.

line in the camera frame       ``d_c = R d``, ``m_c = R m + [t]x R d``
event-plane normal, image line ``n ~ m_c``, ``l = m_c``; bearings ``h . m_c = 0``
orthogonality / collinearity   ``n . (R d) = 0`` / ``h . (R m + [t]x R d) = 0``
linear (Kronecker) forms       ``n'R d = (d (x) n)' vec R``, ``vec`` column-major
first-order angular velocity   ``n'R0 d + tau omega . ((R0 d) x n) = O(tau^2)``
linear velocity (given omega)  ``h'Q m_c0 + tau v . ((Q R0 d) x h) = 0``
"""

from __future__ import annotations

import sympy as sp

from .algebra import (
    Expr,
    Matrix,
    cross,
    dot,
    kron,
)

__all__ = [
    "transform_point", "plucker_from_points", "line_to_camera", "bearing", "event_plane_normal",
    "image_line", "image_line_pixels", "orthogonality_constraint", "collinearity_constraint",
    "point_line_distance", "orthogonality_row", "collinearity_row", "orthogonality_first_order", "omega_row",
    "collinearity_velocity", "v_row", "collinearity_first_order",
]


def transform_point(R: Matrix, t: Matrix, X: Matrix) -> Matrix:
    """World point to camera: ``X_c = R X + t``."""
    return R * X + t


def plucker_from_points(P: Matrix, Q: Matrix) -> tuple[Matrix, Matrix]:
    """Plücker line through ``P`` and ``Q``: ``d = Q - P`` (not normalised), ``m = P x d``."""
    d = Q - P
    return d, cross(P, d)


def line_to_camera(R: Matrix, t: Matrix, d: Matrix, m: Matrix) -> tuple[Matrix, Matrix]:
    """Plücker line in the camera frame: ``d_c = R d``, ``m_c = R m + [t]x R d``."""
    d_c = R * d
    return d_c, R * m + cross(t, d_c)


def bearing(X_c: Matrix) -> Matrix:
    """Pinhole bearing ``h = X_c / z_c = (x, y, 1)``."""
    return X_c / X_c[2]


def event_plane_normal(R: Matrix, t: Matrix, p: Matrix, d: Matrix) -> Matrix:
    """Normal of the plane through the camera centre (camera origin) and the line ``(p, d)``:
    ``P_c x d_c`` with ``P_c = R p + t`` a camera-frame point and ``d_c = R d`` the direction."""
    return cross(transform_point(R, t, p), R * d)


def image_line(R: Matrix, t: Matrix, d: Matrix, m: Matrix) -> Matrix:
    """Image line in normalised coordinates: ``l = m_c`` (``l . (x, y, 1) = 0`` on the line)."""
    return line_to_camera(R, t, d, m)[1]


def image_line_pixels(K: Matrix, l: Matrix) -> Matrix:
    """Image line in pixels, ``K^-T l`` (``u ~ K h`` so ``u . K^-T l = h . l``)."""
    return K.inv().T * l


def orthogonality_constraint(n: Matrix, R: Matrix, d: Matrix) -> Expr:
    """``n . (R d)``: the event-plane normal is orthogonal to the camera-frame direction."""
    return dot(n, R * d)


def collinearity_constraint(h: Matrix, R: Matrix, t: Matrix, d: Matrix, m: Matrix) -> Expr:
    """``h . (R m + [t]x R d)``: the bearing lies on the image line ``m_c``."""
    return dot(h, R * m + cross(t, R * d))


def point_line_distance(h: Matrix, l: Matrix) -> Expr:
    """Signed distance of ``h = (x, y, 1)`` to the image line ``l``, ``h.l / sqrt(l1^2 + l2^2)``."""
    return dot(h, l) / sp.sqrt(l[0] ** 2 + l[1] ** 2)


def orthogonality_row(n: Matrix, d: Matrix) -> Matrix:
    """Row ``(d (x) n)'`` with ``row . vec(R) = n'R d``, shape (1, 9)."""
    return kron(d, n).T


def collinearity_row(h: Matrix, m: Matrix, d: Matrix) -> Matrix:
    """Row ``[(m (x) h)', (d (x) h)']`` with ``row . [vec R; vec E] = h'R m + h'E d``, (1, 18)."""
    return kron(m, h).T.row_join(kron(d, h).T)


def orthogonality_first_order(n: Matrix, d: Matrix, R0: Matrix, omega: Matrix, tau: Expr) -> Expr:
    """``n'R0 d + tau omega . ((R0 d) x n)``: ``n'R(tau) d`` to first order in ``tau``."""
    return dot(n, R0 * d) + tau * dot(omega, cross(R0 * d, n))


def omega_row(n: Matrix, d: Matrix, R0: Matrix, tau: Expr) -> tuple[Matrix, Expr]:
    """Row of the first-order angular-velocity system ``A omega ~ b``.

    Returns
    -------
    A : sympy.Matrix, shape (1, 3)
        ``tau ((R0 d) x n)'``.
    b : sympy expression
        ``-n'R0 d``.
    """
    return tau * cross(R0 * d, n).T, -dot(n, R0 * d)


def collinearity_velocity(h: Matrix, m: Matrix, d: Matrix, R0: Matrix, t0: Matrix, Q: Matrix,
                          v: Matrix, tau: Expr) -> Expr:
    """``h'Q m_c0 + tau v . ((Q R0 d) x h)`` with ``m_c0 = R0 m + [t0]x R0 d``: the collinearity
    at time ``tau`` for ``R = Q R0``, ``t = Q t0 + v tau`` (exact when ``Q`` is a rotation)."""
    m_c0 = line_to_camera(R0, t0, d, m)[1]
    return dot(h, Q * m_c0) + tau * dot(v, cross(Q * R0 * d, h))


def v_row(h: Matrix, m: Matrix, d: Matrix, R0: Matrix, t0: Matrix, Q: Matrix, tau: Expr
          ) -> tuple[Matrix, Expr]:
    """Row of the linear-velocity system ``A v = b`` for a known ``Q = exp([omega]x tau)``.

    Returns
    -------
    A : sympy.Matrix, shape (1, 3)
        ``tau ((Q R0 d) x h)'``.
    b : sympy expression
        ``-h'Q m_c0``.
    """
    m_c0 = line_to_camera(R0, t0, d, m)[1]
    return tau * cross(Q * R0 * d, h).T, -dot(h, Q * m_c0)


def collinearity_first_order(h: Matrix, m: Matrix, d: Matrix, R0: Matrix, t0: Matrix,
                             omega: Matrix, v: Matrix, tau: Expr) -> Expr:
    """``h'm_c0 + tau (h'[omega]x m_c0 + v . ((R0 d) x h))``: the collinearity to first order."""
    m_c0 = line_to_camera(R0, t0, d, m)[1]
    return dot(h, m_c0) + tau * (dot(h, cross(omega, m_c0)) + dot(v, cross(R0 * d, h)))
