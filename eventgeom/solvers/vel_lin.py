"""vel_lin: linear angular and linear velocity given the pose at ``t0 = 0``.

First-order orthogonality ``n.R0 d + tau omega.((R0 d) x n) = 0`` over every slice gives
``omega`` (3 unknowns) by least squares; then the collinearity rows of every event at its own
time, ``h.Q m_c0 + tau v.((Q R0 d) x h) = 0`` with ``Q = exp([omega]x tau)``, give ``v`` by
least squares. Both are linear and fully vectorised. The only approximation is the first-order
rotation in the ``omega`` rows: its bias is ``O(|omega| tau)`` relative and vanishes as the time
span shrinks.

Minimal data
------------
* ``omega``: 3 independent orthogonality rows at ``tau != 0``: **3 lines** seen in **2 windows**
  (one at ``t0``, one later; the rows of one line at different times are nearly parallel, so a
  line counts once). Slices at ``tau = 0`` carry no information on ``omega``.
* ``v``: one collinearity row per event at ``tau != 0``, two independent per line and window,
  so those 3 lines already give 6 >= 3 rows.
* every slice needs >= 2 events (an event plane).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..constraints import omega_rows, v_rows
from ..errors import DegenerateError
from ..geometry import Pose, Velocity
from ..lines import Lines3D
from ..observations import Observations
from ._common import SolveInfo, check_problem

__all__ = ["vel_lin", "MIN_LINES"]

MIN_LINES = 3


def _lstsq_svd(A: np.ndarray, b: np.ndarray, what: str) -> tuple[np.ndarray, float]:
    x, _, rank, sv = np.linalg.lstsq(A, b, rcond=None)
    if rank < A.shape[1] or sv[-1] <= 1e-10 * sv[0]:
        raise DegenerateError(f"vel_lin: the {what} rows do not determine it (rank {rank} < "
                              f"{A.shape[1]}): need >= 3 lines seen in >= 2 windows")
    return x, float(sv[0] / sv[-1])


def _lstsq(A: np.ndarray, b: np.ndarray, what: str) -> tuple[np.ndarray, float]:
    """Least squares for 3 unknowns by the normal equations plus one refinement step (for the
    many well-conditioned event rows; the few, time-scaled omega rows use the SVD)."""
    G = A.T @ A
    ev = np.linalg.eigvalsh(G)
    cond = float(np.sqrt(ev[-1] / ev[0])) if ev[0] > 0 else float("inf")
    if not cond < 1e10:
        raise DegenerateError(f"vel_lin: the {what} rows do not determine it (condition {cond:.3g}): need "
                              ">= 3 lines seen in >= 2 windows")
    x = np.linalg.solve(G, A.T @ b)
    x = x + np.linalg.solve(G, A.T @ (b - A @ x))
    return x, cond


def check_velocity_problem(lines: Any, obs: Any, pose: Any, solver: str) -> None:
    check_problem(lines, obs, solver=solver, min_lines=MIN_LINES)
    if not isinstance(pose, Pose):
        raise TypeError(f"{solver}: pose must be a Pose, found {type(pose).__name__}")
    moving = obs.slice_line[obs.slice_time != 0]
    if np.unique(moving).size < MIN_LINES:
        raise DegenerateError(f"{solver} needs >= {MIN_LINES} distinct lines observed at a time "
                              f"other than t0 = 0; found {np.unique(moving).size} (one window only?)")


def vel_lin(lines: Lines3D, obs: Observations, pose: Pose, return_info: bool = False) -> Any:
    """Linear (omega, v) from all windows, given the pose at ``t0 = 0``.

    Parameters
    ----------
    lines : Lines3D
    obs : Observations
        All windows; slice and event times in seconds from ``t0``.
    pose : Pose
        World-to-camera pose at ``t0``.
    return_info : bool
        Also return a :class:`~eventgeom.solvers.SolveInfo` (condition = the worse of the two
        least-squares condition numbers).

    Returns
    -------
    list of Velocity
        One solution (a list for a uniform solver interface).

    Raises
    ------
    DegenerateError
        Below the minimal data of the module docstring.
    """
    check_velocity_problem(lines, obs, pose, "vel_lin")
    A, b = omega_rows(lines, obs, pose)
    omega, c1 = _lstsq_svd(A, b, "angular-velocity")
    A, b = v_rows(lines, obs, pose, omega)
    v, c2 = _lstsq(A, b, "linear-velocity")
    sol = [Velocity(omega, v)]
    if return_info:
        r = A @ v - b
        return sol, SolveInfo(np.array([r @ r]), max(c1, c2), 1, {"cond_omega": c1, "cond_v": c2})
    return sol
