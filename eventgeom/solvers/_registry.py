"""The solver registry: what each solver estimates, its true minimal data and its most solutions.

:data:`SOLVERS` drives the README's solver table (a test compares them), the sweeps' method lookup and the
contract test that every solver passes (noise-free exactness, ranking, errors below the minimum, batch vs
single).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ._abs_lin import abs_lin
from ._abs_pol import abs_pol, abs_pol_minimal
from ._vel_lin import vel_lin
from ._vel_opt import vel_opt

__all__ = ["SolverSpec", "SOLVERS"]


@dataclass(frozen=True)
class SolverSpec:
    """One solver's contract.

    Attributes
    ----------
    name : str
    fn : callable
        ``fn(lines, obs, ...)`` (pose) or ``fn(lines, obs, pose, ...)`` (velocity) -> list, best first.
    kind : {"pose", "velocity"}
    unknowns : str
    min_lines : int
        Fewest distinct lines (in general position) with ``min_events`` events each.
    min_events : int
        Events per line and window at the minimum.
    min_windows : int
        Windows needed (pose solvers: one instant).
    max_solutions : int
        Most solutions returned (roots, their mirrors on planar maps, refinements).
    minimum_note : str
        The minimum in words (the README's wording).
    """

    name: str
    fn: Callable[..., Any]
    kind: str
    unknowns: str
    min_lines: int
    min_events: int
    min_windows: int
    max_solutions: int
    minimum_note: str


SOLVERS: dict[str, SolverSpec] = {s.name: s for s in (
    SolverSpec("abs_lin", abs_lin, "pose", "R, t", 6, 2, 1, 4,
               "6 lines, 2 events each, one window (4 coplanar lines: planar method)"),
    SolverSpec("abs_pol", abs_pol, "pose", "R (Cayley), then t", 3, 1, 1, 54 + 3,
               "3 lines if all roots are returned (up to 8 exact poses); a unique pose needs more"),
    SolverSpec("abs_pol_minimal", abs_pol_minimal, "pose", "R, t", 3, 1, 1, 16 + 3,
               "exactly 3 lines (the sampler of a robust estimator)"),
    SolverSpec("vel_lin", vel_lin, "velocity", "omega, v (pose given)", 3, 2, 2, 1,
               "3 lines seen in 2 windows, 2 events each"),
    SolverSpec("vel_opt", vel_opt, "velocity", "omega, v (pose given)", 3, 2, 2, 1,
               "as vel_lin"),
)}
