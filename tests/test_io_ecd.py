"""ECD readers and writers: round trips, the shipped recording, malformed input, fuzzing."""

from __future__ import annotations

import re
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from eventgeom.io import (
    EventArray,
    FormatError,
    load_ecd,
    read_calib,
    read_events,
    read_frame,
    read_image_index,
    write_events,
)
from eventgeom.io import ecd as ecd_mod
from eventgeom.paths import DataNotFoundError, dataset_dir

from .fuzzing import garble


def random_events(rng: np.random.Generator, n: int, width: int = 240, height: int = 180) -> EventArray:
    """Sorted events with timestamps on the nanosecond grid (they round-trip exactly)."""
    ns = np.cumsum(rng.integers(0, 5000, n)) + int(rng.integers(0, 10**9))
    return EventArray(ns / 1e9, rng.integers(0, width, n), rng.integers(0, height, n),
                      rng.integers(0, 2, n))


def shipped() -> Path:
    try:
        return dataset_dir("ecd_shapes_rotation")
    except DataNotFoundError as e:
        pytest.skip(str(e))


# ------------------------------------------------------------------------- reference parser
# An independent reading of the grammar documented in eventgeom.io.ecd (whole-line regex).
_REF_LINE = re.compile(rb"\t*(?P<t>[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?)\t* "
                       rb"\t*(?P<x>-?[0-9]+)\t* \t*(?P<y>-?[0-9]+)\t* \t*(?P<p>-?[0-9]+)\t*")


class RefError(Exception):
    def __init__(self, line: int) -> None:
        self.line = line


def reference_parse(data: bytes, width: int | None, height: int | None,
                    t_end: float | None = None) -> np.ndarray:
    """Rows ``(t, x, y, p)`` as float64 (K, 4), or RefError(line). Stops after a row t >= t_end."""
    if data[:3] == b"\xef\xbb\xbf":
        data = data[3:]
    lines: list[bytes] = []
    cur = 0
    i = 0
    while i < len(data):  # explicit scan for LF, CRLF and CR
        c = data[i:i + 1]
        if c == b"\n" or c == b"\r":
            lines.append(data[cur:i])
            if data[i:i + 2] == b"\r\n":
                i += 1
            cur = i + 1
        i += 1
    if cur < len(data):
        lines.append(data[cur:])
    rows = []
    last = None
    for k, line in enumerate(lines, start=1):
        m = _REF_LINE.fullmatch(line)
        if m is None:
            raise RefError(k)
        t, x, y, p = float(m["t"]), int(m["x"]), int(m["y"]), int(m["p"])
        if t != t or t in (float("inf"), float("-inf")):
            raise RefError(k)
        if x < 0 or y < 0 or x >= (width or 2**31) or y >= (height or 2**31) or p not in (0, 1):
            raise RefError(k)
        if last is not None and t < last:
            raise RefError(k)
        last = t
        rows.append((t, x, y, p))
        if t_end is not None and t >= t_end:
            break
    return np.array(rows, dtype=np.float64).reshape(-1, 4)


def as_rows(ev: EventArray) -> np.ndarray:
    return np.stack([ev.t, ev.x, ev.y, ev.p], axis=1).astype(np.float64).reshape(-1, 4)


# ------------------------------------------------------------------------- EventArray, writer
def test_event_array_basics():
    rng = np.random.default_rng(0)
    ev = random_events(rng, 50)
    assert len(ev) == 50
    assert ev.t.dtype == np.float64 and ev.x.dtype == np.int32 and ev.p.dtype == np.int8
    assert ev.xy.shape == (50, 2) and ev.xy.dtype == np.float64
    np.testing.assert_array_equal(ev.xy[:, 1], ev.y)
    sub = ev.select(ev.p == 1)
    assert len(sub) == int(np.sum(ev.p == 1)) and np.all(sub.p == 1)
    assert ev.select(np.array([3, 1])).t.tolist() == [ev.t[3], ev.t[1]]
    with pytest.raises(ValueError, match="shape"):
        EventArray(np.zeros(3), np.zeros(2), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="integers"):
        EventArray(np.zeros(1), np.array([0.5]), np.zeros(1), np.zeros(1))
    with pytest.raises(ValueError, match="mask"):
        ev.select(np.ones(3, bool))
    assert len(EventArray.empty()) == 0


