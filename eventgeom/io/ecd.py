"""Event-Camera Dataset (ECD) text formats: events, calibration, image index and frames.

Formats (as written by the ECD, Mueggler et al. 2017):

* ``events.txt`` — one event per line, ``t x y p``: ``t`` in seconds, ``x`` the pixel column (0 at
  the left), ``y`` the row (0 at the top), ``p`` 1 = brighter, 0 = darker; sorted timestamps.
  :func:`read_events` (strict grammar in its docstring), :func:`write_events`.
* ``calib.txt`` — one line ``fx fy cx cy k1 k2 p1 p2 k3`` (pinhole + radial-tangential distortion,
  OpenCV order): :func:`read_calib`.
* ``images.txt`` — one frame per line, ``t path`` relative to the file's folder:
  :func:`read_image_index`; frames by :func:`read_frame`.

Anything malformed raises :class:`~eventgeom.io.FormatError` naming the file and the 1-based line.
"""


from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..camera import PinholeCamera
from ._text import BOM as _BOM
from ._text import FLOAT_RE, FormatError, parse_float
from ._text import LINE_SPLIT_RE as _LINE_SPLIT_RE
from ._text import text_lines as _text_lines
from .events import EventArray

__all__ = ["FormatError", "EventArray", "read_events", "write_events", "read_calib",
           "read_image_index", "read_frame"]

_INT32_MAX = 2**31 - 1
_INT_RE = re.compile(rb"-?[0-9]+")
#: Bytes per block of the streaming C reader (time-range reads).
_BLOCK_BYTES = 1 << 22
#: Events formatted at a time by :func:`write_events`.
_WRITE_CHUNK = 1 << 21


def _check_size(val: Any, name: str) -> int | None:
    if val is None:
        return None
    if isinstance(val, bool) or int(val) != val or val <= 0:
        raise ValueError(f"{name} must be a positive integer or None, found {val!r}")
    return int(val)


def _check_time(val: Any, name: str) -> float | None:
    if val is None:
        return None
    v = float(val)
    if np.isnan(v):
        raise ValueError(f"{name} must be a number or None, found {val!r}")
    return v


class _Validator:
    """Vectorised checks of consecutive blocks of parsed rows (same rules as the slow parser)."""

    def __init__(self, path: Path, width: int | None, height: int | None) -> None:
        self.path, self.width, self.height = path, width, height
        self.prev_t = -np.inf
        self.rows = 0  # rows (= lines) already checked

    def __call__(self, t: NDArray, x: NDArray, y: NDArray, p: NDArray) -> None:
        w = _INT32_MAX + 1 if self.width is None else self.width
        h = _INT32_MAX + 1 if self.height is None else self.height
        bad_t = ~np.isfinite(t)
        bad_x = (x < 0) | (x >= w)
        bad_y = (y < 0) | (y >= h)
        bad_p = (p != 0) & (p != 1)
        prev = np.concatenate([[self.prev_t], t[:-1]])
        bad_m = t < prev
        bad = bad_t | bad_x | bad_y | bad_p | bad_m
        if bad.any():
            i = int(np.argmax(bad))
            line = self.rows + i + 1
            if bad_t[i]:
                reason = f"t must be a finite number, found {float(t[i])!r}"
            elif bad_x[i]:
                reason = _coord_reason("x", int(x[i]), self.width)
            elif bad_y[i]:
                reason = _coord_reason("y", int(y[i]), self.height)
            elif bad_p[i]:
                reason = f"polarity must be 0 or 1, found {int(p[i])}"
            else:
                reason = f"timestamps must not decrease: {float(t[i])!r} after {float(prev[i])!r}"
            raise FormatError(self.path, line, reason)
        if t.size:
            self.prev_t = float(t[-1])
        self.rows += int(t.size)


def _coord_reason(name: str, val: int, size: int | None) -> str:
    if size is None:
        return f"{name} must be an integer in [0, 2**31), found {val}"
    dim = "width" if name == "x" else "height"
    return f"{name} must be an integer in [0, {size}) ({dim} {size}), found {val}"


def _arrow_options() -> tuple[Any, Any, Any]:
    import pyarrow as pa
    import pyarrow.csv as pa_csv

    ro = pa_csv.ReadOptions(column_names=["t", "x", "y", "p"], block_size=_BLOCK_BYTES)
    po = pa_csv.ParseOptions(delimiter=" ", quote_char=False, escape_char=False, double_quote=False,
                             newlines_in_values=False, ignore_empty_lines=False)
    co = pa_csv.ConvertOptions(column_types={"t": pa.float64(), "x": pa.int32(), "y": pa.int32(),
                                             "p": pa.int8()},
                               null_values=[], true_values=[], false_values=[],
                               strings_can_be_null=False, quoted_strings_can_be_null=False)
    return ro, po, co


