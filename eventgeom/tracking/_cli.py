"""``python -m eventgeom track``: track a recording's events against a line map, write a TUM file.

Events via :func:`eventgeom.io.read_event_file` (AEDAT4, EVT2/3, DAT, HDF5, ECD text), the camera via
the ECD ``calib.txt`` reader (sensor size from ``--width/--height`` or the event file's header), the map
via :meth:`eventgeom.LineMap.read`. ``--init-pose`` is ``tx ty tz qx qy qz qw`` (TUM, camera-to-world)
or a TUM file whose first row gives the pose and its time. User errors: one line, exit status 2.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..cli import UserError, nonnegative_float, positive_float, positive_int
from ..errors import DegenerateError
from ..geometry import Pose, Velocity

__all__ = ["register_cli", "run_track", "parse_pose"]


def parse_pose(text: str) -> tuple[Pose, float | None]:
    """``tx ty tz qx qy qz qw`` (camera centre, camera-to-world quaternion) or a TUM file (its first
    row, with its time) -> (world-to-camera Pose, time or None)."""
    from scipy.spatial.transform import Rotation

    from ..io.tum import read_tum

    p = Path(text)
    if p.is_file():
        times, pos, quat = read_tum(p)
        if len(times) == 0:
            raise UserError(f"--init-pose file {text!r} holds no pose")
        t0: float | None = float(times[0])
        pos0, q0 = pos[0], quat[0]
    else:
        try:
            vals = [float(v) for v in text.replace(",", " ").split()]
        except ValueError:
            raise UserError(f"--init-pose must be 'tx ty tz qx qy qz qw' or a TUM file, found {text!r}") from None
        if len(vals) != 7 or not np.all(np.isfinite(vals)):
            raise UserError(f"--init-pose must hold 7 finite numbers 'tx ty tz qx qy qz qw', found {len(vals)}")
        pos0, q0, t0 = np.array(vals[:3]), np.array(vals[3:]), None
        if abs(np.linalg.norm(q0) - 1.0) > 1e-3:
            raise UserError(f"--init-pose quaternion must have unit norm, found norm {np.linalg.norm(q0):.6g}")
    R_wc = Rotation.from_quat(q0).as_matrix()
    return Pose.from_camera_to_world(R_wc, pos0), t0


def _velocity(text: str | None) -> Velocity | None:
    if text is None:
        return None
    try:
        vals = [float(v) for v in text.replace(",", " ").split()]
    except ValueError:
        raise UserError(f"--init-velocity must be 'wx wy wz vx vy vz', found {text!r}") from None
    if len(vals) != 6 or not np.all(np.isfinite(vals)):
        raise UserError(f"--init-velocity must hold 6 finite numbers 'wx wy wz vx vy vz', found {len(vals)}")
    return Velocity(np.array(vals[:3]), np.array(vals[3:]))


def run_track(args: argparse.Namespace) -> int:
    """Read the inputs, track, write ``--out`` (TUM) and optionally ``--windows`` (CSV); print a summary."""
    from ..io import read_calib, read_event_file
    from ..io.formats import event_file_info
    from ..linemap import LineMap
    from ._options import TrackOptions
    from ._track import track

    for name in ("events", "calib", "map"):
        if not Path(getattr(args, name)).is_file():
            raise UserError(f"--{name} {getattr(args, name)!r}: no such file")
    try:
        width, height = args.width, args.height
        if width is None or height is None:
            info = event_file_info(args.events)
            width = width if width is not None else info.width
            height = height if height is not None else info.height
        if width is None or height is None:
            raise UserError("the sensor size is not in the event file: give --width and --height")
        camera = read_calib(args.calib, width, height)
        line_map = LineMap.read(args.map)
        events = read_event_file(args.events)
        pose, t_pose = parse_pose(args.init_pose) if args.init_pose is not None else (None, None)
        t_start = args.t_start if args.t_start is not None else t_pose
        opt = TrackOptions.sparse() if args.sparse else TrackOptions()
        if args.window is not None:
            opt = opt.updated(window=args.window)
        print(f"eventgeom track: {len(events)} events, {len(line_map)} map segments, {width} x {height} sensor, "
              f"windows <= {opt.window * 1e3:g} ms", flush=True)
        w0, c0 = time.perf_counter(), time.process_time()
        res = track(events, camera, line_map, initial_pose=pose, initial_velocity=_velocity(args.init_velocity),
                    options=opt, progress=not args.no_progress, t_start=t_start)
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    except (ValueError, DegenerateError) as exc:  # FormatError and bad input included
        raise UserError(str(exc)) from None
    n = res.to_tum(args.out, include_coasting=args.include_coasting)
    if args.windows is not None:
        res.to_frame().to_csv(args.windows, index=False)
    counts = ", ".join(f"{k} {v}" for k, v in res.status_counts().items())
    print(f"{len(res)} windows: {counts}; {n} poses written to {args.out}")
    print(f"{wall:.2f} s wall, {cpu:.2f} s CPU: {len(events) / max(wall, 1e-12) / 1e6:.3f} M events/s")
    for reason, k in list(res.reasons().items())[:5]:
        if reason not in ("tracked", "reinitialised"):
            print(f"  {k} x {reason}")
    return 0


def register_cli(subparsers: Any) -> None:
    """Add ``track --events FILE --calib FILE --map FILE [--init-pose ...] [--window S] --out FILE``."""
    p = subparsers.add_parser("track", help="track the camera through an event file against a line map",
                              description="Pose and velocity per window from raw events, a calibrated camera "
                                          "and a 3D line map; writes a TUM trajectory (evo reads it).")
    p.add_argument("--events", required=True, help="event file (AEDAT4, EVT2/3 .raw, .dat, HDF5, ECD .txt)")
    p.add_argument("--calib", required=True, help="ECD calib.txt: fx fy cx cy k1 k2 p1 p2 k3")
    p.add_argument("--map", required=True, help="line map file (LineMap text format)")
    p.add_argument("--init-pose", default=None,
                   help="'tx ty tz qx qy qz qw' (camera-to-world, TUM) or a TUM file; default: cold start")
    p.add_argument("--init-velocity", default=None, help="'wx wy wz vx vy vz' (rad/s, map unit/s, camera frame)")
    p.add_argument("--t-start", type=nonnegative_float, default=None,
                   help="time (s) of the initial pose (default: the TUM row's, else the first event's)")
    p.add_argument("--window", type=positive_float, default=None, help="longest window (s), default 0.02")
    p.add_argument("--sparse", action="store_true",
                   help="TrackOptions.sparse(): few events per edge (a 240 x 180 sensor, a slow camera)")
    p.add_argument("--width", type=positive_int, default=None, help="sensor width (px) if not in the event file")
    p.add_argument("--height", type=positive_int, default=None, help="sensor height (px)")
    p.add_argument("--out", required=True, help="TUM file to write")
    p.add_argument("--windows", default=None, help="also write one CSV row per window (status, counts, ...)")
    p.add_argument("--include-coasting", action="store_true", help="also write the coasting windows' predictions")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run_track)