def test_write_read_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    ev = random_events(rng, 5000)
    path = tmp_path / "events.txt"
    write_events(path, ev)
    text = path.read_text()
    assert text.endswith("\n") and text.count("\n") == 5000
    first = text.split("\n", 1)[0].split(" ")
    assert len(first) == 4 and len(first[0].split(".")[1]) == 9  # 9 decimals, as the ECD
    back = read_events(path, width=240, height=180)
    assert back == ev  # exact: t = k / 1e9 reads back bit for bit


def test_write_rounds_to_nanoseconds_and_rejects_bad_events(tmp_path):
    path = tmp_path / "e.txt"
    ev = EventArray(np.array([0.1234567894, 1.0000000006, 2.5]), np.array([0, 1, 2]),
                    np.array([3, 4, 5]), np.array([1, 0, 1]))
    write_events(path, ev)
    assert path.read_text().split("\n")[:3] == ["0.123456789 0 3 1", "1.000000001 1 4 0",
                                                "2.500000000 2 5 1"]
    write_events(path, EventArray.empty())
    assert path.read_bytes() == b"" and len(read_events(path)) == 0
    bad = [EventArray(np.array([1.0, 0.5]), np.zeros(2), np.zeros(2), np.zeros(2)),
           EventArray(np.array([np.nan]), np.zeros(1), np.zeros(1), np.zeros(1)),
           EventArray(np.array([0.0]), np.array([-1]), np.zeros(1), np.zeros(1)),
           EventArray(np.array([0.0]), np.zeros(1), np.zeros(1), np.array([2]))]
    for b in bad:
        with pytest.raises(ValueError):
            write_events(path, b)


def test_write_in_chunks_and_append(tmp_path):
    rng = np.random.default_rng(5)
    ev = random_events(rng, 1000)
    path = tmp_path / "e.txt"
    with mock.patch.object(ecd_mod, "_WRITE_CHUNK", 64):
        write_events(path, ev)
    assert read_events(path) == ev
    write_events(path, ev.select(np.arange(400)))
    write_events(path, ev.select(np.arange(400, 1000)), append=True)
    write_events(path, EventArray.empty(), append=True)
    assert read_events(path) == ev


def test_negative_timestamps_round_trip(tmp_path):
    ev = EventArray(np.array([-1.5, -0.000000001, 0.0, 3.0]), np.arange(4), np.arange(4),
                    np.array([0, 1, 0, 1]))
    write_events(tmp_path / "e.txt", ev)
    assert (tmp_path / "e.txt").read_text().split("\n")[1] == "-0.000000001 1 1 1"
    assert read_events(tmp_path / "e.txt") == ev


# ------------------------------------------------------------------------- accepted variants
@pytest.mark.parametrize("data, n", [
    (b"", 0),
    (b"\xef\xbb\xbf", 0),
    (b"0.5 1 2 1", 1),                              # no trailing newline
    (b"0.5 1 2 1\n0.6 3 4 0\n", 2),
    (b"0.5 1 2 1\r\n0.6 3 4 0\r\n", 2),              # CRLF
    (b"0.5 1 2 1\r0.6 3 4 0", 2),                    # CR
    (b"\xef\xbb\xbf0.5 1 2 1\n", 1),                 # byte-order mark
    (b"5e-1 01 2 1\n.6 3 4 -0\n6. 3 4 0\n", 3),      # number spellings of the grammar
    (b"0.5 1 2 1\n0.5 3 4 0\n", 2),                  # equal timestamps are allowed
    (b"\t0.5 1\t \t2 1\t\n", 1),                     # tabs at field edges are trimmed
])
def test_accepted_variants(tmp_path, data, n):
    path = tmp_path / "e.txt"
    path.write_bytes(data)
    ev = read_events(path, width=240, height=180)
    assert len(ev) == n
    np.testing.assert_array_equal(as_rows(ev), reference_parse(data, 240, 180))


