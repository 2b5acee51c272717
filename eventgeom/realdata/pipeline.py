"""Per-window pose from real events with a line map, scored against the motion-capture ground truth.

Windows of ``width`` seconds cut the events; each gives one pose at its middle ``t0`` (world to camera,
``X_c = R X_w + t``, metres). Association at the ground-truth pose (``"truth"``) or by the front-end from the
previous window's estimate of the same method, started from the ground truth (``"frontend"``) or by the cold
start (``"cold"``). Methods :data:`METHODS`: ``abs_lin``, ``abs_pol``, ``refined`` (``abs_pol(refine=True)``),
``robust`` (:func:`eventgeom.robust.estimate_pose`), ``joint`` (:func:`~eventgeom.solvers.refine_pose_velocity`).
Errors: rotation (deg) and camera-centre distance (cm) to the ground truth with the map's camera offset
(``X_c = R X_w + t - camera_offset``). A pose whose centre lies behind the wall plane is the mirror pose:
counted, never kept. Entry points :func:`run_sequence`, :func:`run_tracker`, :func:`evo_errors`; the command
``python -m eventgeom realdata track`` is in :mod:`.track_cli`. Measurements: ``notes/realdata-pose.md``.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import DegenerateError
from ..geometry import Pose, Velocity
from ..io import EcdRecording, EventArray

__all__ = ["METHODS", "ASSOCIATIONS", "WINDOWS_MS", "PoseOptions", "PoseRun", "TrackerRun", "window_starts",
           "pose_errors", "behind_plane", "ground_truth_reference", "run_sequence", "run_tracker", "write_tum_files",
           "evo_errors", "write_csv"]

Array = NDArray[np.float64]

METHODS = ("abs_lin", "abs_pol", "refined", "robust", "joint")
ASSOCIATIONS = ("truth", "frontend", "cold")
#: Spans (s) of events from the first window's start given to the cold start, tried in turn until it finds a pose.
COLD_SPANS = (0.02, 0.05, 0.1, 0.2, 0.4)
WINDOWS_MS = (5, 10, 20, 50)
#: A joint estimate is reliable only with a 3-sigma rotation bound below this (the solvers' bound); the
#: velocity's own verdict is not used (over one window it is not determined, see the notes).
JOINT_ROTATION_BOUND_DEG = 2.0


@dataclass(frozen=True)
class PoseOptions:
    """Every setting of the per-window pipeline (defaults measured in ``notes/realdata-pose.md``).

    Attributes
    ----------
    gate_px : float
        Association gate (undistorted px) about each projected segment.
    ambiguity_ratio, ambiguity_odds : float
        Front-end ambiguity tests (distance ratio; likelihood odds);
        1.0 keeps the nearest segment (the wall's shapes meet at corners, where these tests drop most of
        the events of short edges).
    min_events, min_length_px, min_elongation : int, float, float
        Slice checks of :func:`eventgeom.frontend.build_observations` (a slice per line per window).
    min_support : int
        Map segments with fewer supporting real events are dropped (white-sheet borders, tape);
        0 keeps every segment.
    robust_threshold_px : float
        Inlier threshold of the robust pose.
    joint_loss, joint_scale_px : str, float
        Loss of the joint refinement (started from the refined pose and zero velocity).
    frontend_passes : int
        With the front-end's association: associate at the prediction, solve, then associate again at
        that estimate and solve (``2``: one re-association), as an ICP step.
    """

    gate_px: float = 2.5
    ambiguity_ratio: float = 1.0
    ambiguity_odds: float = 1.0
    min_events: int = 3
    min_length_px: float = 3.0
    min_elongation: float = 2.0
    min_support: int = 0
    robust_threshold_px: float = 3.0
    joint_loss: str = "huber"
    joint_scale_px: float = 2.0
    frontend_passes: int = 2


@dataclass
class PoseRun:
    """Per-window results of one association mode and window width.

    Attributes
    ----------
    width : float
        Window length (s).
    association : str
        ``"truth"`` or ``"frontend"``.
    methods : tuple of str
    t0 : ndarray, shape (W,)
        Window middles (s): the time of every pose.
    R_gt, t_gt : ndarray, shape (W, 3, 3), (W, 3)
        Ground truth at ``t0`` (world to camera, with the map's camera offset).
    R, t : ndarray, shape (M, W, 3, 3), (M, W, 3)
        Estimates (NaN where a method gave none).
    ok : ndarray of bool, shape (M, W)
        An estimate exists (in front of the wall) and the window's data could fix a pose.
    reliable : ndarray of bool, shape (M, W)
        The estimate passed its solver's verdict (residual, cheirality, covariance bounds); only reliable
        estimates become the next window's prediction.
    mirror : ndarray of bool, shape (M, W)
        The solver ranked the mirror pose (centre behind the wall) first; the best candidate in front of
        the wall was taken instead, never the mirror.
    lines, events : ndarray of int, shape (M, W)
        Distinct lines and events (slice inliers) the method's window used.
    rot_deg, centre_cm : ndarray, shape (M, W)
        Errors to the ground truth (NaN where not ``ok``).
    reasons : list of list of str
        Why a window has no estimate, per method.
    lock_on : float
        With ``association="cold"``: seconds of events the cold start needed before the first window
        (NaN: it found no pose); 0 otherwise.
    """

    width: float
    association: str
    methods: tuple[str, ...]
    t0: Array
    R_gt: Array
    t_gt: Array
    R: Array
    t: Array
    ok: NDArray[np.bool_]
    reliable: NDArray[np.bool_]
    mirror: NDArray[np.bool_]
    lines: NDArray[np.int64]
    events: NDArray[np.int64]
    rot_deg: Array
    centre_cm: Array
    reasons: list[list[str]] = field(default_factory=list)
    lock_on: float = 0.0

    def method_index(self, method: str) -> int:
        if method not in self.methods:
            raise ValueError(f"method must be one of {self.methods}, found {method!r}")
        return self.methods.index(method)

    def poses(self, method: str) -> tuple[Array, list[Pose]]:
        """``(times (N,), poses)`` of the windows where ``method`` gave a kept estimate."""
        m = self.method_index(method)
        k = np.flatnonzero(self.ok[m])
        return self.t0[k], [Pose(self.R[m, i], self.t[m, i]) for i in k]

    def summary(self) -> list[dict[str, Any]]:
        """One row per method: medians and 90th percentiles of the kept estimates, medians of the reliable
        ones, counts (windows, kept, reliable, mirrors), median lines and events used per window with a pose."""
        rows = []
        for m, name in enumerate(self.methods):
            ok = self.ok[m]
            r, c = self.rot_deg[m, ok], self.centre_cm[m, ok]
            rows.append(dict(
                association=self.association, window_ms=round(1000 * self.width, 3), method=name,
                windows=int(self.t0.size), lock_on_s=self.lock_on, kept=int(ok.sum()),
                reliable=int(self.reliable[m].sum()),
                mirrors=int(self.mirror[m].sum()),
                med_rot_deg=_q(r, 50), p90_rot_deg=_q(r, 90), med_centre_cm=_q(c, 50), p90_centre_cm=_q(c, 90),
                max_rot_deg=_q(r, 100), med_rot_deg_reliable=_q(self.rot_deg[m, self.reliable[m]], 50),
                med_centre_cm_reliable=_q(self.centre_cm[m, self.reliable[m]], 50),
                med_lines=_q(self.lines[m, ok].astype(float), 50),
                med_events=_q(self.events[m, ok].astype(float), 50)))
        return rows

    def rows(self) -> list[dict[str, Any]]:
        """One row per method and window (the CSV of :func:`write_csv`)."""
        out = []
        for m, name in enumerate(self.methods):
            for i in range(self.t0.size):
                out.append(dict(association=self.association, window_ms=round(1000 * self.width, 3), method=name,
                                t0=float(self.t0[i]), ok=bool(self.ok[m, i]), reliable=bool(self.reliable[m, i]),
                                mirror=bool(self.mirror[m, i]),
                                lines=int(self.lines[m, i]), events=int(self.events[m, i]),
                                rot_deg=float(self.rot_deg[m, i]), centre_cm=float(self.centre_cm[m, i]),
                                reason=self.reasons[m][i] if self.reasons else ""))
        return out


def _q(a: Array, q: float) -> float:
    return float(np.percentile(a, q)) if a.size else math.nan


# ------------------------------------------------------------------------------------------ geometry
def window_starts(events: EventArray, time_range: tuple[float, float], width: float,
                  start: float | None = None, end: float | None = None) -> Array:
    """Starts (s) of consecutive windows of ``width`` s covering the events inside ``time_range``
    (the ground truth's span) and ``[start, end)``; every window lies inside both, shape (W,)."""
    if not (np.isfinite(width) and width > 0):
        raise ValueError(f"width must be a positive number of seconds, found {width!r}")
    if len(events) == 0:
        return np.zeros(0)
    lo = max(float(events.t[0]), time_range[0], -np.inf if start is None else float(start))
    hi = min(float(events.t[-1]), time_range[1], np.inf if end is None else float(end))
    n = int(np.floor((hi - lo) / width + 1e-9))
    return lo + width * np.arange(max(n, 0))


def pose_errors(R: Any, t: Any, R_gt: Any, t_gt: Any) -> tuple[Array, Array]:
    """Rotation error (deg) and camera-centre error (cm, inputs in metres) of batched world-to-camera
    poses ``R (..., 3, 3)``, ``t (..., 3)`` against ``R_gt``, ``t_gt`` (same shapes); NaN propagates."""
    R, t, R_gt, t_gt = (np.asarray(a, float) for a in (R, t, R_gt, t_gt))
    dR = np.einsum("...ij,...kj->...ik", R, R_gt)
    cos = np.clip((np.trace(dR, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    c = -np.einsum("...ji,...j->...i", R, t)
    c_gt = -np.einsum("...ji,...j->...i", R_gt, t_gt)
    return np.degrees(np.arccos(cos)), 100.0 * np.linalg.norm(c - c_gt, axis=-1)


def behind_plane(pose: Pose, plane_n: Any, plane_d: float) -> bool:
    """True when the camera centre of ``pose`` is on the far side of the plane ``n . X_w = d`` (``n``
    towards the camera side): the mirror pose of a planar map."""
    c = -np.asarray(pose.R).T @ np.asarray(pose.t)
    return bool(np.dot(np.asarray(plane_n, float), c) - float(plane_d) < 0)


def ground_truth_reference(rec: EcdRecording, t0: Any, smoothing: float = 0.01) -> dict[str, Array]:
    """What the ground truth itself can resolve at the window times ``t0`` (W,).

    ``rec`` carries the map's camera offset. Returns ``jitter_deg`` (the motion capture's local roughness,
    :meth:`~eventgeom.io.Trajectory.jitter_deg`: single 5 ms steps), ``vs_smooth_deg`` / ``vs_smooth_cm``
    (the plain ground truth against itself smoothed by a Gaussian of ``smoothing`` s), and ``still_deg`` /
    ``still_cm`` (the first window's ground-truth pose held still, scored as an estimate).
    """
    t0 = np.asarray(t0, float)
    traj = rec.trajectory
    R, t = traj.poses_at(t0)
    lo, hi = traj.time_range
    ok = (t0 - 0.015 >= lo) & (t0 + 0.015 <= hi)
    jit = np.full(t0.size, np.nan)
    if ok.any():
        jit[ok] = traj.jitter_deg(t0[ok])
    Rs, ts = traj.smoothed(smoothing).poses_at(t0)
    sd, sc = pose_errors(Rs, ts, R, t)
    hd, hc = pose_errors(np.broadcast_to(R[:1], R.shape), np.broadcast_to(t[:1], t.shape), R, t)
    return dict(jitter_deg=jit, vs_smooth_deg=sd, vs_smooth_cm=sc, still_deg=hd, still_cm=hc)


# ------------------------------------------------------------------------------------------ one window
def _first_in_front(poses: list[Pose], plane: tuple[Any, float]) -> tuple[Pose | None, bool]:
    """The best-ranked candidate in front of the wall, and whether the solver's best was the mirror."""
    front = [P for P in poses if np.all(np.isfinite(P.t)) and not behind_plane(P, *plane)]
    return (front[0] if front else None), bool(poses) and behind_plane(poses[0], *plane)


def _solve(method: str, lines: Any, obs: Any, t0: float, focal: float, prior: Pose | None, opt: PoseOptions,
           plane: tuple[Any, float]) -> tuple[Pose | None, bool, bool, str]:
    """``(pose or None, reliable, mirror_first, reason)`` of one method on one window."""
    from ..solvers import abs_lin, abs_pol, refine_pose_velocity

    if method in ("abs_lin", "abs_pol", "refined", "joint"):
        solver = abs_lin if method == "abs_lin" else abs_pol
        poses, info = solver(lines, obs, refine=method != "abs_pol", return_info=True)
        pose, mirror_first = _first_in_front(poses, plane)
        if pose is None:
            return None, False, mirror_first, "every candidate puts the camera behind the wall"
        if method != "joint" or pose is not poses[0]:
            reliable = info.reliable and pose is poses[0]
            return pose, reliable, mirror_first, "; ".join(info.reasons)
        jp, _, jinfo = refine_pose_velocity(lines, obs, pose, Velocity(np.zeros(3), np.zeros(3)), t0=t0,
                                            loss=opt.joint_loss, loss_scale_px=opt.joint_scale_px, focal=focal,
                                            return_info=True)
        if behind_plane(jp, *plane):
            return None, False, True, "the joint refinement moved the camera behind the wall"
        bound = float(jinfo.detail.get("rotation_bound_deg", math.inf))
        return jp, info.reliable and bound <= JOINT_ROTATION_BOUND_DEG, mirror_first, f"rotation bound {bound:.2f} deg"
    if method == "robust":
        from ..robust import estimate_pose

        res = estimate_pose(lines, obs, focal=focal, prior=prior, threshold_px=opt.robust_threshold_px)
        if res.model is None:
            return None, False, False, f"robust pose not found: {res.reason}"
        if behind_plane(res.model, *plane):
            return None, False, True, "robust pose behind the wall"
        return res.model, bool(res.reliable), False, "; ".join(res.detail.get("reasons", ()))
    raise ValueError(f"method must be one of {METHODS}, found {method!r}")


def _observe(events: EventArray, camera: Any, line_map: Any, pose: Pose, t0: float, opt: PoseOptions) -> Any:
    from ..frontend import process_window

    assoc = dict(gate_px=opt.gate_px, ambiguity_ratio=opt.ambiguity_ratio, ambiguity_odds=opt.ambiguity_odds)
    return process_window(events, camera, line_map, pose, None, t0=t0, associate_options=assoc,
                          slice_options=dict(min_events=opt.min_events, min_length_px=opt.min_length_px,
                                             min_elongation=opt.min_elongation))


# ------------------------------------------------------------------------------------------ a sequence
def run_sequence(rec: EcdRecording, wmap: Any, width: float, *, association: str = "truth",
                 methods: Any = METHODS, options: PoseOptions | None = None, start: float | None = None,
                 end: float | None = None, progress: bool = False) -> PoseRun:
    """Per-window poses of ``rec``'s events with the wall map ``wmap``.

    Parameters
    ----------
    rec : EcdRecording
        Events (sensor pixels, s), camera, ground truth (without offset: the map's is applied here).
    wmap : WallMap
        Line map with ``plane_n``, ``plane_d``, ``camera_offset``, ``support`` (metres, world frame).
    width : float
        Window length (s).
    association : {"truth", "frontend", "cold"}
        Events associated at the ground truth of ``t0``, or from the previous window's estimate of each
        method (its own chain; a window without a reliable estimate keeps the last one as prediction),
        started from the ground truth (``"frontend"``) or with no pose (``"cold"``): then
        :func:`eventgeom.frontend.cold_start` on the first :data:`COLD_SPANS` seconds of events, in turn,
        until it finds a pose; windows starting before the end of that span get none (``lock_on``).
    methods : sequence of str
        Subset of :data:`METHODS`.
    options : PoseOptions, optional
    start, end : float, optional
        Limit the windows to ``[start, end)`` (s).
    progress : bool
        A tqdm bar over the windows.

    Returns
    -------
    PoseRun
    """
    from ..realdata.wallmap.mapfile import to_linemap

    opt = options or PoseOptions()
    methods = tuple(methods)
    for m in methods:
        if m not in METHODS:
            raise ValueError(f"methods: unknown method {m!r}; choose from {', '.join(METHODS)}")
    if association not in ASSOCIATIONS:
        raise ValueError(f"association must be one of {ASSOCIATIONS}, found {association!r}")
    wm = wmap.subset(wmap.support >= opt.min_support) if opt.min_support > 0 else wmap
    line_map = to_linemap(wm)
    lines = line_map.lines
    recc = rec.with_camera_offset(wmap.camera_offset)
    cam = rec.camera
    focal = 0.5 * (cam.fx + cam.fy)
    starts = window_starts(rec.events, recc.trajectory.time_range, width, start, end)
    W, M = starts.size, len(methods)
    t0 = starts + 0.5 * width
    R_gt, t_gt = recc.trajectory.poses_at(t0) if W else (np.zeros((0, 3, 3)), np.zeros((0, 3)))
    R = np.full((M, W, 3, 3), np.nan)
    t = np.full((M, W, 3), np.nan)
    ok = np.zeros((M, W), bool)
    reliable = np.zeros((M, W), bool)
    mirror = np.zeros((M, W), bool)
    n_lines = np.zeros((M, W), np.int64)
    n_events = np.zeros((M, W), np.int64)
    reasons: list[list[str]] = [[""] * W for _ in range(M)]
    pred = [Pose(R_gt[0], t_gt[0]) if W else None] * M
    plane = (wmap.plane_n, float(wmap.plane_d))
    lock_on, first = 0.0, 0
    if association == "cold" and W:
        cold, lock_on = _cold_start(rec, cam, line_map, float(starts[0]), plane)
        first = int(np.searchsorted(starts, starts[0] + lock_on - 1e-9)) if cold is not None else W
        pred = [cold] * M
        for m in range(M):
            for i in range(min(first, W)):
                reasons[m][i] = "before the cold start's lock-on"
        if cold is None:
            lock_on = math.nan
    passes = 1 if association == "truth" else max(1, int(opt.frontend_passes))
    it: Any = range(W)
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(it, desc=f"{association} {1000 * width:g} ms", unit="window", leave=False)
    for i in it:
        if i < first:
            continue
        ev = rec.events.between(starts[i], starts[i] + width)
        shared = _observe(ev, cam, line_map, Pose(R_gt[i], t_gt[i]), t0[i], opt) if association == "truth" else None
        for m, name in enumerate(methods):
            at = pred[m]
            for _ in range(passes):
                obs, rep = shared if shared is not None else _observe(ev, cam, line_map, at, t0[i], opt)
                n_lines[m, i], n_events[m, i] = rep.counts["lines"], rep.counts["inliers"]
                if not rep.ok:
                    pose, rel, mir, why = None, False, False, "; ".join(rep.reasons)
                    break
                try:
                    pose, rel, mir, why = _solve(name, lines, obs, float(t0[i]), focal,
                                                 None if association == "truth" else pred[m], opt, plane)
                except DegenerateError as exc:
                    pose, rel, mir, why = None, False, False, str(exc)
                if pose is None:
                    break
                at = pose
            mirror[m, i] = mir
            reasons[m][i] = why
            if pose is None:
                continue
            R[m, i], t[m, i], ok[m, i], reliable[m, i] = pose.R, pose.t, True, rel
            if rel:
                pred[m] = pose
    rot, cen = pose_errors(R, t, R_gt[None], t_gt[None])
    return PoseRun(width, association, methods, t0, R_gt, t_gt, R, t, ok, reliable, mirror, n_lines, n_events,
                   np.where(ok, rot, np.nan), np.where(ok, cen, np.nan), reasons, lock_on)


def _cold_start(rec: EcdRecording, cam: Any, line_map: Any, t_start: float,
                plane: tuple[Any, float]) -> tuple[Pose | None, float]:
    """The cold start's pose on the first ``span`` seconds of events (:data:`COLD_SPANS` in turn) and the
    span that gave it; ``(None, last span)`` when none did. A pose behind the wall is not accepted."""
    from ..frontend import ColdStartOptions, cold_start

    for span in COLD_SPANS:
        ev = rec.events.between(t_start, t_start + span)
        if len(ev) == 0:
            continue
        res = cold_start(ev, cam, line_map, options=ColdStartOptions(max_window=span))
        if res.found and res.pose is not None and not behind_plane(res.pose, *plane):
            return res.pose, float(span)
    return None, float(COLD_SPANS[-1])


@dataclass
class TrackerRun:
    """The tracker (:func:`eventgeom.track`) on the real events, scored against the ground truth.

    Attributes
    ----------
    start : str
        ``"truth"`` (ground-truth pose at the first window) or ``"cold"`` (no pose: the cold start).
    width : float
        Nominal window length (s).
    track : Track
        The tracker's result (``times`` (W,), poses, ``status``, ``n_lines``, ``n_used``).
    rot_deg, centre_cm : ndarray, shape (W,)
        Errors to the ground truth with the map's camera offset (NaN where lost).
    lock_on : float
        Seconds from the first window's start to the first window with a pose (NaN: never).
    """

    start: str
    width: float
    track: Any
    rot_deg: Array
    centre_cm: Array
    lock_on: float

    def summary(self) -> dict[str, Any]:
        """Medians after lock-on, counts of each status, lock-on time."""
        st = [s.split(":")[0] for s in self.track.status]
        has = np.isfinite(self.rot_deg)
        return dict(start=self.start, window_ms=round(1000 * self.width, 3), windows=len(st),
                    tracked=st.count("tracked"), reinitialised=st.count("reinitialised"),
                    coasting=st.count("coasting"), lost=st.count("lost"), lock_on_s=self.lock_on,
                    med_rot_deg=_q(self.rot_deg[has], 50), p90_rot_deg=_q(self.rot_deg[has], 90),
                    max_rot_deg=_q(self.rot_deg[has], 100), med_centre_cm=_q(self.centre_cm[has], 50),
                    p90_centre_cm=_q(self.centre_cm[has], 90),
                    med_lines=_q(np.asarray(self.track.n_lines, float), 50),
                    med_events=_q(np.asarray(self.track.n_used, float), 50))


def run_tracker(rec: EcdRecording, wmap: Any, width: float, *, start: str = "truth", options: Any = None,
                progress: bool = False, t_start: float | None = None, t_end: float | None = None) -> TrackerRun:
    """Run :func:`eventgeom.track` over ``rec``'s events inside the ground truth's span with the wall map.

    ``start="truth"``: initial pose = the ground truth (with the map's offset) at the first event inside
    the ground truth's span, zero initial velocity; ``"cold"``: no initial pose (the tracker's cold start).
    The ground truth is used only to score. ``t_start``, ``t_end`` (s): limit the events further.
    ``options``: default :meth:`TrackOptions.sparse() <eventgeom.TrackOptions.sparse>` (this 240 x 180 sensor
    fires 3-10 events per edge per 20 ms here).

    Raises
    ------
    ValueError
        An unknown ``start``.
    """
    from .. import track as _track
    from ..realdata.wallmap.mapfile import to_linemap

    if start not in ("truth", "cold"):
        raise ValueError(f"start must be 'truth' or 'cold', found {start!r}")
    if options is None:
        from ..tracking import TrackOptions

        options = TrackOptions.sparse()
    recc = rec.with_camera_offset(wmap.camera_offset)
    lo, hi = recc.trajectory.time_range
    ev = rec.events.between(max(lo, -math.inf if t_start is None else float(t_start)),
                            min(hi, math.inf if t_end is None else float(t_end)))
    if len(ev) == 0:
        raise ValueError("the events do not overlap the ground truth")
    t_start = float(ev.t[0])
    init = recc.trajectory.pose_at(t_start) if start == "truth" else None
    tr = _track(ev, rec.camera, to_linemap(wmap), initial_pose=init, window=width, options=options,
                progress=progress, t_start=t_start)
    times = np.asarray(tr.times, float)
    inside = (times >= lo) & (times <= hi)
    rot = np.full(times.size, np.nan)
    cen = np.full(times.size, np.nan)
    if inside.any():
        Rg, tg = recc.trajectory.poses_at(times[inside])
        rot[inside], cen[inside] = pose_errors(tr.R[inside], tr.t[inside], Rg, tg)
    has = np.all(np.isfinite(tr.t), axis=1) & np.array([not s.startswith("coasting") for s in tr.status])
    lock = float(tr.window_start[np.argmax(has)] - t_start) if has.any() else math.nan
    return TrackerRun(start, float(width), tr, rot, cen, lock)


# ------------------------------------------------------------------------------------------ files, evo
def write_tum_files(run: PoseRun, out: Any) -> dict[str, Path]:
    """TUM files (camera-to-world, :func:`eventgeom.io.write_tum_poses`) of the ground truth at the window
    times and of each method's kept estimates; returns ``{"groundtruth" | method: path}``."""
    from ..io import write_tum_poses

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tag = f"{run.association}_{1000 * run.width:g}ms"
    paths = {"groundtruth": out / f"groundtruth_{tag}.tum"}
    write_tum_poses(paths["groundtruth"], run.t0, [Pose(R, t) for R, t in zip(run.R_gt, run.t_gt)])
    for m in run.methods:
        times, poses = run.poses(m)
        if len(poses) >= 2:
            paths[m] = out / f"{m}_{tag}.tum"
            write_tum_poses(paths[m], times, poses)
    return paths


def evo_errors(est_path: Any, ref_path: Any, delta: int = 1) -> dict[str, float]:
    """Absolute and relative trajectory errors with evo's Python API, no alignment (the map fixes the
    world frame): ``ape_trans_cm`` / ``ape_rot_deg`` (median and RMSE) and ``rpe_trans_cm`` /
    ``rpe_rot_deg`` (RMSE over pose pairs ``delta`` frames apart), ``matched`` poses."""
    from evo.core import metrics, sync
    from evo.tools import file_interface

    ref = file_interface.read_tum_trajectory_file(str(ref_path))
    est = file_interface.read_tum_trajectory_file(str(est_path))
    ref, est = sync.associate_trajectories(ref, est, max_diff=1e-4)
    out: dict[str, float] = {"matched": float(est.num_poses)}
    for key, rel, scale in (("trans_cm", metrics.PoseRelation.translation_part, 100.0),
                            ("rot_deg", metrics.PoseRelation.rotation_angle_deg, 1.0)):
        ape = metrics.APE(rel)
        ape.process_data((ref, est))
        out[f"ape_{key}_median"] = scale * float(ape.get_statistic(metrics.StatisticsType.median))
        out[f"ape_{key}_rmse"] = scale * float(ape.get_statistic(metrics.StatisticsType.rmse))
        if est.num_poses > delta:
            rpe = metrics.RPE(rel, delta=delta, delta_unit=metrics.Unit.frames, all_pairs=False)
            rpe.process_data((ref, est))
            out[f"rpe_{key}_rmse"] = scale * float(rpe.get_statistic(metrics.StatisticsType.rmse))
    return out


def write_csv(rows: list[dict[str, Any]], path: Any) -> Path:
    """Write dict rows (same keys) as a CSV file."""
    path = Path(path)
    if not rows:
        path.write_text("")
        return path
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return path


def _option_names() -> list[str]:
    return [f.name for f in fields(PoseOptions)]
