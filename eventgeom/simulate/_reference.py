"""Synthetic scenes: the reference generator, faithfully, and an asynchronous per-event generator.

Entry points: :func:`reference_scene` (the reference protocol), :func:`scene_from_segments` (given segments,
pose and velocity) and :func:`async_scene` (per-event times) take the ``rng`` and return a :class:`Scene`;
:func:`reference_camera` is the protocol's camera. Reference protocol:

* camera 640 x 480, ``fx = fy = 800``, ``cx = 320``, ``cy = 240``, no distortion; ``R0 = Rz Ry Rx``,
  angles ``U(-1, 1)`` rad; ``t0`` entries ``2.5 U(0, 1)``; ``v`` ``U(-5, 5)`` m/s, ``omega`` ``U(-0.125, 0.125)`` rad/s;
* ``2 L`` integer pixels back-projected at depths ``U(5, 10)`` through the initial pose: the endpoints;
* window times ``0`` and ``n_samples - 1`` sorted ``U(0, max_time)``; per window ``n_events`` points uniform
  on each segment, moved by the pose at that time, projected, with Gaussian pixel noise (``pixel_noise``
  px); the window's stored time (carried by all its events) gets Gaussian noise (``time_noise`` s);
* event-plane normals fitted per slice by ``normal_fit`` (:mod:`eventgeom.eventplanes`).

Draws follow the reference's order, not MATLAB's generator: scenes are statistically, not bitwise, equal.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._checks import as_array
from ..camera import PinholeCamera
from ..eventplanes import fit_normals
from ..geometry import Pose, Velocity, rot_zyx, so3_exp
from ..lines import Lines3D
from ..observations import Observations

__all__ = ["Scene", "reference_camera", "reference_scene", "scene_from_segments", "async_scene",
           "REFERENCE_PROTOCOL"]

Array = NDArray[np.float64]

#: The reference's test setting (keywords of :func:`reference_scene`): 20 lines, 20 windows, 15 events per
#: line and window over 0.1 s, 1 px pixel noise, 1 ms window-time noise.
REFERENCE_PROTOCOL: dict[str, float] = dict(n_lines=20, n_samples=20, n_events=15, max_time=0.1, pixel_noise=1.0,
                                            time_noise=1e-3)


@dataclass(frozen=True)
class Scene:
    """A synthetic scene with its ground truth.

    Attributes
    ----------
    camera : PinholeCamera
    lines : Lines3D
        World lines (L).
    segments : ndarray, shape (L, 2, 3)
        World endpoints of the observed segments.
    obs : Observations
        All windows.
    pose : Pose
        Ground-truth world-to-camera pose at ``t0 = 0``.
    velocity : Velocity
        Ground-truth constant velocity.
    window_times : ndarray, shape (W,)
        True (noise-free) time of each window (for the asynchronous scene, its start).
    """

    camera: PinholeCamera
    lines: Lines3D
    segments: Array
    obs: Observations
    pose: Pose
    velocity: Velocity
    window_times: Array


def reference_camera() -> PinholeCamera:
    """The reference's camera: 640 x 480, ``f = 800``, principal point (320, 240)."""
    return PinholeCamera.from_params(800.0, 800.0, 320.0, 240.0, 640, 480)


def _check_counts(n_lines: int, n_samples: int, n_events: int, max_time: float,
                  pixel_noise: float, time_noise: float) -> None:
    for name, val, lo in (("n_lines", n_lines, 1), ("n_samples", n_samples, 1), ("n_events", n_events, 2)):
        if int(val) != val or val < lo:
            raise ValueError(f"{name} must be an integer >= {lo}, found {val!r}")
    for name, val in (("max_time", max_time), ("pixel_noise", pixel_noise), ("time_noise", time_noise)):
        if not np.isfinite(val) or val < 0:
            raise ValueError(f"{name} must be finite and >= 0, found {val!r}")


def _random_state(rng: np.random.Generator, cam: PinholeCamera, n_lines: int
                  ) -> tuple[Pose, Velocity, Array]:
    R0 = rot_zyx(*rng.uniform(-1.0, 1.0, 3))
    t0 = 2.5 * rng.uniform(0.0, 1.0, 3)
    v = rng.uniform(-5.0, 5.0, 3)
    omega = rng.uniform(-0.125, 0.125, 3)
    pose = Pose(R0, t0)
    assert cam.width is not None and cam.height is not None
    px = np.round(rng.uniform(0.0, 1.0, (2 * n_lines, 2)) * [cam.width, cam.height])
    depth = rng.uniform(5.0, 10.0, 2 * n_lines)
    X_c = cam.backproject(px, depth, undistort=False)
    X_w = (X_c - t0) @ R0  # R0' (X_c - t0)
    return pose, Velocity(omega, v), X_w.reshape(n_lines, 2, 3)


