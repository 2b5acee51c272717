"""Rendered events along the real trajectory: a planar-wall event renderer.

Everything this module makes is **rendered events along the real trajectory**, never real
events: the recording (``eventgeom.io.load_ecd``) has 0.5 s of real events but 60 s of
motion-capture poses and frames, and this renderer fills the rest with the standard planar model.

Model
-----
1. *Texture.* The wall is the plane ``n . X_w = d`` (world frame). A texture of it is mosaicked
   from the slow, sharp APS frames: every frame is flat-fielded (vignetting divided out),
   normalised to its white level, and resampled onto a regular grid of the plane through the
   plane-induced map *texel -> world -> camera -> lens distortion -> frame pixel* (one
   ``cv2.remap`` per frame: undistortion and the homography in a single interpolation); the
   per-texel median over frames is the texture (linear intensity, white about 1, black ink 0
   because the frames clip it).
2. *Camera.* The pose is the interpolated ground truth (``rec.trajectory.poses_at``: SLERP and
   linear), world to camera ``X_c = R X_w + t``. At render step ``k`` every sensor pixel's
   undistorted bearing ``h`` (precomputed once from the calibration) is mapped to the texture by
   the inverse plane homography ``G_k^-1 h`` with ``G_k = [R_k A_1, R_k A_2, R_k A_3 + t_k]``,
   ``A`` the texel-to-world matrix, and the texture is sampled by one ``cv2.remap``.
3. *Pixels.* Log intensity ``L = log(I + log_eps)`` (``log_eps`` stands in for the ink's
   reflectance and the photoreceptor's dark current, which the frames clip). Each pixel keeps a
   reference level; whenever ``L`` moves a per-pixel contrast threshold ``C+`` (or ``C-``) away
   from it an ON (OFF) event is emitted and the reference moves by the threshold. ``L`` is
   linear in time between render steps, so every crossing gets its interpolated timestamp.
   Thresholds vary per pixel (normal, fixed for the sensor); crossings closer than the
   refractory period to the pixel's previous emitted event are dropped (the reference still
   moves: a suppressed crossing is lost, not delayed); shot noise adds Poisson events at
   random pixels, independent of the reference.
4. *Steps.* Render steps are adaptive: on a fine base grid the largest pixel displacement of a
   grid of probe pixels (lifted onto the wall, reprojected with distortion) is computed from the
   ground-truth poses and each base interval is split so that no probe moves more than
   ``max_displacement_px`` per step. This bounds the displacement by the real angular and
   linear speed, jitter of the ground truth included.

Output is an :class:`eventgeom.io.EventArray` (``t`` seconds, ``x``, ``y`` distorted sensor
pixels, ``p`` in {0, 1}) and, through the CLI, the ECD text format ``events.txt`` plus a sidecar
``events.json`` / ``README.md`` that says what the file is.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._checks import as_array
from .camera import PinholeCamera
from .geometry import Pose
from .wallmap import _OffsetTrajectory

__all__ = ["LABEL", "RenderParams", "TextureParams", "PlaneTexture", "EventRenderer", "build_texture",
           "cached_texture", "step_times", "smooth_trajectory", "render_trajectory", "render_events",
           "render_to_dir", "compare_streams", "summary", "comparison_figure", "texture_figure",
           "sequence_figure", "event_frame_figure", "register_cli"]

LABEL = "rendered events along the real trajectory"
"""The label every output of this module carries (file sidecars, figure titles)."""

Array = NDArray[np.float64]


# ---------------------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class RenderParams:
    """Parameters of the pixel model and of the render steps (all defaults documented).

    The defaults of the thresholds, ``log_eps`` and the shot noise were calibrated against the
    real first 0.5 s of ``ecd_shapes_rotation`` (slow motion, about 2.4 deg/s): they match its
    event rate (rendered / real 0.99 with the committed map) and its polarity balance (41.3 % ON
    real, 42.5 % rendered: ``C+ / C- = 1.4``); the refractory period is not constrained by that slice (its shortest
    interval between two events of one pixel is 1.7 ms) and is a typical DAVIS value.

    Attributes
    ----------
    threshold_on, threshold_off : float
        Mean contrast thresholds ``C+``, ``C-`` (log-intensity units) for ON and OFF events.
    threshold_sigma : float
        Per-pixel standard deviation of both thresholds (fixed pattern: drawn once per sensor).
    threshold_min : float
        Thresholds are clipped from below at this value.
    refractory_period : float
        Seconds after an emitted event during which the pixel emits nothing.
    shot_noise_rate : float
        Shot-noise events per pixel per second (Poisson, uniform over pixels and time).
    shot_noise_on_fraction : float
        Fraction of shot-noise events that are ON.
    log_eps : float
        Offset added to the texture's linear intensity (white about 1) before the log; sets the
        edge contrast ``log((1 + log_eps) / log_eps)``.
    max_displacement_px : float
        Largest displacement (distorted sensor pixels) of any probe pixel in one render step.
    base_step : float
        Seconds between the base samples on which the displacement is measured.
    pose_smoothing : float
        Standard deviation (seconds) of a Gaussian smoothing of the ground-truth samples before
        interpolation (the motion capture jitters by single 5 ms steps of up to about 1 degree,
        which would otherwise render as bursts of events); 0 renders the raw interpolation.
    """

    threshold_on: float = 0.84
    threshold_off: float = 0.60
    threshold_sigma: float = 0.06
    threshold_min: float = 0.05
    refractory_period: float = 1e-4
    shot_noise_rate: float = 0.01
    shot_noise_on_fraction: float = 0.5
    log_eps: float = 0.05
    max_displacement_px: float = 0.5
    base_step: float = 1e-3
    pose_smoothing: float = 0.01

    def __post_init__(self) -> None:
        for name in ("threshold_on", "threshold_off", "threshold_min", "log_eps",
                     "max_displacement_px", "base_step"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0):
                raise ValueError(f"RenderParams.{name} must be a positive number, found {val!r}")
        for name in ("threshold_sigma", "refractory_period", "shot_noise_rate", "pose_smoothing"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val >= 0):
                raise ValueError(f"RenderParams.{name} must be a non-negative number, found {val!r}")
        if not 0.0 <= self.shot_noise_on_fraction <= 1.0:
            raise ValueError("RenderParams.shot_noise_on_fraction must be in [0, 1], "
                             f"found {self.shot_noise_on_fraction!r}")


@dataclass(frozen=True)
class TextureParams:
    """How the wall texture is mosaicked from the frames.

    Attributes
    ----------
    texel_size : float
        Metres per texel (the sensor's footprint at 0.8 m is about 4 mm per pixel).
    max_speed_deg_s : float
        Frames whose ground-truth rotation speed is below this are used (sharp ones).
    fill_speed_deg_s : float
        Texels no sharp frame sees are filled from frames up to this speed (blurrier).
    frame_time_offset : float
        Seconds added to a frame's timestamp to get its pose (the data README: about 10 ms).
    max_frames : int
        At most this many of the slowest frames are used in each tier.
    border_px : float
        Frame pixels closer than this to the border are not used.
    margin : float
        Metres added around the footprint of the trajectory on the wall.
    pose_smoothing : float
        Gaussian smoothing (seconds) of the ground truth for the frames' poses (as
        :attr:`RenderParams.pose_smoothing`).
    max_depth : float
        Rays meeting the wall farther than this (metres, grazing) are left out of the footprint.
    extent_quantile : float
        The texture spans the ``[q, 1 - q]`` quantiles of the footprint of the sensor's border
        over the trajectory; beyond it the renderer repeats the texture's border (plain wall).
    """

    texel_size: float = 0.002
    max_speed_deg_s: float = 15.0
    fill_speed_deg_s: float = 60.0
    frame_time_offset: float = 0.010
    max_frames: int = 40
    border_px: float = 3.0
    margin: float = 0.05
    pose_smoothing: float = 0.01
    max_depth: float = 1.4
    extent_quantile: float = 0.02

    def __post_init__(self) -> None:
        for name in ("texel_size", "max_speed_deg_s", "fill_speed_deg_s"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0):
                raise ValueError(f"TextureParams.{name} must be a positive number, found {val!r}")
        if int(self.max_frames) != self.max_frames or self.max_frames < 1:
            raise ValueError(f"TextureParams.max_frames must be a positive integer, found {self.max_frames!r}")


# ---------------------------------------------------------------------------------------- plane
def _as_plane(wall_plane_or_map: Any) -> tuple[Array, float]:
    """``(n, d)`` or an object with ``plane_n`` / ``plane_d`` (a ``WallMap``) -> unit ``n`` (3,), ``d``."""
    if hasattr(wall_plane_or_map, "plane_n") and hasattr(wall_plane_or_map, "plane_d"):
        n, d = wall_plane_or_map.plane_n, wall_plane_or_map.plane_d
    else:
        try:
            n, d = wall_plane_or_map
        except (TypeError, ValueError):
            raise ValueError("wall_plane_or_map must be a pair (n (3,), d) or a WallMap with plane_n, "
                             f"plane_d, found {type(wall_plane_or_map).__name__}") from None
    n = as_array(n, "wall plane normal n", (3,))
    norm = float(np.linalg.norm(n))
    if norm < 1e-12:
        raise ValueError("wall plane normal n is zero")
    d = float(d)
    if not math.isfinite(d):
        raise ValueError(f"wall plane offset d must be finite, found {d!r}")
    return n / norm, d / norm


def _ray_plane(R: Array, t: Array, h: Array, n: Array, d: float) -> Array:
    """World points where camera rays ``h`` (M, 3) of poses ``(R (N,3,3), t (N,3))`` hit ``n.X = d``.

    Returns (N, M, 3). With ``X = R' (lam h - t)``: ``lam = (d + n.R't) / (n.R'h)``.
    """
    Rn = np.einsum("nij,j->ni", R, n)  # R n, i.e. the normal in the camera frame: n.R'h = (R n).h
    num = d + np.einsum("ni,ni->n", Rn, t)
    den = h @ Rn.T  # (M, N)
    lam = (num[None, :] / den).T  # (N, M)
    Xc = lam[..., None] * h[None, :, :] - t[:, None, :]
    return np.einsum("nji,nmj->nmi", R, Xc)


# ---------------------------------------------------------------------------------------- texture
@dataclass(frozen=True)
class PlaneTexture:
    """A texture of the wall plane ``n . X_w = d``.

    Texel ``(a, b)`` (column, row; float, centre of texel (0, 0) at ``(0, 0)``) is the world point
    ``X_w = A @ (a, b, 1)`` with ``A = [texel e1, texel e2, origin]``.

    Attributes
    ----------
    image : ndarray, shape (H, W), float32
        Linear intensity, white about 1.
    origin : ndarray, shape (3,)
        World point of texel (0, 0).
    axes : ndarray, shape (3, 2)
        Orthonormal in-plane world directions of increasing ``a`` and ``b``.
    texel_size : float
        Metres per texel.
    n, d : ndarray (3,), float
        The plane.
    coverage : ndarray, shape (H, W), int16
        How many frames contributed to each texel (0: filled from a blurrier tier or inpainted).
    frame_indices : ndarray of int
        The frames used (indices into ``rec.image_paths``).
    """

    image: NDArray[np.float32]
    origin: Array
    axes: Array
    texel_size: float
    n: Array
    d: float
    coverage: NDArray[np.int16]
    frame_indices: NDArray[np.int64]

    @property
    def A(self) -> Array:
        """Texel-to-world matrix (3, 3): ``X_w = A @ (a, b, 1)``."""
        return np.column_stack([self.texel_size * self.axes[:, 0], self.texel_size * self.axes[:, 1],
                                self.origin])

    def world_to_texel(self, X: Any) -> Array:
        """World points on the plane (..., 3) -> texel coordinates (..., 2)."""
        X = as_array(X, "X", (3,), batch=True)
        return (X - self.origin) @ self.axes / self.texel_size


def _rotation_speed_deg_s(trajectory: Any, ts: Array, h: float = 0.01) -> Array:
    """Rotation speed (deg/s) from ground-truth poses ``h`` seconds either side of ``ts``."""
    lo, hi = trajectory.time_range
    ta = np.clip(ts - h, lo, hi)
    tb = np.clip(ts + h, lo, hi)
    Ra, _ = trajectory.poses_at(ta)
    Rb, _ = trajectory.poses_at(tb)
    cos = (np.einsum("nji,nji->n", Ra, Rb) - 1.0) / 2.0
    ang = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    return ang / np.maximum(tb - ta, 1e-9)


def _read_frame(path: Any) -> NDArray[np.uint8]:
    from .io import read_frame

    return read_frame(path)


def _flat_field(paths: list[Any], camera: PinholeCamera, n_frames: int = 200) -> NDArray[np.float32]:
    """Vignetting estimate (H, W): blurred per-pixel median over many frames, max 1.

    Over a sequence in which the camera sweeps a mostly white wall, the per-pixel median of the
    frames (each normalised by its own median) is the white level times the lens falloff.
    """
    import cv2

    idx = np.unique(np.linspace(0, len(paths) - 1, min(n_frames, len(paths))).round().astype(int))
    stack = np.empty((len(idx), camera.height, camera.width), np.float32)
    for j, i in enumerate(idx):
        f = _read_frame(paths[i]).astype(np.float32)
        stack[j] = f / max(float(np.median(f)), 1.0)
    ff = np.median(stack, axis=0)
    ff = cv2.GaussianBlur(ff, (0, 0), 8.0)
    return (ff / ff.max()).astype(np.float32)


def build_texture(rec: Any, wall_plane_or_map: Any, params: TextureParams | None = None,
                  progress: bool = False) -> PlaneTexture:
    """Mosaic a texture of the wall from the slow frames of ``rec``.

    Parameters
    ----------
    rec : EcdRecording
        From :func:`eventgeom.io.load_ecd` (uses ``camera``, ``trajectory``, ``image_times``,
        ``image_paths``).
    wall_plane_or_map : (n (3,), d) or WallMap
        The wall plane ``n . X_w = d`` in the world frame.
    params : TextureParams, optional
    progress : bool
        tqdm bar over the frames.

    Returns
    -------
    PlaneTexture

    Raises
    ------
    ValueError
        If no frame is slow enough (raise ``params.max_speed_deg_s``).
    """
    import cv2

    params = params or TextureParams()
    n, d = _as_plane(wall_plane_or_map)
    cam: PinholeCamera = rec.camera
    # the renderer's poses (smoothed ground truth, with the map's camera offset if any)
    traj = render_trajectory(rec, wall_plane_or_map, RenderParams(pose_smoothing=params.pose_smoothing))
    lo, hi = traj.time_range
    times = np.asarray(rec.image_times, float) + params.frame_time_offset
    inside = (times >= lo) & (times <= hi)
    speed = np.full(times.shape, np.inf)
    speed[inside] = _rotation_speed_deg_s(traj, times[inside])

    # plane axes: e1 along the (first) camera x axis projected on the plane, e2 = n x e1
    R0, _ = traj.poses_at(np.array([lo]))
    x_cam = R0[0][0]  # camera x axis in world = first row of R_cw
    e1 = x_cam - (x_cam @ n) * n
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    if e2 @ R0[0][1] < 0:  # keep b increasing with the image rows (camera y)
        e2 = -e2
    axes = np.column_stack([e1, e2])

    # extent: footprint of the sensor border along the whole trajectory (20 Hz)
    W, H = cam.width, cam.height
    border = np.concatenate([
        np.column_stack([np.linspace(-0.5, W - 0.5, 25), np.full(25, -0.5)]),
        np.column_stack([np.linspace(-0.5, W - 0.5, 25), np.full(25, H - 0.5)]),
        np.column_stack([np.full(19, -0.5), np.linspace(-0.5, H - 0.5, 19)]),
        np.column_stack([np.full(19, W - 0.5), np.linspace(-0.5, H - 0.5, 19)]),
    ])
    hb = cam.pixels_to_bearings(border)
    ts = np.linspace(lo, hi, max(2, int((hi - lo) * 20)))
    Rs, tvec = traj.poses_at(ts)
    Xb = _ray_plane(Rs, tvec, hb, n, d)
    depth = np.einsum("nmi,ni->nm", Xb, Rs[:, 2, :]) + tvec[:, 2:3]  # z in the camera frame
    Xb = Xb[(depth > 0) & (depth < params.max_depth)]
    if Xb.shape[0] == 0:
        raise ValueError(f"the wall plane is not in front of the camera within max_depth={params.max_depth} m")
    ab = Xb @ axes
    q = 100.0 * params.extent_quantile
    amin = np.percentile(ab, q, axis=0) - params.margin
    amax = np.percentile(ab, 100.0 - q, axis=0) + params.margin
    size = np.ceil((amax - amin) / params.texel_size).astype(int) + 1
    Wt, Ht = int(size[0]), int(size[1])
    origin = n * d + axes @ amin  # n d is on the plane; axes coordinates of it are 0
    tex = PlaneTexture(np.zeros((Ht, Wt), np.float32), origin, axes, params.texel_size, n, d,
                       np.zeros((Ht, Wt), np.int16), np.zeros(0, np.int64))

    flat = _flat_field(list(rec.image_paths), cam)
    A = tex.A
    aa, bb = np.meshgrid(np.arange(Wt, dtype=float), np.arange(Ht, dtype=float))
    Xw = np.stack([aa, bb, np.ones_like(aa)], axis=-1) @ A.T  # (Ht, Wt, 3)

    def warp_tier(idx: NDArray[np.int64]) -> tuple[NDArray[np.float32], NDArray[np.int16]]:
        stack = np.full((len(idx), Ht, Wt), np.nan, np.float32)
        Rf, tf = traj.poses_at(times[idx])
        it = idx
        if progress:
            from tqdm.auto import tqdm

            it = tqdm(idx, desc="texture frames", leave=False)
        for j, i in enumerate(it):
            # the frame's footprint on the texture (bounding box of its border rays)
            fb = _ray_plane(Rf[j:j + 1], tf[j:j + 1], hb, n, d)[0]
            fab = (fb - origin) @ axes / params.texel_size
            a0, b0 = np.clip(np.floor(fab.min(axis=0)).astype(int) - 1, 0, [Wt, Ht])
            a1, b1 = np.clip(np.ceil(fab.max(axis=0)).astype(int) + 2, 0, [Wt, Ht])
            if a1 <= a0 or b1 <= b0:
                continue
            Xc = Xw[b0:b1, a0:a1] @ Rf[j].T + tf[j]
            front = Xc[..., 2] > 1e-6
            uv = cam.project(np.where(front[..., None], Xc, np.array([0.0, 0.0, 1.0])))
            ok = front & (uv[..., 0] >= params.border_px) & (uv[..., 0] <= W - 1 - params.border_px) \
                & (uv[..., 1] >= params.border_px) & (uv[..., 1] <= H - 1 - params.border_px)
            frame = _read_frame(rec.image_paths[i]).astype(np.float32) / flat
            white = float(np.percentile(frame, 90))
            frame /= max(white, 1e-3)
            mx = uv[..., 0].astype(np.float32)
            my = uv[..., 1].astype(np.float32)
            w = cv2.remap(frame, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
            sub = stack[j, b0:b1, a0:a1]
            sub[ok] = w[ok]
        cov = np.sum(np.isfinite(stack), axis=0).astype(np.int16)
        with np.errstate(all="ignore"):
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                med = np.nanmedian(stack, axis=0).astype(np.float32)
        return med, cov

    order = np.argsort(speed)
    sharp = order[speed[order] < params.max_speed_deg_s][: params.max_frames]
    if sharp.size == 0:
        raise ValueError(f"no frame rotates slower than max_speed_deg_s={params.max_speed_deg_s} deg/s "
                         f"(slowest: {np.min(speed):.1f} deg/s)")
    image, coverage = warp_tier(sharp)
    used = [sharp]
    hole = coverage == 0
    if hole.any():
        fill = order[(speed[order] >= params.max_speed_deg_s) & (speed[order] < params.fill_speed_deg_s)]
        fill = fill[: params.max_frames]
        if fill.size:
            img2, cov2 = warp_tier(fill)
            take = hole & (cov2 > 0)
            image[take] = img2[take]
            used.append(fill)
            hole &= ~take
    if hole.any():  # nothing saw it: inpaint from the neighbours (it lies outside most views)
        filled = np.where(hole, 0.0, image).astype(np.float32)
        scale = float(np.nanmax(filled)) or 1.0
        u8 = np.clip(filled / scale * 255.0, 0, 255).astype(np.uint8)
        inp = cv2.inpaint(u8, hole.astype(np.uint8), 5, cv2.INPAINT_TELEA).astype(np.float32) / 255 * scale
        image[hole] = inp[hole]
    return dataclasses.replace(tex, image=np.ascontiguousarray(image, np.float32), coverage=coverage,
                               frame_indices=np.concatenate(used).astype(np.int64))


# ---------------------------------------------------------------------------------------- steps
def _probe_pixels(camera: PinholeCamera, nx: int = 9, ny: int = 7) -> Array:
    """A grid of sensor pixels (nx * ny, 2) including the corners (the fastest-moving points)."""
    u = np.linspace(0.0, camera.width - 1.0, nx)
    v = np.linspace(0.0, camera.height - 1.0, ny)
    uu, vv = np.meshgrid(u, v)
    return np.column_stack([uu.ravel(), vv.ravel()])


def step_times(rec: Any, wall_plane_or_map: Any, start: float, end: float,
               params: RenderParams | None = None) -> Array:
    """Adaptive render-step times in ``[start, end]`` (both included), increasing.

    On a base grid of spacing ``params.base_step`` the largest displacement of a grid of probe
    pixels (lifted onto the wall at one base time, reprojected with distortion at the next) is
    measured from the interpolated ground truth; each base interval is split evenly into
    ``ceil(displacement / params.max_displacement_px)`` steps.

    Returns
    -------
    ndarray, shape (K,)
    """
    params = params or RenderParams()
    start, end = _check_range(rec, start, end)
    traj = render_trajectory(rec, wall_plane_or_map, params)
    return _step_times(traj, rec.camera, _as_plane(wall_plane_or_map), start, end, params)


def _step_times(traj: Any, cam: PinholeCamera, plane: tuple[Array, float], start: float, end: float,
                params: RenderParams) -> Array:
    n, d = plane
    nb = max(1, int(math.ceil((end - start) / params.base_step)))
    tb = np.linspace(start, end, nb + 1)
    R, t = traj.poses_at(tb)
    R, t = np.asarray(R, float), np.asarray(t, float)
    uv = _probe_pixels(cam)
    X = _ray_plane(R, t, cam.pixels_to_bearings(uv), n, d)  # (nb+1, P, 3)
    Xc = np.einsum("nij,nmj->nmi", R[1:], X[:-1]) + t[1:, None, :]
    Xc[..., 2] = np.maximum(Xc[..., 2], 1e-9)
    disp = np.linalg.norm(cam.project(Xc) - uv[None], axis=-1).max(axis=1)  # (nb,)
    n_sub = np.maximum(1, np.ceil(disp / params.max_displacement_px)).astype(np.int64)
    k = np.repeat(np.arange(nb), n_sub)
    j = np.arange(k.size) - np.repeat(np.cumsum(n_sub) - n_sub, n_sub)
    ts = tb[k] + (tb[k + 1] - tb[k]) * (j / n_sub[k])
    return np.append(ts, end)


def smooth_trajectory(trajectory: Any, sigma: float) -> Any:
    """The ground truth with its samples smoothed by a Gaussian of ``sigma`` seconds.

    Positions are Gaussian-weighted means of the samples within ``4 sigma``; orientations are
    each sample's rotation moved by the weighted mean of its neighbours' rotation vectors relative
    to it (a one-step Karcher mean). Times are unchanged. ``sigma = 0`` returns ``trajectory``.

    Parameters
    ----------
    trajectory : eventgeom.io.Trajectory
    sigma : float
        Seconds (>= 0).

    Returns
    -------
    eventgeom.io.Trajectory
    """
    from scipy.spatial.transform import Rotation

    from .io import Trajectory

    sigma = float(sigma)
    if not (math.isfinite(sigma) and sigma >= 0):
        raise ValueError(f"sigma must be a non-negative number of seconds, found {sigma!r}")
    if sigma == 0:
        return trajectory
    ts = trajectory.times
    P = trajectory.positions
    rot = Rotation.from_quat(trajectory.quats_xyzw)
    N = ts.size
    dt = float(np.median(np.diff(ts)))
    K = max(1, int(math.ceil(4.0 * sigma / dt)))
    idx = np.arange(N)[:, None] + np.arange(-K, K + 1)[None, :]
    valid = (idx >= 0) & (idx < N)
    idx = np.clip(idx, 0, N - 1)
    w = np.where(valid, np.exp(-0.5 * ((ts[idx] - ts[:, None]) / sigma) ** 2), 0.0)
    w /= w.sum(axis=1, keepdims=True)
    P_s = np.einsum("nk,nki->ni", w, P[idx])
    rel = (rot[np.repeat(np.arange(N), 2 * K + 1)].inv() * rot[idx.ravel()]).as_rotvec().reshape(N, -1, 3)
    rot_s = rot * Rotation.from_rotvec(np.einsum("nk,nki->ni", w, rel))
    return Trajectory(ts, P_s, rot_s.as_quat())


def render_trajectory(rec: Any, wall_plane_or_map: Any, params: RenderParams) -> Any:
    """The poses the renderer follows: the ground truth smoothed by ``params.pose_smoothing``
    (:func:`smooth_trajectory`), shifted by a camera offset if the map carries one
    (``WallMap.camera_offset``) or ``rec.trajectory`` is an offset view of the ground truth."""
    traj = rec.trajectory
    offset = np.zeros(3)
    if hasattr(traj, "offset") and hasattr(traj, "_traj"):  # eventgeom.wallmap.with_camera_offset view
        offset = offset + np.asarray(traj.offset, float)
        traj = traj._traj
    map_offset = getattr(wall_plane_or_map, "camera_offset", None)
    if map_offset is not None and not np.any(offset):
        offset = as_array(map_offset, "camera_offset", (3,))
    traj = smooth_trajectory(traj, params.pose_smoothing)
    return _OffsetTrajectory(traj, offset) if np.any(offset) else traj


def _check_range(rec: Any, start: float, end: float) -> tuple[float, float]:
    """Clip ``[start, end]`` to the ground truth's time range; raise if nothing is left."""
    start, end = float(start), float(end)
    if not (math.isfinite(start) and math.isfinite(end)):
        raise ValueError(f"start and end must be finite, found start={start!r}, end={end!r}")
    lo, hi = (float(x) for x in rec.trajectory.time_range)
    s, e = max(start, lo), min(end, hi)
    if not e > s:
        raise ValueError(f"[start, end] = [{start}, {end}] s does not overlap the ground truth's "
                         f"time range [{lo}, {hi}] s")
    return s, e


# ---------------------------------------------------------------------------------------- renderer
class EventRenderer:
    """The per-pixel event model, stepped along given poses (state kept between calls).

    Parameters
    ----------
    camera : PinholeCamera
        Sensor size and calibration (distortion included: events are in distorted pixels).
    texture : PlaneTexture
        The wall.
    params : RenderParams
    rng : numpy.random.Generator
        Draws the per-pixel thresholds, the initial reference levels and the shot noise.

    Notes
    -----
    Call :meth:`reset` once with the first pose, then :meth:`advance` with increasing times.
    Events are returned sorted by time, in ``(t_prev, t_last_step]``.
    """

    def __init__(self, camera: PinholeCamera, texture: PlaneTexture, params: RenderParams,
                 rng: np.random.Generator) -> None:
        if camera.width is None or camera.height is None:
            raise ValueError("camera must have a width and a height")
        self.camera, self.texture, self.params, self.rng = camera, texture, params, rng
        W, H = camera.width, camera.height
        self.shape = (H, W)
        vv, uu = np.mgrid[0:H, 0:W]
        uv = np.column_stack([uu.ravel(), vv.ravel()]).astype(float)
        self.h = np.ascontiguousarray(camera.pixels_to_bearings(uv).T, np.float32)  # (3, N) undistorted
        self._eps = np.float32(params.log_eps)
        npx = W * H
        p = params
        self.C_on = np.maximum(rng.normal(p.threshold_on, p.threshold_sigma, npx), p.threshold_min
                               ).astype(np.float32)
        self.C_off = np.maximum(rng.normal(p.threshold_off, p.threshold_sigma, npx), p.threshold_min
                                ).astype(np.float32)
        self.A = texture.A
        self.tex = np.ascontiguousarray(texture.image, np.float32)
        self.L_ref: Array | None = None
        self.L_prev: Array | None = None
        self.t_prev = -math.inf
        self.t_last = np.full(npx, -math.inf)
        self.n_steps = 0

    def log_intensity(self, R: Array, t: Array) -> Array:
        """Log intensity (H * W,) seen from world-to-camera pose ``(R, t)``: one remap of the texture."""
        import cv2

        A = self.A
        G = np.column_stack([R @ A[:, 0], R @ A[:, 1], R @ A[:, 2] + t])  # texel (a, b, 1) -> X_c
        q = np.linalg.inv(G).astype(np.float32) @ self.h  # (3, N) homogeneous texel coords per pixel
        w = q[2]
        if np.any(w <= 0):  # rays missing the wall (behind the camera): sample far outside (border)
            w = np.where(w <= 0, np.float32(1e-6), w)
            q[0] = np.where(q[2] <= 0, np.float32(-1e6), q[0])
            q[1] = np.where(q[2] <= 0, np.float32(-1e6), q[1])
        mx = (q[0] / w).reshape(self.shape)
        my = (q[1] / w).reshape(self.shape)
        img = cv2.remap(self.tex, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return np.log(img.ravel() + self._eps)

    def reset(self, t0: float, R: Array, t: Array) -> None:
        """Start at time ``t0``, pose ``(R, t)``: references drawn uniformly inside the threshold band."""
        L = self.log_intensity(R, t)
        # stationary state of a pixel: L - L_ref uniform in (-C_off, C_on)
        self.L_ref = (L - self.rng.uniform(-self.C_off, self.C_on)).astype(np.float32)
        self.L_prev = L
        self.t_prev = float(t0)
        self.t_last[:] = -math.inf

    def advance(self, times: Any, R: Any, t: Any) -> tuple[Array, NDArray[np.int16], NDArray[np.int16],
                                                           NDArray[np.int8]]:
        """Step to each of ``times`` (K,) with poses ``R`` (K, 3, 3), ``t`` (K, 3).

        Returns
        -------
        t, x, y, p : ndarrays (E,)
            Event times (s, sorted), pixel column and row (distorted sensor pixels), polarity 0/1.
        """
        if self.L_ref is None or self.L_prev is None:
            raise RuntimeError("call reset() before advance()")
        times = as_array(times, "times", (None,))
        R = as_array(R, "R", (times.size, 3, 3))
        t = as_array(t, "t", (times.size, 3))
        if times.size and (times[0] <= self.t_prev or np.any(np.diff(times) <= 0)):
            raise ValueError("times must increase and follow the previous step "
                             f"(previous {self.t_prev}, first {times[0]})")
        p = self.params
        W = self.shape[1]
        npx = self.h.shape[1]
        out_t: list[Array] = []
        out_i: list[NDArray[np.int64]] = []
        out_p: list[NDArray[np.int8]] = []
        L_ref, t_last = self.L_ref, self.t_last
        for k in range(times.size):
            tk = float(times[k])
            dt = tk - self.t_prev
            L_new = self.log_intensity(R[k], t[k])
            diff = L_new - L_ref
            idx = np.flatnonzero((diff >= self.C_on) | (diff <= -self.C_off))
            if idx.size:
                dk = diff[idx]
                on = dk > 0
                C = np.where(on, self.C_on[idx], self.C_off[idx])  # float32, like L
                s = np.where(on, 1.0, -1.0)
                ncross = np.floor(np.abs(dk) / C).astype(np.int64)
                C = C.astype(np.float64)  # times in float64 (float32 would round 60 s to 4 us)
                dL = L_new[idx].astype(np.float64) - self.L_prev[idx]
                adL = np.maximum(np.abs(dL), 1e-12)
                frac1 = np.clip(s * (L_ref[idx] + s * C - self.L_prev[idx]) / adL, 0.0, 1.0)
                delta = dt * C / adL  # time between successive crossings of this pixel
                t_first = self.t_prev + dt * frac1
                if p.refractory_period > 0:
                    i0 = np.maximum(0.0, np.ceil((t_last[idx] + p.refractory_period - t_first) / delta - 1e-9))
                    m = np.maximum(1.0, np.ceil(p.refractory_period / delta - 1e-9))
                    i0 = np.minimum(i0, ncross).astype(np.int64)  # i0 = ncross: nothing kept
                    m = np.minimum(m, ncross + 1).astype(np.int64)
                    kept = np.where(i0 < ncross, (ncross - 1 - i0) // m + 1, 0)
                else:
                    i0 = np.zeros(idx.size, np.int64)
                    m = np.ones(idx.size, np.int64)
                    kept = ncross
                L_ref[idx] += s * ncross * C
                if kept.sum():
                    rep = np.repeat(np.arange(idx.size), kept)
                    within = np.arange(rep.size) - np.repeat(np.cumsum(kept) - kept, kept)
                    j = i0[rep] + m[rep] * within
                    te = np.minimum(t_first[rep] + j * delta[rep], tk)
                    has = kept > 0
                    t_last[idx[has]] = np.minimum(
                        t_first[has] + (i0[has] + m[has] * (kept[has] - 1)) * delta[has], tk)
                    out_t.append(te)
                    out_i.append(idx[rep])
                    out_p.append(on[rep].astype(np.int8))
            if p.shot_noise_rate > 0:
                nn = self.rng.poisson(p.shot_noise_rate * npx * dt)
                if nn:
                    out_t.append(self.t_prev + dt * (1.0 - self.rng.random(nn)))  # in (t_prev, tk]
                    out_i.append(self.rng.integers(0, npx, nn))
                    out_p.append((self.rng.random(nn) < p.shot_noise_on_fraction).astype(np.int8))
            self.L_prev = L_new
            self.t_prev = tk
            self.n_steps += 1
        if not out_t:
            e = np.zeros(0, np.int16)
            return np.zeros(0), e, e.copy(), np.zeros(0, np.int8)
        te = np.concatenate(out_t)
        ie = np.concatenate(out_i)
        pe = np.concatenate(out_p)
        order = np.argsort(te, kind="stable")
        te, ie, pe = te[order], ie[order], pe[order]
        return te, (ie % W).astype(np.int16), (ie // W).astype(np.int16), pe


# ---------------------------------------------------------------------------------------- public API
def _as_rng(rng: Any) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or isinstance(rng, (int, np.integer)):
        return np.random.default_rng(rng)
    raise ValueError(f"rng must be a numpy Generator, an int seed or None, found {type(rng).__name__}")


def _iter_render(rec: Any, wall_plane_or_map: Any, start: float, end: float, params: RenderParams,
                 rng: np.random.Generator, texture: PlaneTexture | None, progress: bool,
                 chunk_steps: int = 500) -> Any:
    """Yield ``(t, x, y, p)`` chunks of rendered events in time order, then the step count."""
    start, end = _check_range(rec, start, end)
    n, d = _as_plane(wall_plane_or_map)
    if texture is None:
        texture = build_texture(rec, wall_plane_or_map, progress=progress)
    traj = render_trajectory(rec, wall_plane_or_map, params)
    ts = _step_times(traj, rec.camera, (n, d), start, end, params)
    renderer = EventRenderer(rec.camera, texture, params, rng)
    R0, t0 = traj.poses_at(ts[:1])
    renderer.reset(ts[0], np.asarray(R0[0]), np.asarray(t0[0]))
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=end - start, unit="sim s", desc=f"rendering ({LABEL})",
                   bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} sim s [{elapsed}<{remaining}]")
    try:
        for i in range(1, ts.size, chunk_steps):
            tc = ts[i:i + chunk_steps]
            R, t = traj.poses_at(tc)
            yield renderer.advance(tc, np.asarray(R), np.asarray(t))
            if bar is not None:
                bar.n = min(float(tc[-1]) - start, bar.total)
                bar.refresh()
    finally:
        if bar is not None:
            bar.close()


def render_events(rec: Any, wall_plane_or_map: Any, start: float, end: float,
                  params: RenderParams | None = None, rng: Any = None, progress: bool = True,
                  texture: PlaneTexture | None = None) -> Any:
    """Render events along the real (ground-truth) trajectory over ``[start, end]`` seconds.

    The result is **rendered events along the real trajectory**, not real events (see the
    module docstring for the model).

    Parameters
    ----------
    rec : EcdRecording
        From :func:`eventgeom.io.load_ecd`.
    wall_plane_or_map : (n (3,), d) or WallMap
        The wall plane ``n . X_w = d`` (world frame), e.g. ``wallmap.estimate_wall_plane(rec)``.
    start, end : float
        Seconds on the recording's clock; clipped to ``rec.trajectory.time_range`` (the ground
        truth starts about 22 ms after the first event). No event at ``start`` itself: it sets the
        pixels' reference levels.
    params : RenderParams, optional
    rng : numpy.random.Generator or int or None
        Thresholds, initial references and shot noise; an int seeds a new generator (the same
        seed gives the same events). ``None``: an unseeded generator.
    progress : bool
        tqdm bar over simulated seconds.
    texture : PlaneTexture, optional
        Reuse a texture from :func:`build_texture` (built from the frames otherwise).

    Returns
    -------
    EventArray
        ``t`` (s, sorted, in ``(start, end]``), ``x``, ``y`` (distorted sensor pixels), ``p`` (0/1).

    Raises
    ------
    ValueError
        If ``[start, end]`` misses the ground truth, or on a bad plane / parameters.
    """
    from .io import EventArray

    params = params or RenderParams()
    chunks = list(_iter_render(rec, wall_plane_or_map, start, end, params, _as_rng(rng), texture, progress))
    if not chunks:
        return EventArray.empty()
    return EventArray(*(np.concatenate([c[k] for c in chunks]) for k in range(4)))


# ---------------------------------------------------------------------------------------- comparison
def _event_image(ev: Any, width: int, height: int) -> Array:
    img = np.zeros(height * width)
    np.add.at(img, np.asarray(ev.y, np.int64) * width + np.asarray(ev.x, np.int64), 1.0)
    return img.reshape(height, width)


def compare_streams(real: Any, rendered: Any, camera: PinholeCamera, t_range: tuple[float, float] | None = None,
                    bin_width: float = 0.02, blur_px: float = 2.0) -> dict[str, Any]:
    """Compare a real event stream with a rendered one over their common time range.

    Parameters
    ----------
    real, rendered : EventArray
        Sorted events (sensor pixels). ``rendered`` is *rendered events along the real
        trajectory*.
    camera : PinholeCamera
        Sensor size.
    t_range : (float, float), optional
        Window compared (both ends included); default the overlap of the two streams' time spans.
    bin_width : float
        Seconds per bin of the event-rate curves.
    blur_px : float
        Gaussian sigma (pixels) applied to both per-pixel count images before comparing them
        spatially (sub-pixel placement of an edge is not the point).

    Returns
    -------
    dict
        Scalars: ``t_start, t_end, n_real, n_rendered, rate_real, rate_rendered`` (events/s),
        ``rate_ratio`` (rendered / real), ``rate_corr`` (Pearson correlation of the binned rate
        curves), ``on_fraction_real, on_fraction_rendered``, ``on_fraction_diff`` (rendered - real),
        ``spatial_corr`` (Pearson correlation of the blurred count images), ``spatial_tv``
        (total-variation distance of the blurred, normalised count images, 0 = same, 1 =
        disjoint), ``active_px_real, active_px_rendered`` (pixels with at least one event),
        ``events_per_active_px_real, events_per_active_px_rendered``, ``centroid_shift_px``.
        Arrays: ``bin_edges`` (B+1,), ``rate_real_t, rate_rendered_t`` (B,) events/s,
        ``on_fraction_real_t, on_fraction_rendered_t`` (B,) (NaN where a bin is empty),
        ``image_real, image_rendered`` (H, W) per-pixel counts.

    Raises
    ------
    ValueError
        If the window is empty or has no real or no rendered event.
    """
    from scipy.ndimage import gaussian_filter

    if camera.width is None or camera.height is None:
        raise ValueError("camera must have a width and a height")
    if t_range is None:
        if len(real) == 0 or len(rendered) == 0:
            raise ValueError(f"need events in both streams, found {len(real)} real and {len(rendered)} rendered")
        t_range = (max(float(real.t[0]), float(rendered.t[0])), min(float(real.t[-1]), float(rendered.t[-1])))
    t0, t1 = float(t_range[0]), float(t_range[1])
    if not t1 > t0:
        raise ValueError(f"t_range must be an increasing pair, found {t_range}")
    if not bin_width > 0:
        raise ValueError(f"bin_width must be positive, found {bin_width!r}")
    a = real.between(t0, float(np.nextafter(t1, np.inf)))  # [t0, t1], both ends included
    b = rendered.between(t0, float(np.nextafter(t1, np.inf)))
    if len(a) == 0 or len(b) == 0:
        raise ValueError(f"no events in [{t0}, {t1}] s: {len(a)} real, {len(b)} rendered")
    W, H = camera.width, camera.height
    nb = max(1, int(round((t1 - t0) / bin_width)))
    edges = np.linspace(t0, t1, nb + 1)
    width = np.diff(edges)
    ra = np.histogram(a.t, edges)[0]
    rb = np.histogram(b.t, edges)[0]
    pa = np.histogram(a.t, edges, weights=a.p.astype(float))[0]
    pb = np.histogram(b.t, edges, weights=b.p.astype(float))[0]
    with np.errstate(invalid="ignore", divide="ignore"):
        on_a = np.where(ra > 0, pa / ra, np.nan)
        on_b = np.where(rb > 0, pb / rb, np.nan)
    ia, ib = _event_image(a, W, H), _event_image(b, W, H)
    ga = gaussian_filter(ia, blur_px) if blur_px > 0 else ia
    gb = gaussian_filter(ib, blur_px) if blur_px > 0 else ib
    na, nbn = ga / ga.sum(), gb / gb.sum()
    yy, xx = np.mgrid[0:H, 0:W]
    ca = np.array([(ia * xx).sum(), (ia * yy).sum()]) / ia.sum()
    cb = np.array([(ib * xx).sum(), (ib * yy).sum()]) / ib.sum()

    def corr(u: Array, v: Array) -> float:
        u, v = u.ravel() - u.mean(), v.ravel() - v.mean()
        den = float(np.sqrt((u * u).sum() * (v * v).sum()))
        return float((u * v).sum() / den) if den > 0 else float("nan")

    dur = t1 - t0
    act_a, act_b = int(np.count_nonzero(ia)), int(np.count_nonzero(ib))
    return {
        "label": f"real events vs {LABEL}",
        "t_start": t0, "t_end": t1,
        "n_real": len(a), "n_rendered": len(b),
        "rate_real": len(a) / dur, "rate_rendered": len(b) / dur,
        "rate_ratio": len(b) / len(a),
        "rate_corr": corr(ra / width, rb / width),
        "on_fraction_real": float(a.p.mean()), "on_fraction_rendered": float(b.p.mean()),
        "on_fraction_diff": float(b.p.mean() - a.p.mean()),
        "spatial_corr": corr(ga, gb),
        "spatial_tv": float(0.5 * np.abs(na - nbn).sum()),
        "active_px_real": act_a, "active_px_rendered": act_b,
        "events_per_active_px_real": len(a) / max(act_a, 1),
        "events_per_active_px_rendered": len(b) / max(act_b, 1),
        "centroid_shift_px": float(np.linalg.norm(cb - ca)),
        "bin_edges": edges, "rate_real_t": ra / width, "rate_rendered_t": rb / width,
        "on_fraction_real_t": on_a, "on_fraction_rendered_t": on_b,
        "image_real": ia, "image_rendered": ib,
    }


def summary(stats: dict[str, Any]) -> dict[str, Any]:
    """The scalar entries of :func:`compare_streams`'s result (for a table)."""
    return {k: v for k, v in stats.items() if np.ndim(v) == 0}


# ---------------------------------------------------------------------------------------- texture cache
def _cache_dir() -> Path:
    import os

    return Path(os.environ.get("EVENTGEOM_CACHE", "~/.cache/eventgeom")).expanduser()


def cached_texture(rec: Any, wall_plane_or_map: Any, params: TextureParams | None = None,
                   cache: bool = True, progress: bool = False) -> PlaneTexture:
    """:func:`build_texture`, cached as ``.npz`` under ``$EVENTGEOM_CACHE`` (default ``~/.cache/eventgeom``).

    The key hashes the plane, the texture parameters and the recording's frame list, so a new
    plane or new parameters rebuild. ``cache=False`` always rebuilds (and does not write).
    """
    import hashlib

    params = params or TextureParams()
    n, d = _as_plane(wall_plane_or_map)
    off = np.asarray(getattr(wall_plane_or_map, "camera_offset", np.zeros(3)), float)
    key = json.dumps({"n": np.round(n, 9).tolist(), "d": round(d, 9), "params": dataclasses.asdict(params),
                      "camera_offset": np.round(off, 9).tolist(),
                      "frames": [str(p) for p in rec.image_paths], "times": np.round(rec.image_times, 9).tolist(),
                      "version": 1}, sort_keys=True)
    path = _cache_dir() / f"texture_{hashlib.sha256(key.encode()).hexdigest()[:16]}.npz"
    if cache and path.is_file():
        z = np.load(path)
        return PlaneTexture(z["image"], z["origin"], z["axes"], float(z["texel_size"]), z["n"], float(z["d"]),
                            z["coverage"], z["frame_indices"])
    tex = build_texture(rec, wall_plane_or_map, params, progress=progress)
    if cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        np.savez_compressed(tmp, image=tex.image, origin=tex.origin, axes=tex.axes, texel_size=tex.texel_size,
                            n=tex.n, d=tex.d, coverage=tex.coverage, frame_indices=tex.frame_indices)
        tmp.replace(path)
    return tex


# ---------------------------------------------------------------------------------------- files
def _sidecar(params: RenderParams, tex_params: TextureParams, plane: tuple[Array, float], start: float,
             end: float, seed: Any, n_events: int, n_steps: int, wall_s: float, source: str) -> dict[str, Any]:
    n, d = plane
    return {
        "label": LABEL,
        "what": ("RENDERED events along the real trajectory (NOT real events): a planar-wall event renderer "
                 "(texture mosaicked from the APS frames, camera along the interpolated motion-capture ground "
                 "truth, per-pixel log-intensity threshold crossings). Made by eventgeom.render."),
        "format": "ECD events.txt: one event per line 't x y p' (t seconds, x 0..239, y 0..179 distorted "
                  "sensor pixels, p 1=ON 0=OFF)",
        "source_recording": source,
        "t_start": start, "t_end": end,
        "n_events": int(n_events), "n_render_steps": int(n_steps), "wall_time_s": round(wall_s, 2),
        "seed": seed,
        "wall_plane": {"n": np.asarray(n).tolist(), "d": float(d), "equation": "n . X_world = d"},
        "render_params": dataclasses.asdict(params),
        "texture_params": dataclasses.asdict(tex_params),
    }


def render_to_dir(rec: Any, wall_plane_or_map: Any, start: float, end: float, out_dir: str | Path,
                  params: RenderParams | None = None, seed: int | None = 0,
                  texture_params: TextureParams | None = None, progress: bool = True,
                  cache: bool = True) -> dict[str, Any]:
    """Render ``[start, end]`` and write ``out_dir/events.txt`` (ECD format) + sidecars.

    ``events.json`` and ``README.md`` beside the events say that they are **rendered events
    along the real trajectory**, never real events, and record every parameter, the plane, the
    seed, the event count and the wall time. Returns the sidecar dictionary.
    """
    from .io import EventArray, write_events

    params = params or RenderParams()
    texture_params = texture_params or TextureParams()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plane = _as_plane(wall_plane_or_map)
    s, e = _check_range(rec, start, end)
    t_wall = time.perf_counter()
    tex = cached_texture(rec, plane, texture_params, cache=cache, progress=progress)
    ev = render_events(rec, wall_plane_or_map, s, e, params, rng=np.random.default_rng(seed),
                       progress=progress, texture=tex)
    assert isinstance(ev, EventArray)
    write_events(out / "events.txt", ev)
    wall = time.perf_counter() - t_wall
    n_steps = int(step_times(rec, wall_plane_or_map, s, e, params).size - 1)
    meta = _sidecar(params, texture_params, plane, s, e, seed, len(ev), n_steps, wall,
                    str(getattr(rec, "folder", "")))
    off = getattr(wall_plane_or_map, "camera_offset", None)
    meta["camera_offset_m"] = None if off is None else np.asarray(off, float).tolist()
    (out / "events.json").write_text(json.dumps(meta, indent=2) + "\n")
    (out / "README.md").write_text(
        f"# {LABEL.capitalize()} — NOT real events\n\n"
        f"`events.txt` holds {len(ev):,} **{LABEL}** of `{meta['source_recording']}` over "
        f"[{s:.3f}, {e:.3f}] s, made by `eventgeom.render` (planar wall texture from the frames, camera along "
        f"the interpolated motion-capture ground truth, per-pixel log-intensity threshold crossings). They are "
        f"not measurements of the sensor. Format: ECD `t x y p`. Parameters, plane and seed: `events.json`.\n")
    return meta


# ---------------------------------------------------------------------------------------- figures
def comparison_figure(real: Any, rendered: Any, camera: PinholeCamera, stats: dict[str, Any] | None = None,
                      **compare_kw: Any) -> Any:
    """Side-by-side figure: event rate over time, per-pixel counts, polarity balance.

    Parameters
    ----------
    real, rendered : EventArray
        ``rendered`` is *rendered events along the real trajectory*.
    camera : PinholeCamera
    stats : dict, optional
        From :func:`compare_streams` (computed here otherwise, with ``compare_kw``).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    st = stats if stats is not None else compare_streams(real, rendered, camera, **compare_kw)
    fig = plt.figure(figsize=(12, 7.5), layout="constrained")
    gs = fig.add_gridspec(2, 3)
    ax = fig.add_subplot(gs[0, :2])
    e = st["bin_edges"]
    ax.stairs(st["rate_real_t"] / 1e3, e, label=f"real events ({st['n_real']:,})", lw=1.8)
    ax.stairs(st["rate_rendered_t"] / 1e3, e, label=f"{LABEL} ({st['n_rendered']:,})", lw=1.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("event rate (k events/s)")
    ax.set_title(f"event rate: rendered/real = {st['rate_ratio']:.2f}, correlation {st['rate_corr']:.2f}")
    ax.legend(loc="upper left", fontsize=8)
    axp = fig.add_subplot(gs[0, 2])
    mid = 0.5 * (e[1:] + e[:-1])
    axp.plot(mid, st["on_fraction_real_t"], ".-", label="real")
    axp.plot(mid, st["on_fraction_rendered_t"], ".-", label="rendered")
    axp.axhline(st["on_fraction_real"], color="C0", ls=":")
    axp.axhline(st["on_fraction_rendered"], color="C1", ls=":")
    axp.set_ylim(0, 1)
    axp.set_xlabel("time (s)")
    axp.set_ylabel("ON fraction")
    axp.set_title(f"polarity: ON {st['on_fraction_real']:.1%} real, {st['on_fraction_rendered']:.1%} rendered",
                  fontsize=10)
    axp.legend(fontsize=8)
    vmax = max(np.percentile(st["image_real"][st["image_real"] > 0], 99) if st["image_real"].any() else 1, 1)
    for k, (key, name) in enumerate([("image_real", "real events"), ("image_rendered", LABEL)]):
        a = fig.add_subplot(gs[1, k])
        a.imshow(st[key], cmap="magma", vmin=0, vmax=vmax, interpolation="nearest")
        a.set_title(f"{name}: counts per pixel", fontsize=10)
        a.set_axis_off()
    a = fig.add_subplot(gs[1, 2])
    rgb = np.zeros(st["image_real"].shape + (3,))
    rgb[..., 0] = np.clip(st["image_real"] / vmax, 0, 1)
    rgb[..., 1] = np.clip(st["image_rendered"] / vmax, 0, 1)
    a.imshow(rgb, interpolation="nearest")
    a.set_title(f"overlay (red real, green rendered)\nspatial corr {st['spatial_corr']:.2f}, "
                f"TV distance {st['spatial_tv']:.2f}", fontsize=10)
    a.set_axis_off()
    fig.suptitle(f"Real events vs {LABEL} (not real events), "
                 f"[{st['t_start']:.3f}, {st['t_end']:.3f}] s")
    return fig


def texture_figure(texture: PlaneTexture) -> Any:
    """The wall texture (metres on the plane) and how many sharp frames saw each texel."""
    import matplotlib.pyplot as plt

    Ht, Wt = texture.image.shape
    ext = (-0.5 * texture.texel_size, (Wt - 0.5) * texture.texel_size,
           (Ht - 0.5) * texture.texel_size, -0.5 * texture.texel_size)
    fig, ax = plt.subplots(1, 2, figsize=(12, 5), layout="constrained")
    im = ax[0].imshow(texture.image, cmap="gray", vmin=0, vmax=1.2, extent=ext)
    ax[0].set_title(f"wall texture from {texture.frame_indices.size} frames (linear intensity, white = 1)",
                    fontsize=10)
    fig.colorbar(im, ax=ax[0], shrink=0.8)
    im = ax[1].imshow(texture.coverage, cmap="viridis", extent=ext)
    ax[1].set_title("sharp frames per texel (0: blurrier frames or inpainted)", fontsize=10)
    fig.colorbar(im, ax=ax[1], shrink=0.8)
    for a in ax:
        a.set_xlabel("e1 (m)")
        a.set_ylabel("e2 (m)")
    fig.suptitle(f"Texture of the wall plane used for the {LABEL}")
    return fig


def sequence_figure(rec: Any, rendered: Any, bin_width: float = 0.05) -> Any:
    """Rendered event rate over time beside the ground-truth rotation speed (and the real slice)."""
    import matplotlib.pyplot as plt

    if len(rendered) == 0:
        raise ValueError("rendered has no events")
    t0, t1 = float(rendered.t[0]), float(rendered.t[-1])
    nb = max(1, int(round((t1 - t0) / bin_width)))
    edges = np.linspace(t0, t1, nb + 1)
    rate = np.histogram(rendered.t, edges)[0] / np.diff(edges)
    fig, ax = plt.subplots(figsize=(12, 4), layout="constrained")
    ax.stairs(rate / 1e3, edges, label=LABEL, color="C1")
    real = rec.events.between(t0, t1)
    if len(real):
        re = edges[edges <= real.t[-1] + bin_width]
        if re.size >= 2:
            ax.stairs(np.histogram(real.t, re)[0] / np.diff(re) / 1e3, re, label="real events", color="C0")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("events (k/s)")
    ax2 = ax.twinx()
    tt = np.linspace(t0, t1, max(50, nb))
    ax2.plot(tt, rec.trajectory.angular_speed_deg(tt), color="k", lw=0.8, alpha=0.6,
             label="ground-truth rotation speed")
    ax2.set_ylabel("rotation speed (deg/s)")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="upper left", fontsize=8)
    ax.set_title(f"{LABEL.capitalize()} (not real events): {len(rendered):,} events over "
                 f"[{t0:.2f}, {t1:.2f}] s")
    return fig


def event_frame_figure(rec: Any, events: Any, t_center: float, window: float = 0.005, wmap: Any = None,
                       rendered: bool = True, ax: Any = None) -> Any:
    """Events of ``[t_center - window/2, t_center + window/2]`` (ON red, OFF blue, sensor pixels) with
    the map's segments projected (with distortion) at the ground-truth pose of ``t_center``.

    ``rendered`` puts the label *rendered events along the real trajectory* in the title (True) or
    says *real events* (False). Returns the figure.
    """
    import matplotlib.pyplot as plt

    cam: PinholeCamera = rec.camera
    ev = events.between(t_center - window / 2, t_center + window / 2)
    img = np.ones((cam.height, cam.width, 3))
    on = ev.p == 1
    img[ev.y[on], ev.x[on]] = (0.85, 0.1, 0.1)
    img[ev.y[~on], ev.x[~on]] = (0.1, 0.2, 0.9)
    if ax is None:
        fig, ax = plt.subplots(figsize=(6.4, 5), layout="constrained")
    else:
        fig = ax.figure
    ax.imshow(img, interpolation="nearest")
    if wmap is not None and np.asarray(wmap.segments).size:
        traj = render_trajectory(rec, wmap, RenderParams(pose_smoothing=0.0))  # GT (+ map's camera offset)
        R, t = traj.poses_at(np.array([float(np.clip(t_center, *traj.time_range))]))
        pose = Pose(R[0], t[0])
        seg = np.asarray(wmap.segments)
        s = np.linspace(0.0, 1.0, 40)
        X = seg[:, :1, :] + s[None, :, None] * (seg[:, 1:2, :] - seg[:, :1, :])  # (K, 40, 3)
        Xc = pose.transform(X)
        uv = np.where((Xc[..., 2:3] > 1e-6), cam.project(np.where(Xc[..., 2:3] > 1e-6, Xc, 1.0)), np.nan)
        for k in range(uv.shape[0]):
            ax.plot(uv[k, :, 0], uv[k, :, 1], "-", color="limegreen", lw=0.9, alpha=0.9)
    ax.set_xlim(-0.5, cam.width - 0.5)
    ax.set_ylim(cam.height - 0.5, -0.5)
    speed = float(rec.trajectory.angular_speed_deg(np.array([np.clip(t_center, *rec.trajectory.time_range)]))[0])
    what = LABEL if rendered else "real events"
    ax.set_title(f"{what}\n{len(ev):,} events in {1e3 * window:.0f} ms at t = {t_center:.3f} s "
                 f"({speed:.0f} deg/s); map at the GT pose", fontsize=9)
    ax.set_axis_off()
    return fig


# ---------------------------------------------------------------------------------------- CLI
def _run_cli(args: Any) -> int:
    import sys

    from .io import load_ecd
    from .wallmap import estimate_wall_plane, load_map

    rec = load_ecd(args.data)
    if args.plane is not None:
        plane: Any = (np.array(args.plane[:3]), args.plane[3])
    else:
        try:
            plane = load_map()  # the committed map's plane
        except (FileNotFoundError, ValueError) as exc:
            print(f"no wall map ({exc}); estimating the wall plane from the slow frames ...", file=sys.stderr)
            plane = estimate_wall_plane(rec)
    params = RenderParams(max_displacement_px=args.max_displacement, threshold_on=args.threshold_on,
                          threshold_off=args.threshold_off, shot_noise_rate=args.shot_noise,
                          refractory_period=args.refractory)
    meta = render_to_dir(rec, plane, args.start, args.end, args.out, params, seed=args.seed,
                         progress=not args.no_progress, cache=not args.no_cache)
    print(f"wrote {meta['n_events']:,} {LABEL} (NOT real events) over [{meta['t_start']:.3f}, "
          f"{meta['t_end']:.3f}] s to {Path(args.out) / 'events.txt'} in {meta['wall_time_s']:.1f} s "
          f"({meta['n_render_steps']:,} render steps); sidecar events.json / README.md")
    return 0


def register_cli(subparsers: Any) -> None:
    """Add ``render`` to the ``realdata`` group.

    ``python -m eventgeom realdata render --start 0 --end 60 --out DIR``
    """
    d = RenderParams()
    p = subparsers.add_parser("render", help=f"{LABEL} (ECD events.txt + sidecar; not real events)",
                              description=f"Write {LABEL} (never real events) in the ECD text format.")
    p.add_argument("--start", type=float, default=0.0, help="seconds (clipped to the ground truth)")
    p.add_argument("--end", type=float, default=60.0, help="seconds (clipped to the ground truth)")
    p.add_argument("--out", required=True, help="output folder (events.txt, events.json, README.md)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--data", default=None, help="recording folder (default: eventgeom.dataset_dir())")
    p.add_argument("--plane", type=float, nargs=4, metavar=("NX", "NY", "NZ", "D"), default=None,
                   help="wall plane n.X = d (world); default the committed wall map's plane")
    p.add_argument("--max-displacement", type=float, default=d.max_displacement_px,
                   help="largest pixel displacement per render step")
    p.add_argument("--threshold-on", type=float, default=d.threshold_on)
    p.add_argument("--threshold-off", type=float, default=d.threshold_off)
    p.add_argument("--shot-noise", type=float, default=d.shot_noise_rate, help="Hz per pixel")
    p.add_argument("--refractory", type=float, default=d.refractory_period, help="seconds")
    p.add_argument("--no-cache", action="store_true", help="rebuild the wall texture")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=_run_cli)
