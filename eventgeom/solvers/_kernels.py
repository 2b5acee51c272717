"""The solvers' compiled kernels (numba), gathered from :mod:`._numba` for the lazy loader.

One implementation each, by concern: ``linalg`` (:func:`jit`, :func:`mm3`, :func:`eigh3`, :func:`lu_solve`,
:func:`eig_real`, the shared Levenberg-Marquardt step, ...), ``pose`` (:func:`pose_scores`, :func:`translations`,
:func:`abs_lin_solve`, plane fits, :func:`pose_residuals_jacobian`, :func:`pose_lm`), ``abs_pol``
(:func:`pol_slice_arrays`, :func:`pol_candidates`) and ``velocity`` (:func:`velocity_residuals_jacobian`,
:func:`velocity_lm`). The solver modules keep the checks, the errors and the
documentation; the arithmetic over events, slices and candidates runs here as plain loops compiled with
``cache=True``. ``NUMBA_DISABLE_JIT=1`` runs them as Python (all but the LAPACK binding :func:`eig_real`);
each compiled function's Python original is its ``.py_func``. Arguments are the raw arrays of the data model:
``D, Mo`` (L, 3) line directions and moments; ``sl`` (S,) slice -> line; ``n`` (S, 3) normals; ``es`` (E,)
event -> slice; ``h`` (E, 3) bearings; ``Rs`` (K, 3, 3), ``ts`` (K, 3) poses. Why compiled:
``notes/kernels.md``.
"""

from ._numba.abs_pol import _cayley_R, _exp_left, _polish, _solve3, _translation_cost, pol_candidates, pol_slice_arrays
from ._numba.linalg import (
    eig_real,
    eig_work_size,
    eigh3,
    jit,
    lu_solve,
    mm3,
    mv3,
    normal_equations,
    null_vector,
    qr_r,
    svals3,
)
from ._numba.pose import (
    CONCURRENT,
    OK,
    RANK_DEFICIENT,
    _so3_coeffs,
    abs_lin_solve,
    conditioning_frame,
    direction_planes,
    plane_fit,
    pose_lm,
    pose_residuals_jacobian,
    pose_scores,
    slice_spread,
    translations,
)
from ._numba.velocity import velocity_lm, velocity_residuals_jacobian

__all__ = ["jit", "mm3", "mv3", "eig_real", "eig_work_size", "lu_solve", "null_vector", "eigh3", "svals3",
           "normal_equations", "qr_r",
           "pose_scores", "translations", "conditioning_frame", "abs_lin_solve", "OK", "CONCURRENT",
           "RANK_DEFICIENT", "pol_candidates", "pol_slice_arrays", "pose_residuals_jacobian",
           "velocity_residuals_jacobian", "velocity_lm", "pose_lm", "slice_spread", "plane_fit", "direction_planes",
           "_so3_coeffs", "_solve3", "_cayley_R", "_exp_left", "_polish", "_translation_cost"]