# ------------------------------------------------------------------------- malformed input
GOOD = b"0.1 10 20 1\n0.2 11 21 0\n"


@pytest.mark.parametrize("tail, line, pattern", [
    (b"0.3 12 22", 3, "expected 4 fields"),                      # too few columns
    (b"0.3 12 22 1 7", 3, "expected 4 fields"),                  # too many columns
    (b"0.3 12 22 1 ", 3, "expected 4 fields"),                   # trailing blank
    (b"0.3\t12 22 1", 3, "expected 4 fields"),                   # tab as separator
    (b"\n0.3 12 22 1", 3, "empty line"),                         # blank line
    (b"0.3 1x 22 1", 3, "x is not an integer"),                  # garbage in a field
    (b"0.3 12.0 22 1", 3, "x is not an integer"),
    (b"0,3 12 22 1", 3, "t is not a decimal number"),
    (b"nan 12 22 1", 3, "t must be a finite number"),
    (b"1e999 12 22 1", 3, "t must be a finite number"),
    (b"0.15 12 22 1", 3, "timestamps must not decrease"),        # non-monotonic
    (b"0.3 240 22 1", 3, "x must be an integer in \\[0, 240\\)"),  # outside the sensor
    (b"0.3 12 180 1", 3, "y must be an integer in \\[0, 180\\)"),
    (b"0.3 -1 22 1", 3, "x must be"),
    (b"0.3 12 22 2", 3, "polarity must be 0 or 1"),
    (b"0.3 12 22 -1", 3, "polarity must be 0 or 1"),
    (b"0.3 12 22 300", 3, "polarity must be 0 or 1"),
    (b"0.3 99999999999 22 1", 3, "x must be"),
    (b"0.3 12 22 1\n0.4 1 2 1\n\n", 5, "empty line"),             # trailing blank line
])
@pytest.mark.parametrize("ranged", [False, True])
def test_malformed_names_file_and_line(tmp_path, tail, line, pattern, ranged):
    path = tmp_path / "events.txt"
    path.write_bytes(GOOD + tail)
    kw = dict(t_start=0.0, t_end=10.0) if ranged else {}
    with pytest.raises(FormatError, match=pattern) as info:
        read_events(path, width=240, height=180, **kw)
    err = info.value
    assert isinstance(err, ValueError)
    assert err.line == line and err.path == path
    assert str(path) in str(err) and f"line {line}" in str(err)


def test_coordinates_checked_only_against_given_size(tmp_path):
    path = tmp_path / "e.txt"
    path.write_bytes(b"0.1 500 400 1\n")
    assert read_events(path).x.tolist() == [500]
    with pytest.raises(FormatError, match="width 240"):
        read_events(path, width=240)
    with pytest.raises(FormatError, match="height 180"):
        read_events(path, height=180)


def test_bad_arguments(tmp_path):
    path = tmp_path / "e.txt"
    path.write_bytes(GOOD)
    with pytest.raises(ValueError, match="t_end must be >= t_start"):
        read_events(path, 1.0, 0.5)
    with pytest.raises(ValueError, match="width"):
        read_events(path, width=0)
    with pytest.raises(FileNotFoundError):
        read_events(tmp_path / "missing.txt")


def test_format_error_pickles():
    import pickle

    e = FormatError("a/b.txt", 7, "bad")
    e2 = pickle.loads(pickle.dumps(e))
    assert (e2.path, e2.line, e2.reason, str(e2)) == (e.path, 7, "bad", str(e))


