"""Scenes that approach a degenerate line configuration, for the degeneracy study.

:func:`degenerate_scene` (and :func:`degenerate_segments`, :func:`camera_segments_scene`) build scenes of
one of :data:`KINDS`, at a distance ``eps`` from degeneracy (``eps = 0`` exactly degenerate, ``eps = 1``
about as generic as the reference's scenes):

* ``parallel`` — all lines share one direction; line ``i`` has ``normalize(d0 + eps * g_i)``,
  ``g_i ~ N(0, I)`` (``eps`` roughly an angle in radians);
* ``concurrent`` — all lines pass through one point ``P``; line ``i`` through ``P + eps * g_i`` (metres;
  scene depth 5-10 m);
* ``coplanar`` — all lines in one plane through the camera centre; endpoints offset by ``eps * g`` (metres).

Everything else follows :func:`eventgeom.simulate.reference_scene`, so the study isolates the geometry.
The planar case uses :func:`eventgeom.simulate.planar_scene`. :func:`reliability_summary` scores the
solvers' ``reliable`` verdict over the study, :func:`verdict_trials` / :func:`verdict_variants` compare
verdict variants per trial. Why each kind is degenerate: ``notes/reliability.md``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..geometry import Pose, Velocity, rot_zyx

__all__ = ["KINDS", "degenerate_segments", "camera_segments_scene", "degenerate_scene", "reliability_summary",
           "WRONG_DEG", "VERDICT_SETTINGS", "verdict_trials", "verdict_variants"]

Array = NDArray[np.float64]

KINDS = ("parallel", "concurrent", "coplanar")


def _unit(x: Array) -> Array:
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def degenerate_segments(rng: np.random.Generator, kind: str, eps: float, n_lines: int) -> Array:
    """Segment endpoints in the camera frame at ``t0`` (``(n_lines, 2, 3)``, metres).

    Parameters
    ----------
    rng : numpy.random.Generator
    kind : {"parallel", "concurrent", "coplanar"}
    eps : float
        Distance from the degenerate configuration (>= 0), see the module docstring.
    n_lines : int

    Raises
    ------
    ValueError
        On an unknown ``kind``, ``eps < 0`` or ``n_lines < 1``.
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, found {kind!r}")
    if not np.isfinite(eps) or eps < 0:
        raise ValueError(f"eps must be finite and >= 0, found {eps!r}")
    if int(n_lines) != n_lines or n_lines < 1:
        raise ValueError(f"n_lines must be an integer >= 1, found {n_lines!r}")
    L = int(n_lines)
    K_inv = np.array([[1 / 800, 0, -320 / 800], [0, 1 / 800, -240 / 800], [0, 0, 1]])

    def backproject(px: Array, depth: Array) -> Array:
        h = np.concatenate([px, np.ones(px.shape[:-1] + (1,))], axis=-1) @ K_inv.T
        return h * depth[..., None]

    half = rng.uniform(0.75, 2.0, (L, 2)) * [[-1.0, 1.0]]           # extent along the line (m)
    if kind == "parallel":
        c = backproject(rng.uniform(0, 1, (L, 2)) * [640, 480], rng.uniform(5, 10, L))
        d0 = _unit(rng.normal(size=3))
        d = _unit(d0 + eps * rng.normal(size=(L, 3)))
        return c[:, None, :] + half[..., None] * d[:, None, :]
    if kind == "concurrent":
        P = backproject(rng.uniform(0.3, 0.7, 2) * [640, 480], rng.uniform(6, 9, 1))
        c = P + eps * rng.normal(size=(L, 3))
        d = _unit(rng.normal(size=(L, 3)))
        d[:, 2] *= 0.3                                                # keep depth > 0 along the segment
        d = _unit(d)
        return c[:, None, :] + half[..., None] * d[:, None, :]
    # coplanar: a plane through the camera centre spanned by the optical axis and an image direction
    a = rng.uniform(0, np.pi)
    u = np.array([np.cos(a), np.sin(a), 0.0])
    nrm = np.cross(u, [0.0, 0.0, 1.0])
    pts = (rng.uniform(-0.3, 0.3, (L, 2, 1)) * u + np.array([0, 0, 1.0])) * rng.uniform(5, 10, (L, 2, 1))
    return pts + eps * rng.normal(size=(L, 2, 1)) * nrm


