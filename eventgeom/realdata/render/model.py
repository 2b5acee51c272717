"""The pixel model of the renderer and the poses it follows.

:class:`EventRenderer` steps every sensor pixel along given poses: log intensity
``L = log(I + log_eps)`` sampled from a :class:`~.texture.PlaneTexture` by the plane homography;
an ON (OFF) event whenever ``L`` moves ``C+`` (``C-``) from the pixel's reference, timestamps
interpolated between steps, refractory period and shot noise (:class:`RenderParams`).
:func:`render_trajectory`: the ground truth smoothed, with the map's camera offset.
Everything made with it is :data:`LABEL`, never real events.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..._checks import as_array
from ...camera import PinholeCamera
from ...io import EcdRecording, Trajectory

if TYPE_CHECKING:
    from typing import TypeAlias

    from ..wallmap import WallMap
    from .texture import PlaneTexture

    #: The wall: a ``WallMap`` (plane and camera offset) or a bare plane ``(n (3,), d)``.
    Wall: TypeAlias = WallMap | tuple[Any, float]

__all__ = ["LABEL", "RenderParams", "EventRenderer", "render_trajectory"]

Array = NDArray[np.float64]


LABEL = "rendered events along the real trajectory"
"""The label every output of this module carries (file sidecars, figure titles)."""


@dataclass(frozen=True)
class RenderParams:
    """Parameters of the pixel model and of the render steps (all defaults documented).

    The thresholds, ``log_eps`` and the shot noise are calibrated on the real first 0.5 s of
    ``ecd_shapes_rotation`` (event rate and polarity balance; ``notes/render.md``).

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


def render_trajectory(rec: EcdRecording, wall_plane_or_map: Wall, params: RenderParams) -> Trajectory:
    """The poses the renderer follows (for the texture and for the events alike).

    The ground truth ``rec.trajectory`` smoothed by ``params.pose_smoothing``
    (:meth:`~eventgeom.io.Trajectory.smoothed`), with its camera offset if it has one, else the
    map's (``WallMap.camera_offset``; a plain ``(n, d)`` plane has none).
    """
    traj = rec.trajectory
    map_offset = getattr(wall_plane_or_map, "camera_offset", None)
    if map_offset is not None and not np.any(traj.camera_offset):
        traj = traj.with_camera_offset(as_array(map_offset, "camera_offset", (3,)))
    return traj.smoothed(params.pose_smoothing)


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
