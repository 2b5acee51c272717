"""Synthetic data with ground truth.

* :mod:`._reference` — the reference generator, faithfully (:func:`reference_scene`), an
  asynchronous per-event generator (:func:`async_scene`) and :func:`scene_from_segments`;
* :mod:`._planar` — planar line maps (a wall, a poster) in a world frame of their own
  (:func:`planar_scene`);
* :mod:`._stream` — raw events of a :class:`~eventgeom.LineMap` seen along a trajectory, with
  ground-truth labels (:func:`event_stream`, :func:`event_windows`);
* :mod:`._trajectories` — seeded maps and trajectories for them (:func:`random_line_map`,
  :func:`random_trajectory`, :func:`constant_velocity_trajectory`).
"""

from ._planar import planar_scene, planar_segments
from ._reference import (
    REFERENCE_PROTOCOL,
    Scene,
    async_scene,
    reference_camera,
    reference_scene,
    scene_from_segments,
)
from ._stream import (
    KIND_CLUTTER,
    KIND_HOT,
    KIND_LINE,
    EventStream,
    event_stream,
    event_windows,
    random_hot_pixels,
    random_occlusions,
)
from ._trajectories import constant_velocity_trajectory, random_line_map, random_trajectory

__all__ = ["REFERENCE_PROTOCOL", "Scene", "reference_camera", "reference_scene", "scene_from_segments", "async_scene",
           "planar_scene", "planar_segments",
           "event_stream", "event_windows", "EventStream", "random_occlusions", "random_hot_pixels",
           "KIND_LINE", "KIND_CLUTTER", "KIND_HOT",
           "random_trajectory", "constant_velocity_trajectory", "random_line_map"]
