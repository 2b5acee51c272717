"""Validation of the wall map of ``ecd_shapes_rotation`` beside its targets.

Prints one row per map variant: the committed map, a fresh build with the defaults, the previous
defaults (detections merged only within 4 mm: some edges split into two copies), looser
consistency (``min_ratio=0.1``: more copies), the variants without the camera offset (plain ground
truth), with sub-pixel edge localisation, with longer
segments (``end_quantile=0.8``), with the final fit to the real events (circular: an upper bound of
what any line placement can reach on this metric, not a map to use), and the crude baseline
(segments of four slow frames lifted onto the plane, no merging). Then diagnostics of the
event metric's floor: the same maps scored at the Gaussian-smoothed ground truth (the
motion-capture jitter of the first 0.5 s), and the events that no edge can explain (> 8 px from
every map segment; isolated events without a neighbour within 3 px and 10 ms).
Columns: number of segments, pairs of segments that look like two copies of one edge
(:func:`eventgeom.realdata.wallmap.duplicate_pairs`; one segment per edge is wanted, and copies
lower the event distances artificially), held-out frames median (px), real events median (px)
and fraction within 2 px, build time (s). Targets: held-out <= 0.80 px, events <= 0.45 px and >= 92 %.

    python benchmarks/wallmap_validation.py [--fast]

``--fast`` (or ``EVENTGEOM_FAST=1``) only validates the committed map.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from eventgeom.paths import DataNotFoundError, dataset_dir
from eventgeom.realdata import wallmap as wm
from eventgeom.realdata.wallmap import _geom


def crude_map(rec, n_frames: int = 4) -> wm.WallMap:  # noqa: ANN001
    """The crude baseline: every LSD segment of ``n_frames`` slow build frames lifted onto
    the plane (plain ground truth), no merging."""
    build, _ = wm.default_split(rec)
    frames = build[np.linspace(0, build.size - 1, n_frames).round().astype(int)]
    det = wm.detect_segments(rec, build, min_length=wm.DETECTION["min_length_px"],
                             log_eps=wm.DETECTION["log_eps"])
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
            ("  max_offset=4 mm (previous)", {"max_offset": 0.004}),
            ("  min_ratio=0.1 (looser)", {"min_ratio": 0.1}),
            ("  plain GT (hand_eye=False)", {"hand_eye": False}),
            ("  subpixel=True", {"subpixel": True}),
            ("  end_quantile=0.8 (longer)", {"end_quantile": 0.8}),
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
    print(f"{'map':<32}{'segs':>6}{'copies':>7}{'held-out px':>13}{'events px':>11}{'<= 2 px':>9}{'build s':>9}"
          f"{'offset (cm)':>20}")
    print(f"{'targets':<32}{'':>6}{'0':>7}{'<= ' + format(T['held_out_median_px'], '.2f'):>13}"
          f"{'<= ' + format(T['events_median_px'], '.2f'):>11}{'>= 92%':>9}")
    for name, m, dt in rows:
        v = wm.validate_map(rec, m)
        off = " ".join(f"{100 * x:.1f}" for x in m.camera_offset)
        print(f"{name:<32}{len(m):>6}{len(wm.duplicate_pairs(m)):>7}{v['held_out_median_px']:>13.3f}{v['events_median_px']:>11.3f}"
              f"{100 * v['events_within_2px']:>8.1f}%{dt:>9.1f}{off:>20}")
    print()
    print("diagnostics of the event metric (same maps; smoothed GT: Trajectory.smoothed, Gaussian sigma)")
    print(f"{'map':<32}{'plain GT':>16}{'smoothed 10 ms':>16}{'smoothed 20 ms':>16}")
    for name, m, _ in rows:
        cells = []
        for sm in (None, 0.01, 0.02):
            v = wm.validate_map(rec, m, held_out_frames=[], pose_smoothing=sm)
            cells.append(f"{v['events_median_px']:.3f}/{100 * v['events_within_2px']:.1f}%")
        print(f"{name:<32}" + "".join(f"{c:>16}" for c in cells))
    near, _ = wm.event_distances(rec.with_camera_offset(rows[0][1].camera_offset), rows[0][1])
    ev = rec.events
    from scipy.spatial import cKDTree

    pts = np.stack([np.asarray(ev.x, float), np.asarray(ev.y, float), np.asarray(ev.t, float) * 300.0], 1)
    iso = cKDTree(pts).query_ball_point(pts, 3.0, return_length=True) <= 1  # 3 px ~ 10 ms
    print(f"events > 8 px from every committed segment: {100 * np.mean(near > 8):.1f}% "
          f"(ceiling of 'within 2 px' if they are noise: {100 * np.mean(near <= 8):.1f}%); "
          f"2-8 px: {100 * np.mean((near > 2) & (near <= 8)):.1f}%; isolated (no neighbour within "
          f"3 px and 10 ms): {100 * np.mean(iso):.1f}%")
    # idea: do ON and OFF events sit on either side of the edge line (gradient peak)?
    cm = rows[0][1]
    recc = rec.with_camera_offset(cm.camera_offset)
    near, D = wm.event_distances(recc, cm)
    k = np.argmin(np.where(np.isnan(D), np.inf, D), axis=1)
    uv = rec.camera.undistort_pixels(np.stack([np.asarray(ev.x, float), np.asarray(ev.y, float)], 1))
    R, t = recc.trajectory.poses_at(np.clip(np.asarray(ev.t, float), *rec.trajectory.time_range))
    pe = wm.project_points(rec.camera.K, R, t, cm.segments[k])
    sd = _geom.point_line_dist(uv, pe[:, 0], pe[:, 1])  # + = left of LSD's direction (one fixed side)
    pol = np.asarray(ev.p)
    on, off = (near < 2) & (pol == 1), (near < 2) & (pol == 0)
    print(f"signed distance to the nearest edge line (events within 2 px; + = one fixed side of the "
          f"edge): ON median {np.median(sd[on]):+.3f} px (n={on.sum()}), OFF median "
          f"{np.median(sd[off]):+.3f} px (n={off.sum()})")
    v = wm.validate_map(rec, rows[0][1])
    print()
    print("committed map:")
    print(wm.format_validation(v))
    return 0


if __name__ == "__main__":
    sys.exit(main())
