"""Compiled loop of the tracker's joint refinement: Huber-weighted normal equations in one pass.

(Small dense products through a multi-threaded BLAS can cost more in thread hand-offs than in
arithmetic; this loop does not call BLAS.)
"""

from __future__ import annotations

import numpy as np

from ..solvers._kernels import jit


@jit
def huber_normal_equations(J, r, k):  # pragma: no cover - compiled
    """``A = J' W J`` (p, p), ``g = J' W r`` (p,), Huber cost, ``sum w`` and ``sum w r^2``; ``w = min(1, k/|r|)``."""
    E, p = J.shape
    A = np.zeros((p, p))
    g = np.zeros(p)
    cost = 0.0
    sw = 0.0
    swr2 = 0.0
    for e in range(E):
        a = abs(r[e])
        if a <= k:
            w = 1.0
            cost += a * a
        else:
            w = k / a
            cost += 2.0 * k * a - k * k
        sw += w
        swr2 += w * r[e] * r[e]
        for i in range(p):
            wi = w * J[e, i]
            g[i] += wi * r[e]
            for j in range(i, p):
                A[i, j] += wi * J[e, j]
    for i in range(p):
        for j in range(i):
            A[i, j] = A[j, i]
    return A, g, cost, sw, swr2


@jit
def huber_cost(r, k):  # pragma: no cover - compiled
    cost = 0.0
    for e in range(r.shape[0]):
        a = abs(r[e])
        cost += a * a if a <= k else 2.0 * k * a - k * k
    return cost