def camera_segments_scene(rng: np.random.Generator, seg_c: Array, n_samples: int = 10, n_events: int = 15,
                          max_time: float = 0.1, pixel_noise: float = 1.0, time_noise: float = 1e-3,
                          normal_fit: str = "svd") -> object:
    """A reference-protocol scene around given camera-frame segments (see the module docstring):
    the reference's random pose and velocity, then :func:`eventgeom.simulate.scene_from_segments`.

    Returns
    -------
    eventgeom.simulate.Scene
    """
    from ..simulate import scene_from_segments

    seg_c = np.asarray(seg_c, float)
    if seg_c.ndim != 3 or seg_c.shape[1:] != (2, 3):
        raise ValueError(f"seg_c must have shape (L, 2, 3), found {seg_c.shape}")
    R0 = rot_zyx(*rng.uniform(-1.0, 1.0, 3))
    t0 = 2.5 * rng.uniform(0.0, 1.0, 3)
    vel = Velocity(rng.uniform(-0.125, 0.125, 3), rng.uniform(-5.0, 5.0, 3))
    pose = Pose(R0, t0)
    seg = (seg_c - t0) @ R0                                           # world frame: R0' (X_c - t0)
    times = np.concatenate([[0.0], np.sort(rng.uniform(0.0, max_time, n_samples - 1))])
    return scene_from_segments(rng, seg, pose, vel, times, n_events=n_events, pixel_noise=pixel_noise,
                               time_noise=time_noise, normal_fit=normal_fit)


def degenerate_scene(rng: np.random.Generator, kind: str = "parallel", eps: float = 0.1, n_lines: int = 10,
                     n_samples: int = 10, n_events: int = 15, max_time: float = 0.1, pixel_noise: float = 1.0,
                     time_noise: float = 1e-3, normal_fit: str = "svd") -> object:
    """A scene ``eps`` away from the degenerate configuration ``kind`` (see the module docstring).

    Returns
    -------
    eventgeom.simulate.Scene
    """
    seg_c = degenerate_segments(rng, kind, eps, n_lines)
    return camera_segments_scene(rng, seg_c, n_samples, n_events, max_time, pixel_noise, time_noise, normal_fit)


#: A pose more than this far off (rotation, degrees) is wrong in :func:`reliability_summary`.
WRONG_DEG = 2.0


def reliability_summary(frames: dict, wrong_deg: float = WRONG_DEG) -> object:
    """How well the ``reliable`` verdict separates good from wrong poses, per method.

    Parameters
    ----------
    frames : dict of str to DataFrame
        Per-trial tables of the degeneracy sweeps (columns of :data:`eventgeom.experiments.sweeps.COLUMNS`).
    wrong_deg : float
        Rotation error above which a pose is wrong.

    Returns
    -------
    DataFrame
        Per pose method with a verdict: ``results`` (solved trials), ``reliable`` (fraction flagged reliable),
        ``wrong_but_reliable`` (fraction of the reliable results that are wrong; target <= 0.1 %),
        ``good_but_unreliable`` (fraction of the good results flagged unreliable; target <= 5 %),
        ``wrong`` (fraction of all results that are wrong).
    """
    import pandas as pd

    df = pd.concat(list(frames.values()), ignore_index=True)
    df = df[(df["kind"] == "pose") & (df["status"] == "ok") & df["reliable"].notna()]
    rows = []
    for m, g in df.groupby("method"):
        rel = g["reliable"].to_numpy(float) > 0.5
        wrong = g["rot_deg"].to_numpy(float) > wrong_deg
        rows.append(dict(method=m, results=len(g), reliable=rel.mean(),
                         wrong_but_reliable=(wrong & rel).sum() / max(rel.sum(), 1),
                         good_but_unreliable=(~wrong & ~rel).sum() / max((~wrong).sum(), 1), wrong=wrong.mean()))
    return pd.DataFrame(rows).set_index("method") if rows else pd.DataFrame()