def _project_noisy(rng: np.random.Generator, cam: PinholeCamera, X_c: Array, pixel_noise: float) -> Array:
    uv = cam.project(X_c, distort=False)
    if pixel_noise > 0:
        uv = uv + rng.normal(0.0, pixel_noise, uv.shape)
    return cam.pixels_to_bearings(uv, undistort=False)


def reference_scene(rng: np.random.Generator, n_lines: int = 6, n_samples: int = 10, n_events: int = 2,
                    max_time: float = 0.01, pixel_noise: float = 0.0, time_noise: float = 0.0,
                    normal_fit: str = "svd", plucker: str = "unit") -> Scene:
    """The reference generator's scene (protocol in the module docstring).

    Parameters
    ----------
    rng : numpy.random.Generator
    n_lines : int
        Number of 3D lines ``L``.
    n_samples : int
        Number of time windows (the first at ``t = 0``).
    n_events : int
        Events per line per window (>= 2).
    max_time : float
        Window times are drawn in ``[0, max_time]`` seconds.
    pixel_noise : float
        Standard deviation of the Gaussian pixel noise (pixels).
    time_noise : float
        Standard deviation of the Gaussian noise on each window's stored time (seconds).
    normal_fit : {"svd", "reference"}
        Event-plane fit; ``"reference"`` reproduces the reference's polynomial fit and its failures.
    plucker : {"unit", "reference"}
        ``"unit"``: unit directions. ``"reference"``: the reference's unnormalised ``d = Q - P``,
        ``m = P x Q`` (same lines; each line's constraint rows weighted by its segment length,
        which changes noisy results of the linear and polynomial solvers — see
        ``notes/fidelity.md``).

    Returns
    -------
    Scene
        Slices ordered window-major (``s = k * L + l``); events ordered by slice.

    Raises
    ------
    DegenerateError
        With ``normal_fit="reference"`` when the reference's fit fails (NaN normal of an exactly
        horizontal line, possible only without pixel noise).
    """
    _check_counts(n_lines, n_samples, n_events, max_time, pixel_noise, time_noise)
    if plucker not in ("unit", "reference"):
        raise ValueError(f"plucker must be 'unit' or 'reference', found {plucker!r}")
    if normal_fit not in ("svd", "reference"):
        raise ValueError(f"normal_fit must be 'svd' or 'reference', found {normal_fit!r}")
    cam = reference_camera()
    pose, vel, seg = _random_state(rng, cam, n_lines)
    times = np.concatenate([[0.0], np.sort(rng.uniform(0.0, max_time, n_samples - 1))])
    return scene_from_segments(rng, seg, pose, vel, times, n_events=n_events, pixel_noise=pixel_noise,
                               time_noise=time_noise, normal_fit=normal_fit, camera=cam,
                               unit_lines=plucker == "unit")


