"""Input conversion and validation at the public boundary (private helpers).

Arrays leave these helpers C-contiguous float64 / int64 (one layout, so the compiled kernels see
one signature whatever the caller passed); :func:`frozen` makes the read-only copies the data
model stores.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import DegenerateError


def as_array(x: Any, name: str, shape: tuple[int | None, ...], *, finite: bool = True,
             batch: bool = False) -> NDArray[np.float64]:
    """Convert ``x`` to a float array and check its shape.

    ``shape`` lists the trailing dimensions; ``None`` matches any length. With
    ``batch=True`` any number of leading dimensions is allowed.

    Raises
    ------
    ValueError
        Naming ``name``, the expected and the found shape, or non-finite entries.
    """
    try:
        a = np.asarray(x, dtype=np.float64)
        if not a.flags.c_contiguous:
            a = np.ascontiguousarray(a)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: cannot convert to a float array ({exc})") from None
    nd = len(shape)
    ok = a.ndim >= nd if batch else a.ndim == nd
    if ok:
        tail = a.shape[a.ndim - nd:]
        ok = all(s is None or s == t for s, t in zip(shape, tail))
    if not ok:
        want = ", ".join("N" if s is None else str(s) for s in shape)
        want = f"(..., {want})" if batch else f"({want}{',' if nd == 1 else ''})"
        raise ValueError(f"{name} must have shape {want}, found {a.shape}")
    if finite and not np.all(np.isfinite(a)):
        bad = int(np.count_nonzero(~np.isfinite(a)))
        raise DegenerateError(f"{name} contains {bad} non-finite value(s) (NaN or inf)")
    return a


def as_index(x: Any, name: str, n: int | None = None) -> NDArray[np.int64]:
    """Convert ``x`` to a 1-D int64 index array, checking integrality and range ``[0, n)``."""
    a = np.asarray(x)
    if a.ndim != 1:
        raise ValueError(f"{name} must have shape (N,), found {a.shape}")
    if a.size and not np.issubdtype(a.dtype, np.integer):
        af = np.asarray(a, dtype=float)
        if not np.all(np.isfinite(af)) or np.any(af != np.round(af)):
            raise ValueError(f"{name} must hold integers, found dtype {a.dtype}")
    a = np.ascontiguousarray(a.astype(np.int64, copy=False))
    if n is not None and a.size and (a.min() < 0 or a.max() >= n):
        raise ValueError(f"{name} must index into [0, {n}), found range [{a.min()}, {a.max()}]")
    return a


def frozen(a: NDArray[Any], x: Any = None) -> NDArray[Any]:
    """``a`` as a read-only C-contiguous array that does not share memory with the caller's ``x``.

    ``a`` is copied only when it may share memory with ``x`` (``as_array`` returns the caller's
    own array when it already is C-contiguous float64).
    """
    if x is None or (isinstance(x, np.ndarray) and np.may_share_memory(a, x)) or not a.flags.c_contiguous:
        a = np.array(a, order="C", copy=True)
    a.setflags(write=False)
    return a


def float_tolerance(x: Any, base: float = 1e-9) -> float:
    """Relative tolerance for a constraint checked in float64 on input ``x``: ``base`` for double
    (and non-float) inputs, ``64 eps`` of the input's dtype when coarser (float32: 7.6e-6)."""
    dt = getattr(x, "dtype", None)
    if dt is not None and np.issubdtype(dt, np.floating):
        return max(base, 64.0 * float(np.finfo(dt).eps))
    return base


def index_array(x: Any, name: str, n: int) -> NDArray[np.int64]:
    """Indices (int, shape (K,)) or a boolean mask (shape (n,)) into ``n`` items as int64 indices
    in ``[0, n)`` (negative indices count from the end, as in NumPy).

    Raises
    ------
    ValueError
        Naming ``name``: a mask of the wrong length, non-integer indices, or indices out of range.
    """
    a = np.asarray(x)
    if a.ndim == 0:
        a = a.reshape(1)
    if a.ndim != 1:
        raise ValueError(f"{name} must be 1-D (indices or a boolean mask), found shape {a.shape}")
    if a.dtype == bool:
        if a.shape[0] != n:
            raise ValueError(f"{name}: a boolean mask must have length {n}, found {a.shape[0]}")
        return np.flatnonzero(a).astype(np.int64)
    if a.size and not np.issubdtype(a.dtype, np.integer):
        raise ValueError(f"{name} must hold integer indices or be a boolean mask, found dtype {a.dtype}")
    a = a.astype(np.int64)
    if a.size and (a.min() < -n or a.max() >= n):
        raise ValueError(f"{name} must index into {n} items (range [{-n}, {n})), found range "
                         f"[{a.min()}, {a.max()}]")
    return np.where(a < 0, a + n, a)
