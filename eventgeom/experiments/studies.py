"""The studies of the simulation sweeps: which scene, which parameter varies, its values.

:class:`Sweep` describes one study; :data:`SWEEPS` holds the paper's four (:data:`MAIN_SWEEPS`) and the
studies beyond it (:data:`EXTRA_SWEEPS`: noise-free stability, the degeneracy families and the planar case).
Trial ``i`` of setting ``j`` of sweep ``name`` draws everything from :func:`trial_rng`. The per-trial table's
columns are :data:`COLUMNS`; :func:`fast_mode` reads ``EVENTGEOM_FAST`` (fewer trials for CI).
"""

from __future__ import annotations

import os
import zlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..simulate import REFERENCE_PROTOCOL

SCHEMA_VERSION = 2

#: The reference test setting (keywords of :func:`eventgeom.simulate.reference_scene`).
DEFAULTS: dict[str, Any] = dict(REFERENCE_PROTOCOL)

#: Columns of the per-trial table, in order.
COLUMNS = ["sweep", "setting", "value", "trial", "method", "kind", "pose_src", "rot_deg", "trans_pct",
           "omega_pct", "v_pct", "time_us", "condition", "n_solutions", "reliable", "status"]


def fast_mode() -> bool:
    """True when ``EVENTGEOM_FAST`` is set to a non-empty value other than ``0``."""
    return os.environ.get("EVENTGEOM_FAST", "") not in ("", "0")


# ---------------------------------------------------------------------------------- sweeps
@dataclass(frozen=True)
class Sweep:
    """One study: a scene generator, the parameter that varies and its values.

    Attributes
    ----------
    name : str
        CLI name (``pixel-noise``).
    param : str
        Keyword of the scene generator that varies.
    values : tuple of float
        Its settings.
    label : str
        Axis label.
    display_scale : float
        Multiplier for display (e.g. 1000 for seconds -> ms).
    base : dict
        Fixed keywords (default: :data:`DEFAULTS`).
    scene : str
        ``"reference"`` (:func:`eventgeom.simulate.reference_scene`) or
        ``"degenerate:<kind>"`` (:func:`eventgeom.experiments.degeneracy.degenerate_scene`) or
        ``"planar"`` (:func:`eventgeom.simulate.planar_scene`).
    methods : tuple of str or None
        Methods run (default: all of :data:`POSE_METHODS` and :data:`VELOCITY_METHODS`).
    trials : int
        Default trial count per setting (``fast_trials`` under ``EVENTGEOM_FAST=1``).
    """

    name: str
    param: str
    values: tuple[float, ...]
    label: str
    display_scale: float = 1.0
    base: dict[str, Any] = field(default_factory=lambda: dict(DEFAULTS))
    scene: str = "reference"
    methods: tuple[str, ...] | None = None
    trials: int = 1000
    fast_trials: int = 8
    log_x: bool = False

    def kwargs(self, setting: int) -> dict[str, Any]:
        """Scene keywords of setting ``setting``."""
        kw = dict(self.base)
        v = self.values[setting]
        kw[self.param] = int(v) if self.param.startswith("n_") else float(v)
        return kw

    def display_values(self) -> list[float]:
        return [v * self.display_scale for v in self.values]


_POSE_ONLY = ("abs_lin_ref", "abs_lin_raw", "abs_lin", "abs_pol_raw", "abs_pol", "poselib_pnpl", "plucker_dlt")
_VEL = ("vel_lin", "vel_opt", "vel_lin@est", "vel_opt@est")
#: Methods of the four main sweeps; ``abs_pol_allwin`` only in the pixel-noise sweep (cost).
_MAIN_METHODS = ("abs_lin_ref", "abs_lin_raw", "abs_pol_raw", "abs_lin", "abs_pol", "abs_pol_minimal", "poselib_pnpl",
                 "poselib_p3ll", "plucker_dlt") + _VEL

SWEEPS: dict[str, Sweep] = {
    "pixel-noise": Sweep("pixel-noise", "pixel_noise", (0.1, 0.5, 1.0, 1.5, 2.0, 2.5), "pixel noise (px)",
                         methods=_MAIN_METHODS + ("abs_pol_allwin",)),
    "time-noise": Sweep("time-noise", "time_noise", (1e-3, 5e-3, 10e-3, 15e-3, 20e-3, 25e-3),
                        "time noise (ms)", display_scale=1e3, methods=_MAIN_METHODS),
    "events": Sweep("events", "n_events", (3, 6, 10, 15, 20, 30), "events per line per window",
                    methods=_MAIN_METHODS),
    "lines": Sweep("lines", "n_lines", (3, 6, 10, 15, 20, 30), "number of lines", methods=_MAIN_METHODS),
}
MAIN_SWEEPS = tuple(SWEEPS)

_NOISE_FREE = dict(DEFAULTS, pixel_noise=0.0, time_noise=0.0)
_DEGEN_EPS = (1.0, 0.3, 0.1, 0.03, 0.01, 0.003, 0.001, 0.0)
_DEGEN_BASE = dict(n_lines=10, n_samples=10, n_events=15, max_time=0.1, pixel_noise=1.0, time_noise=1e-3)
_DEGEN_METHODS = _POSE_ONLY + ("vel_lin", "vel_opt")
#: The planar case of the degeneracy study: a planar map in a world frame of its own, head-on to grazing.
_PLANAR_ANGLES = (0.0, 15.0, 30.0, 45.0, 60.0, 70.0, 80.0)
_PLANAR_BASE = dict(_DEGEN_BASE)

#: Studies beyond the paper: noise-free stability, and the degeneracy study.
EXTRA_SWEEPS: dict[str, Sweep] = {
    "stability": Sweep("stability", "pixel_noise", (0.0,), "noise-free", base=_NOISE_FREE,
                       methods=_MAIN_METHODS, trials=1000, fast_trials=40),
    **{f"degeneracy-{k}": Sweep(f"degeneracy-{k}", "eps", _DEGEN_EPS, f"distance from degeneracy ({k})",
                                base=dict(_DEGEN_BASE), scene=f"degenerate:{k}", methods=_DEGEN_METHODS,
                                trials=200, fast_trials=6, log_x=True)
       for k in ("parallel", "concurrent", "coplanar")},
    "degeneracy-planar": Sweep("degeneracy-planar", "view_angle_deg", _PLANAR_ANGLES,
                               "view angle from the plane's normal (deg)", base=dict(_PLANAR_BASE), scene="planar",
                               methods=_DEGEN_METHODS, trials=200, fast_trials=6),
}
SWEEPS.update(EXTRA_SWEEPS)


def default_trials(sweep: Sweep) -> int:
    """The sweep's trial count, reduced under ``EVENTGEOM_FAST=1``."""
    return sweep.fast_trials if fast_mode() else sweep.trials


def _get_sweep(name: str | Sweep) -> Sweep:
    if isinstance(name, Sweep):
        return name
    try:
        return SWEEPS[name]
    except KeyError:
        raise ValueError(f"unknown sweep {name!r}; choose from {sorted(SWEEPS)}") from None


def trial_rng(sweep: str, setting: int, trial: int, seed: int = 0) -> np.random.Generator:
    """The generator of one trial, from ``SeedSequence((seed, crc32(sweep)), spawn_key=(setting, trial))``."""
    ss = np.random.SeedSequence((int(seed), zlib.crc32(sweep.encode())), spawn_key=(int(setting), int(trial)))
    return np.random.default_rng(ss)

