"""Symbolic checks of every identity of :mod:`.lines`, and their lambdified numeric forms.

Each ``check_*`` returns a :class:`CheckResult` whose ``residual`` is the identity's left-hand
minus right-hand side, reduced by :func:`~.algebra.reduce_zero` (numerators fully expanded);
``passed`` means every entry is identically zero. :data:`CHECKS` maps each name to its function
and parametrisations, :func:`run_checks` runs them, :func:`lambdified` gives the numpy versions
compared with :mod:`eventgeom.constraints` in the tests.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import sympy as sp
from numpy.typing import NDArray

from .algebra import (
    ROTATIONS,
    Expr,
    Matrix,
    cross,
    dot,
    lambdify_batched,
    mat3,
    reduce_zero,
    skew,
    so3_exp_rodrigues,
    so3_exp_series,
    vec,
    vec3,
)
from .algebra import symbolic_rotation as _rot
from .lines import (
    bearing,
    collinearity_constraint,
    collinearity_first_order,
    collinearity_row,
    collinearity_velocity,
    event_plane_normal,
    image_line_pixels,
    line_to_camera,
    omega_row,
    orthogonality_constraint,
    orthogonality_first_order,
    orthogonality_row,
    plucker_from_points,
    point_line_distance,
    transform_point,
    v_row,
)

__all__ = [
    "CheckResult", "CHECKS", "run_checks", "lambdified", "check_rotation", "check_line_to_camera",
    "check_event_plane", "check_image_line", "check_image_line_pixels", "check_bearings_on_image_line",
    "check_orthogonality", "check_collinearity", "check_point_line_distance", "check_orthogonality_kron",
    "check_collinearity_kron", "check_rodrigues_ode", "check_exp_series", "check_orthogonality_first_order",
    "check_omega_row", "check_collinearity_velocity", "check_v_row", "check_collinearity_first_order",
]


@dataclass(frozen=True)
class CheckResult:
    """Outcome of one symbolic check.

    Attributes
    ----------
    name : str
        Check function name without ``check_``.
    statement : str
        The identity, LaTeX.
    rotation : str
        Parametrisation used (``"cayley"``, ``"quaternion"``, ``"matrix"`` or ``"-"``).
    residual : sympy.Matrix
        Reduced left-minus-right side (see :func:`reduce_zero`).
    """

    name: str
    statement: str
    rotation: str
    residual: Matrix

    @property
    def passed(self) -> bool:
        return all(e == 0 for e in self.residual)

    def __repr__(self) -> str:
        return f"CheckResult({self.name}, {self.rotation}, {'passed' if self.passed else 'FAILED'})"


def _result(name: str, statement: str, rotation: str, *residuals: Matrix | Expr) -> CheckResult:
    parts = [reduce_zero(r) for r in residuals]
    flat = sp.Matrix([e for p in parts for e in p])
    return CheckResult(name, statement, rotation, flat)


def _kind(rotation: str, allowed: tuple[str, ...] = ROTATIONS + ("matrix",)) -> str:
    if rotation not in allowed:
        raise ValueError(f"rotation must be one of {allowed}, found {rotation!r}")
    return rotation


def check_rotation(rotation: str = "cayley") -> CheckResult:
    """``R'R = I`` and ``det R = 1`` for the parametrisation."""
    R = _rot(_kind(rotation))
    return _result("rotation", r"R^\top R = I,\ \det R = 1", rotation, R.T * R - sp.eye(3), R.det() - 1)


def check_line_to_camera(rotation: str = "cayley") -> CheckResult:
    """The Plücker line of the transformed points ``R P + t``, ``R Q + t`` is
    ``(R d, R m + [t]x R d)`` of the world line through ``P, Q``."""
    R, t, P, Q = _rot(_kind(rotation)), vec3("t"), vec3("p"), vec3("q")
    d, m = plucker_from_points(P, Q)
    d_pts, m_pts = plucker_from_points(transform_point(R, t, P), transform_point(R, t, Q))
    d_c, m_c = line_to_camera(R, t, d, m)
    return _result("line_to_camera", r"\mathrm{pl}(RP+t, RQ+t) = (R d,\ R m + [t]_\times R d)",
                   rotation, d_pts - d_c, m_pts - m_c)