def _arrow_batches(path: Path) -> Iterator[tuple[NDArray, NDArray, NDArray, NDArray]]:
    """Yield ``(t, x, y, p)`` blocks from pyarrow's streaming C reader (may raise ArrowInvalid)."""
    import pyarrow.csv as pa_csv

    ro, po, co = _arrow_options()
    with pa_csv.open_csv(path, read_options=ro, parse_options=po, convert_options=co) as reader:
        for batch in reader:
            cols = [batch.column(i).to_numpy(zero_copy_only=False) for i in range(4)]
            yield cols[0], cols[1], cols[2], cols[3]


def _arrow_table(path: Path) -> Iterator[tuple[NDArray, NDArray, NDArray, NDArray]]:
    """The whole file in one block from pyarrow's multi-threaded C reader (may raise ArrowInvalid)."""
    import pyarrow.csv as pa_csv

    ro, po, co = _arrow_options()
    table = pa_csv.read_csv(path, read_options=ro, parse_options=po, convert_options=co)
    cols = [table.column(i).to_numpy() for i in range(4)]
    del table
    yield cols[0], cols[1], cols[2], cols[3]


def _iter_lines(path: Path, chunk: int = 1 << 20) -> Iterator[bytes]:
    """Lines of a file without their endings (LF, CRLF or CR), read in chunks; a leading
    byte-order mark is dropped and a final line ending does not start an extra line."""
    with open(path, "rb") as f:
        head = f.read(len(_BOM))
        pending = b"" if head == _BOM else head
        while True:
            data = f.read(chunk)
            if not data:
                break
            pending += data
            parts = _LINE_SPLIT_RE.split(pending)
            if pending.endswith(b"\r"):  # maybe the first half of a CRLF: decide with the next chunk
                pending = parts[-2] + b"\r"
                yield from parts[:-2]
            else:
                pending = parts[-1]
                yield from parts[:-1]
    parts = _LINE_SPLIT_RE.split(pending)
    if parts[-1] == b"":
        parts.pop()
    yield from parts


