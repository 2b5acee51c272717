"""The solvers: ``solver(lines, obs, ...) -> list`` best first by the solver's own residual.

==========================  ============================  ============  ===========================================
solver                      unknowns                      solutions     true minimal data (see each module)
==========================  ============================  ============  ===========================================
``abs_lin``                 R, t (one instant)            2-4 (ranked)  6 lines, 2 events each, one window
                                                                        (4 coplanar lines: planar method)
``abs_pol``                 R (Cayley, global), then t    <= 27 roots   3 lines when all roots are kept (several
                                                                        exact poses), else more; 180 deg guarded
``abs_pol_minimal``         R, t from exactly 3 slices    <= 8 roots    exactly 3 lines (for RANSAC)
``vel_lin``                 omega, v (pose known)         1             3 lines in 2 windows, 2 events each
``vel_opt``                 omega, v (pose known)         1             as ``vel_lin``
==========================  ============================  ============  ===========================================

Pose solvers treat all slices of ``obs`` as one instant (pass ``obs.window(k)``); velocity solvers
take all windows and the pose at ``t0`` (``obs.t0`` or ``t0=``). Below its minimum a solver raises
:class:`~eventgeom.DegenerateError`. ``return_info=True`` adds a :class:`SolveInfo` with the
``reliable`` verdict and its ``reasons``. :func:`refine_pose_velocity` refines the pose at ``t0`` and
the velocity together on every event at its own time, with a 12 x 12 covariance.
"""

from ._abs_lin import abs_lin
from ._abs_pol import BatchResult, abs_pol, abs_pol_minimal
from ._abs_pol_batch import abs_pol_batch, abs_pol_minimal_batch, stack_problems
from ._common import SolveInfo, kernels_cached, pose_cost, rank_poses, refine_pose, translation_lsq
from ._joint import nees, pose_covariance, refine_pose_velocity, velocity_covariance
from ._loader import KernelLoadError
from ._registry import SOLVERS, SolverSpec
from ._vel_lin import vel_lin
from ._vel_opt import vel_opt

__all__ = ["abs_lin", "abs_pol", "abs_pol_minimal", "abs_pol_batch", "abs_pol_minimal_batch", "BatchResult",
           "stack_problems",
           "vel_lin", "vel_opt", "SolveInfo", "pose_cost", "rank_poses", "refine_pose", "translation_lsq",
           "kernels_cached", "KernelLoadError", "refine_pose_velocity", "pose_covariance", "velocity_covariance",
           "nees", "SOLVERS", "SolverSpec"]