def check_event_plane(rotation: str = "cayley") -> CheckResult:
    """The event-plane normal ``P_c x d_c`` equals ``m_c``; the plane contains the camera centre
    (trivially: it passes through 0) and every point ``R (p + lam d) + t`` of the line."""
    R, t, p, d, lam = _rot(_kind(rotation)), vec3("t"), vec3("p"), vec3("d"), sp.Symbol("lambda", real=True)
    n = event_plane_normal(R, t, p, d)
    _, m_c = line_to_camera(R, t, d, cross(p, d))
    X_c = transform_point(R, t, p + lam * d)
    return _result("event_plane", r"P_c \times d_c = m_c,\ m_c \cdot X_c(\lambda) = 0", rotation,
                   n - m_c, dot(m_c, X_c))


def check_image_line(rotation: str = "cayley") -> CheckResult:
    """The image line through the bearings of two points of the line, ``h1 x h2``, is ``m_c`` up to
    scale: ``z1 z2 (h1 x h2) = (mu - lam) m_c``."""
    R, t, p, d = _rot(_kind(rotation)), vec3("t"), vec3("p"), vec3("d")
    lam, mu = sp.symbols("lambda mu", real=True)
    X1, X2 = transform_point(R, t, p + lam * d), transform_point(R, t, p + mu * d)
    _, m_c = line_to_camera(R, t, d, cross(p, d))
    return _result("image_line", r"z_1 z_2\, (h_1 \times h_2) = (\mu - \lambda)\, m_c", rotation,
                   X1[2] * X2[2] * cross(bearing(X1), bearing(X2)) - (mu - lam) * m_c)


def check_image_line_pixels(rotation: str = "-") -> CheckResult:
    """Pixels ``u = K h`` of an upper-triangular ``K`` satisfy ``u . (K^-T l) = h . l``."""
    fx, fy, cx, cy, sk = sp.symbols("f_x f_y c_x c_y s", real=True)
    K = sp.Matrix([[fx, sk, cx], [0, fy, cy], [0, 0, 1]])
    x, y = sp.symbols("x y", real=True)
    h, l = sp.Matrix([x, y, 1]), vec3("l")
    return _result("image_line_pixels", r"(K h) \cdot (K^{-\top} l) = h \cdot l", "-",
                   dot(K * h, image_line_pixels(K, l)) - dot(h, l))


def check_bearings_on_image_line(rotation: str = "cayley") -> CheckResult:
    """Every bearing ``h`` of a point ``R (p + lam d) + t`` satisfies ``h . m_c = 0``
    (after clearing the depth ``z``)."""
    R, t, p, d, lam = _rot(_kind(rotation)), vec3("t"), vec3("p"), vec3("d"), sp.Symbol("lambda", real=True)
    X_c = transform_point(R, t, p + lam * d)
    _, m_c = line_to_camera(R, t, d, cross(p, d))
    return _result("bearings_on_image_line", r"h \cdot m_c = 0", rotation, dot(bearing(X_c), m_c))


def check_orthogonality(rotation: str = "cayley") -> CheckResult:
    """``n = m_c`` (any scale) is orthogonal to ``R d``: ``m_c . (R d) = m . d = 0``."""
    R, t, p, d = _rot(_kind(rotation)), vec3("t"), vec3("p"), vec3("d")
    _, m_c = line_to_camera(R, t, d, cross(p, d))
    return _result("orthogonality", r"n \cdot (R d) = 0 \quad (n \propto m_c)", rotation,
                   orthogonality_constraint(m_c, R, d))


