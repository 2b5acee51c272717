"""Event files written by cameras: iniVation AEDAT4, Prophesee EVT2/EVT3 ``.raw`` and ``.dat``, HDF5.

Every reader returns an :class:`~eventgeom.io.EventArray` (sensor pixels, polarity 0/1) with
absolute times in seconds: the file's microsecond clock (AEDAT4: as stored; EVT/DAT: plus the
header's ``t0``; HDF5: plus ``t_offset``) divided by 1e6. Decoding of AEDAT4, EVT and DAT goes
through ``faery`` (its Rust decoders and encoders); HDF5 (``events/{x,y,t,p}``, ``t`` in
microseconds, optional ``t_offset`` and ``ms_to_idx`` as in DSEC) through ``h5py``, with
``hdf5plugin`` imported when present for Blosc-compressed files; ECD text (``.txt``) through
:func:`eventgeom.io.ecd.read_events`. A file that is truncated, of
another format, or malformed raises :class:`~eventgeom.io.FormatError`.

Entry points: :func:`read_event_file` (format from magic bytes, then extension),
:func:`write_event_file`, :func:`event_file_info`, and the per-format readers
:func:`read_aedat4`, :func:`read_evt`, :func:`read_dat`, :func:`read_hdf5`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
from numpy.typing import NDArray

from ._text import FormatError
from .events import EventArray

__all__ = ["EVENT_FORMATS", "EventFileInfo", "detect_event_format", "event_file_info", "read_event_file",
           "read_aedat4", "read_evt", "read_dat", "read_hdf5", "write_event_file"]

#: Format names accepted by ``format=``: what :func:`detect_event_format` returns.
EVENT_FORMATS = ("aedat4", "evt2", "evt2.1", "evt3", "dat", "hdf5", "ecd")
_AEDAT_MAGIC = b"#!AER-DAT4.0"
_HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"
_HEADER_MAX = 1 << 20  # bytes scanned for a Prophesee '%' header
_EXT = {".aedat4": "aedat4", ".aedat": "aedat4", ".raw": "evt3", ".dat": "dat", ".h5": "hdf5",
        ".hdf5": "hdf5", ".hdf": "hdf5", ".txt": "ecd"}
_EVT_WORD = {"evt2": 4, "evt2.1": 8, "evt3": 2}  # bytes per word of the EVT stream


@dataclass(frozen=True)
class EventFileInfo:
    """What a file's header says.

    Attributes
    ----------
    format : str
        One of :data:`EVENT_FORMATS`.
    width, height : int or None
        Sensor size in pixels (None when the file does not store it, as in DSEC HDF5).
    """

    format: str
    width: int | None
    height: int | None


# ---------------------------------------------------------------------------------- detection
def _prophesee_header(path: Path) -> tuple[int, dict[str, str], list[bytes]]:
    """Length in bytes of the ``%`` header lines, ``key -> value`` pairs, and the raw lines."""
    with open(path, "rb") as f:
        head = f.read(_HEADER_MAX)
    pos, lines = 0, []
    while head[pos:pos + 1] == b"%":
        end = head.find(b"\n", pos)
        if end < 0:
            raise FormatError(path, None, "header line without its line ending (truncated header)")
        line = head[pos:end].rstrip(b"\r")
        lines.append(line)
        pos = end + 1
        if line.strip() == b"% end":
            break
    meta: dict[str, str] = {}
    for line in lines:
        parts = line[1:].decode("latin-1").strip().split(None, 1)
        if len(parts) == 2:
            meta[parts[0].lower()] = parts[1].strip()
        if parts and parts[0].lower() == "format" and len(parts) == 2:  # "% format EVT3;width=..;height=.."
            fields = parts[1].split(";")
            meta["format"] = fields[0].strip().lower()
            for kv in fields[1:]:
                k, _, v = kv.partition("=")
                meta[k.strip().lower()] = v.strip()
    return pos, meta, lines


def _evt_version(meta: dict[str, str]) -> str | None:
    fmt = meta.get("format", "")
    if fmt in ("evt3", "evt3.0"):
        return "evt3"
    if fmt in ("evt2", "evt2.0"):
        return "evt2"
    if fmt in ("evt21", "evt2.1"):
        return "evt2.1"
    evt = meta.get("evt", "")
    return {"3.0": "evt3", "2.0": "evt2", "2.1": "evt2.1"}.get(evt)


def _header_size(meta: dict[str, str]) -> tuple[int | None, int | None]:
    w, h = meta.get("width"), meta.get("height")
    if (w is None or h is None) and "geometry" in meta:
        w, _, h = meta["geometry"].partition("x")
    try:
        return (int(w), int(h)) if w is not None and h is not None else (None, None)
    except ValueError:
        return None, None


def detect_event_format(path: str | Path) -> str:
    """The format of an event file, from its magic bytes / header, else its extension.

    Returns
    -------
    str
        One of :data:`EVENT_FORMATS`. A ``.raw`` file's EVT version comes from its header
        (``% evt 3.0`` or ``% format EVT3;...``).

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    FormatError
        If neither the content nor the extension names a known format, or a ``.raw`` header
        states no EVT version.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"event file not found: {path}")
    with open(path, "rb") as f:
        head = f.read(16)
    ext = _EXT.get(path.suffix.lower())
    if head.startswith(_AEDAT_MAGIC):
        return "aedat4"
    if head.startswith(_HDF5_MAGIC):
        return "hdf5"
    if head.startswith(b"%"):
        _, meta, _ = _prophesee_header(path)
        version = _evt_version(meta)
        if version is not None:
            return version
        if ext == "dat" or (ext not in ("evt3", "aedat4", "hdf5") and "version" in meta):
            return "dat"  # a '.raw' header without an EVT version is an error, not DAT
        raise FormatError(path, None, "Prophesee header states no EVT version ('% evt 3.0' or '% format EVT3')")
    if ext is None:
        raise FormatError(path, None, f"unknown event file type: no known magic bytes (starts with {head[:12]!r}) "
                                      f"and extension {path.suffix!r} is not one of {sorted(_EXT)}")
    return ext


