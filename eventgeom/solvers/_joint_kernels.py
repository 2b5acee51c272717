"""Compiled residuals and Jacobian of the joint pose-velocity refinement (:mod:`._joint`).

Arguments follow :mod:`._kernels`: ``D, Mo`` (L, 3) line directions and moments; ``sl`` (S,) slice ->
line; ``n`` (S, 3) event-plane normals; ``es`` (E,) event -> slice; ``h`` (E, 3) bearings; ``tau`` (E,)
event times minus ``t0``; ``stau`` (S,) slice times minus ``t0``; ``off`` (S,) each slice's time offset
(seconds, added to its events' and its own ``tau``). Unknowns ``x = (delta, t, omega, v)``: the pose at
``t0`` is ``R = exp([delta]x) R0``, ``t``; the constant-velocity model is that of
:class:`eventgeom.Velocity`.
"""

from __future__ import annotations

import numpy as np

from ._kernels import _so3_coeffs, jit, mm3, mv3

__all__ = ["joint_residuals_jacobian"]


@jit
def _rot(p0, p1, p2, ca, cb, u0, u1, u2, sign):  # pragma: no cover - compiled
    """``exp(sign [p]x) u`` from the coefficients of ``p`` (``sign = -1``: the transpose)."""
    q0, q1, q2 = p1 * u2 - p2 * u1, p2 * u0 - p0 * u2, p0 * u1 - p1 * u0
    w0, w1, w2 = p1 * q2 - p2 * q1, p2 * q0 - p0 * q2, p0 * q1 - p1 * q0
    return u0 + sign * ca * q0 + cb * w0, u1 + sign * ca * q1 + cb * w1, u2 + sign * ca * q2 + cb * w2


@jit
def _jlt(p0, p1, p2, cb, cg, u0, u1, u2):  # pragma: no cover - compiled
    """``J_l(p)' u = u - cb p x u + cg p x (p x u)``."""
    q0, q1, q2 = p1 * u2 - p2 * u1, p2 * u0 - p0 * u2, p0 * u1 - p1 * u0
    w0, w1, w2 = p1 * q2 - p2 * q1, p2 * q0 - p0 * q2, p0 * q1 - p1 * q0
    return u0 - cb * q0 + cg * w0, u1 - cb * q1 + cg * w1, u2 - cb * q2 + cg * w2