def check_collinearity(rotation: str = "cayley") -> CheckResult:
    """The bearing of every point of the line satisfies ``h . (R m + [t]x R d) = 0``."""
    R, t, p, d, lam = _rot(_kind(rotation)), vec3("t"), vec3("p"), vec3("d"), sp.Symbol("lambda", real=True)
    h = bearing(transform_point(R, t, p + lam * d))
    return _result("collinearity", r"h \cdot (R m + [t]_\times R d) = 0", rotation,
                   collinearity_constraint(h, R, t, d, cross(p, d)))


def check_point_line_distance(rotation: str = "-") -> CheckResult:
    """The signed distance formula: for the foot ``f = h - dist * (l1, l2, 0)/|(l1, l2)|``,
    ``f . l = 0``, and ``h - f`` has length ``|dist|``."""
    x, y = sp.symbols("x y", real=True)
    l1, l2 = sp.symbols("l_1 l_2", positive=True)
    l3 = sp.Symbol("l_3", real=True)
    h, l = sp.Matrix([x, y, 1]), sp.Matrix([l1, l2, l3])
    dist = point_line_distance(h, l)
    u = sp.Matrix([l1, l2, 0]) / sp.sqrt(l1**2 + l2**2)
    f = h - dist * u
    return _result("point_line_distance", r"f = h - \delta\, \hat l_{12}: f \cdot l = 0,\ |h - f| = |\delta|",
                   "-", dot(f, l), dot(h - f, h - f) - dist**2)


def check_orthogonality_kron(rotation: str = "matrix") -> CheckResult:
    """``n'R d = (d (x) n)' vec(R)`` for every matrix ``R`` (column-major vec)."""
    R = _rot(_kind(rotation), "r")
    n, d = vec3("n"), vec3("d")
    return _result("orthogonality_kron", r"n^\top R d = (d \otimes n)^\top \mathrm{vec}(R)", rotation,
                   orthogonality_constraint(n, R, d) - (orthogonality_row(n, d) * vec(R))[0, 0])


def check_collinearity_kron(rotation: str = "matrix") -> CheckResult:
    """``h'R m + h'E d = (m (x) h)' vec R + (d (x) h)' vec E`` for any ``R, E``; and with
    ``E = [t]x R`` it is the collinearity ``h . (R m + [t]x R d)``."""
    kind = _kind(rotation)
    R = _rot(kind, "r")
    E = mat3("E")
    h, m, d, t = vec3("h"), vec3("m"), vec3("d"), vec3("t")
    row = collinearity_row(h, m, d)
    lin = (row * vec(R).col_join(vec(E)))[0, 0]
    lin_t = (row * vec(R).col_join(vec(skew(t) * R)))[0, 0]
    return _result("collinearity_kron",
                   r"h^\top R m + h^\top E d = (m \otimes h)^\top \mathrm{vec} R + (d \otimes h)^\top \mathrm{vec} E",
                   rotation, dot(h, R * m) + dot(h, E * d) - lin,
                   collinearity_constraint(h, R, t, d, m) - lin_t)


def _omega_theta() -> tuple[Matrix, Expr]:
    omega = vec3("omega")
    return omega, sp.sqrt(dot(omega, omega))


def check_rodrigues_ode(rotation: str = "-") -> CheckResult:
    """Rodrigues' ``Q(tau)`` is ``exp([omega]x tau)``: ``Q(0) = I`` and ``dQ/dtau = [omega]x Q``."""
    omega, _ = _omega_theta()
    tau = sp.Symbol("tau", real=True)
    Q = so3_exp_rodrigues(omega, tau)
    return _result("rodrigues_ode", r"Q(0) = I,\ \dot Q = [\omega]_\times Q", "-",
                   Q.subs(tau, 0) - sp.eye(3), Q.diff(tau) - skew(omega) * Q)