# ------------------------------------------------------------------------- time ranges, blocks
@pytest.mark.parametrize("block", [None, 1 << 10])
def test_time_range_equals_filtered_full_read(tmp_path, block):
    rng = np.random.default_rng(2)
    ev = random_events(rng, 3000)
    path = tmp_path / "e.txt"
    write_events(path, ev)
    t0, t1 = ev.t[0], ev.t[-1]
    cases = [(None, None), (t0, None), (None, t1), (ev.t[100], ev.t[2000]), (t1 + 1, None),
             (None, t0), (t0 - 5, t0 - 1), (ev.t[500], ev.t[500]), (ev.t[2999], t1 + 1)]
    patch = mock.patch.object(ecd_mod, "_BLOCK_BYTES", block or ecd_mod._BLOCK_BYTES)
    with patch:
        for a, b in cases:
            got = read_events(path, a, b, 240, 180)
            assert got == ev.between(a, b), (a, b)


def test_errors_in_later_blocks_and_across_block_boundaries(tmp_path):
    rng = np.random.default_rng(3)
    ev = random_events(rng, 2000)
    path = tmp_path / "e.txt"
    write_events(path, ev)
    lines = path.read_bytes().split(b"\n")
    with mock.patch.object(ecd_mod, "_BLOCK_BYTES", 1 << 10):  # about 50 lines per block
        for k in (1, 49, 50, 51, 777, 1999):  # 0-based line index to break
            for bad in (b"garbage", lines[k - 1] if k else b"x", b"0.0 1 1 1"):
                broken = lines.copy()
                broken[k] = bad
                path.write_bytes(b"\n".join(broken))
                try:
                    reference_parse(path.read_bytes(), 240, 180)
                    continue  # the substitution happened to be valid (e.g. a repeated line)
                except RefError as r:
                    want = r.line
                with pytest.raises(FormatError) as info:
                    read_events(path, width=240, height=180)
                assert info.value.line == want
                # a range that ends well before the broken line still reads
                if k > 600:
                    got = read_events(path, None, ev.t[100], 240, 180)
                    assert got == ev.between(None, ev.t[100])


# ------------------------------------------------------------------------- fuzzing
ALPHABET = list(b"0123456789 .-+eE\n\r\tnaix,#\x00\xff") + [0xEF, 0xBB, 0xBF]


def base_file(seed: int, n: int) -> bytes:
    """``n`` valid lines on a 24 x 18 sensor, t from 1 s, about 2.5 us apart."""
    rng = np.random.default_rng(seed)
    ns = 10**9 + np.cumsum(rng.integers(0, 5000, n))
    ev = EventArray(ns / 1e9, rng.integers(0, 24, n), rng.integers(0, 18, n), rng.integers(0, 2, n))
    lines = [f"{t:.9f} {x} {y} {p}" for t, x, y, p in zip(ev.t, ev.x, ev.y, ev.p)]
    return ("\n".join(lines) + ("\n" if seed % 2 else "")).encode()


@st.composite
def garbled(draw: st.DrawFn) -> bytes:
    base = base_file(draw(st.integers(0, 10**6)), draw(st.integers(0, 12)))
    return draw(garble(base, ALPHABET))


def check_against_reference(path: Path, data: bytes, size: int | None) -> None:
    path.write_bytes(data)
    try:
        want = reference_parse(data, size, size)
    except RefError as r:
        with pytest.raises(FormatError) as info:
            read_events(path, width=size, height=size)
        assert info.value.line == r.line, (data, info.value)
        return
    got = read_events(path, width=size, height=size)  # any other exception fails the test
    np.testing.assert_array_equal(as_rows(got), want)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=garbled(), size=st.sampled_from([None, 24, 20]), block=st.sampled_from([0, 1 << 6]))
def test_fuzz_read_events_matches_reference(tmp_path, data, size, block):
    """Whole-file reads (one block, or 64-byte blocks when locating an error): FormatError at
    the reference's line, or exactly the reference's events."""
    with mock.patch.object(ecd_mod, "_BLOCK_BYTES", block or ecd_mod._BLOCK_BYTES):
        check_against_reference(tmp_path / "fuzz.txt", data, size)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=garbled(), frac=st.floats(0.0, 1.2), block=st.sampled_from([1 << 6, 1 << 8]))
