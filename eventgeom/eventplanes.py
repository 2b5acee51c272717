"""Event-plane normals from event bearings.

The events of one line in one short window lie (up to noise) on the image line ``m_c``; the
plane through the camera centre and that image line has unit normal ``n ~ m_c`` (camera frame).
:func:`fit_normals` (bearings (E, 3), event -> slice (E,), number of slices) returns (S, 3) and
dispatches to one of two fits:

``"svd"`` (default, :func:`fit_normals_svd`)
    Total least squares: the eigenvector of ``sum h h'`` with the smallest eigenvalue, for all
    slices at once (batched ``eigh``). Exact for noise-free data, defined for every orientation.
``"reference"`` (:func:`fit_normals_reference`)
    The reference implementation's fit, ported faithfully: an ordinary least-squares line
    ``y = a x + b`` through the events and the normal ``(a, -1, b)``; NaN for an exactly horizontal
    fitted line, ``(1, 0, -c)`` for a vertical one ``x = c``; biased for steep lines under noise.
    Why these edge cases and how they match the reference: ``notes/eventplanes.md``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._checks import as_array, as_index
from .errors import DegenerateError

__all__ = ["fit_normals", "fit_normals_svd", "fit_normals_reference"]

Array = NDArray[np.float64]


def _check(bearings: Any, event_slice: Any, n_slices: int) -> tuple[Array, NDArray[np.int64]]:
    h = as_array(bearings, "bearings", (None, 3))
    es = as_index(event_slice, "event_slice", n_slices)
    if es.shape[0] != h.shape[0]:
        raise ValueError(f"event_slice must have {h.shape[0]} entries, found {es.shape[0]}")
    counts = np.bincount(es, minlength=n_slices)
    few = np.flatnonzero(counts < 2)
    if few.size:
        raise DegenerateError(f"an event plane needs >= 2 events; slice(s) {few[:10].tolist()} "
                              f"have {counts[few[:10]].tolist()}")
    return h, es


def fit_normals_svd(bearings: Any, event_slice: Any, n_slices: int) -> Array:
    """Total-least-squares event-plane normals, one per slice.

    Parameters
    ----------
    bearings : array-like, shape (E, 3)
    event_slice : array-like of int, shape (E,)
    n_slices : int

    Returns
    -------
    n : ndarray, shape (n_slices, 3), unit normals.
    """
    h, es = _check(bearings, event_slice, n_slices)
    scale = np.linalg.norm(h, axis=1, keepdims=True)
    hn = h / scale  # unit bearings: every event weighs the same, better conditioned
    M = np.zeros((n_slices, 9))
    np.add.at(M, es, (hn[:, :, None] * hn[:, None, :]).reshape(-1, 9))
    _, V = np.linalg.eigh(M.reshape(n_slices, 3, 3))
    n, u, w = V[:, :, 0], V[:, :, 1], V[:, :, 2]
    # Forming sum h h' squares the conditioning (two events close together lose ~8 digits).
    # Polish: minimise |H (n + a u + b w)|^2 over (a, b), with the residuals H n, H u, H w formed
    # directly from the bearings (accurate), twice: the SVD's accuracy at the eigh's cost.
    def acc(x: Array) -> Array:
        return np.bincount(es, weights=x, minlength=n_slices)

    for _ in range(2):
        rn = np.einsum("ei,ei->e", hn, n[es])
        ru = np.einsum("ei,ei->e", hn, u[es])
        rw = np.einsum("ei,ei->e", hn, w[es])
        guu, guw, gww, gu, gw = acc(ru * ru), acc(ru * rw), acc(rw * rw), acc(rn * ru), acc(rn * rw)
        det = guu * gww - guw * guw
        ok = det > 0
        det = np.where(ok, det, 1.0)
        a = np.where(ok, -(gww * gu - guw * gw) / det, 0.0)
        b = np.where(ok, -(guu * gw - guw * gu) / det, 0.0)
        n = n + a[:, None] * u + b[:, None] * w
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        u = u - np.einsum("si,si->s", u, n)[:, None] * n
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        w = np.cross(n, u)
    return n


def fit_normals_reference(bearings: Any, event_slice: Any, n_slices: int) -> Array:
    """The reference's polynomial-fit normals (see the module docstring), NaN where it fails."""
    h, es = _check(bearings, event_slice, n_slices)
    x, y = h[:, 0] / h[:, 2], h[:, 1] / h[:, 2]
    cnt = np.bincount(es, minlength=n_slices).astype(float)

    def s(w: Array) -> Array:
        return np.bincount(es, weights=w, minlength=n_slices)

    # centre on each slice's first event: exact zeros for exactly horizontal / vertical lines
    first = np.full(n_slices, h.shape[0], dtype=np.int64)
    np.minimum.at(first, es, np.arange(h.shape[0]))
    x0, y0 = x[first], y[first]
    dx, dy = x - x0[es], y - y0[es]
    sdx, sdy = s(dx), s(dy)
    sxx = s(dx * dx) - sdx * sdx / cnt
    sxy = s(dx * dy) - sdx * sdy / cnt
    mx, my = x0 + sdx / cnt, y0 + sdy / cnt
    horizontal = s(np.abs(dy)) == 0
    xscale = np.maximum(np.abs(mx), 1.0)
    vertical = s(np.abs(dx)) <= 1e-12 * xscale * cnt
    with np.errstate(divide="ignore", invalid="ignore"):
        a = sxy / sxx
        b = my - a * mx
        n = np.stack([a, -np.ones(n_slices), b], axis=1)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
    n[horizontal] = np.nan  # reference: x = (y - b) / a is 0/0 for a horizontal fitted line
    v = np.flatnonzero(vertical)
    n[v] = np.stack([np.ones(v.size), np.zeros(v.size), -mx[v]], axis=1)
    n[v] /= np.linalg.norm(n[v], axis=1, keepdims=True)
    return n


def fit_normals(bearings: Any, event_slice: Any, n_slices: int, method: str = "svd") -> Array:
    """Event-plane normals by ``method`` ``"svd"`` or ``"reference"``; shape (n_slices, 3)."""
    if method == "svd":
        return fit_normals_svd(bearings, event_slice, n_slices)
    if method == "reference":
        return fit_normals_reference(bearings, event_slice, n_slices)
    raise ValueError(f"normal_fit must be 'svd' or 'reference', found {method!r}")
