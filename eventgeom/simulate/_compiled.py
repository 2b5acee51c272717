"""Compiled loops of the raw-event simulator (numba; imported on the first simulation, not with the package).

:func:`segment_bearings`: exact per-event geometry (SLERP pose, rotation, projection) in one pass;
:func:`refractory_keep`: the per-pixel dead time, a sequential rule.
"""

from __future__ import annotations

import numpy as np

from ..solvers._kernels import jit


@jit
def refractory_keep(pix, t, period, last):  # pragma: no cover - compiled
    """Mask (N,) of the events a sensor with a per-pixel dead time ``period`` (s) emits.

    ``pix`` (N,) int64 linear pixel indices into ``last``, ``t`` (N,) sorted times (s). An event
    is kept when at least ``period`` has passed since the last *kept* event of its pixel (a sequential
    rule: the reason this is a loop). ``last`` (n_pix,): time of each pixel's last emitted event
    (``-inf``: none), updated in place (so that consecutive windows share the state).
    """
    keep = np.empty(t.shape[0], np.bool_)
    for i in range(t.shape[0]):
        j = pix[i]
        if t[i] - last[j] >= period:
            keep[i] = True
            last[j] = t[i]
        else:
            keep[i] = False
    return keep


@jit
def segment_bearings(P, D, rows, sp, k, t, edges, q_e, th_e, p_e, off, near):  # pragma: no cover - compiled
    """Bearings (N, 3) of the points ``P[rows] + sp D[rows]`` at times ``t`` inside steps ``k``.

    The pose at ``t`` is the SLERP of the step's end quaternions ``q_e[k], q_e[k + 1]`` ((x, y, z, w)
    of ``R_cw``, same hemisphere, angle ``th_e[k]`` between them) and the linear interpolation of
    the camera centres ``p_e``: ``X_c = R (X - p) - off``. Rows behind ``near`` are NaN.
    """
    n = t.shape[0]
    out = np.empty((n, 3))
    for i in range(n):
        kk = k[i]
        w = (t[i] - edges[kk]) / (edges[kk + 1] - edges[kk])
        th = th_e[kk]
        if th < 1e-9:
            a, b = 1.0 - w, w
        else:
            sn = np.sin(th)
            a, b = np.sin((1.0 - w) * th) / sn, np.sin(w * th) / sn
        qx = a * q_e[kk, 0] + b * q_e[kk + 1, 0]
        qy = a * q_e[kk, 1] + b * q_e[kk + 1, 1]
        qz = a * q_e[kk, 2] + b * q_e[kk + 1, 2]
        qw = a * q_e[kk, 3] + b * q_e[kk + 1, 3]
        r = rows[i]
        s = sp[i]
        vx = P[r, 0] + s * D[r, 0] - ((1.0 - w) * p_e[kk, 0] + w * p_e[kk + 1, 0])
        vy = P[r, 1] + s * D[r, 1] - ((1.0 - w) * p_e[kk, 1] + w * p_e[kk + 1, 1])
        vz = P[r, 2] + s * D[r, 2] - ((1.0 - w) * p_e[kk, 2] + w * p_e[kk + 1, 2])
        # v' = v + qw c + u x c, c = 2 u x v  (u = (qx, qy, qz))
        cx = 2.0 * (qy * vz - qz * vy)
        cy = 2.0 * (qz * vx - qx * vz)
        cz = 2.0 * (qx * vy - qy * vx)
        X = vx + qw * cx + (qy * cz - qz * cy) - off[0]
        Y = vy + qw * cy + (qz * cx - qx * cz) - off[1]
        Z = vz + qw * cz + (qx * cy - qy * cx) - off[2]
        if Z < near:
            out[i, 0] = np.nan
            out[i, 1] = np.nan
            out[i, 2] = np.nan
        else:
            out[i, 0] = X / Z
            out[i, 1] = Y / Z
            out[i, 2] = 1.0
    return out