def event_file_info(path: str | Path, *, format: str | None = None) -> EventFileInfo:
    """Format and sensor size of an event file, from its header (events are not decoded)."""
    path = Path(path)
    fmt = _check_format(path, format)
    if fmt in ("hdf5", "ecd"):
        return EventFileInfo(fmt, None, None)
    decoder = _faery_decoder(path, fmt)
    w, h = decoder.dimensions()
    return EventFileInfo(fmt, int(w), int(h))


def _check_format(path: Path, format: str | None) -> str:
    if format is None:
        return detect_event_format(path)
    if format not in EVENT_FORMATS:
        raise ValueError(f"format must be one of {EVENT_FORMATS} or None, found {format!r}")
    if not path.is_file():
        raise FileNotFoundError(f"event file not found: {path}")
    return format


# ---------------------------------------------------------------------------------- reading
def read_event_file(path: str | Path, *, format: str | None = None, t_start: float | None = None,
                    t_end: float | None = None) -> EventArray:
    """Read the events of a camera file.

    Parameters
    ----------
    path : str or Path
        An AEDAT4 (``.aedat4``), Prophesee EVT2/EVT2.1/EVT3 (``.raw``), Prophesee DAT (``.dat``),
        HDF5 (``.h5``/``.hdf5``, ``events/{x,y,t,p}``) or ECD text (``.txt``, ``t x y p``) file.
    format : str or None
        One of :data:`EVENT_FORMATS`; None detects it (:func:`detect_event_format`).
    t_start, t_end : float or None
        Keep events with ``t_start <= t < t_end`` (absolute seconds, as returned).

    Returns
    -------
    EventArray
        ``t`` absolute seconds (float64, non-decreasing), ``x`` column and ``y`` row in sensor
        pixels (0 at the top-left), ``p`` 1 = brighter, 0 = darker.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    FormatError
        Truncated or malformed file, or a file of another format than the one named.
    """
    path = Path(path)
    fmt = _check_format(path, format)
    t0, t1 = _time(t_start, "t_start"), _time(t_end, "t_end")
    if fmt == "ecd":
        from .ecd import read_events

        return read_events(path, t_start=t0, t_end=t1)
    if fmt == "hdf5":
        return read_hdf5(path, t_start=t0, t_end=t1)
    if fmt == "aedat4":
        return read_aedat4(path, t_start=t0, t_end=t1)
    if fmt == "dat":
        return read_dat(path, t_start=t0, t_end=t1)
    return read_evt(path, t_start=t0, t_end=t1, version=fmt)