@jit
def joint_residuals_jacobian(D, Mo, sl, n, es, h, tau, stau, off, R0, x, w):  # pragma: no cover - compiled
    """Residuals, Jacobian (rows, 12) in ``x`` and each row's derivative in its time offset (rows,).

    Rows: every event's distance to its line's image at its own time (E), then, when ``w > 0``,
    ``w n_s . R(tau_s) d_s`` per slice (S). Event ``e`` of slice ``s`` at ``T = tau_e + off_s`` sees
    ``l = Q m0 + T v x (Q a0)``, ``Q = exp([omega T]x)``, ``a0 = R d``, ``m0 = R m + t x a0``;
    ``r = h . l / |l_xy|``, ``g = dr/dl``. Derivatives: ``dr/dm0 = Q' g =: G``;
    ``dr/da0 = T Q' (g x v) + G x t =: U``; ``dr/dt = a0 x G``; ``dr/ddelta = J_l(delta)' (a0 x U + b0 x G)``
    (``b0 = R m``); ``dr/domega = -T J_l(omega T)' (g x Qm0 + T (g x v) x Qa0)``; ``dr/dv = -T g x Qa0``;
    ``dr/dT = g . (omega x Qm0 + v x Qa0 + T v x (omega x Qa0))``.

    Returns
    -------
    r : ndarray, shape (E + S',)
    J : ndarray, shape (E + S', 12)
    dT : ndarray, shape (E + S',)
        ``dr/dT`` of each row (its slice's time offset).
    """
    S, E = sl.shape[0], es.shape[0]
    nrow = E + (S if w > 0 else 0)
    dl = x[0:3]
    t = x[3:6]
    om0, om1, om2 = x[6], x[7], x[8]
    v0, v1, v2 = x[9], x[10], x[11]
    ca, cb, cg = _so3_coeffs(dl)
    K = np.zeros((3, 3))
    K[0, 1], K[0, 2], K[1, 0], K[1, 2], K[2, 0], K[2, 1] = -dl[2], dl[1], dl[2], -dl[0], -dl[1], dl[0]
    R = mm3(np.eye(3) + ca * K + cb * mm3(K, K), R0)
    a = np.empty((S, 3))
    b = np.empty((S, 3))
    m0 = np.empty((S, 3))
    for s in range(S):
        a[s] = mv3(R, D[sl[s]])
        b[s] = mv3(R, Mo[sl[s]])
        m0[s, 0] = b[s, 0] + t[1] * a[s, 2] - t[2] * a[s, 1]
        m0[s, 1] = b[s, 1] + t[2] * a[s, 0] - t[0] * a[s, 2]
        m0[s, 2] = b[s, 2] + t[0] * a[s, 1] - t[1] * a[s, 0]
    r = np.empty(nrow)
    J = np.zeros((nrow, 12))
    dT = np.zeros(nrow)
    phi = np.empty(3)
    for e in range(E):
        s = es[e]
        T = tau[e] + off[s]
        p0, p1, p2 = om0 * T, om1 * T, om2 * T
        phi[0], phi[1], phi[2] = p0, p1, p2
        qa, qb, qg = _so3_coeffs(phi)
        A0, A1, A2 = _rot(p0, p1, p2, qa, qb, a[s, 0], a[s, 1], a[s, 2], 1.0)
        M0, M1, M2 = _rot(p0, p1, p2, qa, qb, m0[s, 0], m0[s, 1], m0[s, 2], 1.0)
        c0, c1, c2 = v1 * A2 - v2 * A1, v2 * A0 - v0 * A2, v0 * A1 - v1 * A0  # v x Qa0
        l0, l1, l2 = M0 + T * c0, M1 + T * c1, M2 + T * c2
        s2 = l0 * l0 + l1 * l1
        sq = np.sqrt(s2)
        hl = h[e, 0] * l0 + h[e, 1] * l1 + h[e, 2] * l2
        r[e] = hl / sq
        f = hl / (s2 * sq)
        g0, g1, g2 = h[e, 0] / sq - f * l0, h[e, 1] / sq - f * l1, h[e, 2] / sq
        # velocity block (as velocity_residuals_jacobian)
        y0, y1, y2 = g1 * v2 - g2 * v1, g2 * v0 - g0 * v2, g0 * v1 - g1 * v0  # g x v
        x0, x1, x2 = g1 * M2 - g2 * M1, g2 * M0 - g0 * M2, g0 * M1 - g1 * M0  # g x Qm0
        z0, z1, z2 = y1 * A2 - y2 * A1, y2 * A0 - y0 * A2, y0 * A1 - y1 * A0  # (g x v) x Qa0
        o0, o1, o2 = _jlt(p0, p1, p2, qb, qg, x0 + T * z0, x1 + T * z1, x2 + T * z2)
        J[e, 6], J[e, 7], J[e, 8] = -T * o0, -T * o1, -T * o2
        J[e, 9] = -T * (g1 * A2 - g2 * A1)
        J[e, 10] = -T * (g2 * A0 - g0 * A2)
        J[e, 11] = -T * (g0 * A1 - g1 * A0)
        # pose block: G = Q' g, U = T Q' (g x v) + G x t
        G0, G1, G2 = _rot(p0, p1, p2, qa, qb, g0, g1, g2, -1.0)
        u0, u1, u2 = _rot(p0, p1, p2, qa, qb, y0, y1, y2, -1.0)
        U0 = T * u0 + (G1 * t[2] - G2 * t[1])
        U1 = T * u1 + (G2 * t[0] - G0 * t[2])
        U2 = T * u2 + (G0 * t[1] - G1 * t[0])
        a0, a1, a2 = a[s, 0], a[s, 1], a[s, 2]
        b0, b1, b2 = b[s, 0], b[s, 1], b[s, 2]
        J[e, 3] = a1 * G2 - a2 * G1
        J[e, 4] = a2 * G0 - a0 * G2
        J[e, 5] = a0 * G1 - a1 * G0
        k0 = (a1 * U2 - a2 * U1) + (b1 * G2 - b2 * G1)
        k1 = (a2 * U0 - a0 * U2) + (b2 * G0 - b0 * G2)
        k2 = (a0 * U1 - a1 * U0) + (b0 * G1 - b1 * G0)
        J[e, 0], J[e, 1], J[e, 2] = _jlt(dl[0], dl[1], dl[2], cb, cg, k0, k1, k2)
        # time: dl/dT = omega x Qm0 + v x Qa0 + T v x (omega x Qa0)
        e0, e1, e2 = om1 * A2 - om2 * A1, om2 * A0 - om0 * A2, om0 * A1 - om1 * A0
        d0 = (om1 * M2 - om2 * M1) + c0 + T * (v1 * e2 - v2 * e1)
        d1 = (om2 * M0 - om0 * M2) + c1 + T * (v2 * e0 - v0 * e2)
        d2 = (om0 * M1 - om1 * M0) + c2 + T * (v0 * e1 - v1 * e0)
        dT[e] = g0 * d0 + g1 * d1 + g2 * d2
    if w > 0:
        for s in range(S):
            i = E + s
            T = stau[s] + off[s]
            p0, p1, p2 = om0 * T, om1 * T, om2 * T
            phi[0], phi[1], phi[2] = p0, p1, p2
            qa, qb, qg = _so3_coeffs(phi)
            A0, A1, A2 = _rot(p0, p1, p2, qa, qb, a[s, 0], a[s, 1], a[s, 2], 1.0)
            n0, n1, n2 = w * n[s, 0], w * n[s, 1], w * n[s, 2]
            r[i] = n0 * A0 + n1 * A1 + n2 * A2
            # d/da0 = Q' wn; d/ddelta = J_l(delta)' (a0 x Q' wn); d/domega = T J_l(omega T)' (Qa0 x wn)
            G0, G1, G2 = _rot(p0, p1, p2, qa, qb, n0, n1, n2, -1.0)
            a0, a1, a2 = a[s, 0], a[s, 1], a[s, 2]
            J[i, 0], J[i, 1], J[i, 2] = _jlt(dl[0], dl[1], dl[2], cb, cg, a1 * G2 - a2 * G1, a2 * G0 - a0 * G2,
                                             a0 * G1 - a1 * G0)
            o0, o1, o2 = _jlt(p0, p1, p2, qb, qg, A1 * n2 - A2 * n1, A2 * n0 - A0 * n2, A0 * n1 - A1 * n0)
            J[i, 6], J[i, 7], J[i, 8] = T * o0, T * o1, T * o2
            e0, e1, e2 = om1 * A2 - om2 * A1, om2 * A0 - om0 * A2, om0 * A1 - om1 * A0
            dT[i] = n0 * e0 + n1 * e1 + n2 * e2
    return r, J, dT
