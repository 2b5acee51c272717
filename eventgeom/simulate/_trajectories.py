"""Camera trajectories and line maps for the raw-event simulator (ground truth as ``io.Trajectory``).

* :func:`random_trajectory` — a smooth shaking motion around a viewpoint looking at a target, scaled
  so that its peak angular speed is exactly the one asked for;
* :func:`constant_velocity_trajectory` — this package's constant-velocity model, sampled;
* :func:`random_line_map` — random 3D or planar segments in a random world frame (a :class:`LineMap`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from .._checks import as_array
from ..geometry import Pose, Velocity, so3_exp
from ..io.trajectory import Trajectory
from ..linemap import LineMap
from ._planar import _random_rotation, planar_segments

__all__ = ["random_trajectory", "constant_velocity_trajectory", "random_line_map"]

Array = NDArray[np.float64]


def _look_rotation(C: Array, target: Array, up: Array) -> Array:
    """Camera-to-world rotations (M, 3, 3) whose optical axis (z) points from ``C`` (M, 3) to ``target``."""
    z = target - C
    z /= np.linalg.norm(z, axis=-1, keepdims=True)
    x = np.cross(up, z)
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)  # columns: camera axes in the world


def _peak_speed_deg(times: Array, rot: Rotation) -> float:
    """Largest angular speed (deg/s) of the piecewise-constant-rate (SLERP) interpolation of ``rot``."""
    step = (rot[:-1].inv() * rot[1:]).magnitude()
    return float(np.degrees(np.max(step / np.diff(times))))


def random_trajectory(rng: np.random.Generator, duration: float, max_speed_deg_s: float, *,
                      look_at: Any = (0.0, 0.0, 0.0), distance: float | None = None, view_dir: Any = None,
                      max_angle_deg: float = 10.0, max_shift: float = 0.05, t0: float = 0.0,
                      sample_rate: float | None = None, n_components: int = 3) -> Trajectory:
    """A smooth random camera motion looking at ``look_at``, peak angular speed ``max_speed_deg_s``.

    The camera centre stays near ``look_at - distance * view_dir`` (moving by up to about
    ``max_shift * distance`` along smooth random sinusoids, less when that alone would turn the
    camera faster than a fifth of ``max_speed_deg_s``); its optical axis points at
    ``look_at``, perturbed by a smooth random rotation ``exp([phi(t)]x)`` (sums of
    ``n_components`` sinusoids per axis) of up to about ``max_angle_deg``. The rotation amplitude is
    then scaled (a few fixed-point steps) so that the largest angular speed over the samples is
    ``max_speed_deg_s`` within 0.5 %; at high speeds the sinusoids' frequencies rise instead of
    their amplitude (``f ~ speed / (2 pi amplitude)``), as a hand-held camera shaken fast.

    Parameters
    ----------
    rng : numpy.random.Generator
    duration : float
        Seconds (> 0); samples cover ``[t0, t0 + duration]``.
    max_speed_deg_s : float
        Peak angular speed, degrees per second (> 0; up to 1,000 and beyond).
    look_at : array-like (3,) or LineMap
        Target point in the world frame; a map means its :meth:`~LineMap.centroid`.
    distance : float, optional
        Camera-to-target distance (map unit). Default 1, or for a map 3 times the RMS distance of
        its endpoints from their centroid (a map of size 1 then fills about half of a 640 x 480,
        f = 800 image).
    view_dir : array-like (3,), optional
        Direction from the camera to the target (world frame). Default: random; for a planar
        ``look_at`` map, its plane normal pointing at the plane (either side) tilted by up to 20°.
    max_angle_deg, max_shift : float
        Rotation amplitude (degrees) and translation amplitude (fraction of ``distance``).
    t0 : float
        First sample time (absolute seconds, like a recording's clock).
    sample_rate : float, optional
        Samples per second; default such that a sample step rotates at most about 0.3 degree (at least 1 kHz).
    n_components : int
        Sinusoids per axis.

    Returns
    -------
    Trajectory
        Camera-to-world samples; ``poses_at`` gives world-to-camera poses.
    """
    duration, speed = float(duration), float(max_speed_deg_s)
    if distance is None:
        X = look_at.segments.reshape(-1, 3) if isinstance(look_at, LineMap) else None
        distance = 1.0 if X is None else 3.0 * float(np.sqrt(np.mean(np.sum((X - X.mean(0)) ** 2, 1))))
    for name, val in (("duration", duration), ("max_speed_deg_s", speed), ("distance", distance),
                      ("max_angle_deg", max_angle_deg)):
        if not (np.isfinite(val) and val > 0):
            raise ValueError(f"{name} must be finite and > 0, found {val!r}")
    if not (np.isfinite(max_shift) and max_shift >= 0):
        raise ValueError(f"max_shift must be finite and >= 0, found {max_shift!r}")
    if isinstance(look_at, LineMap):
        lmap, target = look_at, look_at.centroid()
    else:
        lmap, target = None, as_array(look_at, "look_at", (3,))
    if view_dir is None:
        if lmap is not None and len(lmap) >= 2 and lmap.is_planar():
            n = lmap.plane().n * rng.choice([-1.0, 1.0])
            tilt = np.radians(rng.uniform(0.0, 20.0))
            a = rng.normal(size=3)
            a -= (a @ n) * n
            view_dir = so3_exp(tilt * a / np.linalg.norm(a)) @ n
        else:
            view_dir = rng.normal(size=3)
    view_dir = as_array(view_dir, "view_dir", (3,))
    view_dir = view_dir / np.linalg.norm(view_dir)
    amp = np.radians(max_angle_deg)
    f0 = max(np.radians(speed) / (2 * np.pi * amp), 1.0 / duration)  # Hz, so that ~1 period fits
    rate = sample_rate if sample_rate is not None else max(1000.0, speed / 0.3)
    n = max(int(np.ceil(duration * rate)) + 1, 3)
    times = t0 + np.linspace(0.0, duration, n)
    tau = times - t0

    def sinusoids(scale: float) -> Array:
        f = f0 * rng.uniform(0.5, 1.0, (n_components, 3))
        ph = rng.uniform(0, 2 * np.pi, (n_components, 3))
        a = rng.normal(size=(n_components, 3))
        s = np.sin(2 * np.pi * f[None] * tau[:, None, None] + ph[None])  # (N, K, 3)
        out = np.sum(a[None] * s, axis=1)
        return scale * out / max(np.max(np.abs(out)), 1e-12)

    # the centre's motion turns the look-at axis by about |dC/dt| / distance: keep it to a fifth of the speed
    shift = sinusoids(min(max_shift, 0.2 * np.radians(speed) / (2 * np.pi * f0)) * distance)
    phi = sinusoids(amp)
    up = np.cross(view_dir, rng.normal(size=3))  # a random roll
    up /= np.linalg.norm(up)
    C = target - distance * view_dir + shift
    R_look = Rotation.from_matrix(_look_rotation(C, target[None], up[None]))
    k = 1.0
    for _ in range(8):  # fixed point on the amplitude: peak speed is nearly linear in it
        rot = R_look * Rotation.from_rotvec(k * phi)
        peak = _peak_speed_deg(times, rot)
        if abs(peak / speed - 1.0) < 1e-3:
            break
        k *= speed / peak
    return Trajectory(times, C, rot.as_quat())


def constant_velocity_trajectory(pose: Pose, velocity: Velocity, duration: float, *, t0: float = 0.0,
                                 sample_rate: float = 1000.0) -> Trajectory:
    """Sample this package's constant-velocity model about ``t0``.

    ``R(tau) = exp([omega]x tau) R0``, ``t(tau) = exp([omega]x tau) t0 + v tau`` (world to camera),
    ``tau = t - t0`` in ``[0, duration]``, sampled at ``sample_rate`` Hz. Between samples the
    trajectory interpolates (SLERP, linear centre): the rotation is then exact, the translation
    within ``O(|omega| |v| / sample_rate^2)``.
    """
    duration = float(duration)
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be finite and > 0, found {duration!r}")
    n = max(int(np.ceil(duration * float(sample_rate))) + 1, 3)
    tau = np.linspace(0.0, duration, n)
    R, t = pose.at_times(tau, velocity)
    R_wc = np.transpose(R, (0, 2, 1))
    p = -np.einsum("nij,nj->ni", R_wc, t)
    return Trajectory(t0 + tau, p, Rotation.from_matrix(R_wc).as_quat())


def random_line_map(rng: np.random.Generator, n_lines: int, kind: str = "3d", *, size: float = 1.0,
                    depth: float | None = None, off_plane: float = 0.0, world_offset: float = 5.0) -> LineMap:
    """``n_lines`` random segments in a random world frame.

    Parameters
    ----------
    kind : {"3d", "planar"}
        ``"3d"``: endpoints uniform in a box ``size x size x depth`` (default ``depth = size``);
        ``"planar"``: on one plane, in a ``size x size`` square (a wall), with Gaussian scatter
        ``off_plane`` (std) about it. Segments are at least ``size / 8`` long.
    size : float
        Extent of the map (map unit, e.g. metres).
    world_offset : float
        The map's local frame is rotated at random and its centre placed this far from the world
        origin (as a motion-capture frame would be); :meth:`LineMap.centroid` finds it again.

    Returns
    -------
    LineMap
        ``ids`` ``0 .. n_lines-1``; ``meta["kind"]`` is ``kind``.
    """
    if int(n_lines) != n_lines or n_lines < 1:
        raise ValueError(f"n_lines must be an integer >= 1, found {n_lines!r}")
    if kind not in ("3d", "planar"):
        raise ValueError(f"kind must be '3d' or 'planar', found {kind!r}")
    if not (np.isfinite(size) and size > 0):
        raise ValueError(f"size must be finite and > 0, found {size!r}")
    n_lines = int(n_lines)
    half = 0.5 * size
    if kind == "planar":
        seg = planar_segments(rng, n_lines, half, off_plane)
    else:
        dz = 0.5 * (size if depth is None else float(depth))
        lo, hi = np.array([-half, -half, -dz]), np.array([half, half, dz])
        seg = np.empty((0, 2, 3))
        while seg.shape[0] < n_lines:
            cand = rng.uniform(lo, hi, (2 * n_lines, 2, 3))
            ok = np.linalg.norm(cand[:, 1] - cand[:, 0], axis=1) >= size / 8
            seg = np.concatenate([seg, cand[ok]])
        seg = seg[:n_lines]
    R = _random_rotation(rng)
    o = rng.normal(size=3)
    o *= world_offset / max(np.linalg.norm(o), 1e-12)
    return LineMap(seg @ R.T + o, meta={"kind": kind})