def read_aedat4(path: str | Path, *, t_start: float | None = None, t_end: float | None = None) -> EventArray:
    """Events of the first event stream of an iniVation AEDAT4 file (timestamps: microseconds as stored).

    A file cut inside its packets raises :class:`FormatError`; a cut inside the trailing file
    index (after the last packet) loses no event and is read in full.
    """
    path = Path(path)
    with open(path, "rb") as f:
        head = f.read(len(_AEDAT_MAGIC))
    if head != _AEDAT_MAGIC:
        raise FormatError(path, None, f"not an AEDAT4 file: expected magic {_AEDAT_MAGIC!r}, found {head!r}")
    return _decode(path, "aedat4", _time(t_start, "t_start"), _time(t_end, "t_end"))


def read_evt(path: str | Path, *, t_start: float | None = None, t_end: float | None = None,
             version: str | None = None) -> EventArray:
    """Events of a Prophesee EVT2, EVT2.1 or EVT3 ``.raw`` file (version from the header unless given).

    The stream after the ``%`` header must be whole words (EVT3: 2 bytes, EVT2: 4, EVT2.1: 8);
    a file cut inside a word raises :class:`FormatError`. (A cut that falls between words leaves
    a shorter valid stream, which no reader can tell from a recording that stopped there.)
    """
    path = Path(path)
    size = path.stat().st_size
    hlen, meta, _ = _prophesee_header(path)
    if hlen == 0:
        raise FormatError(path, None, "not a Prophesee EVT file: no '%' header")
    found = _evt_version(meta)
    if version is None:
        if found is None:
            raise FormatError(path, None, "Prophesee header states no EVT version ('% evt 3.0' or '% format EVT3')")
        version = found
    if version not in _EVT_WORD:
        raise ValueError(f"version must be one of {sorted(_EVT_WORD)} or None, found {version!r}")
    if found is not None and found != version:
        raise FormatError(path, None, f"header says {found}, asked to read {version}")
    rest = (size - hlen) % _EVT_WORD[version]
    if rest:
        raise FormatError(path, None, f"truncated {version} stream: {size - hlen} bytes after the header are not "
                                      f"whole {_EVT_WORD[version]}-byte words ({rest} extra byte(s))")
    return _decode(path, version, _time(t_start, "t_start"), _time(t_end, "t_end"))


def read_dat(path: str | Path, *, t_start: float | None = None, t_end: float | None = None) -> EventArray:
    """Events (CD type) of a Prophesee DAT file; a file cut inside an 8-byte event raises :class:`FormatError`."""
    path = Path(path)
    size = path.stat().st_size
    hlen, meta, _ = _prophesee_header(path)
    if hlen == 0:
        raise FormatError(path, None, "not a Prophesee DAT file: no '%' header")
    if _evt_version(meta) is not None:
        raise FormatError(path, None, "this is an EVT stream (its header names an EVT version), not DAT")
    with open(path, "rb") as f:
        f.seek(hlen)
        tag = f.read(2)
    if len(tag) < 2:
        raise FormatError(path, None, "truncated DAT file: no event type and size after the header")
    ev_size = tag[1]
    if ev_size != 8:
        raise FormatError(path, None, f"DAT event size must be 8 bytes, found {ev_size}")
    rest = (size - hlen - 2) % ev_size
    if rest:
        raise FormatError(path, None, f"truncated DAT file: {size - hlen - 2} bytes of events are not whole "
                                      f"8-byte events ({rest} extra byte(s))")
    return _decode(path, "dat", _time(t_start, "t_start"), _time(t_end, "t_end"))


