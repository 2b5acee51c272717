"""``python -m eventgeom realdata track``: the per-window pose and the tracker on a real sequence.

Writes TUM files (camera-to-world, ``tum/``), ``per_window.csv``, ``summary.csv``, ``evo.csv`` (APE / RPE),
``tracker.csv`` and ``real_pose_*.png`` into ``--out``; progress bars on stderr; user errors print one line
and exit 2. The work is :mod:`eventgeom.realdata.pipeline`; the figures :mod:`eventgeom.experiments.realdata_pose`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..errors import DegenerateError
from ..geometry import Pose
from ..io import EcdRecording
from .pipeline import (
    ASSOCIATIONS,
    METHODS,
    WINDOWS_MS,
    TrackerRun,
    evo_errors,
    run_sequence,
    run_tracker,
    write_csv,
    write_tum_files,
)

__all__ = ["register_cli"]


# ------------------------------------------------------------------------------------------ command line
def register_cli(subparsers: Any) -> None:
    """Add ``track`` to the ``realdata`` group: ``python -m eventgeom realdata track [--sequence NAME]
    [--windows 5,10,20,50] [--methods ...] [--association truth,frontend] --out DIR``."""
    p = subparsers.add_parser("track", help="per-window pose of the real events against the ground truth "
                                            "(TUM files, CSV, figures)")
    p.add_argument("--sequence", default="shapes_rotation", help="ECD sequence name (default shapes_rotation)")
    p.add_argument("--data", default=None, help="sequence folder (default: the fetched sequence, else the shipped "
                                                "0.5 s excerpt)")
    p.add_argument("--windows", default=",".join(map(str, WINDOWS_MS)), help="window lengths in ms, comma-separated")
    p.add_argument("--methods", default=",".join(METHODS), help=f"comma-separated subset of {','.join(METHODS)}")
    p.add_argument("--association", default=",".join(ASSOCIATIONS),
                   help="comma-separated: truth (associate at the ground truth), frontend (from the previous "
                        "estimate, started at the ground truth), cold (the same, started by the cold start)")
    p.add_argument("--start", type=float, default=None, help="first time (s)")
    p.add_argument("--end", type=float, default=None, help="last time (s)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-tracker", action="store_true", help="skip the tracker (eventgeom.track) runs")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=_cli_track)


def _csv_list(text: str, allowed: tuple[str, ...], name: str) -> tuple[str, ...]:
    from ..cli import UserError

    items = tuple(s.strip() for s in text.split(",") if s.strip())
    bad = [s for s in items if s not in allowed]
    if bad or not items:
        raise UserError(f"{name}: unknown {', '.join(bad) or '(empty)'}; choose from {', '.join(allowed)}")
    return items


def _windows(text: str) -> tuple[float, ...]:
    from ..cli import UserError

    try:
        w = tuple(float(s) for s in text.split(",") if s.strip())
    except ValueError:
        raise UserError(f"--windows: expected comma-separated milliseconds, found {text!r}") from None
    if not w or any(not (np.isfinite(x) and x > 0) for x in w):
        raise UserError(f"--windows: expected positive milliseconds, found {text!r}")
    return w


def _find_sequence(sequence: str, data: str | None) -> tuple[Path, str]:
    """The folder to read and a sentence saying which data it is."""
    from ..cli import UserError
    from ..paths import DataNotFoundError, dataset_dir
    from .datasets import fetched_sequence_dir

    if data is not None:
        folder = Path(data)
        if not (folder / "events.txt").is_file():
            raise UserError(f"--data: {folder} holds no events.txt (an ECD sequence folder is needed)")
        return folder, f"events of {folder}"
    try:
        full = fetched_sequence_dir(sequence)
    except (KeyError, ValueError):
        full = None
    if full is not None:
        if sequence != "shapes_rotation" and not (Path(full) / "map.txt").is_file():
            raise UserError(f"--sequence {sequence}: no wall map in {full}; build it with "
                            f"'python -m eventgeom realdata map --sequence {sequence}'")
        return Path(full), f"the full fetched sequence {sequence} ({full})"
    if sequence != "shapes_rotation":
        raise UserError(f"--sequence {sequence}: not fetched and no wall map ships for it; run "
                        f"'python -m eventgeom data fetch {sequence}' and build its map first")
    try:
        folder = dataset_dir("ecd_shapes_rotation")
    except DataNotFoundError as exc:
        raise UserError(f"no data: {exc}") from None
    return Path(folder), f"the shipped excerpt of shapes_rotation ({folder}; real events of its first 0.5 s)"


def _cli_track(args: Any) -> int:
    from ..cli import check_writable_dir
    from ..io import load_ecd
    from ..realdata.wallmap import load_map

    windows = _windows(args.windows)
    methods = _csv_list(args.methods, METHODS, "--methods")
    assocs = _csv_list(args.association, ASSOCIATIONS, "--association")
    out = Path(check_writable_dir(args.out))
    folder, what = _find_sequence(args.sequence, args.data)
    print(f"realdata track: {what}")
    rec = load_ecd(folder)
    wmap = load_map(folder / "map.txt" if (folder / "map.txt").is_file() else None)
    summary, per_window, evo_rows = [], [], []
    runs = []
    for assoc in assocs:
        for w in windows:
            run = run_sequence(rec, wmap, w / 1000.0, association=assoc, methods=methods, start=args.start,
                               end=args.end, progress=True)
            runs.append(run)
            if run.t0.size == 0:
                print(f"  {assoc} {w:g} ms: no window fits inside the events and the ground truth")
                continue
            summary += run.summary()
            per_window += run.rows()
            paths = write_tum_files(run, out / "tum")
            for m in methods:
                if m in paths:
                    evo_rows.append(dict(association=assoc, window_ms=w, method=m,
                                         **evo_errors(paths[m], paths["groundtruth"])))
            for r in run.summary():
                print(f"  {assoc:8s} {w:5g} ms {r['method']:8s} kept {r['kept']:3d}/{r['windows']:3d} "
                      f"mirrors {r['mirrors']}  median {r['med_rot_deg']:.3f} deg {r['med_centre_cm']:.3f} cm  "
                      f"({r['med_lines']:.0f} lines, {r['med_events']:.0f} events per window)")
    trackers = [] if args.no_tracker else _cli_trackers(rec, wmap, windows, out, args.start, args.end)
    write_csv(per_window, out / "per_window.csv")
    write_csv(summary, out / "summary.csv")
    write_csv(evo_rows, out / "evo.csv")
    if not args.no_figures and any(r.t0.size for r in runs):
        from ..experiments import realdata_pose

        realdata_pose.save_figures(rec, wmap, [r for r in runs if r.t0.size], out, trackers=trackers)
    print(f"realdata track: wrote {out}/per_window.csv, summary.csv, evo.csv, tracker.csv, tum/*.tum"
          + ("" if args.no_figures else ", real_pose_*.png"))
    return 0


def _cli_trackers(rec: EcdRecording, wmap: Any, windows: tuple[float, ...], out: Path, t_start: float | None,
                  t_end: float | None) -> list[TrackerRun]:
    """The tracker from the ground truth and cold, per window length: ``tracker.csv`` and TUM files."""
    from ..io import write_tum_poses

    runs, rows = [], []
    for w in windows:
        for start in ("truth", "cold"):
            try:
                tr = run_tracker(rec, wmap, w / 1000.0, start=start, t_start=t_start, t_end=t_end)
            except (ValueError, DegenerateError) as exc:
                print(f"  tracker {start} {w:g} ms: not run: {exc}")
                continue
            runs.append(tr)
            s = tr.summary()
            rows.append(s)
            ok = np.all(np.isfinite(tr.track.t), axis=1)
            if ok.sum() >= 2:
                write_tum_poses(out / "tum" / f"tracker_{start}_{w:g}ms.tum", tr.track.times[ok],
                                [Pose(R, t) for R, t in zip(tr.track.R[ok], tr.track.t[ok])])
            print(f"  tracker from {start:5s} {w:5g} ms: tracked {s['tracked']}, reinitialised {s['reinitialised']}, "
                  f"coasting {s['coasting']}, lost {s['lost']} of {s['windows']}; lock-on {s['lock_on_s']:.3f} s; "
                  f"median {s['med_rot_deg']:.3f} deg {s['med_centre_cm']:.3f} cm")
    write_csv(rows, out / "tracker.csv")
    return runs
