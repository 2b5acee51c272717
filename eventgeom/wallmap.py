"""A 3D line map of the planar wall of ``ecd_shapes_rotation``, built from frames and ground truth.

Pipeline (:func:`build_map`, parameters in :data:`BUILD_DEFAULTS`)
-------------------------------------------------------------------
1. pick the usable frames (:func:`slow_frames`: ground-truth angular speed below 25 deg/s, the
   others are motion-blurred; ground truth locally smooth, :func:`pose_jitter_deg` < 0.12 deg) and
   hold every third one out for validation (:func:`default_split`);
2. undistort them (same ``K``, distortion removed) and detect straight segments with OpenCV's LSD on
   the *log* image (:func:`detect_segments`, :func:`log_image`): events fire where log intensity
   changes, and on these dim frames the intensity edge sits about half a pixel off that place;
3. estimate the wall plane ``n_w . X_w = d_w`` (:func:`estimate_wall_plane`): a plane sweep along
   the optical axis, then a robust least-squares fit so that segments lifted onto the plane from one
   frame land on the matching segments of every other frame at least 5 cm away (the camera
   translates about 16 cm over the sequence). With ``camera_offset=True`` (used by
   :func:`build_map`) it also fits a constant offset of the optical centre from the
   motion-capture pose (about 2.5 cm): the plane comes out vertical in the motion-capture frame
   (normal ~ -x) and much better determined than without it;
4. lift every detection onto the plane (:func:`lift_segments`), merge the repeated detections of one
   edge across frames (same signed LSD direction, same line within 10 mm, overlapping) and keep the
   edges detected in at least 2 frames and 20 % of the frames that see them
   (:func:`merge_detections`);
5. refine each merged edge: a robust least-squares fit of its in-plane line to the endpoints of all
   its detections, in undistorted pixels of each frame at its ground-truth pose; its extent is a
   quantile of the per-frame extents (conservative, so that endpoints do not overshoot);
6. label every segment with its support (:func:`label_support`): the number of real events of the
   first 0.5 s within 2 px of its projection (white-sheet borders and tape trigger almost none;
   :meth:`WallMap.event_supported` drops them). Optionally (:func:`refine_with_events`) fit the
   lines to those events.

Validation: :func:`validate_map` (targets in :data:`TARGETS`); ``benchmarks/wallmap_validation.py``
prints the numbers beside the targets. Measured on the committed map (55 segments, no two of them
copies of one edge, :func:`duplicate_pairs`): held-out frames 0.654 px (target <= 0.8), real events
93.2 % within 2 px (>= 92 %), real events median 0.562 px (target <= 0.45, not reached). The
median's floor is the plain interpolated ground truth: lines fitted to the validation events
themselves (:func:`refine_with_events`, circular) reach only 0.500 px; at the locally smoothed
ground truth (``pose_smoothing``, a diagnostic) the same map gives 0.505 px (50 ms half-window).
Merging detections within 10 mm instead of 4 mm gave the consistency gain: with 4 mm some edges
were split into two copies 4 mm apart and others dropped by the consistency test.

Frames and conventions
----------------------
World = motion-capture frame of ``groundtruth.txt``. Poses are world to camera (``X_c = R X_w + t``),
taken from the interpolated ground truth at ``frame time + FRAME_POSE_OFFSET`` (+10 ms, see the data
README) for frames and at the event's own time for events. A map built with a camera offset
(:attr:`WallMap.camera_offset`, ``delta``) must be projected with ``X_c = R X_w + t - delta``:
:func:`with_camera_offset` wraps a recording so that its trajectory does that. "Undistorted pixels"
are pixels of the ideal pinhole camera with the same ``K``.

Cache
-----
:func:`build_map` caches its result as a text map under ``$EVENTGEOM_CACHE`` (default
``~/.cache/eventgeom``) named ``wallmap-<hash>.txt``, the hash covering its parameters and the
recording (frame times, calibration, number of events); ``cache=False`` (CLI ``--no-cache``)
rebuilds. The committed map ``eventgeom/data/ecd_shapes_rotation_map.txt`` is what
:func:`load_map` returns by default; ``python -m eventgeom realdata map`` rewrites it.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ._checks import as_array
from .camera import PinholeCamera
from .errors import DegenerateError
from .lines import Lines3D

if TYPE_CHECKING:
    import argparse

__all__ = [
    "FRAME_POSE_OFFSET", "BUILD_DEFAULTS", "TARGETS", "Detections", "WallMap", "frame_poses",
    "smoothed_poses_at", "with_camera_offset", "angular_speed_deg", "pose_jitter_deg", "slow_frames",
    "default_split", "undistort_frame", "log_image", "detect_segments", "subpixel_edges", "estimate_wall_plane",
    "lift_segments", "project_points", "merge_detections", "duplicate_pairs", "label_support",
    "refine_with_events",
    "build_map", "save_map", "load_map", "default_map_path", "cache_dir", "event_distances",
    "held_out_errors", "validate_map", "format_validation", "register_cli",
]

Array = NDArray[np.float64]

FRAME_POSE_OFFSET = 0.010
"""Seconds added to a frame's timestamp to get the ground-truth pose that fits it (data README)."""

DEFAULT_MAP_NAME = "ecd_shapes_rotation_map.txt"


# ---------------------------------------------------------------------------------------------- io glue
def _read_frame(path: Any) -> NDArray[np.uint8]:
    from .io import read_frame

    return read_frame(path)


# ---------------------------------------------------------------------------------------------- poses
class _OffsetTrajectory:
    """A trajectory whose optical centre is shifted by ``offset`` (camera frame): ``t -> t - offset``."""

    def __init__(self, traj: Any, offset: Array) -> None:
        self._traj = traj
        self.offset = np.asarray(offset, float)

    @property
    def time_range(self) -> tuple[float, float]:
        return self._traj.time_range

    def poses_at(self, ts: Any) -> tuple[Array, Array]:
        R, t = self._traj.poses_at(ts)
        return R, np.asarray(t, float) - self.offset

    def pose_at(self, t: float) -> Any:
        from .geometry import Pose

        R, tt = self.poses_at(np.array([float(t)]))
        return Pose(R[0], tt[0])

    def __getattr__(self, name: str) -> Any:
        return getattr(self._traj, name)


class _RecordingView:
    """A recording with its trajectory replaced (everything else delegated)."""

    def __init__(self, rec: Any, trajectory: Any) -> None:
        self._rec = rec
        self.trajectory = trajectory

    def __getattr__(self, name: str) -> Any:
        return getattr(self._rec, name)


def with_camera_offset(rec: Any, offset: Any) -> Any:
    """``rec`` whose ground-truth poses put the optical centre at ``offset`` (camera frame, metres)
    from the motion-capture pose: ``X_c = R X_w + t - offset``. A zero offset returns ``rec``."""
    offset = as_array(offset, "offset", (3,))
    if not np.any(offset):
        return rec
    base = rec._rec if isinstance(rec, _RecordingView) else rec
    return _RecordingView(base, _OffsetTrajectory(base.trajectory, offset))


def smoothed_poses_at(rec: Any, times: Any, half_window: float = 0.025, step: float = 0.005,
                      degree: int = 2) -> tuple[Array, Array]:
    """Locally smoothed ground-truth world-to-camera poses at ``times`` (N,).

    The interpolated ground truth is sampled every ``step`` seconds over ``+- half_window`` (clipped
    to the trajectory's range); rotation vectors relative to the centre sample and camera centres
    are fitted by a polynomial of ``degree`` in time (least squares, vectorised over ``times``) and
    evaluated at the centre. This removes the motion-capture jitter (single 5 ms steps of up to
    about 1 degree) without lagging the motion.

    Returns
    -------
    R : ndarray, shape (N, 3, 3)
    t : ndarray, shape (N, 3)
    """
    from scipy.spatial.transform import Rotation

    times = np.atleast_1d(np.asarray(times, float))
    lo, hi = rec.trajectory.time_range
    offs = np.arange(-half_window, half_window + 0.5 * step, step)
    ts = np.clip(times[:, None] + offs[None, :], lo, hi)
    R, t = rec.trajectory.poses_at(ts.ravel())
    R = np.asarray(R, float).reshape(times.size, offs.size, 3, 3)
    t = np.asarray(t, float).reshape(times.size, offs.size, 3)
    Rc, _ = rec.trajectory.poses_at(np.clip(times, lo, hi))
    C = -np.einsum("nkji,nkj->nki", R, t)  # camera centres
    # relative rotations R_k Rc^T (world->camera, left perturbation)
    rel = np.einsum("nkij,nlj->nkil", R, Rc)
    rv = Rotation.from_matrix(rel.reshape(-1, 3, 3)).as_rotvec().reshape(times.size, offs.size, 3)
    dt = ts - times[:, None]
    A = dt[..., None] ** np.arange(degree + 1)  # (N, k, deg+1)
    # per-time least squares; the constant term is the smoothed value at dt = 0
    pinv = np.linalg.pinv(A)  # (N, deg+1, k)
    rv0 = np.einsum("nk,nkj->nj", pinv[:, 0, :], rv)
    C0 = np.einsum("nk,nkj->nj", pinv[:, 0, :], C)
    Rs = np.einsum("nij,njl->nil", Rotation.from_rotvec(rv0).as_matrix(), Rc)
    return Rs, -np.einsum("nij,nj->ni", Rs, C0)


