"""Usable frames and LSD segments: slow frames, their ground-truth poses, detection on the log image.

Frames are undistorted to the ideal pinhole camera with the same ``K`` and segments are detected
with OpenCV's LSD on the log image (events fire where log intensity changes). A frame's pose is the
interpolated ground truth at ``frame time + FRAME_POSE_OFFSET``. Entry points: :func:`slow_frames`,
:func:`default_split`, :func:`detect_segments`, :func:`subpixel_edges`, :func:`frame_poses`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...camera import PinholeCamera
from ...io import EcdRecording, read_frame

__all__ = ["FRAME_POSE_OFFSET", "DETECTION", "Detections", "frame_poses", "slow_frames", "default_split",
           "undistort_frame", "log_image", "detect_segments", "subpixel_edges"]

Array = NDArray[np.float64]

DETECTION: dict[str, float] = {"min_length_px": 5.0, "log_eps": 8.0}
"""LSD settings of the map (shortest segment in pixels, offset of the log image): shared by
:func:`~eventgeom.realdata.wallmap.build_map` and the held-out check."""


FRAME_POSE_OFFSET = 0.010
"""Seconds added to a frame's timestamp to get the ground-truth pose that fits it (data README)."""


def frame_poses(rec: EcdRecording, frames: Any, offset: float = FRAME_POSE_OFFSET,
                smooth: float | None = None) -> tuple[Array, Array]:
    """Ground-truth world-to-camera poses of frames ``frames`` (indices into ``rec.image_times``).

    ``smooth``: Gaussian smoothing (s) of the ground truth (:meth:`Trajectory.smoothed
    <eventgeom.io.Trajectory.smoothed>`); ``None`` for the plain interpolated ground truth.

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
        return rec.trajectory.smoothed(smooth).poses_at(times)
    R, t = rec.trajectory.poses_at(times)
    return np.asarray(R, float).reshape(-1, 3, 3), np.asarray(t, float).reshape(-1, 3)


def slow_frames(rec: EcdRecording, max_speed_deg: float = 25.0, max_jitter_deg: float | None = 0.12,
                offset: float = FRAME_POSE_OFFSET) -> NDArray[np.int64]:
    """Indices of the frames usable for mapping: ground-truth angular speed below ``max_speed_deg``
    (deg/s; faster frames are motion-blurred), ground truth locally smooth (``trajectory.jitter_deg``
    below ``max_jitter_deg``, ``None`` to skip), time inside the trajectory's range."""
    times = np.asarray(rec.image_times, float) + offset
    lo, hi = rec.trajectory.time_range
    ok = (times - 0.02 >= lo) & (times + 0.02 <= hi)
    idx = np.flatnonzero(ok)
    w = rec.trajectory.angular_speed_deg(times[idx])
    idx = idx[w < max_speed_deg]
    if max_jitter_deg is not None and idx.size:
        idx = idx[rec.trajectory.jitter_deg(times[idx]) < max_jitter_deg]
    return idx


def default_split(rec: EcdRecording, held_out_every: int = 3, **slow_kw: Any) -> tuple[NDArray[np.int64],
                                                                             NDArray[np.int64]]:
    """Split the slow frames into (build, held-out): every ``held_out_every``-th slow frame (in time
    order, starting with the second) is held out for validation."""
    fr = slow_frames(rec, **slow_kw)
    mask = (np.arange(fr.size) % held_out_every) == 1
    return fr[~mask], fr[mask]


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


def detect_segments(rec: EcdRecording, frames: Any, min_length: float = 8.0, border: float = 3.0,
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
        img = undistort_frame(read_frame(rec.image_paths[k]), cam)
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


def subpixel_edges(rec: EcdRecording, det: Detections, log_eps: float = 8.0, n_samples: int = 20,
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
        img = undistort_frame(read_frame(rec.image_paths[f]), rec.camera).astype(float)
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
