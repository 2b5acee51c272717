"""Error metrics: the reference's definitions and geodesic ones.

All functions accept leading batch dimensions and return floats or arrays of shape (...,).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._checks import as_array

__all__ = ["rotation_error_deg", "geodesic_error_deg", "translation_error_pct", "velocity_error_pct"]


def _out(x: NDArray[np.float64]) -> Any:
    return float(x) if x.ndim == 0 else x


def rotation_error_deg(R_true: Any, R_est: Any) -> Any:
    """The reference's rotation error: the largest angle (degrees) between corresponding columns.

    ``max_k angle(R_true[:, k], R_est[:, k])``, each angle computed as
    ``atan2(|a x b|, a . b)`` so that it stays exact near zero (``acos`` of the dot product
    bottoms out near 1e-6 degrees).

    Parameters
    ----------
    R_true, R_est : array-like, shape (..., 3, 3)
    """
    A = as_array(R_true, "R_true", (3, 3), batch=True)
    B = as_array(R_est, "R_est", (3, 3), batch=True)
    cross = np.linalg.norm(np.cross(A, B, axis=-2), axis=-2)
    dot = np.sum(A * B, axis=-2)
    return _out(np.degrees(np.max(np.arctan2(cross, dot), axis=-1)))


def geodesic_error_deg(R_true: Any, R_est: Any) -> Any:
    """Geodesic distance on SO(3), ``|log(R_true' R_est)|`` in degrees (atan2-based, exact near 0)."""
    A = as_array(R_true, "R_true", (3, 3), batch=True)
    B = as_array(R_est, "R_est", (3, 3), batch=True)
    D = np.swapaxes(A, -1, -2) @ B
    tr = D[..., 0, 0] + D[..., 1, 1] + D[..., 2, 2]
    w = np.stack([D[..., 2, 1] - D[..., 1, 2], D[..., 0, 2] - D[..., 2, 0],
                  D[..., 1, 0] - D[..., 0, 1]], axis=-1)
    return _out(np.degrees(np.arctan2(np.linalg.norm(w, axis=-1), tr - 1.0)))


def translation_error_pct(t_true: Any, t_est: Any) -> Any:
    """``|t - t_hat| / |t| * 100`` (the reference's translation error)."""
    a = as_array(t_true, "t_true", (3,), batch=True)
    b = as_array(t_est, "t_est", (3,), batch=True)
    return _out(np.linalg.norm(a - b, axis=-1) / np.linalg.norm(a, axis=-1) * 100.0)


def velocity_error_pct(x_true: Any, x_est: Any) -> Any:
    """The reference's velocity error ``|x - x_hat| / (|x| + |x_hat|) * 100`` (omega or v)."""
    a = as_array(x_true, "x_true", (3,), batch=True)
    b = as_array(x_est, "x_est", (3,), batch=True)
    return _out(np.linalg.norm(a - b, axis=-1)
                / (np.linalg.norm(a, axis=-1) + np.linalg.norm(b, axis=-1)) * 100.0)