def test_fuzz_read_events_time_range(tmp_path, data, frac, block):
    """Ranged reads in small blocks: the reference's answer, or FormatError; a range may be read
    although a line after it is broken (documented), but then the answer is still exact."""
    path = tmp_path / "fuzz.txt"
    path.write_bytes(data)
    t_end = 1.0 + frac * 3e-5  # base files start at 1 s, events about 2.5 us apart
    t_start = t_end - 1.5e-5
    try:
        want = reference_parse(data, None, None, t_end=t_end)  # stops after a row t >= t_end
        ref_line = None
    except RefError as r:
        want, ref_line = None, r.line
    with mock.patch.object(ecd_mod, "_BLOCK_BYTES", block):
        try:
            got = read_events(path, t_start, t_end)
        except FormatError as e:
            if want is None:
                assert e.line == ref_line
            else:  # a broken line after the range, inside the block that crossed t_end
                assert want.size and want[-1, 0] >= t_end and e.line > len(want)
            return
    if want is None:
        # accepted only if the lines before the broken one already reached t_end
        lines = re.split(rb"\r\n|\r|\n", data)[:ref_line - 1]
        want = reference_parse(b"\n".join(lines), None, None)
        assert want.size and want[:, 0].max() >= t_end
    sel = want[(want[:, 0] >= t_start) & (want[:, 0] < t_end)]
    np.testing.assert_array_equal(as_rows(got), sel)


def test_fuzz_reference_parser_agrees_with_package_parser(tmp_path):
    """The package's own slow parser (error locator) against the test's reference."""
    rng = np.random.default_rng(4)
    path = tmp_path / "f.txt"
    for _ in range(200):
        data = bytearray(base_file(int(rng.integers(10**6)), 6))
        for _ in range(2):
            if data:
                data[int(rng.integers(len(data)))] = int(rng.choice(ALPHABET))
        path.write_bytes(bytes(data))
        try:
            want = reference_parse(bytes(data), 24, 18)
        except RefError as r:
            with pytest.raises(FormatError) as info:
                ecd_mod._parse_events_python(path, 24, 18, None)
            assert info.value.line == r.line
            continue
        got = ecd_mod._parse_events_python(path, 24, 18, None)
        np.testing.assert_array_equal(np.stack(got, axis=1).astype(float).reshape(-1, 4), want)


# ------------------------------------------------------------------------- calib, images
def test_read_calib(tmp_path):
    p = tmp_path / "calib.txt"
    p.write_text("# comment\n200.5 199.5 120 90 -0.3 0.1 0.001 -0.002 0.01\n\n")
    cam = read_calib(p)
    assert (cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height) == (200.5, 199.5, 120, 90, 240, 180)
    np.testing.assert_array_equal(cam.dist, [-0.3, 0.1, 0.001, -0.002, 0.01])
    p.write_text("100 100 50 40")
    cam = read_calib(p, width=None, height=None)
    assert cam.width is None and np.all(cam.dist == 0)


@pytest.mark.parametrize("text, line, pattern", [
    ("", None, "no calibration line"),
    ("1 2 3 4 5\n", 1, "expected 9 values"),
    ("\n1 2 3 4 5 6 7 8 x\n", 2, "k3 is not a decimal number"),
    ("1 2 3 4 5 6 7 8 inf\n", 1, "k3 is not a decimal number"),
    ("0 2 3 4 5 6 7 8 9\n", 1, "focal lengths must be positive"),
    ("1 2 3 4 5 6 7 8 9\n1 2 3 4\n", 2, "single calibration line"),
])
def test_read_calib_malformed(tmp_path, text, line, pattern):
    p = tmp_path / "calib.txt"
    p.write_text(text)
    with pytest.raises(FormatError, match=pattern) as info:
        read_calib(p)
    assert info.value.line == line and str(p) in str(info.value)


def test_read_image_index(tmp_path):
    p = tmp_path / "images.txt"
    p.write_text("0.1 images/a.png\n0.2 images/b c.png\r\n")
    times, paths = read_image_index(p)
    assert times.tolist() == [0.1, 0.2]
    assert paths == [tmp_path / "images/a.png", tmp_path / "images/b c.png"]
    for text, line in (("0.1 a.png\n0.1 b.png\n", 2), ("0.1\n", 1), ("x a.png\n", 1)):
        p.write_text(text)
        with pytest.raises(FormatError) as info:
            read_image_index(p)
        assert info.value.line == line