def _parse_events_python(path: Path, width: int | None, height: int | None,
                         t_end: float | None, skip: int = 0,
                         prev_t: float = -np.inf) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Pure-Python reference parser of the grammar in the module docstring (slow, exact).

    Used to locate the line of an error the C reader reports without one. The first ``skip``
    lines are taken as already validated (``prev_t``: the last of their timestamps) and are
    neither parsed nor returned. Stops after the first row with ``t >= t_end`` (when given).
    Raises :class:`FormatError` on the first bad line.
    """
    w = _INT32_MAX + 1 if width is None else width
    h = _INT32_MAX + 1 if height is None else height
    ts: list[float] = []
    xs: list[int] = []
    ys: list[int] = []
    ps: list[int] = []
    prev = prev_t
    for k, raw in enumerate(_iter_lines(path), start=1):
        if k <= skip:
            continue
        fields = raw.split(b" ")
        if len(fields) != 4:
            what = "an empty line" if raw == b"" else f"{len(fields)} field(s)"
            raise FormatError(path, k, f"expected 4 fields 't x y p' separated by single spaces, "
                                       f"found {what}: {raw[:80]!r}")
        ft, fx, fy, fp = (f.strip(b"\t") for f in fields)
        if FLOAT_RE.fullmatch(ft) is None:
            raise FormatError(path, k, f"t is not a decimal number: {ft[:40]!r}")
        for name, f in (("x", fx), ("y", fy), ("p", fp)):
            if _INT_RE.fullmatch(f) is None:
                raise FormatError(path, k, f"{name} is not an integer: {f[:40]!r}")
        t, x, y, p = float(ft), int(fx), int(fy), int(fp)
        if not np.isfinite(t):
            raise FormatError(path, k, f"t must be a finite number, found {t!r}")
        if not 0 <= x < w:
            raise FormatError(path, k, _coord_reason("x", x, width))
        if not 0 <= y < h:
            raise FormatError(path, k, _coord_reason("y", y, height))
        if p not in (0, 1):
            raise FormatError(path, k, f"polarity must be 0 or 1, found {p}")
        if t < prev:
            raise FormatError(path, k, f"timestamps must not decrease: {t!r} after {prev!r}")
        prev = t
        ts.append(t)
        xs.append(x)
        ys.append(y)
        ps.append(p)
        if t_end is not None and t >= t_end:
            break
    return (np.array(ts, np.float64), np.array(xs, np.int32), np.array(ys, np.int32),
            np.array(ps, np.int8))


def _is_empty(path: Path) -> bool:
    size = path.stat().st_size
    if size == 0:
        return True
    if size == len(_BOM):
        with open(path, "rb") as f:
            return f.read() == _BOM
    return False


def _has_hex_marker(path: Path) -> bool:
    """Whether the file holds an ``x`` or ``X`` byte: pyarrow reads ``0x15`` as the integer 21, which the ECD
    grammar (decimal integers) does not allow; no valid file has either byte (one ``memchr`` pass each)."""
    import mmap

    with open(path, "rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as m:
        return m.find(b"x") >= 0 or m.find(b"X") >= 0


def read_events(path: str | Path, t_start: float | None = None, t_end: float | None = None,
                width: int | None = None, height: int | None = None) -> EventArray:
    """Read an ECD ``events.txt`` file (``t x y p`` per line) with a C-backed reader.

    Parameters
    ----------
    path : str or Path
        The events file (grammar in the Notes below).
    t_start, t_end : float or None
        Keep the events with ``t_start <= t < t_end`` (seconds, the file's clock). With ``t_end``
        given, reading stops at the first block of the file (about 4 MB) past ``t_end``, since
        timestamps are sorted: lines after that block are neither read nor validated.
    width, height : int or None
        Sensor size in pixels; when given, ``x < width`` and ``y < height`` are checked too.

    Returns
    -------
    EventArray
        ``t`` float64, ``x``/``y`` int32, ``p`` int8, each shape (N,), in file order. An empty
        file (0 bytes) gives zero events.

    Raises
    ------
    FormatError
        On the first malformed line (wrong field count, a field that is not a number, ``t`` not
        finite, a coordinate outside the sensor, polarity not 0/1, a decreasing timestamp),
        naming the file and the 1-based line number.
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        For bad arguments (``t_end < t_start``, a non-positive size).

    Notes
    -----
    The grammar is strict (the fast path of a reader for files of tens of millions of lines) and the
    same for the C-backed reader and for the pure-Python parser that locates errors:

    * lines end with LF, CRLF or CR; the last line may lack its line ending (as in the shipped file);
      a UTF-8 byte-order mark at the start of the file is ignored;
    * every line has exactly four fields separated by single spaces (no leading or trailing spaces,
      no comments, no blank lines); tabs at the start or end of a field are ignored (pyarrow's
      number conversion trims them), a tab between two numbers is an error;
    * ``t`` is a decimal number ``[+-]?(digits[.digits] | .digits)([eE][+-]?digits)?`` that must be
      finite; ``x``, ``y`` and ``p`` are decimal integers ``-?digits``;
    * ``0 <= x < width`` and ``0 <= y < height`` when the sensor size is given (else only
      ``0 <= x, y < 2**31``); ``p`` is 0 or 1; timestamps never decrease.

    An empty file (0 bytes, or only a byte-order mark) holds zero events.

    The file is parsed by pyarrow's C++ CSV reader (multi-threaded for a whole file, streamed
    block by block for a time range; see ``benchmarks/io_read.py`` for the rates) and each block
    is validated with vectorised checks. When pyarrow rejects a block, a pure-Python parser of
    the same grammar re-reads the file to name the first offending line (slow, only on that
    error path).
    """
    path = Path(path)
    t_start, t_end = _check_time(t_start, "t_start"), _check_time(t_end, "t_end")
    if t_start is not None and t_end is not None and t_end < t_start:
        raise ValueError(f"t_end must be >= t_start, found t_start={t_start}, t_end={t_end}")
    width, height = _check_size(width, "width"), _check_size(height, "height")
    if not path.is_file():
        raise FileNotFoundError(f"events file not found: {path}")
    if _is_empty(path):
        return EventArray.empty()

    import pyarrow as pa

    if _has_hex_marker(path):  # the exact parser names the line (or, with t_end, reads the valid rows before it)
        t, x, y, p = _parse_events_python(path, width, height, t_end)
        return EventArray(t, x, y, p).between(t_start, t_end)
    check = _Validator(path, width, height)
    blocks: list[tuple[NDArray, NDArray, NDArray, NDArray]] = []
    try:
        batches = _arrow_table(path) if t_end is None else _arrow_batches(path)
        for t, x, y, p in batches:
            check(t, x, y, p)
            if t_start is not None or t_end is not None:
                i0 = 0 if t_start is None else int(np.searchsorted(t, t_start, side="left"))
                i1 = t.size if t_end is None else int(np.searchsorted(t, t_end, side="left"))
                if i1 > i0:
                    blocks.append((t[i0:i1], x[i0:i1], y[i0:i1], p[i0:i1]))
                if t_end is not None and t.size and t[-1] >= t_end:
                    break
            else:
                blocks.append((t, x, y, p))
    except pa.ArrowInvalid:
        # The C reader rejected a block: the exact Python parser names the first bad line,
        # starting after the lines already validated. If it finds none (pyarrow stricter than
        # the documented grammar), its parse of the whole file is the answer.
        skip, prev = check.rows, check.prev_t
        if t_end is None:  # the one-block reader: find the failing block by streaming
            probe = _Validator(path, width, height)
            try:
                for block in _arrow_batches(path):
                    probe(*block)  # may raise FormatError for an earlier line
            except pa.ArrowInvalid:
                skip, prev = probe.rows, probe.prev_t
        _parse_events_python(path, width, height, t_end, skip, prev)
        t, x, y, p = _parse_events_python(path, width, height, t_end)
        return EventArray(t, x, y, p).between(t_start, t_end)
    if not blocks:
        return EventArray.empty()
    if len(blocks) == 1:
        return EventArray(*blocks[0])
    cols = [np.concatenate([b[i] for b in blocks]) for i in range(4)]
    return EventArray(cols[0], cols[1], cols[2], cols[3])


# ---------------------------------------------------------------------------------- writing events
def write_events(path: str | Path, events: Any, *, append: bool = False) -> None:
    """Write events in the ECD text format, ``t x y p`` per line, ``t`` with 9 decimals.

    Parameters
    ----------
    path : str or Path
        Output file. Every line, the last included, ends with ``\\n``; zero events give an empty
        file (or leave an appended file unchanged).
    events : EventArray or any object with attributes ``t, x, y, p`` (arrays of shape (N,))
        ``t`` finite and non-decreasing (seconds), ``x, y`` non-negative integers, ``p`` in {0, 1}.
    append : bool
        Append to ``path`` instead of overwriting it, e.g. to write a long stream in time
        chunks. The caller keeps the chunks in time order (the reader rejects a decrease).

    Raises
    ------
    ValueError
        If the events would not read back (unsorted or non-finite ``t``, negative coordinates,
        polarity not 0/1, shapes that differ).

    Notes
    -----
    Timestamps are rounded to whole nanoseconds (``round(t * 1e9)``), as in the ECD files; a
    timestamp ``k / 1e9`` with integer ``k`` reads back exactly. Formatting is vectorised with
    pyarrow's compute kernels, ``_WRITE_CHUNK`` events at a time (bounded memory for streams of
    hundreds of millions of events).
    """
    ev = events if isinstance(events, EventArray) else EventArray(events.t, events.x, events.y,
                                                                  events.p)
    path = Path(path)
    n = len(ev)
    if n:
        if not np.all(np.isfinite(ev.t)):
            raise ValueError("events.t must be finite")
        if np.any(np.diff(ev.t) < 0):
            raise ValueError("events.t must be non-decreasing (sort the events first)")
        if ev.x.min() < 0 or ev.y.min() < 0:
            raise ValueError("events.x and events.y must be non-negative")
        if np.any((ev.p != 0) & (ev.p != 1)):
            raise ValueError("events.p must be 0 or 1")
        if np.abs(ev.t).max() > 9e9:
            raise ValueError("events.t must be below 9e9 s in magnitude (nanosecond integers)")
    with open(path, "ab" if append else "wb") as f:
        for i0 in range(0, n, _WRITE_CHUNK):
            f.write(_format_events(ev.t[i0:i0 + _WRITE_CHUNK], ev.x[i0:i0 + _WRITE_CHUNK],
                                   ev.y[i0:i0 + _WRITE_CHUNK], ev.p[i0:i0 + _WRITE_CHUNK]))


def _format_events(t: NDArray, x: NDArray, y: NDArray, p: NDArray) -> memoryview:
    """ECD lines ``t x y p\\n`` for one chunk (vectorised with pyarrow compute kernels)."""
    import pyarrow as pa
    import pyarrow.compute as pc

    ns = np.rint(t * 1e9).astype(np.int64)
    neg = ns < 0
    a = np.abs(ns)
    sec = pa.array(a // 1_000_000_000).cast(pa.string())
    frac = pc.utf8_lpad(pa.array(a % 1_000_000_000).cast(pa.string()), 9, "0")
    tstr = pc.binary_join_element_wise(sec, frac, ".")
    if neg.any():
        tstr = pc.binary_join_element_wise(pa.array(np.where(neg, "-", "")), tstr, "")
    line = pc.binary_join_element_wise(tstr, pa.array(x).cast(pa.string()),
                                       pa.array(y).cast(pa.string()),
                                       pa.array(p).cast(pa.string()), " ")
    line = pc.binary_join_element_wise(line, pa.scalar("\n"), "")
    if isinstance(line, pa.ChunkedArray):
        line = line.combine_chunks()
    # the character data of a string array is its strings back to back: the file's bytes
    offsets = np.frombuffer(line.buffers()[1], dtype=np.int32)[line.offset:line.offset + len(line) + 1]
    return memoryview(line.buffers()[2])[offsets[0]:offsets[-1]]

def read_calib(path: str | Path, width: int | None = 240, height: int | None = 180) -> PinholeCamera:
    """Read an ECD ``calib.txt``: one line ``fx fy cx cy k1 k2 p1 p2 k3``.

    Parameters
    ----------
    path : str or Path
        The calibration file. Blank lines and lines starting with ``#`` are ignored; exactly
        one other line must hold 9 numbers (or 4, ``fx fy cx cy``, for an undistorted camera)
        separated by whitespace.
    width, height : int or None
        Image size in pixels (the ECD's DAVIS240C: 240 x 180).

    Returns
    -------
    PinholeCamera
        ``K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``, ``dist = (k1, k2, p1, p2, k3)`` (OpenCV
        radial-tangential order), pixels with the origin at the centre of the top-left pixel.

    Raises
    ------
    FormatError
        Wrong number of values or lines, a value that is not a finite number, ``fx, fy <= 0``.
    """
    path = Path(path)
    rows = _text_lines(path)
    if not rows:
        raise FormatError(path, None, "no calibration line 'fx fy cx cy k1 k2 p1 p2 k3' found")
    if len(rows) > 1:
        raise FormatError(path, rows[1][0], "expected a single calibration line, found another")
    line, fields = rows[0]
    if len(fields) not in (4, 9):
        raise FormatError(path, line, f"expected 9 values 'fx fy cx cy k1 k2 p1 p2 k3' (or 4), "
                                      f"found {len(fields)}")
    names = ["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"]
    vals = [parse_float(path, line, nm, f) for nm, f in zip(names, fields)]
    if vals[0] <= 0 or vals[1] <= 0:
        raise FormatError(path, line, f"focal lengths must be positive, found fx={vals[0]}, "
                                      f"fy={vals[1]}")
    dist = vals[4:] if len(vals) == 9 else [0.0] * 5
    return PinholeCamera.from_params(vals[0], vals[1], vals[2], vals[3], width, height, dist)


def read_image_index(path: str | Path) -> tuple[NDArray[np.float64], list[Path]]:
    """Read an ECD ``images.txt``: ``t path`` per line.

    Parameters
    ----------
    path : str or Path
        The index file. Blank lines and lines starting with ``#`` are ignored; the image path is
        the rest of the line after the timestamp and whitespace (so it may contain spaces, but
        not leading or trailing ones).

    Returns
    -------
    times : ndarray, shape (N,)
        Frame timestamps (seconds), strictly increasing.
    paths : list of Path, length N
        Image files, resolved relative to the folder of ``path`` (not checked for existence).

    Raises
    ------
    FormatError
        A line without a path, a timestamp that is not a finite number, or timestamps that do
        not increase.
    """
    path = Path(path)
    base = path.resolve().parent
    data = path.read_bytes()
    if data.startswith(_BOM):
        data = data[len(_BOM):]
    times: list[float] = []
    paths: list[Path] = []
    for k, raw in enumerate(_LINE_SPLIT_RE.split(data), start=1):
        parts = raw.strip().split(None, 1)
        if not parts or parts[0].startswith(b"#"):
            continue
        if len(parts) != 2:
            raise FormatError(path, k, f"expected 't path', found {raw[:80]!r}")
        t = parse_float(path, k, "t", parts[0])
        if times and t <= times[-1]:
            raise FormatError(path, k, f"timestamps must increase: {t!r} after {times[-1]!r}")
        try:
            rel = parts[1].decode("utf-8")
        except UnicodeDecodeError:
            raise FormatError(path, k, "image path is not valid UTF-8") from None
        times.append(t)
        paths.append(base / rel)
    return np.array(times, dtype=np.float64), paths


def read_frame(path: str | Path) -> NDArray[np.uint8]:
    """Read one grayscale frame as uint8, shape (H, W) (OpenCV ``IMREAD_GRAYSCALE``).

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    FormatError
        If OpenCV cannot decode it.
    """
    import cv2

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"image not found: {path}")
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise FormatError(path, None, "OpenCV could not decode the image")
    return np.ascontiguousarray(img, dtype=np.uint8)
