"""Symbolic derivation of the line constraints that every eventgeom solver uses (SymPy).

:mod:`.algebra` (vectors, symbolic rotations, exact zero tests), :mod:`.lines` (the constraints,
each a function returning expressions) and :mod:`.checks` (each identity proven on fully symbolic
parameters; lambdified forms for comparison with :mod:`eventgeom.constraints`). Everything is
re-exported here: ``from derivations import constraints as C; C.check_orthogonality("cayley")``.
Conventions: pose world -> camera ``X_c = R X_w + t``; Plücker ``(d, m)``, ``m = p x d``;
bearings ``h = (x, y, 1)``; constant-velocity model about ``t0 = 0``; ``vec`` column-major.
"""

from __future__ import annotations

from .algebra import (
    INVERSE_SCALES,
    ROTATIONS,
    cayley_unnormalised,
    cross,
    dot,
    is_zero,
    kron,
    lambdify_batched,
    mat3,
    reduce_zero,
    rotation,
    skew,
    so3_exp_rodrigues,
    so3_exp_series,
    symbolic_rotation,
    vec,
    vec3,
)
from .checks import (
    CHECKS,
    CheckResult,
    check_bearings_on_image_line,
    check_collinearity,
    check_collinearity_first_order,
    check_collinearity_kron,
    check_collinearity_velocity,
    check_event_plane,
    check_exp_series,
    check_image_line,
    check_image_line_pixels,
    check_line_to_camera,
    check_omega_row,
    check_orthogonality,
    check_orthogonality_first_order,
    check_orthogonality_kron,
    check_point_line_distance,
    check_rodrigues_ode,
    check_rotation,
    check_v_row,
    lambdified,
    run_checks,
)
from .lines import (
    bearing,
    collinearity_constraint,
    collinearity_first_order,
    collinearity_row,
    collinearity_velocity,
    event_plane_normal,
    image_line,
    image_line_pixels,
    line_to_camera,
    omega_row,
    orthogonality_constraint,
    orthogonality_first_order,
    orthogonality_row,
    plucker_from_points,
    point_line_distance,
    transform_point,
    v_row,
)

__all__ = [
    "vec3", "mat3", "skew", "cross", "dot", "vec", "kron", "cayley_unnormalised", "rotation",
    "symbolic_rotation", "INVERSE_SCALES", "ROTATIONS", "so3_exp_rodrigues", "so3_exp_series", "is_zero",
    "reduce_zero", "lambdify_batched", "transform_point", "plucker_from_points", "line_to_camera", "bearing",
    "event_plane_normal", "image_line", "image_line_pixels", "orthogonality_constraint",
    "collinearity_constraint", "point_line_distance", "orthogonality_row", "collinearity_row",
    "orthogonality_first_order", "omega_row", "collinearity_velocity", "v_row", "collinearity_first_order",
    "CheckResult", "CHECKS", "run_checks", "lambdified", "check_rotation", "check_line_to_camera",
    "check_event_plane", "check_image_line", "check_image_line_pixels", "check_bearings_on_image_line",
    "check_orthogonality", "check_collinearity", "check_point_line_distance", "check_orthogonality_kron",
    "check_collinearity_kron", "check_rodrigues_ode", "check_exp_series", "check_orthogonality_first_order",
    "check_omega_row", "check_collinearity_velocity", "check_v_row", "check_collinearity_first_order",
]
