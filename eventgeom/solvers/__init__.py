"""The solvers: ``solver(lines, obs, ...) -> list`` best first by the solver's own residual.

========================  ==========================  ===========  ==================================
solver                    unknowns                    solutions    minimal data (documented per module)
========================  ==========================  ===========  ==================================
``abs_lin``               R, t (one instant)          2 (ranked)   6 lines, 2 events each, 1 window
``vel_lin``               omega, v (pose known)       1            3 lines in 2 windows, 2 events each
``vel_opt``               omega, v (pose known)       1            as ``vel_lin``
========================  ==========================  ===========  ==================================
"""

from ._common import SolveInfo, pose_cost, rank_poses, refine_pose, translation_lsq
from .abs_lin import abs_lin
from .vel_lin import vel_lin
from .vel_opt import vel_opt

__all__ = ["abs_lin", "vel_lin", "vel_opt", "SolveInfo", "pose_cost", "rank_poses", "refine_pose",
           "translation_lsq"]