def frame_poses(rec: Any, frames: Any, offset: float = FRAME_POSE_OFFSET,
                smooth: float | None = None) -> tuple[Array, Array]:
    """Ground-truth world-to-camera poses of frames ``frames`` (indices into ``rec.image_times``).

    ``smooth``: half-window (s) of :func:`smoothed_poses_at`; ``None`` for the plain interpolated
    ground truth.

    Returns
    -------
    R : ndarray, shape (F, 3, 3)
        ``R_cw`` at ``image_times[frames] + offset``.
    t : ndarray, shape (F, 3)
        ``t_cw`` at the same times.
    """
    frames = np.atleast_1d(np.asarray(frames, dtype=np.int64))
    times = np.asarray(rec.image_times, float)[frames] + offset
    if smooth:
        return smoothed_poses_at(rec, times, half_window=smooth)
    R, t = rec.trajectory.poses_at(times)
    return np.asarray(R, float).reshape(-1, 3, 3), np.asarray(t, float).reshape(-1, 3)


def angular_speed_deg(rec: Any, times: Any, half_window: float = 0.01) -> Array:
    """Ground-truth angular speed (deg/s) at ``times`` (N,), from a central difference of the
    interpolated orientations over ``+- half_window`` seconds (smooths the 5 ms jitter)."""
    times = np.atleast_1d(np.asarray(times, float))
    R0, _ = rec.trajectory.poses_at(times - half_window)
    R1, _ = rec.trajectory.poses_at(times + half_window)
    dR = np.einsum("nij,nkj->nik", R1, R0)
    cos = np.clip((np.trace(dR, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    return np.degrees(np.arccos(cos)) / (2.0 * half_window)


def pose_jitter_deg(rec: Any, times: Any, half_window: float = 0.015, step: float = 0.005) -> Array:
    """Local roughness of the ground-truth orientation at ``times`` (N,), degrees.

    The orientation is sampled every ``step`` seconds over ``+- half_window``; the score is the
    largest deviation of a sample from the geodesic midpoint of its two neighbours (the ground truth
    has single 5 ms steps of up to about 1 degree, which would bias anything built on that frame).
    """
    times = np.atleast_1d(np.asarray(times, float))
    offs = np.arange(-half_window, half_window + 0.5 * step, step)
    ts = (times[:, None] + offs[None, :]).ravel()
    R, _ = rec.trajectory.poses_at(ts)
    R = np.asarray(R, float).reshape(times.size, offs.size, 3, 3)
    from scipy.spatial.transform import Rotation

    Rp, Rc, Rn = R[:, :-2], R[:, 1:-1], R[:, 2:]
    # midpoint of neighbours: Rp exp(0.5 log(Rp^T Rn)); deviation angle of Rc from it
    rel = Rotation.from_matrix(np.einsum("nkji,nkjl->nkil", Rp, Rn).reshape(-1, 3, 3))
    half = Rotation.from_rotvec(0.5 * rel.as_rotvec()).as_matrix().reshape(Rp.shape)
    mid = np.einsum("nkij,nkjl->nkil", Rp, half)
    dev = Rotation.from_matrix(np.einsum("nkji,nkjl->nkil", mid, Rc).reshape(-1, 3, 3)).magnitude()
    return np.degrees(dev.reshape(times.size, -1).max(axis=1))


def slow_frames(rec: Any, max_speed_deg: float = 25.0, max_jitter_deg: float | None = 0.12,
                offset: float = FRAME_POSE_OFFSET) -> NDArray[np.int64]:
    """Indices of the frames usable for mapping: ground-truth angular speed below ``max_speed_deg``
    (deg/s; faster frames are motion-blurred), ground truth locally smooth (:func:`pose_jitter_deg`
    below ``max_jitter_deg``, ``None`` to skip), time inside the trajectory's range."""
    times = np.asarray(rec.image_times, float) + offset
    lo, hi = rec.trajectory.time_range
    ok = (times - 0.02 >= lo) & (times + 0.02 <= hi)
    idx = np.flatnonzero(ok)
    w = angular_speed_deg(rec, times[idx])
    idx = idx[w < max_speed_deg]
    if max_jitter_deg is not None and idx.size:
        idx = idx[pose_jitter_deg(rec, times[idx]) < max_jitter_deg]
    return idx


# ---------------------------------------------------------------------------------------------- detection
@dataclass(frozen=True)
class Detections:
    """LSD segments of several undistorted frames (struct of arrays).

    Attributes
    ----------
    frame : ndarray, shape (M,)
        Frame index (into ``rec.image_times``) of each segment.
    uv : ndarray, shape (M, 2, 2)
        Endpoints in undistorted pixels; the direction ``uv[:, 1] - uv[:, 0]`` is LSD's, which keeps
        the dark side on a fixed hand, so one edge has the same direction in every frame.
    """

    frame: NDArray[np.int64]
    uv: Array

    def __len__(self) -> int:
        return int(self.frame.shape[0])

    def select(self, mask: Any) -> Detections:
        return Detections(self.frame[mask], self.uv[mask])

    @property
    def frames(self) -> NDArray[np.int64]:
        """Distinct frame indices, sorted."""
        return np.unique(self.frame)

    def lengths(self) -> Array:
        return np.linalg.norm(self.uv[:, 1] - self.uv[:, 0], axis=1)


def undistort_frame(img: Any, camera: PinholeCamera) -> NDArray[np.uint8]:
    """Undistort a frame to the ideal pinhole camera with the same ``K`` (bilinear, OpenCV)."""
    import cv2

    img = np.asarray(img)
    if img.ndim != 2:
        raise ValueError(f"img must be a grayscale image (H, W), found shape {img.shape}")
    return cv2.undistort(img, camera.K, camera.dist)


def log_image(img: Any, eps: float = 1.0) -> NDArray[np.uint8]:
    """``log(img + eps)`` rescaled to 0..255 (uint8): the event camera responds to log intensity, so
    edges detected on it sit where events fire (on a dim frame the intensity edge lies about half a
    pixel towards the bright side of the log-intensity edge)."""
    lg = np.log(np.asarray(img, float) + eps)
    lo, hi = float(lg.min()), float(lg.max())
    return np.clip(np.rint(255.0 * (lg - lo) / max(hi - lo, 1e-9)), 0, 255).astype(np.uint8)


def _lsd_segments(img: NDArray[np.uint8], min_length: float) -> Array:
    import cv2

    lsd = cv2.createLineSegmentDetector(cv2.LSD_REFINE_STD)
    seg = lsd.detect(img)[0]
    if seg is None:
        return np.zeros((0, 2, 2))
    seg = np.asarray(seg, float).reshape(-1, 2, 2)
    keep = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1) >= min_length
    return seg[keep]


def detect_segments(rec: Any, frames: Any, min_length: float = 8.0, border: float = 3.0,
                    log: bool = True, log_eps: float = 1.0, progress: bool = False) -> Detections:
    """Detect straight segments with LSD in the undistorted frames ``frames``.

    With ``log`` (default), LSD runs on the log image (:func:`log_image`), where the edges are
    where the events fire.

    Segments shorter than ``min_length`` pixels are dropped, and so are those with an endpoint
    within ``border`` pixels of the valid (mapped) area of the undistorted image.
    """
    from tqdm.auto import tqdm

    cam: PinholeCamera = rec.camera
    frames = np.atleast_1d(np.asarray(frames, dtype=np.int64))
    valid = _valid_undistorted_mask(cam, border)
    out_f, out_uv = [], []
    for k in tqdm(frames, desc="LSD on slow frames", disable=not progress, leave=False):
        img = undistort_frame(_read_frame(rec.image_paths[k]), cam)
        if log:
            img = log_image(img, log_eps)
        seg = _lsd_segments(img, min_length)
        if seg.shape[0]:
            ij = np.clip(np.rint(seg).astype(int), 0, [cam.width - 1, cam.height - 1])
            ok = valid[ij[..., 1], ij[..., 0]].all(axis=1)
            seg = seg[ok]
        out_f.append(np.full(seg.shape[0], k, dtype=np.int64))
        out_uv.append(seg)
    return Detections(np.concatenate(out_f) if out_f else np.zeros(0, np.int64),
                      np.concatenate(out_uv) if out_uv else np.zeros((0, 2, 2)))


def subpixel_edges(rec: Any, det: Detections, log_eps: float = 8.0, n_samples: int = 20,
                   half_width: float = 2.0, step: float = 0.25, max_shift: float = 1.5,
                   progress: bool = False) -> Detections:
    """Move every detection onto the sub-pixel peak of the log-intensity gradient across it.

    For each segment, ``n_samples`` points between 10 % and 90 % of its length are sampled along its
    normal over ``+- half_width`` px (``step``); at each, the peak of ``|d log(I + log_eps) / d
    normal|`` (the undistorted frame's log image in floating point, no 8-bit rounding) is
    located with a parabolic fit. The log image is sampled with cubic splines and differentiated
    along the normal (bilinear samples of its gradient would pull every peak onto the pixel grid,
    by up to 0.3 px). A line ``shift = a + b s`` (``s`` in 0..1 along the segment) is
    fitted to the peaks within 0.75 px of their median (at least 5), and the endpoints are moved
    by it along the normal; segments whose shift would exceed ``max_shift`` px, or with too few
    peaks, are left as LSD placed them. Frames are read and undistorted again (loop over frames;
    vectorised over segments and samples).

    Returns
    -------
    Detections
        Same frames and directions, endpoints moved (undistorted pixels).
    """
    from scipy.ndimage import map_coordinates, spline_filter
    from tqdm.auto import tqdm

    if len(det) == 0:
        return det
    uv = det.uv.copy()
    offs = np.arange(-half_width, half_width + 1e-9, step)
    s = np.linspace(0.1, 0.9, n_samples)
    for f in tqdm(np.unique(det.frame), desc="sub-pixel edges", disable=not progress, leave=False):
        idx = np.flatnonzero(det.frame == f)
        img = undistort_frame(_read_frame(rec.image_paths[f]), rec.camera).astype(float)
        coef = spline_filter(np.log(img + log_eps), order=3)
        a, dv = uv[idx, 0], uv[idx, 1] - uv[idx, 0]
        u = dv / np.maximum(np.linalg.norm(dv, axis=1, keepdims=True), 1e-12)
        nr = np.stack([-u[:, 1], u[:, 0]], axis=1)
        P = (a[:, None, None] + s[None, :, None, None] * dv[:, None, None]
             + offs[None, None, :, None] * nr[:, None, None])  # (S, n_samples, n_offs, 2)
        lg = map_coordinates(coef, [P[..., 1].ravel(), P[..., 0].ravel()], order=3, mode="nearest",
                             prefilter=False).reshape(P.shape[:-1])
        G = np.abs(np.gradient(lg, step, axis=2))
        k = np.argmax(G, axis=2)
        valid = (k > 0) & (k < offs.size - 1)
        kk = np.clip(k, 1, offs.size - 2)[..., None]
        g0, g1, g2 = (np.take_along_axis(G, kk + j, axis=2)[..., 0] for j in (-1, 0, 1))
        den = g0 - 2.0 * g1 + g2
        frac = np.where(den < 0, 0.5 * (g0 - g2) / np.where(den < 0, den, -1.0), 0.0)
        o = offs[kk[..., 0]] + np.clip(frac, -0.5, 0.5) * step
        med = np.median(np.where(valid, o, np.nan), axis=1, keepdims=True) if valid.any() else o
        w = (valid & (np.abs(o - med) < 0.75)).astype(float)
        # weighted least squares of o = c0 + c1 s per segment (closed-form 2x2 normal equations)
        S0, S1, S2 = w.sum(1), (w * s).sum(1), (w * s * s).sum(1)
        T0, T1 = (w * o).sum(1), (w * o * s).sum(1)
        det2 = S0 * S2 - S1 ** 2
        ok = (S0 >= 5) & (det2 > 1e-9)
        c1 = np.where(ok, (S0 * T1 - S1 * T0) / np.where(ok, det2, 1.0), 0.0)
        c0 = np.where(ok, (T0 - c1 * S1) / np.maximum(S0, 1.0), 0.0)
        sh = np.stack([c0, c0 + c1], axis=1)  # shift at s = 0 and s = 1
        ok &= np.all(np.abs(sh) <= max_shift, axis=1)
        uv[idx] += np.where(ok[:, None, None], sh[..., None] * nr[:, None, :], 0.0)
    return Detections(det.frame, uv)


def _valid_undistorted_mask(cam: PinholeCamera, border: float) -> NDArray[np.bool_]:
    """Pixels of the undistorted image whose source lies inside the sensor by ``border`` pixels."""
    u, v = np.meshgrid(np.arange(cam.width, dtype=float), np.arange(cam.height, dtype=float))
    uv = np.stack([u, v], axis=-1)
    src = cam.normalized_to_pixels(cam.pixels_to_normalized(uv, undistort=False), distort=True)
    return ((src[..., 0] >= border - 0.5) & (src[..., 0] <= cam.width - 0.5 - border)
            & (src[..., 1] >= border - 0.5) & (src[..., 1] <= cam.height - 0.5 - border))


# ---------------------------------------------------------------------------------------------- geometry
def project_points(K: Array, R: Array, t: Array, X: Any) -> Array:
    """World points ``X`` (F, ..., 3) -> undistorted pixels (F, ..., 2) with poses ``R`` (F, 3, 3),
    ``t`` (F, 3). Points behind the camera give NaN."""
    X = np.asarray(X, float)
    F = R.shape[0]
    Xf = X.reshape(F, -1, 3)
    Xc = np.einsum("fij,fnj->fni", R, Xf) + t[:, None, :]
    z = Xc[..., 2]
    z = np.where(z > 1e-9, z, np.nan)
    x, y = Xc[..., 0] / z, Xc[..., 1] / z
    u = K[0, 0] * x + K[0, 1] * y + K[0, 2]
    v = K[1, 1] * y + K[1, 2]
    return np.stack([u, v], axis=-1).reshape(X.shape[:-1] + (2,))


def _rays(K: Array, R: Array, t: Array, uv: Array) -> tuple[Array, Array]:
    """Camera centres (F, 3) and world ray directions (F, ..., 3) of undistorted pixels (F, ..., 2)."""
    Kinv = np.linalg.inv(K)
    F = R.shape[0]
    uvf = uv.reshape(F, -1, 2)
    h = np.concatenate([uvf, np.ones(uvf.shape[:-1] + (1,))], axis=-1) @ Kinv.T
    dirs = np.einsum("fji,fnj->fni", R, h)  # R^T h
    C = -np.einsum("fji,fj->fi", R, t)
    return C, dirs.reshape(uv.shape[:-1] + (3,))


def _lift(K: Array, R: Array, t: Array, uv: Array, n: Array, d: float) -> Array:
    """Intersect the rays of undistorted pixels ``uv`` (F, ..., 2) with the plane ``n . X = d``."""
    C, dirs = _rays(K, R, t, uv)
    F = R.shape[0]
    dirs_f = dirs.reshape(F, -1, 3)
    s = (d - C @ n)[:, None] / (dirs_f @ n)
    X = C[:, None, :] + s[..., None] * dirs_f
    return X.reshape(uv.shape[:-1] + (3,))


def lift_segments(rec: Any, det: Detections, plane_n: Any, plane_d: float,
                  offset: float = FRAME_POSE_OFFSET, smooth: float | None = None) -> Array:
    """Lift detections onto the plane ``plane_n . X_w = plane_d``: world endpoints, shape (M, 2, 3).

    Poses from :func:`frame_poses` (``offset``, ``smooth``)."""
    n = as_array(plane_n, "plane_n", (3,))
    n = n / np.linalg.norm(n)
    R, t = frame_poses(rec, det.frame, offset, smooth)
    return _lift(rec.camera.K, R, t, det.uv, n, float(plane_d))


def _point_line_dist(p: Array, a: Array, b: Array) -> Array:
    """Signed distance of points ``p`` (..., 2) to the infinite lines through ``a``, ``b`` (..., 2)."""
    d = b - a
    L = np.linalg.norm(d, axis=-1)
    return ((p[..., 0] - a[..., 0]) * d[..., 1] - (p[..., 1] - a[..., 1]) * d[..., 0]) / np.maximum(L, 1e-12)


def _point_segment_dist(p: Array, a: Array, b: Array) -> Array:
    """Distance of points ``p`` (..., 2) to the segments ``[a, b]`` (..., 2) (broadcast)."""
    ab = b - a
    ap = p - a
    den = np.maximum(np.sum(ab * ab, axis=-1), 1e-12)
    s = np.clip(np.sum(ap * ab, axis=-1) / den, 0.0, 1.0)
    q = a + s[..., None] * ab
    return np.linalg.norm(p - q, axis=-1)


# ---------------------------------------------------------------------------------------------- plane
def _plane_basis(n: Array) -> tuple[Array, Array]:
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(n, a)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(n, e1)


def _pair_list(C: Array, min_baseline: float, max_pairs: int) -> NDArray[np.int64]:
    i, j = np.triu_indices(C.shape[0], 1)
    b = np.linalg.norm(C[i] - C[j], axis=1)
    keep = b >= min_baseline
    i, j, b = i[keep], j[keep], b[keep]
    order = np.argsort(-b)[:max_pairs]
    return np.stack([i[order], j[order]], axis=1)


def _match_pairs(K: Array, R: Array, t: Array, segs: list[Array], pairs: NDArray[np.int64], n: Array,
                 d: float, thresh: float, max_angle_deg: float = 6.0) -> list[tuple[int, int, Array, Array]]:
    """For each frame pair (a, b): segments of a transferred to b through the plane, matched to b's
    segments (same signed direction within ``max_angle_deg``, overlapping, both endpoints within
    ``thresh`` px of b's line). Returns (a, b, idx_a, idx_b) per pair."""
    out = []
    cos_max = np.cos(np.radians(max_angle_deg))
    for a, b in pairs:
        sa, sb = segs[a], segs[b]
        if sa.shape[0] == 0 or sb.shape[0] == 0:
            continue
        X = _lift(K, R[a:a + 1], t[a:a + 1], sa[None], n, d)[0]
        p = project_points(K, R[b:b + 1], t[b:b + 1], X[None])[0]  # (Ma, 2, 2)
        if not np.all(np.isfinite(p)):
            continue
        da = p[:, 1] - p[:, 0]
        da /= np.linalg.norm(da, axis=1, keepdims=True)
        db = sb[:, 1] - sb[:, 0]
        db /= np.linalg.norm(db, axis=1, keepdims=True)
        cos = da @ db.T  # (Ma, Mb)
        e0 = np.abs(_point_line_dist(p[:, None, 0], sb[None, :, 0], sb[None, :, 1]))
        e1 = np.abs(_point_line_dist(p[:, None, 1], sb[None, :, 0], sb[None, :, 1]))
        err = np.maximum(e0, e1)
        mid = 0.5 * (p[:, 0] + p[:, 1])
        ovl = _point_segment_dist(mid[:, None], sb[None, :, 0], sb[None, :, 1])
        midb = 0.5 * (sb[:, 0] + sb[:, 1])
        ovl2 = _point_segment_dist(midb[None, :], p[:, None, 0], p[:, None, 1])
        ok = (cos > cos_max) & (np.minimum(ovl, ovl2) < thresh + 1.0)
        err = np.where(ok, err, np.inf)
        jb = np.argmin(err, axis=1)
        good = np.isfinite(err[np.arange(err.shape[0]), jb]) & (err[np.arange(err.shape[0]), jb] < thresh)
        if np.any(good):
            out.append((int(a), int(b), np.flatnonzero(good), jb[good]))
    return out


def _plane_residuals(K: Array, R: Array, t: Array, segs: list[Array], matches: list, n: Array,
                     d: float) -> Array:
    res = []
    for a, b, ia, ib in matches:
        X = _lift(K, R[a:a + 1], t[a:a + 1], segs[a][ia][None], n, d)[0]
        p = project_points(K, R[b:b + 1], t[b:b + 1], X[None])[0]
        sb = segs[b][ib]
        r = _point_line_dist(p, sb[:, None, 0], sb[:, None, 1]).ravel()
        res.append(r)
    return np.concatenate(res) if res else np.zeros(0)


def _initial_plane(R: Array, t: Array, depth: float) -> tuple[Array, float]:
    """Plane facing the first camera head-on at ``depth`` metres along its optical axis."""
    C = -R[0].T @ t[0]
    z = R[0].T @ np.array([0.0, 0.0, 1.0])
    n = -z
    return n, float(n @ (C + depth * z))


def estimate_wall_plane(rec: Any, frames: Any = None, det: Detections | None = None, *,
                        min_baseline: float = 0.05, max_pairs: int = 400,
                        depths: Sequence[float] = tuple(np.linspace(0.5, 1.2, 36)),
                        thresholds: Sequence[float] = (3.0, 2.0, 1.5, 1.5),
                        offset: float = FRAME_POSE_OFFSET, smooth: float | None = None,
                        camera_offset: bool = False, return_info: bool = False,
                        progress: bool = False) -> Any:
    """Estimate the wall plane ``n_w . X_w = d_w`` in the world (motion-capture) frame.

    Segments detected in slow frames (``frames``, default :func:`slow_frames`) are transferred
    between every pair of frames at least ``min_baseline`` metres apart through the plane (lift
    onto the plane from one frame, project into the other at the ground-truth poses) and matched to
    the other frame's segments. A sweep over ``depths`` along the first frame's optical axis picks
    the plane with the most matches; then a robust (Huber, 1 px) least-squares fit of the three
    plane parameters minimises the transferred endpoints' distances to their matched lines, with
    matches recomputed at each of ``thresholds`` (px).

    Parameters
    ----------
    rec : EcdRecording
        From :func:`eventgeom.io.load_ecd` (needs ``camera``, ``trajectory``, ``image_times``,
        ``image_paths``).
    frames : array-like of int, optional
        Frame indices to use; default the slow frames.
    det : Detections, optional
        Precomputed detections of those frames (detected here otherwise).
    offset, smooth : float
        Frame-to-pose time offset and ground-truth smoothing, see :func:`frame_poses`.
    camera_offset : bool
        Also fit a constant offset ``delta`` (camera frame) of the optical centre from the
        motion-capture pose (``t -> t - delta``; 3 more parameters, returned in ``info``). On
        ``shapes_rotation`` it comes out at about (-0.3, 1.1, 2.2) cm and lowers the transfer
        residuals; the plane returned is then the plane for the corrected cameras.

    Returns
    -------
    n_w : ndarray, shape (3,)
        Unit normal, pointing from the wall towards the camera side.
    d_w : float
        Offset (metres): the plane is ``n_w . X_w = d_w``.
    info : dict
        Only with ``return_info=True``: ``rms_px``, ``median_abs_px``, ``n_residuals``, ``n_pairs``,
        ``frames``, ``depth_scores``, ``camera_offset`` (zeros unless fitted).

    Raises
    ------
    DegenerateError
        If fewer than two frames are ``min_baseline`` apart or too few segments match.
    """
    from scipy.optimize import least_squares

    if det is None:
        if frames is None:
            frames = slow_frames(rec, offset=offset)
        det = detect_segments(rec, frames, progress=progress)
    elif frames is None:
        frames = det.frames
    frames = np.unique(np.asarray(frames, dtype=np.int64))
    if frames.size < 2:
        raise DegenerateError(f"frames: need at least two frames, found {frames.size}")
    K = rec.camera.K
    R, t = frame_poses(rec, frames, offset, smooth)
    C = -np.einsum("fji,fj->fi", R, t)
    segs = [det.uv[det.frame == f] for f in frames]
    pairs = _pair_list(C, min_baseline, max_pairs)
    if pairs.shape[0] == 0:
        raise DegenerateError(f"no pair of frames is at least min_baseline={min_baseline} m apart "
                              f"(largest baseline {np.max(np.linalg.norm(C[:, None] - C[None], axis=2)):.3f} m)")
    # sweep the depth along the first camera's optical axis
    scores = []
    for depth in depths:
        n0, d0 = _initial_plane(R, t, depth)
        m = _match_pairs(K, R, t, segs, pairs, n0, d0, thresholds[0])
        scores.append(sum(len(x[2]) for x in m))
    n, d = _initial_plane(R, t, float(depths[int(np.argmax(scores))]))
    e1, e2 = _plane_basis(n)

    npar = 6 if camera_offset else 3

    def unpack(x: Array) -> tuple[Array, float, Array]:
        nn = n + x[0] * e1 + x[1] * e2
        nn = nn / np.linalg.norm(nn)
        return nn, d + x[2], (t - x[3:6]) if camera_offset else t

    def resid(x: Array, mm: list) -> Array:
        nn, dd, tt = unpack(x)
        return _plane_residuals(K, R, tt, segs, mm, nn, dd)

    x = np.zeros(npar)
    matches: list = []
    for th in thresholds:
        nn, dd, tt = unpack(x)
        matches = _match_pairs(K, R, tt, segs, pairs, nn, dd, th)
        if sum(len(m[2]) for m in matches) < 10:
            raise DegenerateError("too few segments match across frames to fit the wall plane")
        sol = least_squares(resid, x, args=(matches,), loss="huber", f_scale=1.0, x_scale=0.01)
        x = sol.x
    n_w, d_w, tt = unpack(x)
    delta = x[3:6].copy() if camera_offset else np.zeros(3)
    if n_w @ C[0] - d_w < 0:  # normal towards the camera side
        n_w, d_w = -n_w, -d_w
    if not return_info:
        return n_w, float(d_w)
    r = _plane_residuals(K, R, tt, segs, matches, n_w, d_w)
    info = {"rms_px": float(np.sqrt(np.mean(r ** 2))), "median_abs_px": float(np.median(np.abs(r))),
            "n_residuals": int(r.size), "n_pairs": len(matches), "frames": frames,
            "depth_scores": np.asarray(scores), "camera_offset": delta}
    return n_w, float(d_w), info


# ---------------------------------------------------------------------------------------------- map
@dataclass(frozen=True)
class WallMap:
    """Straight edges of the wall, in the world (motion-capture) frame.

    Attributes
    ----------
    segments : ndarray, shape (K, 2, 3)
        World endpoints of each edge (metres), on the plane.
    plane_n : ndarray, shape (3,)
        Unit normal of the wall plane ``plane_n . X_w = plane_d``, towards the camera side.
    plane_d : float
        Plane offset (metres).
    n_frames : ndarray, shape (K,)
        Number of frames in which the merged edge was detected.
    support : ndarray, shape (K,)
        Number of real events (first 0.5 s) within 2 px (undistorted) of the edge projected at the
        ground-truth pose; ``-1`` when unknown.
    camera_offset : ndarray, shape (3,)
        Position of the optical centre relative to the motion-capture pose, in the camera frame
        (metres), with which the map was built and must be projected: ``X_c = R X_w + t -
        camera_offset`` (see :func:`with_camera_offset`). Zero (the default map): the plain ground
        truth.
    """

    segments: Array
    plane_n: Array
    plane_d: float
    n_frames: NDArray[np.int64]
    support: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    camera_offset: Array = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        object.__setattr__(self, "camera_offset", as_array(self.camera_offset, "camera_offset", (3,)))
        seg = as_array(self.segments, "segments", (None, 2, 3))
        K = seg.shape[0]
        n = as_array(self.plane_n, "plane_n", (3,))
        if abs(np.linalg.norm(n) - 1.0) > 1e-6:
            raise ValueError(f"plane_n must be a unit vector, found norm {np.linalg.norm(n)}")
        nf = np.asarray(self.n_frames, dtype=np.int64).reshape(-1)
        if nf.shape != (K,):
            raise ValueError(f"n_frames must have shape ({K},), found {nf.shape}")
        sup = np.asarray(self.support, dtype=np.int64).reshape(-1)
        if sup.size == 0:
            sup = np.full(K, -1, dtype=np.int64)
        if sup.shape != (K,):
            raise ValueError(f"support must have shape ({K},), found {sup.shape}")
        object.__setattr__(self, "segments", seg)
        object.__setattr__(self, "plane_n", n)
        object.__setattr__(self, "plane_d", float(self.plane_d))
        object.__setattr__(self, "n_frames", nf)
        object.__setattr__(self, "support", sup)

    def __len__(self) -> int:
        return int(self.segments.shape[0])

    def lines(self) -> Lines3D:
        """The edges as infinite world lines (Plücker)."""
        return Lines3D.from_endpoints(self.segments[:, 0], self.segments[:, 1])

    def lengths(self) -> Array:
        return np.linalg.norm(self.segments[:, 1] - self.segments[:, 0], axis=1)

    def subset(self, mask: Any) -> WallMap:
        """The edges selected by a boolean mask or indices."""
        return WallMap(self.segments[mask], self.plane_n, self.plane_d, self.n_frames[mask],
                       self.support[mask], self.camera_offset)

    def event_supported(self, min_events: int = 20) -> WallMap:
        """The edges with at least ``min_events`` supporting real events (drops sheet borders, tape).

        Raises
        ------
        ValueError
            If the support is unknown (``-1``; compute it with :func:`label_support`).
        """
        if np.any(self.support < 0):
            raise ValueError("support is unknown for some segments; label the map with label_support()")
        return self.subset(self.support >= min_events)

    def with_support(self, support: Any) -> WallMap:
        return WallMap(self.segments, self.plane_n, self.plane_d, self.n_frames, support, self.camera_offset)


def _in_plane_basis(n: Array, d: float) -> tuple[Array, Array, Array]:
    e1, e2 = _plane_basis(n)
    return n * d, e1, e2


def _lines_from_params(n: Array, d: float, theta: Array, rho: Array, c2: Array) -> tuple[Array, Array]:
    """In-plane lines through ``c2 + rho (cos th, sin th)`` (plane coordinates, ``c2`` (K, 2) a fixed
    centre per line) with direction ``(-sin th, cos th)`` -> world point (K, 3), unit direction (K, 3)."""
    o, e1, e2 = _in_plane_basis(n, d)
    c, s = np.cos(theta), np.sin(theta)
    P = (o + c2[:, :1] * e1 + c2[:, 1:] * e2
         + rho[:, None] * (c[:, None] * e1 + s[:, None] * e2))
    D = -s[:, None] * e1 + c[:, None] * e2
    return P, D


def _line_pixel_residuals(K: Array, R: Array, t: Array, P: Array, D: Array, uv: Array) -> Array:
    """Signed distances (px) of undistorted pixels ``uv`` (M, J, 2) to the projections of world lines
    (point ``P`` (M, 3), direction ``D`` (M, 3)) in frames ``R`` (M, 3, 3), ``t`` (M, 3)."""
    m = np.cross(P, D)
    d_c = np.einsum("mij,mj->mi", R, D)
    m_c = np.einsum("mij,mj->mi", R, m) + np.cross(t, d_c)
    l = m_c @ np.linalg.inv(K)  # pixel lines K^-T m_c
    l = l / np.linalg.norm(l[:, :2], axis=1, keepdims=True)
    return uv[..., 0] * l[:, None, 0] + uv[..., 1] * l[:, None, 1] + l[:, None, 2]


def _cluster(X2: Array, max_angle_deg: float, max_offset: float, max_gap: float) -> NDArray[np.int64]:
    """Connected components of lifted 2D segments ``X2`` (M, 2, 2) that are the same edge."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    M = X2.shape[0]
    D = X2[:, 1] - X2[:, 0]
    L = np.linalg.norm(D, axis=1)
    u = D / L[:, None]
    nrm = np.stack([-u[:, 1], u[:, 0]], axis=1)
    rows, cols = [], []
    cos_max = np.cos(np.radians(max_angle_deg))
    chunk = 512
    for a0 in range(0, M, chunk):
        a = slice(a0, min(M, a0 + chunk))
        cos = u[a] @ u.T
        # perpendicular offsets of b's endpoints from a's line, and of a's from b's
        off_ab = np.abs(np.einsum("ak,abjk->abj", nrm[a], X2[None, :, :, :] - X2[a, None, None, 0]))
        off_ba = np.abs(np.einsum("bk,abjk->abj", nrm, X2[a, None, :, :] - X2[None, :, None, 0]))
        off = np.maximum(off_ab.max(axis=2), off_ba.max(axis=2))
        # gap along a's direction between the intervals
        sa = np.einsum("ak,ajk->aj", u[a], X2[a])  # (A, 2)
        sb = np.einsum("ak,bjk->abj", u[a], X2)  # (A, B, 2)
        gap = np.maximum(sb.min(axis=2) - sa.max(axis=1)[:, None], sa.min(axis=1)[:, None] - sb.max(axis=2))
        ok = (cos > cos_max) & (off < max_offset) & (gap < max_gap)
        r, c = np.nonzero(ok)
        rows.append(r + a0)
        cols.append(c)
    r = np.concatenate(rows)
    c = np.concatenate(cols)
    G = coo_matrix((np.ones(r.size), (r, c)), shape=(M, M))
    _, lab = connected_components(G, directed=False)
    return lab.astype(np.int64)


def merge_detections(rec: Any, det: Detections, plane_n: Any, plane_d: float, *, min_frames: int = 3,
                     min_ratio: float = 0.3, max_angle_deg: float = 3.0, max_offset: float = 0.004,
                     max_gap: float = 0.01, min_length: float = 0.015, refine: bool = True,
                     refine_plane: bool = False, end_quantile: float = 0.5,
                     offset: float = FRAME_POSE_OFFSET,
                     smooth: float | None = None) -> tuple[WallMap, NDArray[np.int64]]:
    """Lift detections onto the plane, merge repeated detections of one edge, keep consistent edges.

    Two detections are the same edge when their lifted world segments have the same signed direction
    within ``max_angle_deg``, each one's endpoints lie within ``max_offset`` metres of the other's
    line, and they overlap or leave a gap below ``max_gap`` metres; edges are the connected
    components of that relation. An edge is kept when detected in at least ``min_frames`` frames and
    in at least ``min_ratio`` of the frames in which it projects inside the image.

    With ``refine``, each edge's in-plane line (2 parameters; with ``refine_plane`` also the plane's
    3) is the robust least-squares fit (Huber, 0.5 px) of the pixel distances of all its detections'
    endpoints to its projection, at each frame's ground-truth pose. Its extent along the line: for
    each end, the ``end_quantile`` (median) over frames of that frame's extreme detected endpoint,
    over the frames in which that end projects inside the image.

    Returns
    -------
    wmap : WallMap
        ``support`` unknown (-1); see :func:`label_support`.
    label : ndarray, shape (M,)
        Edge index of each detection, -1 for dropped ones.
    """
    from scipy.optimize import least_squares
    from scipy.sparse import lil_matrix

    n = as_array(plane_n, "plane_n", (3,))
    n = n / np.linalg.norm(n)
    d = float(plane_d)
    if len(det) == 0:
        raise DegenerateError("det: no detections to merge")
    K = rec.camera.K
    cam: PinholeCamera = rec.camera
    R, t = frame_poses(rec, det.frame, offset, smooth)
    X = _lift(K, R, t, det.uv, n, d)  # (M, 2, 3)
    o, e1, e2 = _in_plane_basis(n, d)
    X2 = np.stack([(X - o) @ e1, (X - o) @ e2], axis=-1)
    lab = _cluster(X2, max_angle_deg, max_offset, max_gap)
    ncl = int(lab.max()) + 1
    # initial in-plane line of each cluster: length-weighted mean direction, mean offset
    w = np.linalg.norm(X2[:, 1] - X2[:, 0], axis=1)
    u = (X2[:, 1] - X2[:, 0]) / w[:, None]
    U = np.zeros((ncl, 2))
    np.add.at(U, lab, u * w[:, None])
    U /= np.linalg.norm(U, axis=1, keepdims=True)
    nr = np.stack([U[:, 1], -U[:, 0]], axis=1)  # normal (cos th, sin th) with direction (-sin, cos)
    theta = np.arctan2(nr[:, 1], nr[:, 0])
    mid = 0.5 * (X2[:, 0] + X2[:, 1])
    W = np.bincount(lab, weights=w, minlength=ncl)
    cen = np.stack([np.bincount(lab, weights=mid[:, k] * w, minlength=ncl) for k in range(2)], 1) / W[:, None]
    rho = np.zeros(ncl)
    # frames per cluster
    pair = np.unique(np.stack([lab, det.frame], 1), axis=0)
    nfr = np.bincount(pair[:, 0], minlength=ncl)
    keep = nfr >= min_frames
    if not np.any(keep):
        raise DegenerateError(f"no edge is detected in at least min_frames={min_frames} frames")
    # refine lines (and optionally the plane) on the kept clusters
    kid = np.flatnonzero(keep)
    remap = np.full(ncl, -1)
    remap[kid] = np.arange(kid.size)
    sel = remap[lab] >= 0
    li = remap[lab[sel]]
    uv_sel, R_sel, t_sel = det.uv[sel], R[sel], t[sel]
    th, rh, c2 = theta[kid], rho[kid], cen[kid]
    nk = kid.size
    if refine:
        def unpack(x: Array) -> tuple[Array, float, Array, Array]:
            if refine_plane:
                nn = n + x[0] * e1 + x[1] * e2
                nn = nn / np.linalg.norm(nn)
                return nn, d + x[2], x[3:3 + nk], x[3 + nk:]
            return n, d, x[:nk], x[nk:]

        def fun(x: Array) -> Array:
            nn, dd, a, b = unpack(x)
            P, D = _lines_from_params(nn, dd, a, b, c2)
            return _line_pixel_residuals(K, R_sel, t_sel, P[li], D[li], uv_sel).ravel()

        npl = 3 if refine_plane else 0
        sp = lil_matrix((2 * li.size, npl + 2 * nk), dtype=int)
        rows = np.arange(2 * li.size)
        sp[rows, npl + np.repeat(li, 2)] = 1
        sp[rows, npl + nk + np.repeat(li, 2)] = 1
        if refine_plane:
            sp[:, :3] = 1
        x0 = np.concatenate([np.zeros(npl), th, rh])
        sol = least_squares(fun, x0, jac_sparsity=sp, loss="huber", f_scale=0.5, x_scale=1e-3, method="trf",
                            max_nfev=50)
        n, d, th, rh = unpack(sol.x)
        if n @ (-R[0].T @ t[0]) - d < 0:
            raise DegenerateError("refined plane flipped to the other side of the camera")
    P, D = _lines_from_params(n, d, th, rh, c2)
    # extents: per frame, extreme detected endpoints along the line, then a quantile over frames
    Xs = _lift(K, R_sel, t_sel, uv_sel, n, d)
    s = np.einsum("mjk,mk->mj", Xs - P[li][:, None, :], D[li])  # (Ms, 2)
    fr_sel = det.frame[sel]
    key = li * (int(det.frame.max()) + 1) + fr_sel
    ukey, inv = np.unique(key, return_inverse=True)
    smin = np.full(ukey.size, np.inf)
    smax = np.full(ukey.size, -np.inf)
    np.minimum.at(smin, inv, s.min(axis=1))
    np.maximum.at(smax, inv, s.max(axis=1))
    kl = ukey // (int(det.frame.max()) + 1)
    kf = ukey % (int(det.frame.max()) + 1)
    # does each end project inside the image (margin 4 px) in that frame?
    Rf, tf = frame_poses(rec, kf, offset, smooth)
    ends = np.stack([P[kl] + smin[:, None] * D[kl], P[kl] + smax[:, None] * D[kl]], axis=1)
    pe = project_points(K, Rf, tf, ends)
    inside = _inside(cam, pe, 4.0)
    lo = np.full(nk, np.nan)
    hi = np.full(nk, np.nan)
    for k in range(nk):  # loop over edges (not events): a few hundred
        m = kl == k
        a = smin[m][inside[m, 0]]
        b = smax[m][inside[m, 1]]
        lo[k] = np.quantile(a, 1 - end_quantile) if a.size else np.min(smin[m])
        hi[k] = np.quantile(b, end_quantile) if b.size else np.max(smax[m])
    seg = np.stack([P + lo[:, None] * D, P + hi[:, None] * D], axis=1)
    ok = (hi - lo) >= min_length
    # consistency: detected in >= min_ratio of the frames where it is fully visible
    frames = det.frames
    Rv, tv = frame_poses(rec, frames, offset, smooth)
    pv = project_points(K, Rv, tv, np.broadcast_to(seg[None], (frames.size,) + seg.shape))
    vis = _inside(cam, pv, 0.0).all(axis=2)  # (F, K)
    seen = np.zeros((frames.size, nk), bool)
    seen[np.searchsorted(frames, fr_sel), li] = True
    ratio = seen.sum(0) / np.maximum(vis.sum(0) + (seen & ~vis).sum(0), 1)
    nfk = seen.sum(0)
    ok &= (ratio >= min_ratio) & (nfk >= min_frames)
    out = WallMap(seg[ok], n, d, nfk[ok])
    final = np.full(nk, -1)
    final[ok] = np.arange(int(ok.sum()))
    label = np.full(len(det), -1, dtype=np.int64)
    label[np.flatnonzero(sel)] = final[li]
    return out, label


def duplicate_pairs(wmap: WallMap, max_angle_deg: float = 8.0, max_offset: float = 0.010,
                    min_overlap: float = -0.002) -> NDArray[np.int64]:
    """Pairs of map segments that look like two copies of one edge.

    A pair ``(i, j)``, ``i < j``, qualifies when the segments have the same signed direction (LSD
    keeps the dark side on a fixed hand, so the two borders of a strip do not qualify) within
    ``max_angle_deg``, both endpoints of ``j`` lie within ``max_offset`` metres of ``i``'s line, and
    their extents along ``i`` overlap by more than ``min_overlap`` metres (a small gap counts).
    A map with one segment per edge has none; copies would lower the event distances artificially
    (each event picks the nearer copy).

    Returns
    -------
    ndarray, shape (P, 2)
        Index pairs.
    """
    o, e1, e2 = _in_plane_basis(wmap.plane_n, wmap.plane_d)
    S = np.stack([(wmap.segments - o) @ e1, (wmap.segments - o) @ e2], axis=-1)  # (K, 2, 2)
    u = S[:, 1] - S[:, 0]
    u = u / np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)
    nrm = np.stack([-u[:, 1], u[:, 0]], axis=1)
    cos = u @ u.T
    off = np.abs(np.einsum("ik,ijek->ije", nrm, S[None] - S[:, None, None, 0])).max(axis=2)  # (K, K)
    si = np.einsum("ik,iek->ie", u, S)  # (K, 2)
    sj = np.einsum("ik,jek->ije", u, S)  # (K, K, 2)
    ovl = np.minimum(si.max(1)[:, None], sj.max(2)) - np.maximum(si.min(1)[:, None], sj.min(2))
    ok = (cos > np.cos(np.radians(max_angle_deg))) & (off < max_offset) & (ovl > min_overlap)
    ok = ok | ok.T  # symmetric: either one's endpoints within max_offset of the other's line
    i, j = np.nonzero(np.triu(ok, 1))
    return np.stack([i, j], axis=1).astype(np.int64)


def _inside(cam: PinholeCamera, uv: Array, margin: float) -> NDArray[np.bool_]:
    ok = np.all(np.isfinite(uv), axis=-1)
    with np.errstate(invalid="ignore"):
        ok &= (uv[..., 0] >= margin - 0.5) & (uv[..., 0] <= cam.width - 0.5 - margin)
        ok &= (uv[..., 1] >= margin - 0.5) & (uv[..., 1] <= cam.height - 0.5 - margin)
    return ok


# ---------------------------------------------------------------------------------------------- events
def _clip_times(rec: Any, ts: Array) -> Array:
    lo, hi = rec.trajectory.time_range
    return np.clip(ts, lo, hi)


def _segment_distance_matrix(p: Array, a: Array, b: Array) -> Array:
    """Distances of points ``p`` (N, 2) to segments ``[a, b]`` (N, K, 2) or (K, 2): (N, K)."""
    if a.ndim == 2:
        a, b = a[None], b[None]
    return _point_segment_dist(p[:, None, :], a, b)


def event_distances(rec: Any, wmap: WallMap, events: Any = None, time_offset: float = 0.0,
                    chunk: int = 4096, pose_smoothing: float | None = None) -> tuple[Array, Array]:
    """Distance (undistorted px) of each real event to every projected map segment.

    Each event's pixel is undistorted (``camera.undistort_pixels``); the map is projected at the
    ground-truth pose interpolated at the event's own time ``+ time_offset`` (the first 0.5 s cannot
    resolve an event-clock offset, so 0 by default; times before the first ground-truth sample use
    that sample). Vectorised over events and segments, in chunks of ``chunk`` events.

    ``pose_smoothing`` (seconds, default ``None``: the plain interpolated ground truth, the issue's
    metric) instead projects at the locally smoothed ground truth (:func:`smoothed_poses_at` with
    that half-window): a diagnostic of how much of the residual is motion-capture jitter.

    Returns
    -------
    nearest : ndarray, shape (E,)
        Distance to the nearest segment (inf if none is in front of the camera).
    D : ndarray, shape (E, K)
        All distances (NaN for segments behind the camera).
    """
    ev = rec.events if events is None else events
    cam: PinholeCamera = rec.camera
    uv = cam.undistort_pixels(np.stack([np.asarray(ev.x, float), np.asarray(ev.y, float)], axis=1))
    ts = _clip_times(rec, np.asarray(ev.t, float) + time_offset)
    E, Kn = uv.shape[0], len(wmap)
    D = np.empty((E, Kn))
    for a0 in range(0, E, chunk):
        a = slice(a0, min(E, a0 + chunk))
        if pose_smoothing:
            R, t = smoothed_poses_at(rec, ts[a], half_window=pose_smoothing)
        else:
            R, t = rec.trajectory.poses_at(ts[a])
        seg = np.broadcast_to(wmap.segments[None], (R.shape[0],) + wmap.segments.shape)
        p = project_points(cam.K, R, t, seg)  # (A, K, 2, 2)
        D[a] = _point_segment_dist(uv[a, None, :], p[:, :, 0], p[:, :, 1])
    with np.errstate(invalid="ignore"):
        nearest = np.where(np.all(np.isnan(D), axis=1), np.inf, np.nanmin(np.where(np.isnan(D), np.inf, D),
                                                                          axis=1))
    return nearest, D


def label_support(rec: Any, wmap: WallMap, radius: float = 2.0, events: Any = None) -> WallMap:
    """The map with ``support`` = number of real events within ``radius`` px of each segment."""
    _, D = event_distances(rec, wmap, events)
    return wmap.with_support(np.sum(D < radius, axis=0))


# ---------------------------------------------------------------------------------------------- split
def default_split(rec: Any, held_out_every: int = 3, **slow_kw: Any) -> tuple[NDArray[np.int64],
                                                                             NDArray[np.int64]]:
    """Split the slow frames into (build, held-out): every ``held_out_every``-th slow frame (in time
    order, starting with the second) is held out for validation."""
    fr = slow_frames(rec, **slow_kw)
    mask = (np.arange(fr.size) % held_out_every) == 1
    return fr[~mask], fr[mask]


def held_out_errors(rec: Any, wmap: WallMap, frames: Any, det: Detections | None = None,
                    margin: float = 2.0, offset: float = FRAME_POSE_OFFSET) -> tuple[Array, NDArray[np.int64]]:
    """Per (frame, map segment) error on frames ``frames``: the worse of the two endpoints' distances
    (undistorted px) to the nearest LSD segment detected in that frame, for every map segment whose
    both endpoints project inside the image (``margin`` px). Frames are detected with the same
    settings as the map (:data:`BUILD_DEFAULTS`) unless ``det`` is given.

    Returns
    -------
    err : ndarray, shape (P,)
    seg : ndarray, shape (P,)
        Map segment index of each error.
    """
    frames = np.atleast_1d(np.asarray(frames, dtype=np.int64))
    if frames.size == 0 or len(wmap) == 0:
        return np.zeros(0), np.zeros(0, np.int64)
    if det is None:
        det = detect_segments(rec, frames, min_length=BUILD_DEFAULTS["min_length_px"],
                              log_eps=BUILD_DEFAULTS["log_eps"])
    K = rec.camera.K
    R, t = frame_poses(rec, frames, offset)
    p = project_points(K, R, t, np.broadcast_to(wmap.segments[None], (frames.size,) + wmap.segments.shape))
    errs, segs = [], []
    for i, f in enumerate(frames):  # loop over frames
        sb = det.uv[det.frame == f]
        vis = _inside(rec.camera, p[i], margin).all(axis=1)
        if sb.shape[0] == 0 or not vis.any():
            continue
        ends = p[i][vis].reshape(-1, 2)  # (2V, 2)
        dist = _point_segment_dist(ends[:, None, :], sb[None, :, 0], sb[None, :, 1]).min(axis=1)
        errs.append(dist.reshape(-1, 2).max(axis=1))
        segs.append(np.flatnonzero(vis))
    if not errs:
        return np.zeros(0), np.zeros(0, np.int64)
    return np.concatenate(errs), np.concatenate(segs)


TARGETS = {"held_out_median_px": 0.8, "events_median_px": 0.45, "events_within_2px": 0.92}
"""The issue's targets: held-out median <= 0.8 px, events median <= 0.45 px, >= 92 % within 2 px."""


