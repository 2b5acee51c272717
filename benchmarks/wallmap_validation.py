"""Validation of the wall map of ``ecd_shapes_rotation`` beside the issue's targets (issue 5, part 2).

Prints one row per map variant: the committed map, a fresh build with the defaults, the variants
without the camera offset (plain ground truth) and with the final fit to the real events, and the
crude baseline of the issue (segments of four slow frames lifted onto the plane, no merging).
Columns: number of segments, held-out frames median (px), real events median (px) and fraction
within 2 px, build time (s). Targets: held-out <= 0.80 px, events <= 0.45 px and >= 92 %.

    python benchmarks/wallmap_validation.py [--fast]

``--fast`` (or ``EVENTGEOM_FAST=1``) only validates the committed map.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from eventgeom import wallmap as wm
from eventgeom.paths import DataNotFoundError, dataset_dir


def crude_map(rec, n_frames: int = 4) -> wm.WallMap:  # noqa: ANN001
    """The issue's crude baseline: every LSD segment of ``n_frames`` slow build frames lifted onto
    the plane (plain ground truth), no merging."""
    build, _ = wm.default_split(rec)
    frames = build[np.linspace(0, build.size - 1, n_frames).round().astype(int)]
    det = wm.detect_segments(rec, build, min_length=wm.BUILD_DEFAULTS["min_length_px"],
                             log_eps=wm.BUILD_DEFAULTS["log_eps"])
    n, d = wm.estimate_wall_plane(rec, det=det)
    sel = det.select(np.isin(det.frame, frames))
    seg = wm.lift_segments(rec, sel, n, d)
    return wm.label_support(rec, wm.WallMap(seg, n, d, np.ones(len(sel), np.int64)))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fast", action="store_true", default=os.environ.get("EVENTGEOM_FAST") == "1")
    args = ap.parse_args(argv)
    try:
        dataset_dir()
    except DataNotFoundError as e:
        print(f"skipped: {e}")
        return 0
    from eventgeom.io import load_ecd

    rec = load_ecd()
    rows: list[tuple[str, wm.WallMap, float]] = [("committed map", wm.load_map(), float("nan"))]
    if not args.fast:
        variants = [
            ("build_map() defaults", {}),
            ("  plain GT (hand_eye=False)", {"hand_eye": False}),
            ("  + refine_events (circular)", {"refine_events": True}),
            ("  plain GT + refine_events", {"hand_eye": False, "refine_events": True}),
        ]
        for name, kw in variants:
            t0 = time.perf_counter()
            m = wm.build_map(rec, progress=False, cache=False, **kw)
            rows.append((name, m, time.perf_counter() - t0))
        t0 = time.perf_counter()
        rows.append(("crude: 4 frames, no merging", crude_map(rec), time.perf_counter() - t0))
    T = wm.TARGETS
    print(f"{'map':<32}{'segs':>6}{'held-out px':>13}{'events px':>11}{'<= 2 px':>9}{'build s':>9}"
          f"{'offset (cm)':>20}")
    print(f"{'targets':<32}{'':>6}{'<= ' + format(T['held_out_median_px'], '.2f'):>13}"
          f"{'<= ' + format(T['events_median_px'], '.2f'):>11}{'>= 92%':>9}")
    for name, m, dt in rows:
        v = wm.validate_map(rec, m)
        off = " ".join(f"{100 * x:.1f}" for x in m.camera_offset)
        print(f"{name:<32}{len(m):>6}{v['held_out_median_px']:>13.3f}{v['events_median_px']:>11.3f}"
              f"{100 * v['events_within_2px']:>8.1f}%{dt:>9.1f}{off:>20}")
    v = wm.validate_map(rec, rows[0][1])
    print()
    print("committed map:")
    print(wm.format_validation(v))
    return 0


if __name__ == "__main__":
    sys.exit(main())
