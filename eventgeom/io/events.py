"""The raw event container, :class:`EventArray` (struct of arrays, sensor pixels, seconds)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["EventArray"]


@dataclass(frozen=True)
class EventArray:
    """Events as a struct of arrays, in sensor pixel coordinates.

    Attributes
    ----------
    t : ndarray of float64, shape (N,)
        Timestamps in seconds (the recording's clock), sorted for anything read from a file.
    x : ndarray of int32, shape (N,)
        Pixel column, 0 at the left (distorted sensor coordinates).
    y : ndarray of int32, shape (N,)
        Pixel row, 0 at the top.
    p : ndarray of int8, shape (N,)
        Polarity: 1 = log intensity increased, 0 = decreased.

    Notes
    -----
    ``int32`` rather than ``int16`` for ``x`` and ``y`` so that linear pixel indices
    ``y * width + x`` do not overflow.
    """

    t: NDArray[np.float64]
    x: NDArray[np.int32]
    y: NDArray[np.int32]
    p: NDArray[np.int8]

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=np.float64)
        if t.ndim != 1:
            raise ValueError(f"t must have shape (N,), found {t.shape}")
        n = t.shape[0]
        for name, dtype in (("x", np.int32), ("y", np.int32), ("p", np.int8)):
            a = np.asarray(getattr(self, name))
            if a.shape != (n,):
                raise ValueError(f"{name} must have shape ({n},) like t, found {a.shape}")
            if a.size and not np.issubdtype(a.dtype, np.integer):
                af = np.asarray(a, dtype=float)
                if not np.all(np.isfinite(af)) or np.any(af != np.round(af)):
                    raise ValueError(f"{name} must hold integers, found dtype {a.dtype}")
            info = np.iinfo(dtype)
            if a.size and (a.min() < info.min or a.max() > info.max):
                raise ValueError(f"{name} out of the range of {np.dtype(dtype).name}: "
                                 f"[{a.min()}, {a.max()}]")
            object.__setattr__(self, name, a.astype(dtype, copy=False))
        object.__setattr__(self, "t", t)

    @classmethod
    def empty(cls) -> EventArray:
        """Zero events (what :func:`read_events` returns for an empty file)."""
        return cls(np.zeros(0), np.zeros(0, np.int32), np.zeros(0, np.int32), np.zeros(0, np.int8))

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def xy(self) -> NDArray[np.float64]:
        """Pixel coordinates ``(x, y)`` as floats, shape (N, 2) (distorted sensor pixels)."""
        return np.stack([self.x, self.y], axis=1).astype(np.float64)

    def select(self, mask: Any) -> EventArray:
        """The events picked by a boolean mask (N,) or an integer index array, in that order."""
        m = np.asarray(mask)
        if m.dtype == bool and m.shape != (len(self),):
            raise ValueError(f"mask must have shape ({len(self)},), found {m.shape}")
        if m.dtype != bool and not (m.size == 0 or np.issubdtype(m.dtype, np.integer)):
            raise ValueError(f"mask must be boolean or integer, found dtype {m.dtype}")
        return EventArray(self.t[m], self.x[m], self.y[m], self.p[m])

    def between(self, t_start: float | None = None, t_end: float | None = None) -> EventArray:
        """Events with ``t_start <= t < t_end`` (either bound may be None); needs sorted ``t``."""
        i0 = 0 if t_start is None else int(np.searchsorted(self.t, t_start, side="left"))
        i1 = len(self) if t_end is None else int(np.searchsorted(self.t, t_end, side="left"))
        i1 = max(i0, i1)
        return EventArray(self.t[i0:i1], self.x[i0:i1], self.y[i0:i1], self.p[i0:i1])

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, EventArray):
            return NotImplemented
        return all(np.array_equal(getattr(self, k), getattr(other, k)) for k in "txyp")

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        if len(self) == 0:
            return "EventArray(0 events)"
        return f"EventArray({len(self)} events, t in [{self.t[0]:.9f}, {self.t[-1]:.9f}] s)"

