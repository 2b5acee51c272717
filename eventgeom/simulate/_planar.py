"""Planar line maps: segments on one world plane seen from a chosen distance and view angle."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..geometry import Pose, Velocity, so3_exp
from ._reference import Scene, reference_camera, scene_from_segments

__all__ = ["planar_scene", "planar_segments"]

Array = NDArray[np.float64]


def _random_rotation(rng: np.random.Generator) -> Array:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def planar_segments(rng: np.random.Generator, n_lines: int, half_size: float, off_plane: float = 0.0) -> Array:
    """``n_lines`` random segments on the plane ``z = 0`` of a local frame, shape (L, 2, 3).

    Endpoints uniform in ``[-half_size, half_size]^2``, each segment at least ``half_size / 4``
    long; ``off_plane`` adds Gaussian noise (std, same unit) to every endpoint's ``z`` (a fitted
    map's scatter about its plane).
    """
    seg = np.empty((n_lines, 2, 3))
    for i in range(n_lines):
        while True:
            P = rng.uniform(-half_size, half_size, (2, 2))
            if np.linalg.norm(P[1] - P[0]) >= half_size / 4:
                break
        seg[i, :, :2] = P
        seg[i, :, 2] = 0.0
    if off_plane > 0:
        seg[..., 2] += rng.normal(0.0, off_plane, (n_lines, 2))
    return seg


def planar_scene(rng: np.random.Generator, n_lines: int = 12, n_samples: int = 10, n_events: int = 15,
                 max_time: float = 0.1, pixel_noise: float = 1.0, time_noise: float = 0.0, *,
                 distance: float = 2.0, view_angle_deg: float = 30.0, off_plane: float = 0.0,
                 world_offset: float = 5.0, speed: float = 0.5, normal_fit: str = "svd") -> Scene:
    """Lines on one world plane, seen from ``distance`` at ``view_angle_deg`` off the plane's normal.

    The plane is the ``z = 0`` plane of a local frame, the segments fill a square of half size
    ``0.7 distance`` (about the field of view of the reference camera at ``distance``, less at grazing
    angles); the camera centre sits ``distance`` from the square's centre along a direction
    ``view_angle_deg`` from the normal (0: head-on, towards 90: grazing), looking at it with a
    random roll. The local frame is then placed in a random world frame: a random rotation and an
    origin ``world_offset`` (same unit) away, as a motion-capture frame would be. The velocity is
    random with ``|omega| <= 0.2`` rad/s and ``|v| = speed`` per second. Events follow
    :func:`~eventgeom.simulate.scene_from_segments` (the reference protocol's event model; window
    times as :func:`~eventgeom.simulate.reference_scene`). Only segments whose two endpoints project
    inside the image and in front of the camera are kept (at least 3 are required).

    Returns
    -------
    Scene
        ``segments`` in the world frame; ``lines`` all on one plane (up to ``off_plane``).

    Raises
    ------
    ValueError
        On a non-positive ``distance`` or an angle outside ``[0, 89]`` degrees.
    """
    if not (distance > 0 and np.isfinite(distance)):
        raise ValueError(f"distance must be finite and > 0, found {distance!r}")
    if not (0.0 <= view_angle_deg <= 89.0):
        raise ValueError(f"view_angle_deg must be in [0, 89], found {view_angle_deg!r}")
    cam = reference_camera()
    a = np.radians(view_angle_deg)
    az = rng.uniform(0, 2 * np.pi)
    # camera centre in the local frame, looking at the origin
    C = distance * np.array([np.sin(a) * np.cos(az), np.sin(a) * np.sin(az), np.cos(a)])
    z = -C / np.linalg.norm(C)
    x = np.cross([0.0, 0.0, 1.0], z) if a > 1e-9 else np.array([1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R_cl = np.stack([x, y, z])  # rows: camera axes in the local frame
    R_cl = so3_exp(np.array([0.0, 0.0, rng.uniform(-np.pi, np.pi)])) @ R_cl
    half = 0.7 * distance
    kept = np.zeros((0, 2, 3))
    for _ in range(50):  # draw until enough segments are fully visible
        seg = planar_segments(rng, 4 * n_lines, half, off_plane)
        Xc = (seg - C) @ R_cl.T
        uv = cam.project(Xc, distort=False)
        ok = np.all(Xc[..., 2] > 0.1 * distance, axis=1) & np.all(cam.in_image(uv), axis=1)
        kept = np.concatenate([kept, seg[ok]])
        if kept.shape[0] >= n_lines:
            break
    if kept.shape[0] < 3:
        raise ValueError("planar_scene: fewer than 3 segments are visible; lower view_angle_deg")
    seg = kept[:n_lines]
    # random world frame: X_w = R_wl X_l + o
    R_wl = _random_rotation(rng)
    o = rng.normal(size=3)
    o *= world_offset / max(np.linalg.norm(o), 1e-12)
    seg_w = seg @ R_wl.T + o
    R_cw = R_cl @ R_wl.T
    pose = Pose(R_cw, -R_cw @ (R_wl @ C + o))
    omega = rng.uniform(-0.2, 0.2, 3) / np.sqrt(3)
    v = rng.normal(size=3)
    v *= speed / np.linalg.norm(v)
    times = np.concatenate([[0.0], np.sort(rng.uniform(0.0, max_time, n_samples - 1))])
    return scene_from_segments(rng, seg_w, pose, Velocity(omega, v), times, n_events=n_events,
                               pixel_noise=pixel_noise, time_noise=time_noise, normal_fit=normal_fit, camera=cam)