def test_read_frame_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_frame(tmp_path / "none.png")
    (tmp_path / "bad.png").write_bytes(b"not a png")
    with pytest.raises(FormatError, match="decode"):
        read_frame(tmp_path / "bad.png")


# ------------------------------------------------------------------------- the shipped recording
def test_shipped_events():
    folder = shipped()
    raw = (folder / "events.txt").read_bytes()
    assert not raw.endswith(b"\n")  # the case the reader must handle
    ev = read_events(folder / "events.txt", width=240, height=180)
    assert len(ev) == 9058
    assert (ev.t[0], ev.x[0], ev.y[0], ev.p[0]) == (0.0, 33, 39, 1)
    assert ev.t[-1] == pytest.approx(0.499973001, abs=1e-12)
    assert np.all(np.diff(ev.t) >= 0) and set(np.unique(ev.p).tolist()) == {0, 1}
    assert ev.x.max() <= 239 and ev.y.max() <= 179
    np.testing.assert_array_equal(as_rows(ev), reference_parse(raw, 240, 180))
    part = read_events(folder / "events.txt", 0.1, 0.2)
    assert part == ev.between(0.1, 0.2) and 0 < len(part) < len(ev)


def test_shipped_recording_bundle():
    folder = shipped()
    rec = load_ecd(folder)
    assert len(rec.events) == 9058 and len(rec.trajectory) == 11883
    assert len(rec.image_times) == len(rec.image_paths) == 1357
    assert all(p.is_file() for p in rec.image_paths[:: 100])
    assert rec.image_paths[0] == folder / "images" / "frame_00000000.png"
    cam = rec.camera
    assert (cam.width, cam.height) == (240, 180)
    assert cam.fx == pytest.approx(199.092366542) and cam.dist[0] == pytest.approx(-0.368436311798)
    img = rec.frame(0)
    assert img.shape == (180, 240) and img.dtype == np.uint8
    # README fact: frames are dim, peak brightness about 113/255
    assert 60 < int(img.max()) < 200
    assert load_ecd().folder == folder


def test_recording_with_camera_offset_replaces_only_the_trajectory(tmp_path):
    from eventgeom import PinholeCamera
    from eventgeom.io import EcdRecording, Trajectory

    ts = np.linspace(0.0, 1.0, 11)
    traj = Trajectory(ts, np.column_stack([ts, 0 * ts, 0 * ts]), np.tile([0.0, 0.0, 0.0, 1.0], (11, 1)))
    rec = EcdRecording(tmp_path, PinholeCamera.from_params(200, 200, 120, 90, 240, 180), EventArray.empty(),
                       traj, np.zeros(0), [])
    off = rec.with_camera_offset([0.0, 0.01, 0.0])
    assert off.camera is rec.camera and off.events is rec.events and off.folder == rec.folder
    np.testing.assert_allclose(off.trajectory.poses_at([0.5])[1], traj.poses_at([0.5])[1] - [0.0, 0.01, 0.0])
    np.testing.assert_array_equal(rec.trajectory.camera_offset, np.zeros(3))  # rec itself unchanged


def test_hexadecimal_integers_are_rejected(tmp_path):
    """pyarrow reads ``0x15`` as 21; the ECD grammar has decimal integers only (found by the fuzz test)."""
    p = tmp_path / "hex.txt"
    p.write_bytes(b"1.0 5 9 0\n1.000004253 0x15 9 0\n")
    with pytest.raises(FormatError, match="line 2"):
        read_events(p)
    p.write_bytes(b"1.0 5 9 0\n2.0 6 9 0\n3.0 0x15 9 0\n")
    assert len(read_events(p, t_end=1.5)) == 1  # a read that stops before the bad row still reads
    p.write_bytes(b"1.0 5 9 0\n2.0 0X15 9 1\n")
    with pytest.raises(FormatError, match="line 2"):
        read_events(p)
