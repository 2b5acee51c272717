"""Throughput of the ECD event reader and writer on a generated file.

Run: ``python benchmarks/io_read.py [--events 5000000] [--runs 5]``. Writes a synthetic
``events.txt`` (DAVIS240C-sized, sorted timestamps with 9 decimals, as in the ECD) into a temporary
folder, then prints the median over ``--runs`` of the wall time and the rate of

* ``read_events`` on the whole file (validated, target >= 2e6 events/s);
* ``read_events`` with a time range at the start, in the middle and at the end of the file
  (rate counted over the lines actually parsed, and over the events returned);
* ``write_events`` on the same events;
* the error path: a garbled last line, reported as ``FormatError`` with its line number;
* for scale, ``pandas.read_csv(engine="c")`` without any validation.

The machine may be shared: the CPU-time column shows how much of the wall time was this process.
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

from eventgeom.io import EventArray, FormatError, read_events, write_events

TARGET = 2e6  # events per second


def synthetic_events(rng: np.random.Generator, n: int) -> EventArray:
    """``n`` sorted events on a 240 x 180 sensor at about 1 million events per second."""
    ns = np.cumsum(rng.integers(0, 2000, n))  # integer nanoseconds, mean 1 us apart
    return EventArray(ns / 1e9, rng.integers(0, 240, n), rng.integers(0, 180, n),
                      rng.integers(0, 2, n))


def median_time(f: Callable[[], Any], runs: int) -> tuple[float, float, Any]:
    """Median wall time, median CPU time of this process (all threads) and the last result."""
    out = f()  # warm-up (page cache, imports)
    wall, cpu = [], []
    for _ in range(runs):
        t0, c0 = time.perf_counter(), time.process_time()
        out = f()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), statistics.median(cpu), out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--events", type=int, default=5_000_000)
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    ev = synthetic_events(rng, args.events)
    t0, t1 = float(ev.t[0]), float(ev.t[-1])
    span = t1 - t0
    rows: list[tuple[str, int, int, float, float]] = []  # name, lines, returned, wall s, cpu s
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "events.txt"
        dt, ct, _ = median_time(lambda: write_events(path, ev), max(1, args.runs // 2))
        size_mb = path.stat().st_size / 1e6
        rows.append(("write_events", len(ev), len(ev), dt, ct))

        dt, ct, got = median_time(lambda: read_events(path, width=240, height=180), args.runs)
        assert got == ev, "read_events(write_events(ev)) != ev"
        rows.append(("read_events (full, validated)", len(ev), len(got), dt, ct))

        for label, a, b in (("start", 0.0, 0.1), ("middle", 0.45, 0.55), ("end", 0.9, 1.0)):
            ts, te = t0 + a * span, t0 + b * span
            dt, ct, got = median_time(lambda ts=ts, te=te: read_events(path, ts, te, 240, 180),
                                  args.runs)
            assert got == ev.between(ts, te)
            parsed = int(np.searchsorted(ev.t, te))  # lines up to t_end (the reader may read a
            rows.append((f"read_events t in [{a:.2f}, {b:.2f}] of span ({label})", parsed,
                         len(got), dt, ct))  # block more)

        # error path: a bad last line (pyarrow rejects it; the Python parser names the line)
        bad = Path(tmp) / "bad.txt"
        bad.write_bytes(path.read_bytes() + b"0.5 x 1 1\n")

        def read_bad() -> str:
            try:
                read_events(bad, width=240, height=180)
            except FormatError as e:
                return str(e)
            raise AssertionError("no FormatError")

        dt, ct, msg = median_time(read_bad, 1)
        assert f"line {len(ev) + 1}" in msg
        rows.append(("read_events, garbled last line -> FormatError", len(ev) + 1, 0, dt, ct))

        import pandas as pd

        dt, ct, df = median_time(lambda: pd.read_csv(path, sep=" ", header=None, engine="c",
                                                 names=["t", "x", "y", "p"]), args.runs)
        rows.append(("pandas.read_csv(engine='c'), no checks", len(df), len(df), dt, ct))

    print(f"\n{args.events:,} events, file {size_mb:.1f} MB, median of {args.runs} runs "
          f"(target for read_events: >= {TARGET:.0e} events/s)\n")
    head = (f"{'operation':<48} {'lines':>10} {'returned':>10} {'wall [s]':>9} {'cpu [s]':>8} "
            f"{'lines/s':>9} {'events/s':>9}")
    print(head)
    print("-" * len(head))
    for name, parsed, returned, dt, ct in rows:
        print(f"{name:<48} {parsed:>10,} {returned:>10,} {dt:>9.3f} {ct:>8.3f} {parsed / dt:>9.3g} "
              f"{returned / dt:>9.3g}")
    print("(rates per wall-clock second; cpu = CPU time of all threads of this process)")
    full = rows[1]
    ok = full[1] / full[3] >= TARGET
    print(f"\nfull read: {full[1] / full[3]:.3g} events/s -> {'meets' if ok else 'MISSES'} the target")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