def _faery_decoder(path: Path, fmt: str) -> Any:
    import faery

    kw: dict[str, Any] = {"file_type": "aedat" if fmt == "aedat4" else ("dat" if fmt == "dat" else "evt")}
    if fmt in _EVT_WORD:
        kw["version_fallback"] = fmt
        _, meta, _ = _prophesee_header(path)
        w, h = _header_size(meta)
        if w is not None and h is not None:
            kw["dimensions_fallback"] = (w, h)
    try:
        return faery.events_stream_from_file(path, **kw)
    except BaseException as exc:  # faery raises RuntimeError, or a Rust panic (a BaseException)
        _reraise(path, fmt, exc)


def _reraise(path: Path, fmt: str, exc: BaseException) -> NoReturn:
    if isinstance(exc, FormatError) or (not isinstance(exc, Exception) and type(exc).__name__ != "PanicException"):
        raise exc
    raise FormatError(path, None, f"{fmt} decoder failed (truncated or malformed file?): {exc}") from exc


def _decode(path: Path, fmt: str, t_start: float | None, t_end: float | None) -> EventArray:
    """Decode packet by packet with faery, keeping ``t_start <= t < t_end``; stop after ``t_end``."""
    decoder = _faery_decoder(path, fmt)
    w, h = decoder.dimensions()
    parts: list[NDArray] = []
    try:
        for packet in decoder:
            if len(packet) == 0:
                continue
            if t_start is None and t_end is None:
                parts.append(packet)
                continue
            t = packet["t"].astype(np.float64) / 1e6
            if t_end is not None and t[0] >= t_end:  # packets are in time order
                break
            keep = np.ones(t.shape, bool)
            if t_start is not None:
                keep &= t >= t_start
            if t_end is not None:
                keep &= t < t_end
            parts.append(packet if keep.all() else packet[keep])
    except BaseException as exc:
        _reraise(path, fmt, exc)
    if not parts:
        return EventArray.empty()
    ev = np.concatenate(parts)
    us = ev["t"]
    if us.size > 1:
        bad = np.flatnonzero(us[1:] < us[:-1])
        if bad.size:
            i = int(bad[0]) + 1
            raise FormatError(path, None, f"timestamps decrease at event {i}: {int(us[i])} us after "
                                          f"{int(us[i - 1])} us")
    x, y = ev["x"].astype(np.int32), ev["y"].astype(np.int32)
    if x.size and (x.max() >= w or y.max() >= h):
        raise FormatError(path, None, f"event outside the {w} x {h} sensor: x max {x.max()}, y max {y.max()}")
    return EventArray(us.astype(np.float64) / 1e6, x, y, ev["on"].astype(np.int8))


def read_hdf5(path: str | Path, *, t_start: float | None = None, t_end: float | None = None,
              group: str = "events") -> EventArray:
    """Events of an HDF5 file laid out as DSEC's: ``events/{x,y,t,p}``, ``t`` in microseconds.

    ``t_offset`` (microseconds, a scalar at the root) is added when present; ``ms_to_idx``
    (``t[ms_to_idx[ms]] >= 1000 ms``, ``t[ms_to_idx[ms] - 1] < 1000 ms``) limits what is read for a
    time range. Polarity: ``p > 0`` is 1, else 0 (so {-1, 1} and {0, 1} both work).

    Raises
    ------
    FormatError
        Not HDF5, ``events/x``, ``y``, ``t`` or ``p`` missing, arrays of different lengths or not
        1-D, negative pixel coordinates, or decreasing timestamps.
    """
    import h5py

    try:
        import hdf5plugin  # noqa: F401  (registers Blosc/Zstd filters used by DSEC)
    except ImportError:  # pragma: no cover - the plain gzip/lzf files still read
        pass
    path = Path(path)
    t_start, t_end = _time(t_start, "t_start"), _time(t_end, "t_end")
    if not h5py.is_hdf5(path):
        raise FormatError(path, None, "not an HDF5 file (no HDF5 signature)")
    try:
        with h5py.File(path, "r") as f:
            return _read_hdf5_open(path, f, group, t_start, t_end)
    except FormatError:
        raise
    except (OSError, KeyError, ValueError, TypeError) as exc:
        raise FormatError(path, None, f"HDF5 read failed (truncated file or missing filter plugin?): {exc}") from exc


