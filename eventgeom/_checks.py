"""Input conversion and validation at the public boundary (private helpers)."""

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
        a = np.asarray(x, dtype=float)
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
    a = a.astype(np.int64)
    if n is not None and a.size and (a.min() < 0 or a.max() >= n):
        raise ValueError(f"{name} must index into [0, {n}), found range [{a.min()}, {a.max()}]")
    return a