def scene_from_segments(rng: np.random.Generator, segments: Any, pose: Pose, velocity: Velocity, times: Any,
                        n_events: int = 2, pixel_noise: float = 0.0, time_noise: float = 0.0,
                        normal_fit: str = "svd", camera: PinholeCamera | None = None,
                        unit_lines: bool = True) -> Scene:
    """Observe given world segments with the reference protocol's event model.

    Parameters
    ----------
    segments : array-like, shape (L, 2, 3)
        World endpoints.
    pose, velocity : Pose, Velocity
        Ground truth at ``t0 = 0`` and the constant velocity.
    times : array-like, shape (W,)
        True window times (seconds from ``t0``).
    n_events, pixel_noise, time_noise, normal_fit, camera
        As in :func:`reference_scene` (default camera: :func:`reference_camera`).
    unit_lines : bool
        Unit Plücker directions (default) or the reference's ``d = Q - P``, ``m = P x Q``.

    Returns
    -------
    Scene
    """
    cam = reference_camera() if camera is None else camera
    seg = as_array(segments, "segments", (None, 2, 3))
    times = as_array(times, "times", (None,))
    n_lines, n_samples = seg.shape[0], times.shape[0]
    lines = Lines3D.from_endpoints(seg[:, 0], seg[:, 1], unit=unit_lines)
    R_k, t_k = pose.at_times(times, velocity)  # (W, 3, 3), (W, 3)
    P, Q = seg[:, 0], seg[:, 1]
    u = rng.uniform(0.0, 1.0, (n_samples, n_lines, n_events))
    X_w = P[None, :, None, :] + u[..., None] * (Q - P)[None, :, None, :]  # (W, L, n, 3)
    X_c = np.einsum("kij,klnj->klni", R_k, X_w) + t_k[:, None, None, :]
    h = _project_noisy(rng, cam, X_c, pixel_noise).reshape(-1, 3)
    stored = times + (rng.normal(0.0, time_noise, n_samples) if time_noise > 0 else 0.0)
    S = n_samples * n_lines
    slice_line = np.tile(np.arange(n_lines), n_samples)
    slice_window = np.repeat(np.arange(n_samples), n_lines)
    event_slice = np.repeat(np.arange(S), n_events)
    normals = fit_normals(h, event_slice, S, method=normal_fit)
    obs = Observations(slice_line, stored[slice_window], normals, slice_window, event_slice, h,
                       stored[slice_window][event_slice])
    return Scene(cam, lines, seg, obs, pose, velocity, times)


def async_scene(rng: np.random.Generator, n_lines: int = 6, n_samples: int = 10, n_events: int = 10,
                max_time: float = 0.01, pixel_noise: float = 0.0, time_noise: float = 0.0,
                window_length: float | None = None, normal_fit: str = "svd") -> Scene:
    """A scene where every event has its own timestamp, the way a real sensor fires.

    The same random state as :func:`reference_scene` (pose, velocity, segments); the interval
    ``[0, max_time]`` is cut into ``n_samples`` consecutive windows of length
    ``window_length`` (default ``max_time / n_samples``). Each event draws its time uniformly
    in its window and a point uniformly on its segment, is generated from the pose *at that
    instant*, projected and perturbed by pixel noise. Its stored time gets Gaussian noise
    ``time_noise`` (per event: timestamp jitter). Each slice's time is the mean of its events'
    stored times and its normal is fitted from its events (which moved slightly during the
    window: a realistic model error for pose solvers, none for :func:`~eventgeom.solvers.vel_opt`,
    which uses every event at its own time).

    Returns
    -------
    Scene
        ``window_times`` holds each window's start.
    """
    _check_counts(n_lines, n_samples, n_events, max_time, pixel_noise, time_noise)
    cam = reference_camera()
    pose, vel, seg = _random_state(rng, cam, n_lines)
    wl = max_time / n_samples if window_length is None else float(window_length)
    if not np.isfinite(wl) or wl < 0:
        raise ValueError(f"window_length must be finite and >= 0, found {window_length!r}")
    starts = np.arange(n_samples) * (max_time / n_samples)
    S = n_samples * n_lines
    slice_line = np.tile(np.arange(n_lines), n_samples)
    slice_window = np.repeat(np.arange(n_samples), n_lines)
    event_slice = np.repeat(np.arange(S), n_events)
    tau = starts[slice_window][event_slice] + rng.uniform(0.0, wl, S * n_events)
    P, Q = seg[slice_line[event_slice], 0], seg[slice_line[event_slice], 1]
    X_w = P + rng.uniform(0.0, 1.0, (S * n_events, 1)) * (Q - P)
    Qr = so3_exp(vel.omega[None, :] * tau[:, None])
    R_e = Qr @ pose.R
    t_e = Qr @ pose.t + vel.v[None, :] * tau[:, None]
    X_c = np.einsum("eij,ej->ei", R_e, X_w) + t_e
    h = _project_noisy(rng, cam, X_c, pixel_noise)
    stored = tau + (rng.normal(0.0, time_noise, tau.shape) if time_noise > 0 else 0.0)
    slice_time = np.bincount(event_slice, weights=stored, minlength=S) / n_events
    normals = fit_normals(h, event_slice, S, method=normal_fit)
    obs = Observations(slice_line, slice_time, normals, slice_window, event_slice, h, stored)
    return Scene(cam, Lines3D.from_endpoints(seg[:, 0], seg[:, 1]), seg, obs, pose, vel, starts)