def _read_hdf5_open(path: Path, f: Any, group: str, t_start: float | None, t_end: float | None) -> EventArray:
    import h5py

    g = f.get(group)
    if not isinstance(g, h5py.Group):
        raise FormatError(path, None, f"no group '{group}' with datasets x, y, t, p (found root keys {sorted(f)})")
    missing = [k for k in "xytp" if not isinstance(g.get(k), h5py.Dataset)]
    if missing:
        raise FormatError(path, None, f"missing dataset(s) {', '.join(f'{group}/{k}' for k in missing)} "
                                      f"(found {sorted(g)})")
    shapes = {k: g[k].shape for k in "xytp"}
    n = shapes["t"][0] if len(shapes["t"]) == 1 else -1
    if any(s != (n,) for s in shapes.values()):
        raise FormatError(path, None, f"{group}/x, y, t, p must be 1-D of one length, found shapes {shapes}")
    off_us = 0
    if "t_offset" in f:
        off = np.asarray(f["t_offset"][()])
        if off.size != 1:
            raise FormatError(path, None, f"t_offset must be a scalar, found shape {off.shape}")
        off_us = int(off.reshape(()))
    i0, i1 = 0, n
    if (t_start is not None or t_end is not None) and isinstance(f.get("ms_to_idx"), h5py.Dataset):
        idx = np.asarray(f["ms_to_idx"][()], dtype=np.int64)
        if t_start is not None:
            ms = int(np.floor((t_start * 1e6 - off_us) / 1000.0))
            i0 = 0 if ms <= 0 else (int(idx[ms]) if ms < idx.size else n)
        if t_end is not None:
            ms = int(np.ceil((t_end * 1e6 - off_us) / 1000.0))
            i1 = 0 if ms <= 0 else (int(idx[ms]) if ms < idx.size else n)
        i0, i1 = min(max(i0, 0), n), min(max(i1, i0), n)
    t_raw = np.asarray(g["t"][i0:i1])
    if t_raw.size > 1 and np.any(t_raw[1:] < t_raw[:-1]):
        k = int(np.flatnonzero(t_raw[1:] < t_raw[:-1])[0]) + 1 + i0
        raise FormatError(path, None, f"{group}/t decreases at event {k}")
    if np.issubdtype(t_raw.dtype, np.integer):
        t = (t_raw.astype(np.int64) + off_us).astype(np.float64) / 1e6
    else:
        t = (t_raw.astype(np.float64) + off_us) / 1e6
    a, b = 0, t.size
    if t_start is not None:
        a = int(np.searchsorted(t, t_start, side="left"))
    if t_end is not None:
        b = max(a, int(np.searchsorted(t, t_end, side="left")))
    x = np.asarray(g["x"][i0 + a:i0 + b])
    y = np.asarray(g["y"][i0 + a:i0 + b])
    p = np.asarray(g["p"][i0 + a:i0 + b])
    if x.size and (x.min() < 0 or y.min() < 0):
        raise FormatError(path, None, f"negative pixel coordinates: x min {x.min()}, y min {y.min()}")
    return EventArray(t[a:b], x.astype(np.int32), y.astype(np.int32), (p > 0).astype(np.int8))