def validate_map(rec: Any, wmap: WallMap, held_out_frames: Any = None, det: Detections | None = None,
                 radius: float = 2.0, pose_smoothing: float | None = None) -> dict[str, Any]:
    """Validation numbers of a map (see the issue's targets, :data:`TARGETS`).

    Parameters
    ----------
    rec : EcdRecording
    wmap : WallMap
    held_out_frames : array-like of int, optional
        Frames not used to build the map; default the held-out part of :func:`default_split`.
    det : Detections, optional
        Precomputed detections of the held-out frames.
    pose_smoothing : float, optional
        Diagnostic only: project the map for the events at the smoothed ground truth
        (:func:`event_distances`); ``None`` (default) is the issue's metric.

    Poses are the interpolated ground truth (frames at ``+ FRAME_POSE_OFFSET``, events at their own
    time), moved by the map's ``camera_offset`` if it has one.

    Returns
    -------
    dict
        ``held_out_median_px`` (worse endpoint of each visible map segment to the nearest detected
        segment, median over frames and segments), ``held_out_n`` (number of such pairs),
        ``held_out_frames``, ``events_median_px`` (real events, first 0.5 s, distance to the nearest
        projected segment in undistorted pixels), ``events_within_2px`` (fraction),
        ``n_events``, ``n_segments``, ``support`` (K,) events within ``radius`` px of each segment,
        ``targets``, ``passed`` (dict of booleans).
    """
    rec = with_camera_offset(rec, wmap.camera_offset)
    if held_out_frames is None:
        held_out_frames = default_split(rec)[1]
    held_out_frames = np.atleast_1d(np.asarray(held_out_frames, dtype=np.int64))
    err, _ = held_out_errors(rec, wmap, held_out_frames, det)
    nearest, D = event_distances(rec, wmap, pose_smoothing=pose_smoothing)
    out: dict[str, Any] = {
        "held_out_median_px": float(np.median(err)) if err.size else float("nan"),
        "held_out_n": int(err.size),
        "held_out_frames": held_out_frames,
        "events_median_px": float(np.median(nearest)),
        "events_within_2px": float(np.mean(nearest < radius)),
        "n_events": int(nearest.size),
        "n_segments": len(wmap),
        "support": np.sum(D < radius, axis=0),
        "targets": dict(TARGETS),
    }
    out["passed"] = {
        "held_out_median_px": out["held_out_median_px"] <= TARGETS["held_out_median_px"],
        "events_median_px": out["events_median_px"] <= TARGETS["events_median_px"],
        "events_within_2px": out["events_within_2px"] >= TARGETS["events_within_2px"],
    }
    return out


