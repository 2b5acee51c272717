"""Build the wall map from the slow frames and the ground truth (:func:`build_map`), and its CLI.

Steps and their parameters (:data:`BUILD_DEFAULTS`): slow frames, LSD, wall plane with the camera
offset, merge, event support. Results are cached under :func:`eventgeom.paths.cache_dir` as
``wallmap-<hash>.txt``. ``python -m eventgeom realdata map`` rewrites the committed map.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ...io import EcdRecording
from ...paths import cache_dir
from .detect import DETECTION, default_split, detect_segments, slow_frames, subpixel_edges
from .mapfile import WallMap, default_map_path, load_map, save_map
from .merge import merge_detections
from .plane import estimate_wall_plane
from .validate import format_validation, label_support, refine_with_events, validate_map

if TYPE_CHECKING:
    import argparse

__all__ = ["BUILD_DEFAULTS", "build_map", "register_cli"]


BUILD_DEFAULTS: dict[str, Any] = {
    "max_speed_deg": 25.0, "max_jitter_deg": 0.12, "held_out_every": 3,
    "min_length_px": DETECTION["min_length_px"], "log_eps": DETECTION["log_eps"],
    "min_frames": 2, "min_ratio": 0.2, "max_angle_deg": 3.0, "max_offset": 0.010,
    "max_gap": 0.01, "end_quantile": 0.35, "refine_plane": False, "support_radius": 2.0,
    "hand_eye": True, "refine_events": False, "plane_max_speed_deg": 40.0, "subpixel": False,
}
"""Parameters of :func:`build_map` (all documented there)."""


_CACHE_VERSION = 2  # bump when the pipeline changes so that old cached maps are not reused


def _cache_key(rec: EcdRecording, params: dict[str, Any]) -> str:
    h = hashlib.sha1()
    h.update(f"wallmap-v{_CACHE_VERSION}".encode())
    h.update(json.dumps(params, sort_keys=True, default=float).encode())
    h.update(np.asarray(rec.image_times, float).tobytes())
    h.update(np.asarray(rec.camera.K).tobytes() + np.asarray(rec.camera.dist).tobytes())
    h.update(str(len(rec.events)).encode())
    return h.hexdigest()[:16]


def build_map(rec: EcdRecording, progress: bool = True, cache: bool = True, frames: Any = None,
              **params: Any) -> WallMap:
    """Build the line map of the wall from the slow frames and the ground truth.

    Steps: :func:`slow_frames` (angular speed < ``max_speed_deg``, ground-truth jitter <
    ``max_jitter_deg``), split off every ``held_out_every``-th one for validation
    (:func:`default_split`), :func:`detect_segments` (LSD on the undistorted log image,
    ``log_eps``, segments >= ``min_length_px``), :func:`estimate_wall_plane` (on the build frames
    and the other non-held-out frames slower than ``plane_max_speed_deg``: more baseline),
    :func:`merge_detections` (``min_frames``, ``min_ratio``, ``max_angle_deg``, ``max_offset``,
    ``max_gap``, ``end_quantile``, ``refine_plane``), then :func:`label_support` (events within
    ``support_radius`` px). Defaults in :data:`BUILD_DEFAULTS`.

    ``subpixel=True`` moves every detection onto the sub-pixel peak of the log-intensity gradient
    (:func:`subpixel_edges`) before the plane and the merge (off by default: ``notes/wallmap.md``).

    ``hand_eye=True`` also fits the optical centre's offset from the motion-capture pose with the
    plane (:func:`estimate_wall_plane` ``camera_offset``) and builds the map with the corrected
    poses; the map then stores it (:attr:`WallMap.camera_offset`) and must be projected with
    :meth:`~eventgeom.io.EcdRecording.with_camera_offset`. ``refine_events=True`` ends with
    :func:`refine_with_events` (fits the lines to the very events the validation uses: reported
    separately, off by default).

    Parameters
    ----------
    rec : EcdRecording
    progress : bool
        tqdm progress bar over the steps and frames.
    cache : bool
        Read / write the result under :func:`eventgeom.paths.cache_dir` (``wallmap-<hash>.txt``).
    frames : array-like of int, optional
        Build frames (default: the build part of :func:`default_split`).
    **params
        Overrides of :data:`BUILD_DEFAULTS`.

    Returns
    -------
    WallMap
    """
    from tqdm.auto import tqdm

    unknown = set(params) - set(BUILD_DEFAULTS)
    if unknown:
        raise ValueError(f"unknown build_map parameter(s): {sorted(unknown)}")
    p = {**BUILD_DEFAULTS, **params}
    if frames is not None:
        frames = np.unique(np.asarray(frames, dtype=np.int64))
    key = _cache_key(rec, {**p, "frames": None if frames is None else frames.tolist()})
    path = cache_dir() / f"wallmap-{key}.txt"
    if cache and path.is_file():
        return load_map(path)
    bar = tqdm(total=4, desc="wall map", disable=not progress)
    if frames is None:
        frames, held = default_split(rec, p["held_out_every"], max_speed_deg=p["max_speed_deg"],
                                     max_jitter_deg=p["max_jitter_deg"])
        plane_frames = np.setdiff1d(slow_frames(rec, p["plane_max_speed_deg"], p["max_jitter_deg"]), held)
        plane_frames = np.union1d(plane_frames, frames)
    else:
        plane_frames = frames
    bar.set_postfix_str(f"LSD on {plane_frames.size} frames")
    det_plane = detect_segments(rec, plane_frames, min_length=p["min_length_px"], log_eps=p["log_eps"],
                                progress=progress)
    if p["subpixel"]:
        det_plane = subpixel_edges(rec, det_plane, log_eps=p["log_eps"], progress=progress)
    det = det_plane.select(np.isin(det_plane.frame, frames))
    bar.update()
    bar.set_postfix_str("wall plane")
    n, d, info = estimate_wall_plane(rec, det=det_plane, camera_offset=p["hand_eye"], return_info=True)
    delta = info["camera_offset"]
    rec_c = rec.with_camera_offset(delta)
    bar.update()
    bar.set_postfix_str("merge + refine")
    wmap, _ = merge_detections(rec_c, det, n, d, min_frames=p["min_frames"], min_ratio=p["min_ratio"],
                               max_angle_deg=p["max_angle_deg"], max_offset=p["max_offset"],
                               max_gap=p["max_gap"], end_quantile=p["end_quantile"],
                               refine_plane=p["refine_plane"])
    wmap = WallMap(wmap.segments, wmap.plane_n, wmap.plane_d, wmap.n_frames, camera_offset=delta)
    bar.update()
    bar.set_postfix_str("event support")
    if p["refine_events"]:
        wmap = refine_with_events(rec_c, wmap, p["support_radius"])
    wmap = label_support(rec_c, wmap, p["support_radius"])
    bar.update()
    bar.close()
    if cache:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            save_map(path, wmap, source=f"build_map {json.dumps(p, sort_keys=True)}, cache key {key}")
        except OSError:
            pass
    return wmap


def _sequence_folder(name: str) -> Path:
    """The folder of fetched sequence ``name`` with the frames and ground truth a map is built from."""
    from ...cli import UserError
    from ..datasets import SEQUENCES, fetched_sequence_dir, sequence_dir

    folder = fetched_sequence_dir(name)
    if folder is None:
        known = "" if name in SEQUENCES else f" (known: {', '.join(sorted(SEQUENCES))})"
        raise UserError(f"--sequence {name}: not fetched into {sequence_dir(name)}{known}; run "
                        f"`python -m eventgeom data fetch {name}` first")
    missing = [f for f in ("images.txt", "groundtruth.txt") if not (folder / f).is_file()]
    if missing:
        raise UserError(f"--sequence {name}: {', '.join(missing)} missing in {folder}: a map needs the frames "
                        "and the ground truth")
    return folder


def _cli_map(args: argparse.Namespace) -> int:
    from ...io import load_ecd

    folder, default_out = args.data, default_map_path()
    if args.sequence is not None:
        folder = _sequence_folder(args.sequence)
        default_out = folder / "map.txt"
    rec = load_ecd(folder)
    wmap = build_map(rec, progress=True, cache=not args.no_cache)
    out = Path(args.out) if args.out else default_out
    out.parent.mkdir(parents=True, exist_ok=True)
    save_map(out, wmap, source="python -m eventgeom realdata map; eventgeom.realdata.wallmap.build_map "
                               f"{json.dumps(BUILD_DEFAULTS, sort_keys=True)}")
    print(f"wrote {len(wmap)} segments to {out}")
    print(format_validation(validate_map(rec, wmap)))
    return 0


def register_cli(subparsers: Any) -> None:
    """Add ``map`` to the ``realdata`` sub-command group:
    ``python -m eventgeom realdata map [--out PATH] [--no-cache] [--data FOLDER | --sequence NAME]``."""
    p = subparsers.add_parser("map", help="rebuild the 3D line map of the wall and print its validation")
    p.add_argument("--out", default=None, help="output map file (default: the packaged map; with --sequence, "
                                               "map.txt in the sequence's folder)")
    p.add_argument("--no-cache", action="store_true", help="rebuild even if a cached map exists")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--data", default=None, help="sequence folder (default: eventgeom.dataset_dir())")
    src.add_argument("--sequence", default=None, help="a sequence fetched with `python -m eventgeom data fetch NAME` "
                                                      "(a planar scene: shapes_*, poster_*)")
    p.set_defaults(func=_cli_map)
