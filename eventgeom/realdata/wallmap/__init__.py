"""A 3D line map of the planar wall of ``ecd_shapes_rotation``, built from frames and ground truth.

Pipeline (:func:`build_map`, parameters in :data:`BUILD_DEFAULTS`): slow frames
(:mod:`.detect`), LSD segments on the undistorted log image, the wall plane and the camera's
offset from the motion-capture pose (:mod:`.plane`), merged and refined edges (:mod:`.merge`),
event support and validation against real events and held-out frames (:mod:`.validate`), the
:class:`WallMap` and its text file (:mod:`.mapfile`). Rationale and measurements:
``notes/wallmap.md``.

Conventions: world = motion-capture frame of ``groundtruth.txt``; poses world to camera,
``X_c = R X_w + t``; a map with a camera offset is projected with ``X_c = R X_w + t - camera_offset``
(``rec.with_camera_offset(wmap.camera_offset)``); pixels "undistorted" = the ideal pinhole camera
with the calibration's ``K``.
"""

from ._geom import project_points
from .build import BUILD_DEFAULTS, build_map, register_cli
from .detect import (
    DETECTION,
    FRAME_POSE_OFFSET,
    Detections,
    default_split,
    detect_segments,
    frame_poses,
    log_image,
    slow_frames,
    subpixel_edges,
    undistort_frame,
)
from .mapfile import WallMap, default_map_path, load_map, save_map
from .merge import duplicate_pairs, merge_detections
from .plane import estimate_wall_plane, lift_segments
from .validate import (
    TARGETS,
    event_distances,
    format_validation,
    held_out_errors,
    label_support,
    refine_with_events,
    validate_map,
)

__all__ = [
    "FRAME_POSE_OFFSET", "DETECTION", "BUILD_DEFAULTS", "TARGETS", "Detections", "WallMap", "frame_poses",
    "slow_frames", "default_split", "undistort_frame", "log_image", "detect_segments", "subpixel_edges",
    "estimate_wall_plane", "lift_segments", "project_points", "merge_detections", "duplicate_pairs",
    "label_support", "refine_with_events", "build_map", "save_map", "load_map", "default_map_path",
    "event_distances", "held_out_errors", "validate_map", "format_validation", "register_cli",
]