# ---------------------------------------------------------------------------------------------- build
BUILD_DEFAULTS: dict[str, Any] = {
    "max_speed_deg": 25.0, "max_jitter_deg": 0.12, "held_out_every": 3, "min_length_px": 5.0,
    "log_eps": 8.0, "min_frames": 2, "min_ratio": 0.2, "max_angle_deg": 3.0, "max_offset": 0.010,
    "max_gap": 0.01, "end_quantile": 0.35, "refine_plane": False, "support_radius": 2.0,
    "hand_eye": True, "refine_events": False, "plane_max_speed_deg": 40.0, "subpixel": False,
}
"""Parameters of :func:`build_map` (all documented there)."""


def cache_dir() -> Path:
    """``$EVENTGEOM_CACHE`` if set, else ``~/.cache/eventgeom`` (created on demand)."""
    env = os.environ.get("EVENTGEOM_CACHE")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "eventgeom"


def default_map_path() -> Path:
    """The committed map, ``eventgeom/data/ecd_shapes_rotation_map.txt``."""
    return Path(__file__).resolve().parent / "data" / DEFAULT_MAP_NAME


_CACHE_VERSION = 2  # bump when the pipeline changes so that old cached maps are not reused


def _cache_key(rec: Any, params: dict[str, Any]) -> str:
    h = hashlib.sha1()
    h.update(f"wallmap-v{_CACHE_VERSION}".encode())
    h.update(json.dumps(params, sort_keys=True, default=float).encode())
    h.update(np.asarray(rec.image_times, float).tobytes())
    h.update(np.asarray(rec.camera.K).tobytes() + np.asarray(rec.camera.dist).tobytes())
    h.update(str(len(rec.events)).encode())
    return h.hexdigest()[:16]


