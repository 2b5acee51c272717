"""A texture of the wall plane mosaicked from the slow, sharp frames (:func:`build_texture`).

Every frame is flat-fielded, normalised to its white level and resampled onto a grid of the plane
through *texel -> world -> camera -> distortion -> frame pixel* (one ``cv2.remap`` per frame); the
per-texel median over frames is the texture (linear intensity, white about 1). Frame poses are the
renderer's (:func:`~.model.render_trajectory`: smoothed ground truth with the map's camera
offset). :func:`cached_texture` caches it under :func:`eventgeom.paths.cache_dir`.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..._checks import as_array
from ...camera import PinholeCamera
from ...io import EcdRecording, read_frame
from ...paths import cache_dir
from .model import RenderParams, render_trajectory

if TYPE_CHECKING:
    from .model import Wall

__all__ = ["TextureParams", "PlaneTexture", "build_texture", "cached_texture"]

Array = NDArray[np.float64]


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


def as_plane(wall_plane_or_map: Wall) -> tuple[Array, float]:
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


def ray_plane(R: Array, t: Array, h: Array, n: Array, d: float) -> Array:
    """World points where camera rays ``h`` (M, 3) of poses ``(R (N,3,3), t (N,3))`` hit ``n.X = d``.

    Returns (N, M, 3). With ``X = R' (lam h - t)``: ``lam = (d + n.R't) / (n.R'h)``.
    """
    Rn = np.einsum("nij,j->ni", R, n)  # R n, i.e. the normal in the camera frame: n.R'h = (R n).h
    num = d + np.einsum("ni,ni->n", Rn, t)
    den = h @ Rn.T  # (M, N)
    lam = (num[None, :] / den).T  # (N, M)
    Xc = lam[..., None] * h[None, :, :] - t[:, None, :]
    return np.einsum("nji,nmj->nmi", R, Xc)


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


def _flat_field(paths: list[Any], camera: PinholeCamera, n_frames: int = 200) -> NDArray[np.float32]:
    """Vignetting estimate (H, W): blurred per-pixel median over many frames, max 1.

    Over a sequence in which the camera sweeps a mostly white wall, the per-pixel median of the
    frames (each normalised by its own median) is the white level times the lens falloff.
    """
    import cv2

    idx = np.unique(np.linspace(0, len(paths) - 1, min(n_frames, len(paths))).round().astype(int))
    stack = np.empty((len(idx), camera.height, camera.width), np.float32)
    for j, i in enumerate(idx):
        f = read_frame(paths[i]).astype(np.float32)
        stack[j] = f / max(float(np.median(f)), 1.0)
    ff = np.median(stack, axis=0)
    ff = cv2.GaussianBlur(ff, (0, 0), 8.0)
    return (ff / ff.max()).astype(np.float32)


def build_texture(rec: EcdRecording, wall_plane_or_map: Wall, params: TextureParams | None = None,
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
    n, d = as_plane(wall_plane_or_map)
    cam: PinholeCamera = rec.camera
    # the renderer's poses (smoothed ground truth, with the map's camera offset if any)
    traj = render_trajectory(rec, wall_plane_or_map, RenderParams(pose_smoothing=params.pose_smoothing))
    lo, hi = traj.time_range
    times = np.asarray(rec.image_times, float) + params.frame_time_offset
    inside = (times >= lo) & (times <= hi)
    speed = np.full(times.shape, np.inf)
    speed[inside] = traj.angular_speed_deg(times[inside])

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
    Xb = ray_plane(Rs, tvec, hb, n, d)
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
            fb = ray_plane(Rf[j:j + 1], tf[j:j + 1], hb, n, d)[0]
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
            frame = read_frame(rec.image_paths[i]).astype(np.float32) / flat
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


def cached_texture(rec: EcdRecording, wall_plane_or_map: Wall, params: TextureParams | None = None,
                   cache: bool = True, progress: bool = False) -> PlaneTexture:
    """:func:`build_texture`, cached as ``.npz`` under :func:`eventgeom.paths.cache_dir`.

    The key hashes the plane, the texture parameters and the recording's frame list, so a new
    plane or new parameters rebuild. ``cache=False`` always rebuilds (and does not write).
    """
    import hashlib

    params = params or TextureParams()
    n, d = as_plane(wall_plane_or_map)
    # the offset the texture is built with (the map's, or the recording's own): part of the key
    off = render_trajectory(rec, wall_plane_or_map, RenderParams(pose_smoothing=0.0)).camera_offset
    key = json.dumps({"n": np.round(n, 9).tolist(), "d": round(d, 9), "params": dataclasses.asdict(params),
                      "camera_offset": np.round(off, 9).tolist(),
                      "frames": [str(p) for p in rec.image_paths], "times": np.round(rec.image_times, 9).tolist(),
                      "version": 1}, sort_keys=True)
    path = cache_dir() / f"texture_{hashlib.sha256(key.encode()).hexdigest()[:16]}.npz"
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
