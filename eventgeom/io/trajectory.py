"""Continuous-time ground truth from sampled camera poses (TUM layout): :class:`Trajectory`.

Samples are camera-to-world as in TUM / the ECD's ``groundtruth.txt``: ``X_w = R_wc(t) X_c + p(t)``,
``R_wc`` from a Hamilton quaternion ``(qx, qy, qz, qw)``. Queries return this package's
world-to-camera convention (:class:`~eventgeom.Pose`): ``R_cw = R_wc'``, ``t_cw = -R_wc' p``
(minus a camera offset, :meth:`Trajectory.with_camera_offset`). ``R_wc`` is interpolated by SLERP,
``p`` linearly; queries outside ``time_range`` raise ``ValueError`` (no extrapolation).

Entry points: :meth:`~Trajectory.poses_at`, :meth:`~Trajectory.velocities_at` (constant-velocity
convention ``R_cw(t + tau) = exp([omega]x tau) R_cw(t)``, ``t_cw(t + tau) = exp([omega]x tau)
t_cw(t) + v tau``, by local polynomial fits), :meth:`~Trajectory.smoothed` (Gaussian),
:meth:`~Trajectory.angular_speed_deg`, :meth:`~Trajectory.jitter_deg`.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation, Slerp

from .._checks import as_array
from ..geometry import Pose, Velocity, so3_exp
from .tum import QUAT_NORM_TOL, read_tum, write_tum

__all__ = ["Trajectory", "DEFAULT_SMOOTHING"]

#: Default half-width (seconds) of the velocity smoothing window: 13 samples at 200 Hz.
DEFAULT_SMOOTHING = 0.03
#: Fewest samples inside a velocity window (the window widens across gaps to reach it).
_MIN_SAMPLES = 4
_WIDEN = 1.5

Array = NDArray[np.float64]


class Trajectory:
    """Sampled camera-to-world poses with interpolation and velocities (see module docstring).

    Parameters
    ----------
    times : array-like, shape (N,)
        Strictly increasing sample times (seconds), ``N >= 2``.
    positions : array-like, shape (N, 3)
        Camera centres ``p`` in the world frame.
    quats_xyzw : array-like, shape (N, 4)
        Camera-to-world orientations ``R_wc``, Hamilton quaternions scalar last; normalised here
        (norms must be within ``QUAT_NORM_TOL`` of 1).
    camera_offset : array-like, shape (3,), optional
        Position of the optical centre relative to the sampled (motion-capture) pose, in the
        camera frame (metres): queries return ``X_c = R X_w + t - camera_offset`` (see
        :meth:`with_camera_offset`). Default zero: the samples are the camera.

    Raises
    ------
    ValueError
        Shapes, non-finite values, fewer than 2 samples, non-increasing times, non-unit
        quaternions.
    """

    def __init__(self, times: Any, positions: Any, quats_xyzw: Any, camera_offset: Any = None) -> None:
        times = as_array(times, "times", (None,))
        n = times.shape[0]
        if n < 2:
            raise ValueError(f"a trajectory needs at least 2 samples, found {n}")
        positions = as_array(positions, "positions", (n, 3))
        quats = as_array(quats_xyzw, "quats_xyzw", (n, 4))
        if np.any(np.diff(times) <= 0):
            i = int(np.argmax(np.diff(times) <= 0))
            raise ValueError(f"times must increase strictly: times[{i + 1}]={times[i + 1]!r} after "
                             f"times[{i}]={times[i]!r}")
        norms = np.linalg.norm(quats, axis=1)
        if np.any(np.abs(norms - 1.0) > QUAT_NORM_TOL):
            raise ValueError(f"quats_xyzw must be unit quaternions (within {QUAT_NORM_TOL}), found "
                             f"norms in [{norms.min():.6g}, {norms.max():.6g}]")
        self._offset = (np.zeros(3) if camera_offset is None
                        else as_array(camera_offset, "camera_offset", (3,)).copy())
        self._times = times
        self._positions = positions
        self._quats = quats / norms[:, None]
        self._rot_wc = Rotation.from_quat(self._quats)
        self._slerp = Slerp(times, self._rot_wc)
        dt = np.diff(times)
        self._median_dt = float(np.median(dt))

    # ------------------------------------------------------------------ construction / export
    @classmethod
    def from_tum(cls, path: str | Path) -> Trajectory:
        """Read a TUM file (camera-to-world, see :func:`eventgeom.io.read_tum`)."""
        return cls(*read_tum(path))

    @classmethod
    def from_poses(cls, times: Any, poses: list[Pose]) -> Trajectory:
        """From world-to-camera poses (this package's convention) at ``times``."""
        from .tum import poses_to_tum

        positions, quats = poses_to_tum(poses)
        return cls(times, positions, quats)

    def to_tum(self, path: str | Path) -> None:
        """Write the samples as a TUM file (camera-to-world, unit quaternions); with a camera
        offset, the positions written are the optical centres ``p + R_wc camera_offset``."""
        pos = self._positions
        if np.any(self._offset):
            pos = pos + self._rot_wc.apply(self._offset)
        write_tum(path, self._times, pos, self._quats)

    def with_camera_offset(self, offset: Any) -> Trajectory:
        """The same samples with the optical centre at ``offset`` from the sampled pose.

        Parameters
        ----------
        offset : array-like, shape (3,)
            Camera frame, metres; replaces this trajectory's :attr:`camera_offset`. Poses of
            the result are ``X_c = R X_w + t - offset`` with ``(R, t)`` those of the samples.

        Returns
        -------
        Trajectory
            ``self`` if the offset is unchanged.
        """
        offset = as_array(offset, "offset", (3,))
        if np.array_equal(offset, self._offset):
            return self
        out = copy.copy(self)  # the same samples, interpolators and all (read-only), another offset
        out._offset = offset.copy()
        return out

    def smoothed(self, sigma: float) -> Trajectory:
        """The samples smoothed by a Gaussian of ``sigma`` seconds (camera offset kept).

        Positions are Gaussian-weighted means of the samples within ``4 sigma``; orientations
        are each sample's rotation moved by the weighted mean of its neighbours' rotation
        vectors relative to it (a one-step Karcher mean). Times are unchanged. This removes the
        motion-capture jitter (single 5 ms steps of up to about 1 degree) that would otherwise
        show in anything rendered or projected along the ground truth.

        Parameters
        ----------
        sigma : float
            Seconds, >= 0; ``0`` returns ``self``.

        Returns
        -------
        Trajectory

        Raises
        ------
        ValueError
            If ``sigma`` is negative or not finite.
        """
        sigma = float(sigma)
        if not (np.isfinite(sigma) and sigma >= 0):
            raise ValueError(f"sigma must be a non-negative number of seconds, found {sigma!r}")
        if sigma == 0:
            return self
        ts, P, rot = self._times, self._positions, self._rot_wc
        N = ts.size
        K = max(1, int(np.ceil(4.0 * sigma / self._median_dt)))
        idx = np.arange(N)[:, None] + np.arange(-K, K + 1)[None, :]
        valid = (idx >= 0) & (idx < N)
        idx = np.clip(idx, 0, N - 1)
        w = np.where(valid, np.exp(-0.5 * ((ts[idx] - ts[:, None]) / sigma) ** 2), 0.0)
        w /= w.sum(axis=1, keepdims=True)
        P_s = np.einsum("nk,nki->ni", w, P[idx])
        rel = (rot[np.repeat(np.arange(N), 2 * K + 1)].inv() * rot[idx.ravel()]).as_rotvec().reshape(N, -1, 3)
        rot_s = rot * Rotation.from_rotvec(np.einsum("nk,nki->ni", w, rel))
        return Trajectory(ts, P_s, rot_s.as_quat(), self._offset)

    # ------------------------------------------------------------------ samples
    @property
    def times(self) -> Array:
        """Sample times, shape (N,) (a copy)."""
        return self._times.copy()

    @property
    def positions(self) -> Array:
        """Camera centres in the world frame, shape (N, 3) (a copy)."""
        return self._positions.copy()

    @property
    def quats_xyzw(self) -> Array:
        """Camera-to-world unit quaternions (Hamilton, scalar last), shape (N, 4) (a copy)."""
        return self._quats.copy()

    @property
    def camera_offset(self) -> Array:
        """Optical centre relative to the sampled pose, camera frame (metres), shape (3,) (a copy)."""
        return self._offset.copy()

    @property
    def time_range(self) -> tuple[float, float]:
        """``(first, last)`` sample time: the interval where queries are allowed."""
        return float(self._times[0]), float(self._times[-1])

    def __len__(self) -> int:
        return int(self._times.shape[0])

    def __repr__(self) -> str:
        t0, t1 = self.time_range
        return f"Trajectory({len(self)} samples, t in [{t0:.6f}, {t1:.6f}] s)"

    # ------------------------------------------------------------------ interpolation
    def _check_times(self, ts: Any, name: str = "t") -> Array:
        ts = as_array(ts, name, (None,), finite=False)
        t0, t1 = self.time_range
        bad = ~((ts >= t0) & (ts <= t1))
        if bad.any():
            v = float(ts[int(np.argmax(bad))])
            raise ValueError(f"{name}={v!r} is outside the trajectory's time range [{t0!r}, {t1!r}]")
        return ts

    def camera_to_world_at(self, ts: Any) -> tuple[Array, Array]:
        """Interpolated camera-to-world poses at times ``ts``.

        Parameters
        ----------
        ts : array-like, shape (M,)
            Times inside :attr:`time_range`.

        Returns
        -------
        R_wc : ndarray, shape (M, 3, 3)
            Orientations (SLERP between neighbouring samples).
        p_w : ndarray, shape (M, 3)
            Camera centres (linear between neighbouring samples).
        """
        ts = self._check_times(ts, "ts")
        R_wc = self._slerp(ts).as_matrix().reshape(-1, 3, 3)
        i = np.clip(np.searchsorted(self._times, ts, side="right") - 1, 0, len(self) - 2)
        t_lo, t_hi = self._times[i], self._times[i + 1]
        w = ((ts - t_lo) / (t_hi - t_lo))[:, None]
        p = (1.0 - w) * self._positions[i] + w * self._positions[i + 1]
        if np.any(self._offset):
            p = p + R_wc @ self._offset
        return R_wc, p

    def poses_at(self, ts: Any) -> tuple[Array, Array]:
        """Batched world-to-camera poses at times ``ts``.

        Parameters
        ----------
        ts : array-like, shape (M,)
            Times inside :attr:`time_range`.

        Returns
        -------
        R_cw : ndarray, shape (M, 3, 3)
            ``R_wc'``.
        t_cw : ndarray, shape (M, 3)
            ``-R_wc' p``; ``X_c = R_cw X_w + t_cw``.

        Raises
        ------
        ValueError
            If a time is outside :attr:`time_range` (or NaN).
        """
        ts = self._check_times(ts, "ts")
        R_wc = self._slerp(ts).as_matrix().reshape(-1, 3, 3)
        i = np.clip(np.searchsorted(self._times, ts, side="right") - 1, 0, len(self) - 2)
        w = ((ts - self._times[i]) / (self._times[i + 1] - self._times[i]))[:, None]
        p = (1.0 - w) * self._positions[i] + w * self._positions[i + 1]
        R_cw = np.transpose(R_wc, (0, 2, 1))
        t_cw = -np.einsum("nij,nj->ni", R_cw, p)
        if np.any(self._offset):
            t_cw = t_cw - self._offset
        return R_cw, t_cw

    def pose_at(self, t: float) -> Pose:
        """World-to-camera :class:`~eventgeom.Pose` at time ``t`` (seconds, inside the range)."""
        R, tt = self.poses_at(np.array([float(t)]))
        return Pose(R[0], tt[0])

    # ------------------------------------------------------------------ velocities
    def velocities_at(self, ts: Any, smoothing: float = DEFAULT_SMOOTHING) -> tuple[Array, Array]:
        """Batched angular and linear velocities in this package's convention.

        Parameters
        ----------
        ts : array-like, shape (M,)
            Query times inside :attr:`time_range`.
        smoothing : float
            Half-width (seconds) of the local fitting window around each query (tricube
            weights, so samples near the window's edges count little). Larger values smooth
            the jitter more and blur accelerations more. Where the samples have gaps (the ECD
            ground truth skips up to 65 ms), the window widens to hold at least 4 samples.

        Returns
        -------
        omega : ndarray, shape (M, 3)
            rad/s, ``dR_cw/dt = [omega]x R_cw`` (minus the camera's angular velocity in the
            camera frame).
        v : ndarray, shape (M, 3)
            m/s, ``dt_cw/dt = [omega]x t_cw + v`` (``v = -R_cw dp/dt``, minus the camera centre's
            velocity in the camera frame).

        Raises
        ------
        ValueError
            A time outside the range, ``smoothing <= 0``, or fewer than 3 samples in all.

        Notes
        -----
        ``omega = -omega_cam`` with ``omega_cam`` the camera's angular velocity in the camera frame
        (``dR_wc/dt = R_wc [omega_cam]x``): the rotation rate of the world seen in camera
        coordinates; ``v = -R_cw dp/dt`` (with a camera offset, of the moved optical centre).
        The rotation vectors ``log(R_cw(t_i) R_cw(t)')`` are fitted by ``c + omega tau + a tau^2``,
        then, with that ``omega``, the translations by ``t_cw(t_i) = exp([omega]x tau_i) t0 + v tau_i
        + b tau_i^2``. Both fits are exact on constant-velocity motion and smooth the motion-capture
        jitter (single 5 ms steps of up to about 1 degree in the ECD ground truth) that plain finite
        differences would amplify. With ``pose = pose_at(t)`` and ``vel = velocity_at(t)``,
        ``pose.at(tau, vel)`` approximates ``pose_at(t + tau)`` for small ``tau``.
        """
        ts = self._check_times(ts, "ts")
        h = float(smoothing)
        if not h > 0 or not np.isfinite(h):
            raise ValueError(f"smoothing must be a positive number of seconds, found {smoothing!r}")
        m = ts.shape[0]
        if m == 0:
            return np.zeros((0, 3)), np.zeros((0, 3))
        # per-query half-width: ``smoothing``, widened across gaps of the ground truth so that at
        # least _MIN_SAMPLES samples lie strictly inside the window
        n = len(self)
        if n < 3:
            raise ValueError(f"velocities need at least 3 trajectory samples, found {n}")
        kmin = min(_MIN_SAMPLES, n)
        c = np.searchsorted(self._times, ts)[:, None] + np.arange(-kmin, kmin)[None, :]
        near = np.sort(np.where((c >= 0) & (c < n), np.abs(self._times[np.clip(c, 0, n - 1)]
                                                           - ts[:, None]), np.inf), axis=1)
        hq = np.maximum(h, _WIDEN * near[:, kmin - 1])  # (M,)
        lo = np.searchsorted(self._times, ts - hq, side="left")
        hi = np.searchsorted(self._times, ts + hq, side="right")
        k = int(np.max(hi - lo))
        idx = lo[:, None] + np.arange(k)[None, :]
        valid = idx < hi[:, None]
        idx = np.minimum(idx, n - 1)
        tau = self._times[idx] - ts[:, None]  # (M, K)
        u = np.clip(np.abs(tau) / hq[:, None], 0.0, 1.0)
        w = np.where(valid, (1.0 - u**3) ** 3, 0.0)
        s = tau / hq[:, None]  # scaled time, for conditioning
        A = np.stack([np.ones_like(s), s, s * s], axis=-1)  # (M, K, 3)

        # rotation: phi_i = log(R_cw(t_i) R_cw(t)') = log(R_wc(t_i)' R_wc(t)) ~ omega tau_i
        rot_ref = self._slerp(ts)
        rot_i = self._rot_wc[idx.ravel()]
        rot_ref_rep = rot_ref[np.repeat(np.arange(m), idx.shape[1])]
        phi = (rot_i.inv() * rot_ref_rep).as_rotvec().reshape(m, -1, 3)
        Aw = A * w[..., None]
        M = np.einsum("mka,mkb->mab", Aw, A)
        rhs = np.einsum("mka,mkc->mac", Aw, phi)
        coef = np.linalg.solve(M, rhs)  # (M, 3 basis, 3 components)
        omega = coef[:, 1, :] / hq[:, None]

        # translation: t_cw(t_i) = exp([omega]x tau_i) t0 + v tau_i + b tau_i^2 (linear in t0, v, b)
        R_cw_i = np.transpose(self._rot_wc[idx.ravel()].as_matrix(), (0, 2, 1)).reshape(m, -1, 3, 3)
        t_cw_i = -np.einsum("mkij,mkj->mki", R_cw_i, self._positions[idx]) - self._offset
        E = so3_exp(omega[:, None, :] * tau[..., None])  # (M, K, 3, 3)
        eye = np.eye(3)
        B = np.concatenate([E, s[..., None, None] * eye, (s * s)[..., None, None] * eye],
                           axis=-1)  # (M, K, 3, 9)
        Bw = B * w[..., None, None]
        N = np.einsum("mkri,mkrj->mij", Bw, B)
        r = np.einsum("mkri,mkr->mi", Bw, t_cw_i)
        sol = np.linalg.solve(N, r[..., None])[..., 0]
        v = sol[:, 3:6] / hq[:, None]
        return omega, v

    def velocity_at(self, t: float, smoothing: float = DEFAULT_SMOOTHING) -> Velocity:
        """:class:`~eventgeom.Velocity` at time ``t`` (see :meth:`velocities_at` for frames)."""
        omega, v = self.velocities_at(np.array([float(t)]), smoothing)
        return Velocity(omega[0], v[0])

    def angular_speed_deg(self, ts: Any, half_window: float = 0.01) -> Array:
        """Rotation speed (deg/s) at times ``ts`` (M,), shape (M,).

        The angle between the interpolated orientations ``half_window`` seconds either side of
        each time (clipped to :attr:`time_range`) divided by their time difference: a central
        difference that averages the 5 ms motion-capture jitter over the window.
        """
        ts = as_array(ts, "ts", (None,), finite=False)
        h = float(half_window)
        if not (h > 0 and np.isfinite(h)):
            raise ValueError(f"half_window must be a positive number of seconds, found {half_window!r}")
        lo, hi = self.time_range
        ta, tb = np.clip(ts - h, lo, hi), np.clip(ts + h, lo, hi)
        R0, _ = self.poses_at(ta)
        R1, _ = self.poses_at(tb)
        dR = np.einsum("nij,nkj->nik", R1, R0)
        cos = np.clip((np.trace(dR, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
        return np.degrees(np.arccos(cos)) / np.maximum(tb - ta, 1e-9)

    def jitter_deg(self, ts: Any, half_window: float = 0.015, step: float = 0.005) -> Array:
        """Local roughness of the orientation at times ``ts`` (M,), degrees, shape (M,).

        The orientation is sampled every ``step`` seconds over ``+- half_window`` (which must lie
        inside :attr:`time_range`); the score is the largest deviation of a sample from the
        geodesic midpoint of its two neighbours (the ECD ground truth has single 5 ms steps of up
        to about 1 degree, which would bias anything built on such an instant).
        """
        ts = as_array(ts, "ts", (None,), finite=False)
        offs = np.arange(-half_window, half_window + 0.5 * step, step)
        R, _ = self.poses_at((ts[:, None] + offs[None, :]).ravel())
        R = R.reshape(ts.size, offs.size, 3, 3)
        Rp, Rc, Rn = R[:, :-2], R[:, 1:-1], R[:, 2:]
        # midpoint of neighbours: Rp exp(0.5 log(Rp^T Rn)); deviation angle of Rc from it
        rel = Rotation.from_matrix(np.einsum("nkji,nkjl->nkil", Rp, Rn).reshape(-1, 3, 3))
        half = Rotation.from_rotvec(0.5 * rel.as_rotvec()).as_matrix().reshape(Rp.shape)
        mid = np.einsum("nkij,nkjl->nkil", Rp, half)
        dev = Rotation.from_matrix(np.einsum("nkji,nkjl->nkil", mid, Rc).reshape(-1, 3, 3)).magnitude()
        return np.degrees(dev.reshape(ts.size, -1).max(axis=1))