def check_exp_series(rotation: str = "-", order: int = 4) -> CheckResult:
    """Series in ``tau`` of Rodrigues' formula equals ``sum_{k<order} (tau [omega]x)^k / k!``;
    in particular ``exp([omega]x tau) = I + tau [omega]x + O(tau^2)``."""
    omega, _ = _omega_theta()
    tau = sp.Symbol("tau", real=True)
    th = sp.Symbol("theta", positive=True)
    a = sp.series(sp.sin(th * tau) / th, tau, 0, order).removeO()
    b = sp.series((1 - sp.cos(th * tau)) / th**2, tau, 0, order).removeO()
    ww = dot(omega, omega)
    a, b = (sp.expand(e).subs(th**2, ww) for e in (a, b))  # even powers of theta only
    K = skew(omega)
    Q_series = sp.eye(3) + a * K + b * K * K
    return _result("exp_series", rf"e^{{[\omega]_\times \tau}} = \sum_{{k<{order}}} "
                   rf"\frac{{(\tau [\omega]_\times)^k}}{{k!}} + O(\tau^{order})", "-",
                   Q_series - so3_exp_series(omega, tau, order))


def _taylor(f: Expr, tau: sp.Symbol, k: int) -> Expr:
    """``k``-th Taylor coefficient of ``f`` at ``tau = 0``."""
    return f.diff(tau, k).subs(tau, 0) / sp.factorial(k)


def check_orthogonality_first_order(rotation: str = "cayley") -> CheckResult:
    """``n'exp([omega]x tau) R0 d = n'R0 d + tau omega . ((R0 d) x n) + O(tau^2)``: the Taylor
    coefficients of order 0 and 1 of the exact (Rodrigues) expression match; the order-2 one is
    ``n'[omega]x^2 R0 d / 2`` (the first-order error)."""
    R0 = _rot(_kind(rotation), "s")
    omega, _ = _omega_theta()
    n, d, tau = vec3("n"), vec3("d"), sp.Symbol("tau", real=True)
    exact = dot(n, so3_exp_rodrigues(omega, tau) * R0 * d)
    approx = orthogonality_first_order(n, d, R0, omega, tau)
    K = skew(omega)
    return _result("orthogonality_first_order",
                   r"n^\top e^{[\omega]_\times\tau} R_0 d = n^\top R_0 d + \tau\, \omega\cdot(R_0 d \times n)"
                   r" + \tfrac{\tau^2}{2} n^\top [\omega]_\times^2 R_0 d + O(\tau^3)", rotation,
                   _taylor(exact, tau, 0) - _taylor(approx, tau, 0),
                   _taylor(exact, tau, 1) - _taylor(approx, tau, 1),
                   _taylor(exact, tau, 2) - dot(n, K * K * R0 * d) / 2)


def check_omega_row(rotation: str = "cayley") -> CheckResult:
    """``A omega - b`` of :func:`omega_row` is the first-order orthogonality."""
    R0 = _rot(_kind(rotation), "s")
    omega, n, d, tau = vec3("omega"), vec3("n"), vec3("d"), sp.Symbol("tau", real=True)
    A, b = omega_row(n, d, R0, tau)
    return _result("omega_row", r"A\omega - b = n^\top R_0 d + \tau\, \omega\cdot(R_0 d\times n)", rotation,
                   (A * omega)[0, 0] - b - orthogonality_first_order(n, d, R0, omega, tau))