#: The settings :func:`verdict_trials` visits: each family at the sweep's ``eps``, the planar case at its angles.
VERDICT_SETTINGS = ([(k, e) for k in KINDS for e in (1.0, 0.3, 0.1, 0.03, 0.01, 0.003, 0.001, 0.0)]
                    + [("planar", a) for a in (0.0, 15.0, 30.0, 45.0, 60.0, 70.0, 80.0)])


def verdict_trials(n_trials: int, method: str = "abs_pol", seed: int = 1000) -> object:
    """Per-trial verdict details of a refined pose solver over :data:`VERDICT_SETTINGS` (1 px, 1 ms, 10 lines).

    Returns
    -------
    DataFrame
        ``kind, x`` (eps or view angle), ``rot`` (degrees), ``centre_err`` (world units), ``depth``,
        ``rotation_bound_deg``, ``translation_bound``, ``reliable``, ``reasons`` (reason names joined by ``;``).
    """
    import pandas as pd

    from ..metrics import geodesic_error_deg
    from ..simulate import planar_scene
    from ..solvers import abs_lin, abs_pol

    if method not in ("abs_pol", "abs_lin"):
        raise ValueError(f"verdict_trials: method must be 'abs_pol' or 'abs_lin', found {method!r}")
    solver = abs_pol if method == "abs_pol" else abs_lin
    rows = []
    for i, (kind, x) in enumerate(VERDICT_SETTINGS):
        rng = np.random.default_rng(seed + i)
        for _ in range(n_trials):
            sc = (planar_scene(rng, n_lines=10, view_angle_deg=x, time_noise=1e-3) if kind == "planar"
                  else degenerate_scene(rng, kind, x))
            try:
                poses, info = solver(sc.lines, sc.obs.window(0), refine=True, return_info=True)
            except ValueError:  # DegenerateError: below the minimum, counted as not solved
                continue
            p = poses[0]
            rows.append(dict(kind=kind, x=x, rot=float(geodesic_error_deg(sc.pose.R, p.R)),
                             centre_err=float(np.linalg.norm(p.center - sc.pose.center)),
                             depth=info.detail["depth"], rotation_bound_deg=info.detail["rotation_bound_deg"],
                             translation_bound=info.detail["translation_bound"], reliable=info.reliable,
                             reasons=";".join(r.split(":")[0] for r in info.reasons)))
    return pd.DataFrame(rows)


def verdict_variants(df: object, wrong_deg: float = WRONG_DEG, centre_rel: float = 0.1) -> object:
    """Wrong-but-reliable and good-but-unreliable fractions of three verdicts on :func:`verdict_trials` rows.

    ``whole pose``: the shipped verdict, good = rotation within ``wrong_deg``; ``rotation only``: the verdict
    without its translation bound; ``whole pose, centre``: the shipped verdict, good = rotation within
    ``wrong_deg`` and camera centre within ``centre_rel`` times the depth.
    """
    import pandas as pd

    wrong = df["rot"].to_numpy() > wrong_deg
    rel = df["reliable"].to_numpy(bool)
    rot_rel = ~df["reasons"].str.contains("cheirality|residual|rotation").to_numpy(bool)
    wrong_c = wrong | (df["centre_err"].to_numpy() > centre_rel * df["depth"].to_numpy())

    def rates(w: np.ndarray, r: np.ndarray) -> dict:
        return dict(wrong_but_reliable=(w & r).sum() / max(r.sum(), 1),
                    good_but_unreliable=(~w & ~r).sum() / max((~w).sum(), 1), results=len(w))

    return pd.DataFrame({"whole pose": rates(wrong, rel), "rotation only": rates(wrong, rot_rel),
                         "whole pose, centre": rates(wrong_c, rel)}).T