def build_map(rec: Any, progress: bool = True, cache: bool = True, frames: Any = None,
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
    (:func:`subpixel_edges`) before the plane and the merge (off by default: measured on
    ``shapes_rotation`` it lowers the event median by only 0.01 px, 0.562 -> 0.551, and moves the
    map off the LSD segments that the held-out check measures against, 0.654 -> 0.843 px, above
    the 0.8 px target; see ``benchmarks/wallmap_validation.py``).

    ``hand_eye=True`` also fits the optical centre's offset from the motion-capture pose with the
    plane (:func:`estimate_wall_plane` ``camera_offset``) and builds the map with the corrected
    poses; the map then stores it (:attr:`WallMap.camera_offset`) and must be projected with
    :func:`with_camera_offset`. ``refine_events=True`` ends with :func:`refine_with_events` (fits
    the lines to the very events the validation uses: reported separately, off by default).

    Parameters
    ----------
    rec : EcdRecording
    progress : bool
        tqdm progress bar over the steps and frames.
    cache : bool
        Read / write the result under :func:`cache_dir` (``wallmap-<hash>.txt``).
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
    rec_c = with_camera_offset(rec, delta)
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


# ---------------------------------------------------------------------------------------------- text io
_HEADER = """\
eventgeom wall map of ecd_shapes_rotation (straight edges of the planar wall)
frame: world = motion-capture frame of groundtruth.txt (metres); poses world->camera X_c = R X_w + t
source: {source}
plane: n . X_w = d with n = {n0:.9f} {n1:.9f} {n2:.9f}  d = {d:.9f}  (n points towards the camera)
camera_offset: {c0:.6f} {c1:.6f} {c2:.6f}  (optical centre from the mocap pose, camera frame, m; project with
  X_c = R X_w + t - camera_offset; zero: the plain ground truth)
columns: x0 y0 z0 x1 y1 z1 n_frames support
  (x0..z1: segment endpoints in the world frame; n_frames: frames that detected the merged edge;
   support: real events of the first 0.5 s within 2 px of the edge at the ground-truth pose, -1 unknown;
   edges with little support are white-sheet borders or tape, which trigger almost no events)
"""


def save_map(path: Any, wmap: WallMap, source: str = "eventgeom.wallmap.build_map") -> None:
    """Write ``wmap`` as a small text file (header comment, one segment per line)."""
    path = Path(path)
    hdr = _HEADER.format(source=source, n0=wmap.plane_n[0], n1=wmap.plane_n[1], n2=wmap.plane_n[2],
                         d=wmap.plane_d, c0=wmap.camera_offset[0], c1=wmap.camera_offset[1],
                         c2=wmap.camera_offset[2])
    rows = np.concatenate([wmap.segments.reshape(-1, 6), wmap.n_frames[:, None], wmap.support[:, None]], 1)
    fmt = ["%.9f"] * 6 + ["%d", "%d"]
    np.savetxt(path, rows, fmt=fmt, header=hdr.rstrip("\n"), comments="# ")


def load_map(path: Any = None) -> WallMap:
    """Read a map written by :func:`save_map`; default the committed map (:func:`default_map_path`).

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        If the header has no plane line or a row does not have 8 columns (file and line named).
    """
    path = default_map_path() if path is None else Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"wall map not found: {path}")
    n = d = None
    off = np.zeros(3)
    rows = []
    for i, line in enumerate(path.read_text().splitlines(), 1):
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            if s[1:].strip().startswith("plane:"):
                tok = s.split("n =")[1].split()
                n = np.array([float(tok[0]), float(tok[1]), float(tok[2])])
                d = float(s.split("d =")[1].split()[0])
            elif s[1:].strip().startswith("camera_offset:"):
                tok = s[1:].strip().split(":", 1)[1].split()
                off = np.array([float(v) for v in tok[:3]])
            continue
        vals = s.split()
        if len(vals) != 8:
            raise ValueError(f"{path}:{i}: expected 8 columns, found {len(vals)}")
        try:
            rows.append([float(v) for v in vals])
        except ValueError as e:
            raise ValueError(f"{path}:{i}: {e}") from None
    if n is None or d is None:
        raise ValueError(f"{path}: no '# plane: n = ... d = ...' header line")
    a = np.array(rows, float).reshape(-1, 8)
    return WallMap(a[:, :6].reshape(-1, 2, 3), n / np.linalg.norm(n), d, a[:, 6].astype(np.int64),
                   a[:, 7].astype(np.int64), off)