def check_collinearity_velocity(rotation: str = "cayley") -> CheckResult:
    """For any rotation ``Q``: ``h . (R m + [t]x R d)`` with ``R = Q R0``, ``t = Q t0 + v tau``
    equals ``h'Q m_c0 + tau v . ((Q R0 d) x h)`` (exact, linear in ``v``). Only ``Q`` needs to be
    a rotation (``Q t0 x Q a = Q (t0 x a)``), so ``R0`` is a generic matrix here (stronger, faster)."""
    kind = _kind(rotation)
    R0, Q = _rot("matrix", "r"), _rot(kind, "u")
    h, m, d, t0, v = vec3("h"), vec3("m"), vec3("d"), vec3("t"), vec3("v")
    tau = sp.Symbol("tau", real=True)
    lhs = collinearity_constraint(h, Q * R0, Q * t0 + v * tau, d, m)
    return _result("collinearity_velocity",
                   r"h\cdot(R(\tau) m + [t(\tau)]_\times R(\tau) d)"
                   r" = h^\top Q m_{c0} + \tau\, v\cdot(Q R_0 d \times h)",
                   rotation, lhs - collinearity_velocity(h, m, d, R0, t0, Q, v, tau))


def check_v_row(rotation: str = "cayley") -> CheckResult:
    """``A v - b`` of :func:`v_row` is :func:`collinearity_velocity`."""
    kind = _kind(rotation)
    R0, Q = _rot(kind, "s"), _rot(kind, "u")
    h, m, d, t0, v = vec3("h"), vec3("m"), vec3("d"), vec3("t"), vec3("v")
    tau = sp.Symbol("tau", real=True)
    A, b = v_row(h, m, d, R0, t0, Q, tau)
    return _result("v_row", r"A v - b = h^\top Q m_{c0} + \tau\, v\cdot(Q R_0 d\times h)", rotation,
                   (A * v)[0, 0] - b - collinearity_velocity(h, m, d, R0, t0, Q, v, tau))


def check_collinearity_first_order(rotation: str = "cayley") -> CheckResult:
    """Order 0 and 1 Taylor coefficients of the exact collinearity at ``tau`` (Rodrigues ``Q``)
    match :func:`collinearity_first_order`."""
    R0 = _rot(_kind(rotation), "s")
    omega, _ = _omega_theta()
    h, m, d, t0, v = vec3("h"), vec3("m"), vec3("d"), vec3("t"), vec3("v")
    tau = sp.Symbol("tau", real=True)
    exact = collinearity_velocity(h, m, d, R0, t0, so3_exp_rodrigues(omega, tau), v, tau)
    approx = collinearity_first_order(h, m, d, R0, t0, omega, v, tau)
    return _result("collinearity_first_order",
                   r"h^\top Q m_{c0} + \tau v\cdot(QR_0d\times h) = h^\top m_{c0} + \tau\,(h^\top[\omega]_\times m_{c0}"
                   r" + v\cdot(R_0 d\times h)) + O(\tau^2)", rotation,
                   _taylor(exact, tau, 0) - _taylor(approx, tau, 0),
                   _taylor(exact, tau, 1) - _taylor(approx, tau, 1))


#: Every check and the parametrisations it is run with by :func:`run_checks`.
CHECKS: dict[str, tuple[Callable[..., CheckResult], tuple[str, ...]]] = {
    "rotation": (check_rotation, ROTATIONS),
    "line_to_camera": (check_line_to_camera, ROTATIONS),
    "event_plane": (check_event_plane, ROTATIONS),
    "image_line": (check_image_line, ROTATIONS),
    "image_line_pixels": (check_image_line_pixels, ("-",)),
    "bearings_on_image_line": (check_bearings_on_image_line, ROTATIONS),
    "orthogonality": (check_orthogonality, ROTATIONS),
    "collinearity": (check_collinearity, ROTATIONS),
    "point_line_distance": (check_point_line_distance, ("-",)),
    "orthogonality_kron": (check_orthogonality_kron, ("matrix",)),
    "collinearity_kron": (check_collinearity_kron, ("matrix",)),
    "rodrigues_ode": (check_rodrigues_ode, ("-",)),
    "exp_series": (check_exp_series, ("-",)),
    "orthogonality_first_order": (check_orthogonality_first_order, ROTATIONS),
    "omega_row": (check_omega_row, ROTATIONS),
    "collinearity_velocity": (check_collinearity_velocity, ROTATIONS),
    "v_row": (check_v_row, ROTATIONS),
    "collinearity_first_order": (check_collinearity_first_order, ROTATIONS),
}


