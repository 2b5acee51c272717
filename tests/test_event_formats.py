"""Camera event files: round trips through the writers, detection, time ranges, and clear errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from eventgeom import data_dir
from eventgeom.io import FormatError, read_events
from eventgeom.io.events import EventArray
from eventgeom.io.formats import (
    EventFileInfo,
    detect_event_format,
    event_file_info,
    read_aedat4,
    read_dat,
    read_event_file,
    read_evt,
    read_hdf5,
    write_event_file,
)

pytest.importorskip("faery")
h5py = pytest.importorskip("h5py")

W, H = 640, 480
# (file name, format the writer is asked for, format the detector must report)
CASES = [("rec.aedat4", None, "aedat4"), ("rec.raw", None, "evt3"), ("rec2.raw", "evt2", "evt2"),
         ("rec.dat", None, "dat"), ("rec.h5", None, "hdf5"), ("events.txt", None, "ecd")]


def _events(seed: int, n: int = 20_000, t0_us: int = 1_650_000_000_000_000) -> EventArray:
    """Sorted events on a W x H sensor with integer-microsecond times on an absolute (Unix) clock."""
    rng = np.random.default_rng(seed)
    us = t0_us + np.sort(rng.integers(0, 4_000_000, n))
    return EventArray(us / 1e6, rng.integers(0, W, n), rng.integers(0, H, n), rng.integers(0, 2, n))


def _clock(detected: str) -> int:
    """Start of the test clock in microseconds: Unix time, or 1 s for ECD text (its writer rounds
    ``t * 1e9`` in float64, exact only for clocks below ~1e7 s, as the ECD's own)."""
    return 1_000_000 if detected == "ecd" else 1_650_000_000_000_000


@pytest.mark.parametrize(("name", "fmt", "detected"), CASES)
def test_round_trip_is_identical(tmp_path: Path, name: str, fmt: str | None, detected: str) -> None:
    ev = _events(1, t0_us=_clock(detected))
    path = write_event_file(tmp_path / name, ev, width=W, height=H, format=fmt)
    assert detect_event_format(path) == detected
    back = read_event_file(path)
    # identical arrays, times included: whole microseconds survive us -> s -> us exactly
    assert len(back) == len(ev)
    for k in "txyp":
        np.testing.assert_array_equal(getattr(back, k), getattr(ev, k), err_msg=k)
    assert back.t[0] >= _clock(detected) / 1e6  # absolute seconds, the header's t0 / t_offset restored


@pytest.mark.parametrize(("name", "fmt", "detected"), CASES)
def test_time_range_matches_between(tmp_path: Path, name: str, fmt: str | None, detected: str) -> None:
    ev = _events(2, t0_us=_clock(detected))
    path = write_event_file(tmp_path / name, ev, width=W, height=H, format=fmt)
    rng = np.random.default_rng(3)
    for _ in range(3):
        a, b = np.sort(rng.uniform(ev.t[0] - 0.5, ev.t[-1] + 0.5, 2))
        got = read_event_file(path, format=detected, t_start=a, t_end=b)
        assert got == ev.between(a, b)
    assert read_event_file(path, t_start=ev.t[-1] + 1.0) == EventArray.empty()


@pytest.mark.parametrize(("name", "fmt", "detected"), CASES[:4])
def test_info_reports_sensor_size(tmp_path: Path, name: str, fmt: str | None, detected: str) -> None:
    path = write_event_file(tmp_path / name, _events(4, n=100), width=W, height=H, format=fmt)
    assert event_file_info(path) == EventFileInfo(detected, W, H)


def test_detection_uses_content_not_extension(tmp_path: Path) -> None:
    ev = _events(5, n=500)
    path = write_event_file(tmp_path / "x.aedat4", ev, width=W, height=H)
    moved = path.rename(tmp_path / "x.bin")
    assert detect_event_format(moved) == "aedat4"
    assert read_event_file(moved) == ev


def test_empty_recording_round_trips(tmp_path: Path) -> None:
    for name in ("e.raw", "e.h5", "e.aedat4"):
        path = write_event_file(tmp_path / name, EventArray.empty(), width=W, height=H)
        assert len(read_event_file(path)) == 0


def test_truncated_evt3_raises(tmp_path: Path) -> None:
    path = write_event_file(tmp_path / "rec.raw", _events(6), width=W, height=H)
    data = path.read_bytes()
    cut = tmp_path / "cut.raw"
    cut.write_bytes(data[:-1])  # half of the last 16-bit word
    with pytest.raises(FormatError, match="truncated evt3"):
        read_event_file(cut)
    with pytest.raises(FormatError, match="truncated evt3"):
        read_evt(cut)


def test_truncated_evt2_and_dat_raise(tmp_path: Path) -> None:
    ev = _events(7)
    for name, fmt, reader, cut_bytes in (("a.raw", "evt2", read_evt, 2), ("a.dat", None, read_dat, 3)):
        path = write_event_file(tmp_path / name, ev, width=W, height=H, format=fmt)
        path.write_bytes(path.read_bytes()[:-cut_bytes])
        with pytest.raises(FormatError, match="truncated"):
            reader(path)


def test_truncated_aedat4_raises(tmp_path: Path) -> None:
    path = write_event_file(tmp_path / "rec.aedat4", _events(8), width=W, height=H)
    data = path.read_bytes()
    (tmp_path / "cut.aedat4").write_bytes(data[: len(data) // 2])  # inside the event packets
    with pytest.raises(FormatError, match="aedat4 decoder failed"):
        read_event_file(tmp_path / "cut.aedat4")


def test_text_file_named_aedat4_raises(tmp_path: Path) -> None:
    path = tmp_path / "notes.aedat4"
    path.write_text("0.1 10 20 1\n0.2 11 21 0\n")
    with pytest.raises(FormatError, match="AEDAT4"):
        read_aedat4(path)
    with pytest.raises(FormatError, match="aedat4"):
        read_event_file(path)


def test_text_file_named_raw_raises(tmp_path: Path) -> None:
    path = tmp_path / "notes.raw"
    path.write_text("% not a camera header\nhello\n")
    with pytest.raises(FormatError, match="EVT version"):
        read_event_file(path)
    (tmp_path / "plain.raw").write_text("hello\n")
    with pytest.raises(FormatError, match="no '%' header"):
        read_event_file(tmp_path / "plain.raw")


def test_hdf5_without_events_x_raises(tmp_path: Path) -> None:
    path = tmp_path / "bad.h5"
    with h5py.File(path, "w") as f:
        g = f.create_group("events")
        for k in "ytp":
            g.create_dataset(k, data=np.zeros(3, np.uint16))
    with pytest.raises(FormatError, match="events/x"):
        read_event_file(path)
    with h5py.File(tmp_path / "nogroup.h5", "w") as f:
        f.create_dataset("t", data=np.zeros(3))
    with pytest.raises(FormatError, match="no group 'events'"):
        read_hdf5(tmp_path / "nogroup.h5")


def test_hdf5_not_hdf5_and_truncated(tmp_path: Path) -> None:
    (tmp_path / "text.h5").write_text("hello\n")
    with pytest.raises(FormatError, match="not an HDF5"):
        read_hdf5(tmp_path / "text.h5")
    path = write_event_file(tmp_path / "rec.h5", _events(9), width=W, height=H)
    data = path.read_bytes()
    (tmp_path / "cut.h5").write_bytes(data[: len(data) // 2])
    with pytest.raises(FormatError):
        read_event_file(tmp_path / "cut.h5")


def test_dsec_layout_t_offset_and_signed_polarity(tmp_path: Path) -> None:
    """A file written as DSEC does (uint32 t relative to t_offset, ms_to_idx) and another with p in {-1, 1}."""
    rng = np.random.default_rng(10)
    n = 5000
    t_rel = np.sort(rng.integers(0, 2_000_000, n)).astype(np.uint32)
    off = 51_648_500_000
    x, y = rng.integers(0, W, n).astype(np.uint16), rng.integers(0, H, n).astype(np.uint16)
    p = rng.integers(0, 2, n).astype(np.uint8)
    ms_to_idx = np.searchsorted(t_rel, np.arange(2001) * 1000, side="left").astype(np.uint64)
    path = tmp_path / "events.h5"
    with h5py.File(path, "w") as f:
        for k, v in zip("txyp", (t_rel, x, y, p)):
            f.create_dataset(f"events/{k}", data=v, compression="lzf")
        f.create_dataset("t_offset", data=np.int64(off))
        f.create_dataset("ms_to_idx", data=ms_to_idx)
    ev = read_event_file(path)
    np.testing.assert_array_equal(ev.t, (t_rel.astype(np.int64) + off) / 1e6)
    np.testing.assert_array_equal(ev.p, p)
    a, b = (off + 700_300) / 1e6, (off + 1_200_001) / 1e6  # not on millisecond boundaries
    assert read_event_file(path, t_start=a, t_end=b) == ev.between(a, b)
    with h5py.File(path, "a") as f:
        del f["events/p"]
        f.create_dataset("events/p", data=np.where(p > 0, 1, -1).astype(np.int8))
    np.testing.assert_array_equal(read_hdf5(path).p, p)


def test_writer_checks_its_input(tmp_path: Path) -> None:
    ev = _events(11, n=50)
    with pytest.raises(ValueError, match="inside 100 x 100"):
        write_event_file(tmp_path / "a.raw", ev, width=100, height=100)
    with pytest.raises(ValueError, match="format must be"):
        write_event_file(tmp_path / "a.bag", ev, width=W, height=H)
    with pytest.raises(ValueError, match="format must be one of"):
        read_event_file(write_event_file(tmp_path / "a.raw", ev, width=W, height=H), format="bag")
    with pytest.raises(FileNotFoundError):
        read_event_file(tmp_path / "missing.raw")


@pytest.mark.parametrize("name", ["real.aedat4", "real.raw", "real.dat", "real.h5"])
def test_real_events_survive_every_format(tmp_path: Path, name: str) -> None:
    """The shipped real DAVIS240C events (ns clock) come back rounded to whole microseconds, x/y/p identical."""
    src = data_dir() / "ecd_shapes_rotation" / "events.txt"
    if not src.is_file():
        pytest.skip(f"real recording not found at {src}")
    ev = read_events(src, width=240, height=180)
    path = write_event_file(tmp_path / name, ev, width=240, height=180)
    back = read_event_file(path)
    for k in "xyp":
        np.testing.assert_array_equal(getattr(back, k), getattr(ev, k), err_msg=k)
    np.testing.assert_array_equal(back.t, np.rint(ev.t * 1e6) / 1e6)
    assert np.abs(back.t - ev.t).max() <= 0.5e-6 + 1e-12  # rounding to the microsecond, nothing more
