"""Association study on the raw-event simulator: precision and recall against clutter and pixel noise.

:func:`association_window` (one seeded 10 ms window with its truth and a tracker-like prediction),
:func:`score` (counts of one association against the truth), :func:`association_trials` (the two
sweeps, cached as CSV under ``paths.cache_dir() / "association"``), :func:`throughput` (events per
second of the front-end, wall and CPU), figures :func:`plot_precision_recall`,
:func:`plot_association`. Precision = right labels / assigned events; recall = right labels / line
events. Measurements and what limits them: ``notes/frontend.md``.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from ..camera import PinholeCamera
from ..frontend import STATUS_AMBIGUOUS, Association, associate, process_window
from ..geometry import Pose, Velocity, skew, so3_exp
from ..linemap import LineMap
from ..simulate import EventStream, event_stream, random_line_map, random_trajectory

__all__ = ["CAMERA", "AssociationWindow", "association_window", "score", "association_trials", "throughput",
           "median_rate", "plot_precision_recall", "plot_association"]

#: The evaluation camera: 640 x 480, f = 500 px, radial distortion.
CAMERA = PinholeCamera.from_params(500.0, 500.0, 319.5, 239.5, 640, 480, dist=(-0.1, 0.02, 0.0, 0.0, 0.0))
T_MID = 100.05  # s: middle of the simulated windows (absolute clock)
PRED_SD = (np.radians(0.2), 0.003, 0.2, 0.02)  # prediction error: rad, map unit, rad/s, map unit/s


@dataclass(frozen=True)
class AssociationWindow:
    """One simulated window: map, events with truth, true state and predictions at ``t0``.

    ``predicted`` (pose) with ``covariance`` (6 x 6) and the true velocity; ``predicted_velocity`` with
    ``covariance12`` (12 x 12, ``(delta, t, omega, v)``) for a tracker-like prediction of both."""

    line_map: LineMap
    stream: EventStream
    pose: Pose
    velocity: Velocity
    predicted: Pose
    covariance: np.ndarray
    t0: float
    predicted_velocity: Velocity
    covariance12: np.ndarray


def association_window(seed: int, kind: str = "3d", n_lines: int = 8, *, clutter: float = 0.2, noise: float = 1.0,
                       speed: float = 200.0, duration: float = 0.01) -> AssociationWindow:
    """A seeded map (``"3d"`` / ``"planar"``), a random trajectory peaking at ``speed`` deg/s, the events
    of ``duration`` s about :data:`T_MID` (``noise`` px, ``clutter`` fraction of uniform events), the
    true pose and velocity (1 ms smoothing) and a prediction drawn from its covariance (0.2 deg about
    the camera centre, 3 mm; for the velocity 0.2 rad/s, 2 cm/s per axis): what a tracker hands over."""
    rng = np.random.default_rng(seed)
    m = random_line_map(rng, n_lines, kind)
    tr = random_trajectory(rng, 0.1, speed, look_at=m, t0=T_MID - 0.05)
    s = event_stream(rng, m, tr, CAMERA, t_start=T_MID - duration / 2, t_end=T_MID + duration / 2,
                     pixel_noise=noise, clutter_fraction=clutter)
    pose, vel = tr.pose_at(T_MID), tr.velocity_at(T_MID, smoothing=1e-3)
    sd = np.repeat(np.asarray(PRED_SD), 3)
    J = np.eye(12)
    J[3:6, :3] = -skew(pose.t)  # (delta, t) of a rotation about the camera centre
    cov = J @ np.diag(sd ** 2) @ J.T
    d = rng.normal(size=12) * sd
    Q = so3_exp(d[:3])
    return AssociationWindow(m, s, pose, vel, Pose(Q @ pose.R, Q @ pose.t + d[3:6]), cov[:6, :6].copy(), T_MID,
                             Velocity(vel.omega + d[6:9], vel.v + d[9:12]), cov)


def score(assoc: Association, stream: EventStream) -> dict[str, int]:
    """Counts of one association against the truth: ``line_events``, ``assigned``, ``right``,
    ``fp_clutter`` (clutter or hot-pixel events given a line), ``fp_wrong`` (line events given another
    line), ``ambiguous_line`` and ``missed_line`` (line events left ambiguous / as clutter)."""
    truth = stream.line_index
    got = assoc.label >= 0
    line = truth >= 0
    return {"line_events": int(line.sum()), "assigned": int(got.sum()),
            "right": int(np.sum(got & (assoc.label == truth))),
            "fp_clutter": int(np.sum(got & ~line)), "fp_wrong": int(np.sum(got & line & (assoc.label != truth))),
            "ambiguous_line": int(np.sum(line & (assoc.status == STATUS_AMBIGUOUS))),
            "missed_line": int(np.sum(line & ~got & (assoc.status != STATUS_AMBIGUOUS)))}


def _cache_path(params: dict[str, Any]) -> Path:
    from ..paths import cache_dir

    key = hashlib.sha1(json.dumps(params, sort_keys=True, default=str).encode()).hexdigest()[:12]
    return cache_dir() / "association" / f"trials-{key}.csv"


def association_trials(n_seeds: int = 4, fast: bool | None = None, *, kinds: Any = ("3d", "planar"),
                       n_lines: Any = (8, 20), clutters: Any = (0.0, 0.1, 0.2, 0.3, 0.4),
                       noises: Any = (0.5, 1.0, 1.5, 2.0), speed: float = 200.0, seed0: int = 0, cache: bool = True,
                       progress: bool = False) -> Any:
    """Precision / recall sweeps, one row per (sweep, kind, lines, level, seed, prediction).

    Sweep ``"clutter"`` varies the clutter fraction at 1 px noise; sweep ``"noise"`` the pixel noise
    (px) at 20 % clutter, with ``noise_px = noise`` and ``gate_px = 3 noise`` (a front-end told its
    sensor's noise). ``prediction`` is ``"true"`` (the true pose and velocity, fixed gates),
    ``"perturbed"`` (the predicted pose of :func:`association_window`, its 6 x 6 covariance, the true
    velocity; two passes) or ``"tracker"`` (predicted pose and velocity, 12 x 12 covariance).
    ``fast`` (default :func:`~eventgeom.experiments.sweeps.fast_mode`): one seed, three levels each.
    Columns: the keys of :func:`score`, ``precision``, ``recall``, ``events``, ``cpu_s`` (both
    predictions' association). Cached as CSV keyed by the parameters.
    """
    import pandas as pd

    from .sweeps import fast_mode

    if fast_mode() if fast is None else fast:
        n_seeds, clutters, noises = 1, tuple(clutters)[::2][:3], tuple(noises)[:3]
    params = dict(n_seeds=n_seeds, kinds=list(kinds), n_lines=list(n_lines), clutters=list(clutters),
                  noises=list(noises), speed=speed, seed0=seed0, version=2)
    path = _cache_path(params)
    if cache and path.exists():
        return pd.read_csv(path)
    grid = [("clutter", k, L, c, 1.0, s) for k in kinds for L in n_lines for c in clutters
            for s in range(seed0, seed0 + n_seeds)]
    grid += [("noise", k, L, 0.2, z, s) for k in kinds for L in n_lines for z in noises
             for s in range(seed0, seed0 + n_seeds)]
    it: Any = grid
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(grid, desc="association")
    rows = []
    for sweep, kind, L, c, z, seed in it:
        w = association_window(seed, kind, L, clutter=c, noise=z, speed=speed)
        opts = {} if sweep == "clutter" else {"noise_px": z, "gate_px": 3.0 * z}
        for pred, (pose, vel, cov) in (("true", (w.pose, w.velocity, None)),
                                       ("perturbed", (w.predicted, w.velocity, w.covariance)),
                                       ("tracker", (w.predicted, w.predicted_velocity, w.covariance12))):
            cpu = time.process_time()
            a = associate(w.stream.events, CAMERA, w.line_map, pose, vel, t0=w.t0, covariance=cov, **opts)
            cpu = time.process_time() - cpu
            row = score(a, w.stream)
            row.update(sweep=sweep, kind=kind, n_lines=L, clutter=c, noise=z, seed=seed, prediction=pred,
                       events=len(w.stream), cpu_s=cpu, precision=row["right"] / max(row["assigned"], 1),
                       recall=row["right"] / max(row["line_events"], 1))
            rows.append(row)
    out = pd.DataFrame(rows)
    if cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        out.to_csv(path, index=False)
    return out


def median_rate(fn: Any, n: int, repeat: int) -> tuple[float, float]:
    """Events per second of wall time and of CPU time of ``fn()`` on ``n`` events (medians of ``repeat`` runs
    after a warm-up)."""
    fn()
    ts, cs = [], []
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        fn()
        ts.append(time.perf_counter() - t)
        cs.append(time.process_time() - c)
    return n / float(np.median(ts)), n / max(float(np.median(cs)), 1e-9)


def throughput(repeat: int = 5, speeds: Any = (300.0, 1000.0), kinds: Any = ("3d", "planar"), n_lines: int = 20,
               seed: int = 0) -> Any:
    """Events per second (medians of ``repeat`` runs, wall and CPU) of :func:`~eventgeom.frontend.associate`
    and :func:`~eventgeom.frontend.process_window` on one 10 ms window per (speed, kind), from the true
    state and from the perturbed prediction with its covariance. One row per (speed, kind, step, prediction)."""
    import pandas as pd

    rows = []
    for speed in speeds:
        for kind in kinds:
            w = association_window(seed, kind, n_lines, speed=speed)
            ev, n = w.stream.events, len(w.stream)
            for pred in ("true", "perturbed"):
                pose, cov = (w.pose, None) if pred == "true" else (w.predicted, w.covariance)
                for step, fn in (("associate", associate), ("process_window", process_window)):
                    call = partial(fn, ev, CAMERA, w.line_map, pose, w.velocity, t0=w.t0, covariance=cov)
                    wall, cpu = median_rate(call, n, repeat)
                    rows.append(dict(speed=speed, kind=kind, step=step, prediction=pred, events=n,
                                     wall_Mev_s=wall / 1e6, cpu_Mev_s=cpu / 1e6))
    return pd.DataFrame(rows)


def plot_precision_recall(df: Any) -> Any:
    """Precision and recall (pooled over seeds) against clutter fraction and pixel noise, per map kind and
    size, for the true state (solid) and the predictions (dashed: pose, dotted: pose and velocity); the
    targets (99 %, 95 %) as grey lines."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 7), layout="constrained")
    axes = fig.subplots(2, 2, sharey="row")
    colors = {}
    for j, (sweep, xcol, xlabel) in enumerate((("clutter", "clutter", "clutter fraction"),
                                               ("noise", "noise", "pixel noise (px)"))):
        d = df[df["sweep"] == sweep]
        for (kind, L, pred), g in d.groupby(["kind", "n_lines", "prediction"]):
            pooled = g.groupby(xcol)[["right", "assigned", "line_events"]].sum()
            col = colors.setdefault((kind, L), f"C{len(colors)}")
            ls = {"true": "-", "perturbed": "--"}.get(pred, ":")
            lab = f"{kind}, {L} lines, {pred}"
            axes[0, j].plot(pooled.index, 100 * pooled["right"] / pooled["assigned"], ls, marker="o", color=col,
                            label=lab)
            axes[1, j].plot(pooled.index, 100 * pooled["right"] / pooled["line_events"], ls, marker="o", color=col,
                            label=lab)
        axes[1, j].set_xlabel(xlabel)
        axes[0, j].axhline(99, color="0.6", lw=1)
        axes[1, j].axhline(95, color="0.6", lw=1)
    axes[0, 0].set_ylabel("precision (%)")
    axes[1, 0].set_ylabel("recall (%)")
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
    axes[0, 1].legend(fontsize=7, ncol=2)
    n_seeds = df["seed"].nunique()
    ev = df.groupby(["kind", "n_lines"])["events"].median()
    fig.suptitle(f"Association on 10 ms windows ({n_seeds} seed(s) per point; median events per window "
                 + ", ".join(f"{k} {L} lines: {v:.0f}" for (k, L), v in ev.items()) + ")", fontsize=9)
    return fig


def _projected(line_map: LineMap, camera: PinholeCamera, pose: Pose, n: int = 50) -> list[np.ndarray]:
    """Sensor pixels (distorted) of points along each segment in front of the camera at ``pose``."""
    P, Q = line_map.endpoints
    s = np.linspace(0.0, 1.0, n)
    out = []
    for p, q in zip(P, Q):
        X = (p + s[:, None] * (q - p)) @ pose.R.T + pose.t
        X = X[X[:, 2] > 1e-3]
        out.append(camera.normalized_to_pixels(X[:, :2] / X[:, 2:3]) if len(X) else np.zeros((0, 2)))
    return out


def plot_association(w: AssociationWindow, assoc: Association) -> Any:
    """The window's events on the sensor coloured by the outcome of ``assoc`` against the truth (right,
    wrong line, clutter given a line, line event left ambiguous / unassigned, clutter rejected),
    with the map projected at the true pose at ``t0`` overlaid; the caption counts lines and events."""
    from matplotlib.figure import Figure

    s = w.stream
    truth, lab = s.line_index, assoc.label
    line, got = truth >= 0, lab >= 0
    cats = [("clutter rejected", ~line & ~got, "0.8", 1),
            ("right line", got & (lab == truth), "tab:green", 1),
            ("line event ambiguous", line & (assoc.status == STATUS_AMBIGUOUS), "tab:orange", 3),
            ("line event unassigned", line & ~got & (assoc.status != STATUS_AMBIGUOUS), "tab:blue", 3),
            ("clutter given a line", ~line & got, "tab:purple", 4),
            ("wrong line", got & line & (lab != truth), "tab:red", 4)]
    fig = Figure(figsize=(8, 6.4), layout="constrained")
    ax = fig.subplots()
    for name, mask, col, size in cats:
        ax.scatter(s.events.x[mask], s.events.y[mask], s=size, c=col, lw=0, label=f"{name} ({int(mask.sum())})")
    for uv in _projected(w.line_map, CAMERA, w.pose):
        ax.plot(uv[:, 0], uv[:, 1], "k-", lw=0.6, alpha=0.7)
    ax.set_xlim(0, CAMERA.width)
    ax.set_ylim(CAMERA.height, 0)
    ax.set_aspect("equal")
    ax.legend(fontsize=7, loc="lower right", markerscale=3)
    sc = score(assoc, s)
    ax.set_title(f"{len(w.line_map)} lines ({assoc.counts['visible_segments']} in view), {len(s)} events in "
                 f"{1e3 * (s.events.t[-1] - s.events.t[0]):.0f} ms ({sc['line_events']} from lines): precision "
                 f"{100 * sc['right'] / max(sc['assigned'], 1):.1f} %, recall "
                 f"{100 * sc['right'] / max(sc['line_events'], 1):.1f} %", fontsize=9)
    return fig