def run_checks(names: Sequence[str] | None = None) -> list[CheckResult]:
    """Run the checks ``names`` (default all of :data:`CHECKS`) with each of their parametrisations."""
    names = list(CHECKS) if names is None else list(names)
    unknown = [n for n in names if n not in CHECKS]
    if unknown:
        raise ValueError(f"unknown check(s) {unknown}; known: {list(CHECKS)}")
    return [CHECKS[n][0](kind) for n in names for kind in CHECKS[n][1]]


# ----------------------------------------------------------------------- numeric (lambdified) forms
@functools.cache
def lambdified() -> dict[str, Callable[..., NDArray[np.float64]]]:
    """Vectorised numpy versions of the symbolic rows and residuals (for comparison with
    :mod:`eventgeom.constraints`). Each maps per-row arrays to ``(N, K)``; ``R``, ``t`` etc. may
    be shared (one ``(3, 3)`` / ``(3,)`` array) or per row (``(N, 3, 3)`` / ``(N, 3)``).

    ========================== ================================ ==================================
    key                        arguments                        output columns
    ========================== ================================ ==================================
    ``orthogonality_rows``     ``n, d``                         9: ``(d (x) n)'``
    ``collinearity_rows``      ``h, m, d``                      18: ``[(m (x) h)', (d (x) h)']``
    ``orthogonality_residual`` ``n, d, R``                      1: ``n . R d``
    ``collinearity_residual``  ``h, d, m, R, t``                1: ``h . m_c``
    ``point_line_distance``    ``h, d, m, R, t``                1: ``h . m_c / |m_c[:2]|``
    ``omega_rows``             ``n, d, R0, tau``                4: ``[A, b]`` of :func:`omega_row`
    ``v_rows``                 ``h, m, d, R0, t0, omega, tau``  4: ``[A, b]`` of :func:`v_row`,
                                                                ``Q`` by Rodrigues (``omega != 0``)
    ``event_image_lines``      ``d, m, R0, t0, omega, v, tau``  3: ``Q m_c0 + tau v x (Q R0 d)``
    ========================== ================================ ==================================
    """
    n, d, m, h, t, t0 = (vec3(x) for x in ("n", "d", "m", "h", "t", "t0"))
    omega, v = vec3("omega"), vec3("v")
    R, R0 = mat3("R"), mat3("R0")
    tau = sp.Symbol("tau", real=True)
    Q = so3_exp_rodrigues(omega, tau)
    l_c = line_to_camera(R, t, d, m)[1]
    A_w, b_w = omega_row(n, d, R0, tau)
    A_v, b_v = v_row(h, m, d, R0, t0, Q, tau)
    m_c0 = line_to_camera(R0, t0, d, m)[1]
    return {
        "orthogonality_rows": lambdify_batched([n, d], orthogonality_row(n, d)),
        "collinearity_rows": lambdify_batched([h, m, d], collinearity_row(h, m, d)),
        "orthogonality_residual": lambdify_batched([n, d, R], [orthogonality_constraint(n, R, d)]),
        "collinearity_residual": lambdify_batched([h, d, m, R, t], [collinearity_constraint(h, R, t, d, m)]),
        "point_line_distance": lambdify_batched([h, d, m, R, t], [point_line_distance(h, l_c)]),
        "omega_rows": lambdify_batched([n, d, R0, tau], list(A_w) + [b_w]),
        "v_rows": lambdify_batched([h, m, d, R0, t0, omega, tau], list(A_v) + [b_v]),
        "event_image_lines": lambdify_batched([d, m, R0, t0, omega, v, tau],
                                              Q * m_c0 + tau * cross(v, Q * R0 * d)),
    }
