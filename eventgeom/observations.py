"""What every solver consumes: slices (one line seen in one short time window, with one event
plane) and their events, stored as a struct of arrays.

Frames and times
----------------
* Times are absolute seconds on the recording's clock; ``t0`` (default 0) is the reference time of the
  constant-velocity model and of the pose given to the velocity solvers, which work with ``tau = t - t0``
  (:attr:`Observations.slice_tau`, :attr:`Observations.event_tau`, formed once in float64).
* ``slice_normal[s]`` is the unit normal of the event plane in the camera frame at
  ``slice_time[s]``; it is ``m_c`` of the line up to scale and sign.
* ``event_bearing[e] = (x, y, 1)`` in normalised undistorted coordinates of the camera at
  ``event_time[e]``; ``event_slice[e]`` says which slice (and so which line) it belongs to.
* ``slice_window[s]`` groups slices observed at (nearly) one instant: pose solvers treat one
  window as one instant (``obs.window(0)``), velocity solvers use all windows.
* Arrays are stored as read-only C-contiguous float64 / int64 copies.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._checks import as_array, as_index, frozen, index_array
from .errors import DegenerateError

__all__ = ["Observations", "TIME_SLACK"]

#: Seconds an event may lie from its slice's time beyond the shorter of the two time spans (all
#: slice times, all event times): wider gaps mean inconsistent clocks or mixed units (us vs s).
TIME_SLACK = 1.0

_FIELDS = ("slice_line", "slice_time", "slice_normal", "slice_window", "event_slice", "event_bearing",
           "event_time")

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class Observations:
    """Slices and events (struct of arrays); see the module docstring for frames.

    Attributes
    ----------
    slice_line : ndarray of int, shape (S,)
        Index of each slice's line in the :class:`~eventgeom.Lines3D` it is solved with.
    slice_time : ndarray, shape (S,)
        Absolute seconds (the recording's clock).
    slice_normal : ndarray, shape (S, 3)
        Unit event-plane normals (normalised on construction), camera frame at ``slice_time``.
    slice_window : ndarray of int, shape (S,)
        Time window of each slice.
    event_slice : ndarray of int, shape (E,)
        Index into the slices.
    event_bearing : ndarray, shape (E, 3)
        ``(x, y, 1)``.
    event_time : ndarray, shape (E,)
        Absolute seconds, same clock as ``slice_time`` (may differ from the slice's time).
    t0 : float
        Reference time (absolute seconds, default 0.0) of the constant-velocity model: the
        velocity solvers take the pose at ``t0`` and work with ``tau = t - t0``. Keyword only in
        spirit: the seven arrays keep their positions.

    All arrays are stored as read-only C-contiguous copies (float64, indices int64); the caller's
    arrays are left untouched.

    Raises
    ------
    ValueError
        On a wrong shape (naming the field and the shape found), out-of-range indices, a
        bearing whose third component is not 1, a non-finite ``t0``, or event times
        farther than :data:`TIME_SLACK` plus the shorter time span from their slice's time
        (inconsistent clocks or mixed units).
    DegenerateError
        On NaN/inf anywhere (times included; a subclass of ``ValueError``) or a zero normal
        (naming the field and the slices).
    """

    slice_line: IntArray
    slice_time: Array
    slice_normal: Array
    slice_window: IntArray
    event_slice: IntArray
    event_bearing: Array
    event_time: Array
    t0: float = 0.0

    def __post_init__(self) -> None:
        sl = as_index(self.slice_line, "slice_line")
        S = sl.shape[0]
        st = _times(self.slice_time, "slice_time")
        sw = as_index(self.slice_window, "slice_window")
        n = as_array(self.slice_normal, "slice_normal", (None, 3), finite=False)
        for name, a in (("slice_time", st), ("slice_window", sw), ("slice_normal", n)):
            if a.shape[0] != S:
                raise ValueError(f"{name} must have {S} rows (one per slice, as slice_line), "
                                 f"found shape {a.shape}")
        bad = np.flatnonzero(~np.all(np.isfinite(n), axis=1))
        if bad.size:
            raise DegenerateError(f"slice_normal is NaN/inf at slice(s) {bad[:10].tolist()}"
                                  f"{' ...' if bad.size > 10 else ''}")
        nn = np.linalg.norm(n, axis=1)
        bad = np.flatnonzero(nn == 0)
        if bad.size:
            raise DegenerateError(f"slice_normal is zero at slice(s) {bad[:10].tolist()}")
        if S and (sl.min() < 0 or sw.min() < 0):
            raise ValueError("slice_line and slice_window must be non-negative")
        es = as_index(self.event_slice, "event_slice", S)
        E = es.shape[0]
        h = as_array(self.event_bearing, "event_bearing", (None, 3))
        et = _times(self.event_time, "event_time")
        for name, a in (("event_bearing", h), ("event_time", et)):
            if a.shape[0] != E:
                raise ValueError(f"{name} must have {E} rows (one per event, as event_slice), "
                                 f"found shape {a.shape}")
        if E and np.max(np.abs(h[:, 2] - 1.0)) > 1e-9:
            raise ValueError("event_bearing must be (x, y, 1): third component differs from 1")
        _check_clock(st, es, et)
        object.__setattr__(self, "t0", _t0(self.t0))
        for name, a in zip(_FIELDS, (sl, st, n / nn[:, None], sw, es, h, et)):
            object.__setattr__(self, name, frozen(a, getattr(self, name)))

    @classmethod
    def _unchecked(cls, sl: IntArray, st: Array, n: Array, sw: IntArray, es: IntArray, h: Array, et: Array,
                   t0: float) -> Observations:
        """Internal fast path: arrays already valid, C-contiguous and owned by the new object
        (e.g. fresh from fancy indexing of a checked object); made read-only, not copied."""
        obj = object.__new__(cls)
        for name, a in zip(_FIELDS, (sl, st, n, sw, es, h, et)):
            a.setflags(write=False)
            object.__setattr__(obj, name, a)
        object.__setattr__(obj, "t0", t0)
        return obj

    # ------------------------------------------------------------------ time
    @property
    def slice_tau(self) -> Array:
        """``slice_time - t0`` (seconds, float64), shape (S,)."""
        return self.slice_time - self.t0

    @property
    def event_tau(self) -> Array:
        """``event_time - t0`` (seconds, float64), shape (E,)."""
        return self.event_time - self.t0

    def with_t0(self, t0: float) -> Observations:
        """The same observations with reference time ``t0`` (absolute seconds); arrays shared."""
        obj = object.__new__(type(self))
        for name in _FIELDS:
            object.__setattr__(obj, name, getattr(self, name))
        object.__setattr__(obj, "t0", _t0(t0))
        return obj

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_slices(cls, slice_line: Any, slice_bearings: Sequence[Any], *,
                    slice_time: Any = None, slice_window: Any = None, slice_normal: Any = None,
                    event_times: Sequence[Any] | None = None,
                    normal_fit: str = "svd", t0: float = 0.0) -> Observations:
        """Build from per-slice lists of bearings.

        Parameters
        ----------
        slice_line : array-like of int, shape (S,)
        slice_bearings : sequence of S arrays, each (E_s, 3)
        slice_time : array-like, shape (S,), default zeros
        slice_window : array-like of int, shape (S,), default zeros (one instant)
        slice_normal : array-like, shape (S, 3), optional
            Fitted from the bearings with :func:`eventgeom.eventplanes.fit_normals` if omitted.
        event_times : sequence of S arrays (E_s,), optional
            Per-event times; default: each event at its slice's time.
        t0 : float
            Reference time (absolute seconds), see :class:`Observations`.
        """
        from .eventplanes import fit_normals

        sl = as_index(slice_line, "slice_line")
        S = sl.shape[0]
        if len(slice_bearings) != S:
            raise ValueError(f"slice_bearings must hold {S} arrays, found {len(slice_bearings)}")
        bs = [as_array(b, f"slice_bearings[{i}]", (None, 3)) for i, b in enumerate(slice_bearings)]
        counts = np.array([b.shape[0] for b in bs], dtype=np.int64)
        st = np.zeros(S) if slice_time is None else as_array(slice_time, "slice_time", (None,))
        sw = np.zeros(S, np.int64) if slice_window is None else as_index(slice_window, "slice_window")
        es = np.repeat(np.arange(S), counts)
        h = np.concatenate(bs) if S else np.zeros((0, 3))
        if event_times is None:
            et = st[es] if st.shape[0] == S else np.zeros(es.shape[0])
        else:
            et = np.concatenate([as_array(t, f"event_times[{i}]", (None,))
                                 for i, t in enumerate(event_times)]) if S else np.zeros(0)
        n = fit_normals(h, es, S, method=normal_fit) if slice_normal is None else slice_normal
        return cls(sl, st, n, sw, es, h, et, t0=t0)

    # ------------------------------------------------------------------ sizes
    @property
    def n_slices(self) -> int:
        return int(self.slice_line.shape[0])

    @property
    def n_events(self) -> int:
        return int(self.event_slice.shape[0])

    @property
    def windows(self) -> IntArray:
        """Sorted distinct window ids."""
        return np.unique(self.slice_window)

    @property
    def lines_used(self) -> IntArray:
        """Sorted distinct line indices with at least one slice."""
        return np.unique(self.slice_line)

    def events_per_slice(self) -> IntArray:
        """Number of events of each slice, shape (S,)."""
        return np.bincount(self.event_slice, minlength=self.n_slices)

    def __len__(self) -> int:
        return self.n_slices

    # ------------------------------------------------------------------ selection
    def select(self, mask: Any) -> Observations:
        """The slices where ``mask`` (bool (S,) or int indices) holds, in their original order,
        with their events re-indexed; ``t0`` is kept.

        Raises
        ------
        ValueError
            Naming ``mask``: a boolean mask of the wrong length or indices out of range.
        """
        keep = np.zeros(self.n_slices, bool)
        keep[index_array(mask, "mask", self.n_slices)] = True
        new_index = np.cumsum(keep) - 1
        ev = keep[self.event_slice]
        return Observations._unchecked(self.slice_line[keep], self.slice_time[keep], self.slice_normal[keep],
                                       self.slice_window[keep], new_index[self.event_slice[ev]],
                                       self.event_bearing[ev], self.event_time[ev], self.t0)

    def window(self, k: int) -> Observations:
        """The slices of window ``k`` (e.g. ``window(0)``: the reference's first time sample).

        Raises
        ------
        DegenerateError
            If window ``k`` has no slice.
        """
        mask = self.slice_window == int(k)
        if not np.any(mask):
            raise DegenerateError(f"window {k} is empty; windows present: {self.windows[:20].tolist()}")
        return self.select(mask)

    def subset(self, line_ids: Any) -> Observations:
        """The slices of the lines ``line_ids`` (int, shape (K,); line indices are kept, not
        renumbered; ids without a slice select nothing).

        Raises
        ------
        ValueError
            Naming ``line_ids``: non-integer or negative ids.
        """
        ids = np.asarray(line_ids)
        if ids.ndim == 0:
            ids = ids.reshape(1)
        if ids.ndim != 1 or (ids.size and not np.issubdtype(ids.dtype, np.integer)) or ids.dtype == bool:
            raise ValueError(f"line_ids must be a 1-D array of int line indices, found shape {ids.shape} "
                             f"and dtype {ids.dtype}")
        if ids.size and ids.min() < 0:
            raise ValueError(f"line_ids must be non-negative line indices, found {int(ids.min())}")
        return self.select(np.isin(self.slice_line, ids.astype(np.int64)))

    def events_select(self, mask: Any) -> Observations:
        """Keep only the events where ``mask`` (bool (E,) or int indices) holds, in their original
        order (slices unchanged).

        Raises
        ------
        ValueError
            Naming ``mask``: a boolean mask of the wrong length or indices out of range.
        """
        keep = np.zeros(self.n_events, bool)
        keep[index_array(mask, "mask", self.n_events)] = True
        return Observations._unchecked(self.slice_line, self.slice_time, self.slice_normal, self.slice_window,
                                       self.event_slice[keep], self.event_bearing[keep], self.event_time[keep],
                                       self.t0)

    def __repr__(self) -> str:
        return (f"Observations({self.n_slices} slices of {self.lines_used.size} lines in "
                f"{self.windows.size} windows, {self.n_events} events, t0 = {self.t0!r} s)")


def _times(x: Any, name: str) -> Array:
    """A 1-D float64 array of finite times (a ``DegenerateError``, a ``ValueError``, naming ``name``
    and the count of NaN/inf otherwise)."""
    return as_array(x, name, (None,))


def _t0(t0: Any) -> float:
    try:
        t = float(t0)
    except (TypeError, ValueError):
        raise ValueError(f"t0 must be a number (absolute seconds), found {t0!r}") from None
    if not np.isfinite(t):
        raise ValueError(f"t0 must be finite, found {t0!r}")
    return t


def _check_clock(st: Array, es: IntArray, et: Array) -> None:
    """Event times near their slices' times: ``|event_time - slice_time[event_slice]|`` at most
    :data:`TIME_SLACK` plus the shorter of the two spans (all slice times, all event times)."""
    if not es.size:
        return
    span = min(float(np.ptp(st)), float(np.ptp(et)))
    off = np.abs(et - st[es])
    worst = int(np.argmax(off))
    if off[worst] > span + TIME_SLACK:
        raise ValueError(
            f"event_time and slice_time disagree: event {worst} at {et[worst]!r} s belongs to slice {int(es[worst])} "
            f"at {st[es[worst]]!r} s ({off[worst]:.3g} s apart; slice times span {np.ptp(st):.3g} s, event times "
            f"{np.ptp(et):.3g} s); both must be seconds on one clock (mixed units, e.g. us and s?)")
