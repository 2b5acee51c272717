"""Per-pixel refractory filter (compiled; imported only when a refractory period is asked for)."""

from __future__ import annotations

import numpy as np

from ..solvers._kernels import jit


@jit
def refractory_keep(pix, t, period, n_pix):  # pragma: no cover - compiled
    """Mask (N,) of the events a sensor with a per-pixel dead time ``period`` (s) emits.

    ``pix`` (N,) int64 linear pixel indices in ``[0, n_pix)``, ``t`` (N,) sorted times (s). An event
    is kept when at least ``period`` has passed since the last *kept* event of its pixel (a sequential
    rule: the reason this is a loop).
    """
    last = np.full(n_pix, -np.inf)
    keep = np.empty(t.shape[0], np.bool_)
    for i in range(t.shape[0]):
        j = pix[i]
        if t[i] - last[j] >= period:
            keep[i] = True
            last[j] = t[i]
        else:
            keep[i] = False
    return keep