# ---------------------------------------------------------------------------------------------- cli
def format_validation(v: dict[str, Any]) -> str:
    """The validation numbers beside the issue's targets, as a small table."""
    lines = [f"{'quantity':<34}{'measured':>10}{'target':>10}  ok",
             f"{'held-out frames median (px)':<34}{v['held_out_median_px']:>10.3f}{'<= 0.80':>10}  "
             f"{v['passed']['held_out_median_px']}",
             f"{'real events median (px)':<34}{v['events_median_px']:>10.3f}{'<= 0.45':>10}  "
             f"{v['passed']['events_median_px']}",
             f"{'real events within 2 px':<34}{100 * v['events_within_2px']:>9.1f}%{'>= 92%':>10}  "
             f"{v['passed']['events_within_2px']}",
             f"segments: {v['n_segments']}, held-out (frame, segment) pairs: {v['held_out_n']} over "
             f"{len(v['held_out_frames'])} frames, events: {v['n_events']}, "
             f"segments with >= 20 supporting events: {int(np.sum(v['support'] >= 20))}"]
    return "\n".join(lines)


def _cli_map(args: argparse.Namespace) -> int:
    from .io import load_ecd

    rec = load_ecd(args.data)
    wmap = build_map(rec, progress=True, cache=not args.no_cache)
    out = Path(args.out) if args.out else default_map_path()
    out.parent.mkdir(parents=True, exist_ok=True)
    save_map(out, wmap, source="python -m eventgeom realdata map; eventgeom.wallmap.build_map "
                               f"{json.dumps(BUILD_DEFAULTS, sort_keys=True)}")
    print(f"wrote {len(wmap)} segments to {out}")
    print(format_validation(validate_map(rec, wmap)))
    return 0