# ---------------------------------------------------------------------------------- writing
def write_event_file(path: str | Path, events: EventArray, *, width: int, height: int,
                     format: str | None = None) -> Path:
    """Write events to a camera file (for tests, conversions and round trips).

    Parameters
    ----------
    path : str or Path
        Output file; the format comes from its extension unless ``format`` is given
        (``.aedat4`` AEDAT4, ``.raw`` EVT3, ``.dat`` DAT2, ``.h5``/``.hdf5`` HDF5 DSEC layout, ``.txt``
        ECD text).
    events : EventArray
        Sorted events; times are stored as whole microseconds (``round(t * 1e6)``, must be >= 0).
    width, height : int
        Sensor size in pixels; every event must lie inside.
    format : str or None
        One of ``"aedat4"``, ``"evt2"``, ``"evt3"``, ``"dat"``, ``"hdf5"``, ``"ecd"`` (EVT2.1 has no
        encoder). ECD text keeps nanoseconds; the others store whole microseconds.

    Returns
    -------
    Path
        The file written.
    """
    path = Path(path)
    if not isinstance(events, EventArray):
        raise ValueError(f"events must be an EventArray, found {type(events).__name__}")
    for name, v in (("width", width), ("height", height)):
        if isinstance(v, bool) or int(v) != v or not 0 < v <= 65535:
            raise ValueError(f"{name} must be an integer in [1, 65535], found {v!r}")
    fmt = format if format is not None else _EXT.get(path.suffix.lower())
    if fmt not in ("aedat4", "evt2", "evt3", "dat", "hdf5", "ecd"):
        raise ValueError(f"format must be one of aedat4, evt2, evt3, dat, hdf5, ecd (or a known extension), "
                         f"found {format!r} for {path.name}")
    us = np.rint(events.t * 1e6)
    if len(events) and (us.min() < 0 or events.x.min() < 0 or events.x.max() >= width
                        or events.y.min() < 0 or events.y.max() >= height):
        raise ValueError(f"events must have t >= 0 and lie inside {width} x {height}: t min {events.t.min()}, "
                         f"x in [{events.x.min()}, {events.x.max()}], y in [{events.y.min()}, {events.y.max()}]")
    if np.any(np.diff(us) < 0):
        raise ValueError("events must be sorted by time")
    us = us.astype(np.int64)
    if fmt == "ecd":
        from .ecd import write_events

        write_events(path, events)
        return path
    if fmt == "hdf5":
        _write_hdf5(path, us, events)
        return path
    import faery

    arr = np.zeros(len(events), dtype=faery.EVENTS_DTYPE)
    arr["t"], arr["x"], arr["y"], arr["on"] = us, events.x, events.y, events.p > 0
    kw: dict[str, Any] = {"file_type": {"aedat4": "aedat", "dat": "dat"}.get(fmt, "evt")}
    if fmt != "aedat4":
        kw["version"] = "dat2" if fmt == "dat" else fmt
    faery.events_stream_from_array(arr, (int(width), int(height))).to_file(path, **kw)
    return path


def _write_hdf5(path: Path, us: NDArray[np.int64], events: EventArray) -> None:
    import h5py

    off = int(us[0]) if us.size else 0
    rel = us - off
    t_dtype = np.uint32 if (rel.size == 0 or rel.max() < 2**32) else np.int64
    n_ms = int(rel[-1] // 1000) + 1 if rel.size else 0
    ms_to_idx = np.searchsorted(rel, np.arange(n_ms + 1, dtype=np.int64) * 1000, side="left").astype(np.uint64)
    with h5py.File(path, "w") as f:
        g = f.create_group("events")
        kw = dict(compression="gzip", compression_opts=4, shuffle=True) if us.size else {}
        g.create_dataset("t", data=rel.astype(t_dtype), **kw)
        g.create_dataset("x", data=events.x.astype(np.uint16), **kw)
        g.create_dataset("y", data=events.y.astype(np.uint16), **kw)
        g.create_dataset("p", data=events.p.astype(np.uint8), **kw)
        f.create_dataset("t_offset", data=np.int64(off))
        f.create_dataset("ms_to_idx", data=ms_to_idx)


def _time(val: Any, name: str) -> float | None:
    if val is None:
        return None
    v = float(val)
    if np.isnan(v):
        raise ValueError(f"{name} must be a number or None, found {val!r}")
    return v
