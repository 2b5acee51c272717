"""Read rates of the camera event formats (AEDAT4, EVT2, EVT3, DAT, HDF5) and of the ECD text reader.

Run: ``python benchmarks/event_formats.py [--events 2000000] [--runs 3]``. Writes the same synthetic
events (640 x 480 sensor, about 1 M events/s, absolute microsecond clock) in every format into a
temporary folder with :func:`eventgeom.io.formats.write_event_file`, then prints per format the file
size, the median write time and the median read time and rate of :func:`read_event_file` (whole
file, and a 10 % time range in the middle), checking that every read returns the events written.
The machine may be shared: the CPU column shows how much of the wall time was this process.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from eventgeom.io import EventArray, read_events, write_events
from eventgeom.io.formats import read_event_file, write_event_file

W, H = 640, 480
FORMATS = [("aedat4", "rec.aedat4"), ("evt3", "rec.raw"), ("evt2", "rec2.raw"), ("dat", "rec.dat"),
           ("hdf5", "rec.h5")]


def synthetic_events(rng: np.random.Generator, n: int) -> EventArray:
    us = 1_700_000_000_000_000 + np.cumsum(rng.integers(0, 3, n))  # ~1 event per microsecond
    return EventArray(us / 1e6, rng.integers(0, W, n), rng.integers(0, H, n), rng.integers(0, 2, n))


def timed(f: Callable[[], Any], runs: int) -> tuple[Any, float, float]:
    """Result, median wall time and median CPU time over ``runs`` calls."""
    walls, cpus, out = [], [], None
    for _ in range(runs):
        w0, c0 = time.perf_counter(), time.process_time()
        out = f()
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    return out, statistics.median(walls), statistics.median(cpus)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--events", type=int, default=2_000_000)
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    ev = synthetic_events(np.random.default_rng(0), args.events)
    a, b = ev.t[0] + 0.45 * (ev.t[-1] - ev.t[0]), ev.t[0] + 0.55 * (ev.t[-1] - ev.t[0])
    part = ev.between(a, b)
    print(f"{len(ev)} events, {ev.t[-1] - ev.t[0]:.2f} s, {W} x {H}; medians of {args.runs} runs")
    print(f"{'format':<8} {'MB':>7} {'write s':>8} {'read s':>8} {'cpu s':>7} {'Mev/s':>7} "
          f"{'range s':>8} {'Mev/s':>7}")
    with tempfile.TemporaryDirectory() as tmp:
        for fmt, name in FORMATS:
            path = Path(tmp) / name
            _, tw, _ = timed(lambda p=path, f=fmt: write_event_file(p, ev, width=W, height=H, format=f), 1)
            got, tr, cr = timed(lambda p=path, f=fmt: read_event_file(p, format=f), args.runs)
            sub, ts, _ = timed(lambda p=path, f=fmt: read_event_file(p, format=f, t_start=a, t_end=b), args.runs)
            assert got == ev and sub == part, fmt
            print(f"{fmt:<8} {path.stat().st_size / 1e6:7.1f} {tw:8.3f} {tr:8.3f} {cr:7.3f} {len(ev) / tr / 1e6:7.2f} "
                  f"{ts:8.3f} {len(part) / ts / 1e6:7.2f}")
        txt = Path(tmp) / "events.txt"
        rel = EventArray(ev.t - np.floor(ev.t[0]), ev.x, ev.y, ev.p)  # ECD-like clock from 0
        _, tw, _ = timed(lambda: write_events(txt, rel), 1)
        got, tr, cr = timed(lambda: read_events(txt), args.runs)
        assert len(got) == len(ev)
        print(f"{'ecd txt':<8} {txt.stat().st_size / 1e6:7.1f} {tw:8.3f} {tr:8.3f} {cr:7.3f} "
              f"{len(ev) / tr / 1e6:7.2f}")


if __name__ == "__main__":
    main()