def register_cli(subparsers: Any) -> None:
    """Add ``map`` to the ``realdata`` sub-command group:
    ``python -m eventgeom realdata map [--out PATH] [--no-cache] [--data FOLDER]``."""
    p = subparsers.add_parser("map", help="rebuild the 3D line map of the wall and print its validation")
    p.add_argument("--out", default=None, help="output map file (default: the packaged map)")
    p.add_argument("--no-cache", action="store_true", help="rebuild even if a cached map exists")
    p.add_argument("--data", default=None, help="sequence folder (default: eventgeom.dataset_dir())")
    p.set_defaults(func=_cli_map)


def refine_with_events(rec: Any, wmap: WallMap, radius: float = 2.0, min_events: int = 20,
                       f_scale: float = 0.5, events: Any = None) -> WallMap:
    """Adjust each edge's in-plane line to the real events that it explains.

    Each event is assigned to its nearest projected segment when closer than ``radius`` px; every
    segment with at least ``min_events`` events gets its in-plane line (angle and offset, 2
    parameters; the plane is kept) fitted robustly (Huber, ``f_scale`` px) to the undistorted
    pixel distances of its events to its projection at the ground-truth pose of each event's time.
    Endpoints keep their position along the line (projected onto the new line). Segments with fewer
    events are unchanged. ``support`` is recomputed.
    """
    from scipy.optimize import least_squares
    from scipy.sparse import lil_matrix

    ev = rec.events if events is None else events
    near, D = event_distances(rec, wmap, ev)
    Dm = np.where(np.isnan(D), np.inf, D)
    k = np.argmin(Dm, axis=1)
    use = near < radius
    cnt = np.bincount(k[use], minlength=len(wmap))
    lines = np.flatnonzero(cnt >= min_events)
    if lines.size == 0:
        return label_support(rec, wmap, radius, ev)
    remap = np.full(len(wmap), -1)
    remap[lines] = np.arange(lines.size)
    use &= remap[k] >= 0
    li = remap[k[use]]
    cam: PinholeCamera = rec.camera
    uv = cam.undistort_pixels(np.stack([np.asarray(ev.x, float), np.asarray(ev.y, float)], 1))[use][:, None, :]
    R, t = rec.trajectory.poses_at(_clip_times(rec, np.asarray(ev.t, float)[use]))
    n, d = wmap.plane_n, wmap.plane_d
    o, e1, e2 = _in_plane_basis(n, d)
    seg = wmap.segments[lines]
    S2 = np.stack([(seg - o) @ e1, (seg - o) @ e2], axis=-1)  # (L, 2, 2)
    c2 = S2.mean(axis=1)
    u = S2[:, 1] - S2[:, 0]
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    th0 = np.arctan2(-u[:, 0], u[:, 1])  # direction (-sin th, cos th) = u
    L = lines.size

    def fun(x: Array) -> Array:
        P, Dd = _lines_from_params(n, d, x[:L], x[L:], c2)
        return _line_pixel_residuals(cam.K, R, t, P[li], Dd[li], uv).ravel()

    sp = lil_matrix((li.size, 2 * L), dtype=int)
    sp[np.arange(li.size), li] = 1
    sp[np.arange(li.size), L + li] = 1
    sol = least_squares(fun, np.concatenate([th0, np.zeros(L)]), jac_sparsity=sp, loss="huber",
                        f_scale=f_scale, x_scale=1e-3, max_nfev=50)
    P, Dd = _lines_from_params(n, d, sol.x[:L], sol.x[L:], c2)
    s = np.einsum("ljk,lk->lj", seg - P[:, None, :], Dd)  # positions of the old ends on the new lines
    new = wmap.segments.copy()
    new[lines] = P[:, None, :] + s[..., None] * Dd[:, None, :]
    return label_support(rec, WallMap(new, n, d, wmap.n_frames, camera_offset=wmap.camera_offset), radius, ev)
