"""The tracker's result, :class:`Track`: one row per window (struct of arrays), TUM output."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..geometry import Pose, Velocity
from ..io.tum import poses_to_tum, write_tum

__all__ = ["Track", "STATUS_TRACKED", "STATUS_REINITIALISED", "STATUS_COASTING", "STATUS_LOST"]

Array = NDArray[np.float64]
STATUS_TRACKED, STATUS_REINITIALISED, STATUS_COASTING, STATUS_LOST = "tracked", "reinitialised", "coasting", "lost"


@dataclass(frozen=True, eq=False)
class Track:
    """A tracked trajectory, one row per window (``W`` windows).

    Attributes
    ----------
    times : ndarray, shape (W,)
        Absolute seconds: the middle of each window, the time of its pose and velocity.
    window_start, window_end : ndarray, shape (W,)
        Absolute seconds: each window is ``[window_start, window_end)``.
    R, t : ndarray, shape (W, 3, 3) and (W, 3)
        World-to-camera pose ``X_c = R X_w + t`` at ``times``; NaN where the track is lost.
    omega, v : ndarray, shape (W, 3)
        Constant velocity about ``times`` (rad/s, map unit/s; the model of :class:`~eventgeom.Velocity`).
    covariance : ndarray, shape (W, 12, 12)
        Of ``(delta, t, omega, v)`` (left rotation perturbation, radians; as the solvers'); for a
        coasting window the prediction's (grown by the process noise); NaN where lost.
    n_events : ndarray of int64, shape (W,)
        Events of the window.
    n_used : ndarray of int64, shape (W,)
        Events in the window's observations (associated and kept by the event-plane fits).
    n_lines : ndarray of int64, shape (W,)
        Distinct map lines with a slice.
    inlier_ratio : ndarray, shape (W,)
        Fraction of the used events within ``inlier_px`` of their line at the result (NaN if none).
    rms_px : ndarray, shape (W,)
        RMS distance (px) of the inlier events at the result.
    pred_sigma_px : ndarray, shape (W,)
        Largest predicted image std (px) of the map's endpoints from the prediction's covariance (the
        association gates grow with it).
    elapsed_s : ndarray, shape (W,)
        Wall time (s) spent on each window.
    status : tuple of str, length W
        ``"tracked"``, ``"reinitialised"`` (a cold start), ``"coasting: <reason>"`` (pose = prediction)
        or ``"lost: <reason>"`` (no pose).
    method : tuple of str, length W
        How the pose was obtained: ``"local"``, ``"robust"``, ``"cold start"``, ``"prediction"``, ``"none"``.
    line_ids : tuple of ndarray of int64
        Map ids of the lines used per window.
    """

    times: Array
    window_start: Array
    window_end: Array
    R: Array
    t: Array
    omega: Array
    v: Array
    covariance: Array
    n_events: NDArray[np.int64]
    n_used: NDArray[np.int64]
    n_lines: NDArray[np.int64]
    inlier_ratio: Array
    rms_px: Array
    pred_sigma_px: Array
    elapsed_s: Array
    status: tuple[str, ...]
    method: tuple[str, ...]
    line_ids: tuple[NDArray[np.int64], ...]

    def __len__(self) -> int:
        return int(self.times.shape[0])

    def __repr__(self) -> str:
        c = ", ".join(f"{k} {v}" for k, v in self.status_counts().items())
        return f"Track({len(self)} windows: {c})"

    @property
    def kinds(self) -> NDArray[np.str_]:
        """Status kind per window (the status up to ``":"``): tracked, reinitialised, coasting, lost."""
        return np.array([s.split(":", 1)[0] for s in self.status])

    @property
    def measured(self) -> NDArray[np.bool_]:
        """Mask (W,) of windows whose pose was estimated from their events (tracked or reinitialised)."""
        k = self.kinds
        return (k == STATUS_TRACKED) | (k == STATUS_REINITIALISED)

    @property
    def has_pose(self) -> NDArray[np.bool_]:
        """Mask (W,) of windows with a pose (all but lost)."""
        return np.all(np.isfinite(self.t), axis=1)

    def status_counts(self) -> dict[str, int]:
        """Windows per status kind, e.g. ``{"tracked": 1990, "coasting": 8, "lost": 2}``."""
        return dict(Counter(self.kinds.tolist()))

    def reasons(self) -> dict[str, int]:
        """Windows per full status string (with its reason), most frequent first."""
        return dict(Counter(self.status).most_common())

    def pose(self, k: int) -> Pose | None:
        """Pose of window ``k`` (None when lost)."""
        return Pose(self.R[k], self.t[k]) if self.has_pose[k] else None

    def velocity(self, k: int) -> Velocity | None:
        """Velocity of window ``k`` (None when lost)."""
        return Velocity(self.omega[k], self.v[k]) if self.has_pose[k] else None

    @property
    def poses(self) -> list[Pose | None]:
        return [self.pose(k) for k in range(len(self))]

    @property
    def velocities(self) -> list[Velocity | None]:
        return [self.velocity(k) for k in range(len(self))]

    def to_tum(self, path: str | Path, *, include_coasting: bool = False) -> int:
        """Write the poses as a TUM file (``t tx ty tz qx qy qz qw``, camera-to-world) that ``evo`` reads.

        Parameters
        ----------
        path : str or Path
        include_coasting : bool
            Also write the coasting windows' predicted poses (default: measured poses only).

        Returns
        -------
        int
            Rows written (lost windows are never written).
        """
        keep = self.measured | (include_coasting & (self.kinds == STATUS_COASTING))
        keep &= self.has_pose
        idx = np.flatnonzero(keep)
        pos, quat = poses_to_tum([Pose(self.R[k], self.t[k]) for k in idx])
        write_tum(path, self.times[idx], pos, quat)
        return int(idx.size)

    def to_frame(self) -> Any:
        """A pandas DataFrame, one row per window: time, status, method, counts, rotation vector (rad),
        ``t``, ``omega``, ``v``, and the 3-sigma rotation bound (deg) of the covariance."""
        import pandas as pd

        from ..geometry import so3_log

        rv = np.array([so3_log(R) if np.all(np.isfinite(R)) else np.full(3, np.nan) for R in self.R]).reshape(-1, 3)
        cov = self.covariance[:, :3, :3]
        with np.errstate(invalid="ignore"):
            bound = np.array([np.degrees(3 * np.sqrt(np.linalg.eigvalsh(c)[-1])) if np.all(np.isfinite(c))
                              else np.nan for c in cov])
        d: dict[str, Any] = {"time": self.times, "window_start": self.window_start, "window_end": self.window_end,
                             "status": list(self.status), "kind": self.kinds, "method": list(self.method),
                             "n_events": self.n_events, "n_used": self.n_used, "n_lines": self.n_lines,
                             "inlier_ratio": self.inlier_ratio, "rms_px": self.rms_px,
                             "pred_sigma_px": self.pred_sigma_px, "elapsed_s": self.elapsed_s,
                             "rotation_bound_deg": bound}
        for name, a in (("rv", rv), ("t", self.t), ("omega", self.omega), ("v", self.v)):
            for i, ax in enumerate("xyz"):
                d[f"{name}_{ax}"] = a[:, i]
        return pd.DataFrame(d)
