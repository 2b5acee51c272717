"""Compiled velocity kernels: residuals and Jacobian of ``vel_opt`` (every event at its own time), its LM."""

from __future__ import annotations

import numpy as np

from .linalg import jit, lm_solve, lm_start, lm_update
from .pose import _so3_coeffs

__all__ = ["velocity_residuals_jacobian", "velocity_lm"]



@jit
def _cross3(u0, u1, u2, v0, v1, v2):  # pragma: no cover - compiled
    """``u x v`` on scalars (no allocation in inner loops)."""
    return u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0


@jit
def velocity_residuals_jacobian(a0, m0, es, h, tau, x, geometric):  # pragma: no cover - compiled
    """Residuals (E,) and Jacobian (E, 6) of :func:`eventgeom.solvers.vel_opt` at ``x = (omega, v)``.

    ``a0 = R0 d_s``, ``m0 = R0 m_s + t0 x a0`` (S, 3) per slice; event ``e`` at time ``tau_e`` sees
    ``l = Q m0 + tau v x (Q a0)``, ``Q = exp([omega tau]x)``; residual ``h . l / |l_xy|``
    (``geometric``) or ``h . l``. Jacobian as documented in :mod:`eventgeom.solvers.vel_opt`.
    """
    E = es.shape[0]
    v0, v1, v2 = x[3], x[4], x[5]
    r = np.empty(E)
    J = np.empty((E, 6))
    phi = np.empty(3)
    for e in range(E):
        s, te = es[e], tau[e]
        p0, p1, p2 = x[0] * te, x[1] * te, x[2] * te
        phi[0], phi[1], phi[2] = p0, p1, p2
        ca, cb, cg = _so3_coeffs(phi)
        # Q u = u + ca (phi x u) + cb phi x (phi x u)
        u0, u1, u2 = a0[s, 0], a0[s, 1], a0[s, 2]
        q0, q1, q2 = _cross3(p0, p1, p2, u0, u1, u2)
        w0, w1, w2 = _cross3(p0, p1, p2, q0, q1, q2)
        A0, A1, A2 = u0 + ca * q0 + cb * w0, u1 + ca * q1 + cb * w1, u2 + ca * q2 + cb * w2
        u0, u1, u2 = m0[s, 0], m0[s, 1], m0[s, 2]
        q0, q1, q2 = _cross3(p0, p1, p2, u0, u1, u2)
        w0, w1, w2 = _cross3(p0, p1, p2, q0, q1, q2)
        M0, M1, M2 = u0 + ca * q0 + cb * w0, u1 + ca * q1 + cb * w1, u2 + ca * q2 + cb * w2
        c0, c1, c2 = _cross3(v0, v1, v2, A0, A1, A2)
        l0, l1, l2 = M0 + te * c0, M1 + te * c1, M2 + te * c2
        hl = h[e, 0] * l0 + h[e, 1] * l1 + h[e, 2] * l2
        if geometric:
            s2 = l0 * l0 + l1 * l1
            sq = np.sqrt(s2)
            r[e] = hl / sq
            f = hl / (s2 * sq)
            g0, g1, g2 = h[e, 0] / sq - f * l0, h[e, 1] / sq - f * l1, h[e, 2] / sq
        else:
            r[e] = hl
            g0, g1, g2 = h[e, 0], h[e, 1], h[e, 2]
        # row = g x Qm + tau (g x v) x Qa; J_omega = -tau J_l(phi)' row; J_v = -tau g x Qa
        x0, x1, x2 = _cross3(g0, g1, g2, M0, M1, M2)
        y0, y1, y2 = _cross3(g0, g1, g2, v0, v1, v2)
        z0, z1, z2 = _cross3(y0, y1, y2, A0, A1, A2)
        o0, o1, o2 = x0 + te * z0, x1 + te * z1, x2 + te * z2
        q0, q1, q2 = _cross3(p0, p1, p2, o0, o1, o2)
        w0, w1, w2 = _cross3(p0, p1, p2, q0, q1, q2)
        J[e, 0] = -te * (o0 - cb * q0 + cg * w0)
        J[e, 1] = -te * (o1 - cb * q1 + cg * w1)
        J[e, 2] = -te * (o2 - cb * q2 + cg * w2)
        ga0, ga1, ga2 = _cross3(g0, g1, g2, A0, A1, A2)
        J[e, 3] = -te * ga0
        J[e, 4] = -te * ga1
        J[e, 5] = -te * ga2
    return r, J


@jit
def velocity_lm(a0, m0, es, h, tau, x0, geometric, max_iter, tol):  # pragma: no cover - compiled
    """Levenberg-Marquardt on :func:`velocity_residuals_jacobian` from ``x0 = (omega, v)``; stops when the
    step or the relative decrease of the cost is below ``tol`` or after ``max_iter`` evaluations.
    Returns ``(x (6,), cost, cost0, evaluations, converged)``; ``x`` never has a higher cost than ``x0``."""
    x = x0.copy()
    r, J = velocity_residuals_jacobian(a0, m0, es, h, tau, x, geometric)
    cost0 = r @ r
    state = lm_start(J, r)
    nfev = 1
    done = False
    while np.isfinite(state[2][0]) and nfev < max_iter:
        dx, pred, ok = lm_solve(state, x)
        if not ok:
            break
        rn, Jn = velocity_residuals_jacobian(a0, m0, es, h, tau, x + dx, geometric)
        nfev += 1
        x, done = lm_update(state, x, dx, pred, rn, Jn, tol)
        if done:
            break
    return x, state[2][0], cost0, nfev, done
