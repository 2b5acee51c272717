"""Front-end on the raw-event simulator: bearings, association (precision, recall, finite extent,
ambiguity, clutter), event planes, Observations a pose solver accepts, and bad input."""

import numpy as np
import pytest

from eventgeom import DegenerateError, PinholeCamera, Pose, Velocity, frontend
from eventgeom.geometry import skew, so3_exp, so3_log
from eventgeom.io import EventArray
from eventgeom.linemap import LineMap
from eventgeom.simulate import (
    KIND_CLUTTER,
    constant_velocity_trajectory,
    event_stream,
    random_line_map,
    random_trajectory,
)
from eventgeom.solvers import abs_pol

CAM = PinholeCamera.from_params(500.0, 500.0, 319.5, 239.5, 640, 480, dist=(-0.1, 0.02, 0.0, 0.0, 0.0))
T_START = 100.0
T_MID = 100.05  # windows [T_MID - 5 ms, T_MID + 5 ms]


def _window(seed, kind, n_lines=8, speed=200.0, half=0.005, clutter=0.2, noise=1.0):
    """A 10 ms window of a random trajectory at 1 px noise and 20 % clutter, its true pose/velocity."""
    rng = np.random.default_rng(seed)
    m = random_line_map(rng, n_lines, kind)
    tr = random_trajectory(rng, 0.1, speed, look_at=m, t0=T_START)
    s = event_stream(rng, m, tr, CAM, t_start=T_MID - half, t_end=T_MID + half, pixel_noise=noise,
                     clutter_fraction=clutter)
    # a short smoothing window: the constant-velocity model then stays within ~0.3 px over the window
    return rng, m, tr, s, tr.pose_at(T_MID), tr.velocity_at(T_MID, smoothing=1e-3)


def _scores(assoc, s):
    truth = s.line_index
    got = assoc.label >= 0
    tp = np.count_nonzero(got & (assoc.label == truth))
    return tp, np.count_nonzero(got), np.count_nonzero(truth >= 0)


SCENES = [(10, "3d"), (11, "planar"), (12, "3d"), (13, "planar")]


def test_bearings_match_the_camera_and_the_table_is_cached():
    rng = np.random.default_rng(0)
    n = 1000
    ev = EventArray(np.sort(rng.uniform(0, 1, n)), rng.integers(0, 640, n), rng.integers(0, 480, n),
                    rng.integers(0, 2, n))
    h = frontend.event_bearings(ev, CAM)
    ref = CAM.pixels_to_bearings(ev.xy)
    assert np.abs(h - ref).max() < 1e-12
    same = PinholeCamera(CAM.K.copy(), 640, 480, CAM.dist.copy())
    assert frontend.pixel_table(same) is frontend.pixel_table(CAM)


def test_association_precision_recall_at_the_true_prediction():
    tot = np.zeros(3)
    for seed, kind in SCENES:
        _, m, _, s, pose, vel = _window(seed, kind)
        a = frontend.associate(s.events, CAM, m, pose, vel, t0=T_MID)
        tot += _scores(a, s)
        c = a.counts
        assert c["assigned"] + c["clutter"] + c["ambiguous"] == c["events"] == len(s)
        # clutter is reported: nearly all simulated clutter events stay unassigned (a few fall on a segment)
        clutter = s.kind == KIND_CLUTTER
        assert np.mean(a.label[clutter] < 0) > 0.95
        assert c["visible_segments"] == len(m) and not a.reasons
    precision, recall = tot[0] / tot[1], tot[0] / tot[2]
    # pooled over ~21k line events: binomial std ~0.06 % (precision), ~0.12 % (recall); measured on 12 other
    # seeds (6 3D, 6 planar): 99.4 % and 96.6 %
    assert precision >= 0.99, precision
    assert recall >= 0.95, recall


def test_association_from_a_perturbed_prediction_with_its_covariance():
    tot = np.zeros(3)
    tot_narrow = np.zeros(3)
    for seed, kind in SCENES:
        rng, m, _, s, pose, vel = _window(seed, kind)
        # prediction error: 0.2 deg about the camera centre and 3 mm, drawn from the stated covariance
        sd = np.r_[np.full(3, np.radians(0.2)), np.full(3, 0.003)]
        J = np.eye(6)
        J[3:, :3] = -skew(pose.t)  # (delta, t) of a rotation about the camera centre
        cov = J @ np.diag(sd ** 2) @ J.T
        d = rng.normal(size=6) * sd
        Q = so3_exp(d[:3])
        pred = Pose(Q @ pose.R, Q @ pose.t + d[3:])
        a = frontend.associate(s.events, CAM, m, pred, vel, t0=T_MID, covariance=cov)
        tot += _scores(a, s)
        if seed == SCENES[0][0]:  # a 12x12 covariance with a zero velocity block gates as the 6x6 one
            cov12 = np.zeros((12, 12))
            cov12[:6, :6] = cov
            g6 = frontend.associate(s.events, CAM, m, pred, vel, t0=T_MID, covariance=cov, refine=False).gate
            g12 = frontend.associate(s.events, CAM, m, pred, vel, t0=T_MID, covariance=cov12, refine=False).gate
            assert np.allclose(g6, g12, rtol=1e-6) and np.all(g6 > 3.0)
            cov12[6:, 6:] = np.eye(6) * 0.1 ** 2  # uncertain velocity: wider gates away from t0
            assert np.all(frontend.associate(s.events, CAM, m, pred, vel, t0=T_MID, covariance=cov12,
                                             refine=False).gate >= g6 - 1e-9)
        tot_narrow += _scores(frontend.associate(s.events, CAM, m, pred, vel, t0=T_MID), s)
    precision, recall = tot[0] / tot[1], tot[0] / tot[2]
    # as at the true pose: the second pass re-associates on the refitted lines with the narrow gate
    assert precision >= 0.99, precision
    assert recall >= 0.95, recall
    assert recall > tot_narrow[0] / tot_narrow[2] + 0.05  # the covariance's gates do the work


def test_dense_maps_lose_recall_at_crossings_not_precision_to_wrong_lines():
    """20-line maps: what is lost are ambiguous events where two same-polarity projections cross (no
    position tells them apart) and clutter inside the gates; events given a wrong line stay rare."""
    tot = np.zeros(3)
    wrong = ambiguous_near = ambiguous = 0
    for seed, kind in SCENES[:2]:
        _, m, _, s, pose, vel = _window(seed + 100, kind, n_lines=20)
        a = frontend.associate(s.events, CAM, m, pose, vel, t0=T_MID)
        tot += _scores(a, s)
        line = s.line_index >= 0
        wrong += np.count_nonzero((a.label >= 0) & line & (a.label != s.line_index))
        # distance of each ambiguous line event to the nearest *other* segment at the prediction
        amb = np.flatnonzero(line & (a.status == frontend.STATUS_AMBIGUOUS))
        ambiguous += amb.size
        tab = frontend.pixel_table(CAM)
        uv = tab.uv[s.events.y[amb].astype(np.int64) * CAM.width + s.events.x[amb]]
        A, B, _ = frontend.project_segments(m, CAM, pose, vel, T_MID, s.events.t[amb], 1e-3)
        d = B - A
        w = uv[:, None, :] - A
        f = np.clip(np.sum(w * d, -1) / np.maximum(np.sum(d * d, -1), 1e-12), 0, 1)
        dist = np.linalg.norm(w - f[..., None] * d, axis=-1)
        dist[np.arange(amb.size), s.line_index[amb]] = np.inf
        ambiguous_near += np.count_nonzero(dist.min(axis=1) <= 3.0 + 1e-9)
    precision, recall = tot[0] / tot[1], tot[0] / tot[2]
    # measured: 98.1 % / 90.0 % (12 other seeds: 98.2 % / 90.2 %); wrong lines 0.7 % of line events
    assert precision >= 0.975 and recall >= 0.88, (precision, recall)
    assert wrong <= 0.012 * tot[2], wrong / tot[2]
    assert ambiguous_near == ambiguous  # every ambiguous line event has a second segment within its gate


def test_compiled_assignment_equals_brute_force():
    """The grid, its quick line-distance rejection and the two-nearest search equal a dense computation of
    every event's distance to every interpolated segment (fast motion: many knots)."""
    from eventgeom.frontend import _associate

    for seed, kind, speed in ((50, "3d", 1000.0), (54, "planar", 1000.0)):
        _, m, _, s, pose, vel = _window(seed, kind, n_lines=12, speed=speed, half=0.002)
        ev = s.events
        a = frontend.associate(ev, CAM, m, pose, vel, t0=T_MID, polarity=False)
        K = a.counts["knots"]
        assert K > 3
        ta, tb = ev.t[0], ev.t[-1]
        A, B, valid = frontend.project_segments(m, CAM, pose, vel, T_MID, np.linspace(ta, tb, K), 1e-3)
        q = (ev.t - ta) * (K - 1) / (tb - ta)
        k = np.clip(q.astype(int), 0, K - 2)
        f = np.clip(q - k, 0, 1)[:, None, None]
        Ae, Be = (1 - f) * A[k] + f * A[k + 1], (1 - f) * B[k] + f * B[k + 1]  # (N, L, 2)
        uv = frontend.pixel_table(CAM).uv[ev.y.astype(np.int64) * CAM.width + ev.x]
        d = Be - Ae
        w = uv[:, None] - Ae
        t = np.clip(np.sum(w * d, -1) / np.maximum(np.sum(d * d, -1), 1e-300), 0, 1)
        dist = np.linalg.norm(w - t[..., None] * d, axis=-1)
        dist[~(valid[k] & valid[k + 1])] = np.inf
        dist[dist > a.gate[k]] = np.inf
        order = np.argsort(dist, axis=1)
        d1, d2 = np.take_along_axis(dist, order[:, :2], 1).T
        l1 = np.where(np.isfinite(d1), order[:, 0], -1)
        # the same decision from the dense distances: nearest, unless a second is nearly as likely
        with np.errstate(invalid="ignore"):
            amb = np.isfinite(d2) & ((d2 ** 2 - d1 ** 2) / 2 < np.log(5.0))
        ref = np.where(amb, -1, l1)
        assert np.array_equal(ref, a.label), np.mean(ref == a.label)
        assert np.allclose(a.distance[np.isfinite(d1)], d1[np.isfinite(d1)], atol=1e-9)
    assert _associate.MAX_KNOTS >= K


def test_likelihood_ambiguity_test():
    cam, m = _two_segment_scene()  # verticals at u = 369.5 and 375.5 (6 px apart)
    u = np.array([371, 372, 373, 370])
    ev = EventArray(np.linspace(0, 1e-3, u.size), u, np.full(u.size, 200), np.zeros(u.size, np.int8))

    def run(**kw):
        return frontend.associate(ev, cam, m, Pose.identity(), Velocity.zero(), t0=0.0, gate_px=5.0, polarity=False,
                                  **kw)
    a = run()
    # d = (1.5, 4.5): log-odds 9 (a distance ratio of 0.33); (2.5, 3.5): 3; (3.5, 2.5): 3 for the other; (0.5, 5.5)
    assert a.label.tolist() == [1, 1, 2, 1] and np.all(a.status == frontend.STATUS_ASSIGNED)
    b = run(ambiguity_odds=50.0)  # ln 50 = 3.9: the two middle events are ambiguous
    assert b.label.tolist() == [1, -1, -1, 1] and b.status[1] == b.status[2] == frontend.STATUS_AMBIGUOUS
    c = run(noise_px=2.0)  # a noisier sensor: the same distances say less
    assert c.label.tolist() == [1, -1, -1, 1]
    assert run(ambiguity_ratio=0.3).label.tolist() == [-1, -1, -1, 1]  # the scale-free ratio test on top
    for bad in ({"ambiguity_odds": 0.5}, {"noise_px": 0.0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            run(**bad)


def test_segments_leaving_the_view_at_an_absolute_clock():
    """A fast pan (constant velocity, 1000 deg/s over 40 ms) moves segments out of the image and others
    in; timestamps on a Unix-like clock (1.7e9 s)."""
    T0 = 1.7e9
    tot = np.zeros(3)
    changed = 0
    for seed in (0, 1):
        rng = np.random.default_rng(seed)
        m = random_line_map(rng, 8, "3d")
        pose = random_trajectory(rng, 0.1, 10.0, look_at=m, t0=0.0).pose_at(0.05)
        vel = Velocity(np.array([0.0, np.radians(1000.0), 0.0]), np.zeros(3))
        tr = constant_velocity_trajectory(pose, vel, 0.04, t0=T0)
        s = event_stream(rng, m, tr, CAM, t_start=T0, t_end=T0 + 0.04, pixel_noise=1.0, clutter_fraction=0.2,
                         threshold_px=4.0)
        a = frontend.associate(s.events, CAM, m, pose, vel, t0=T0)
        tot += _scores(a, s)
        A, B, _ = frontend.project_segments(m, CAM, pose, vel, T0, np.array([T0, T0 + 0.04]), 1e-3)
        box = np.array([CAM.width, CAM.height])
        inside = np.all((A > 0) & (A < box), -1) & np.all((B > 0) & (B < box), -1)  # (2, L) wholly in view
        changed += np.count_nonzero(inside[0] != inside[1])
        assert np.all(np.abs(frontend.process_window(s.events, CAM, m, pose, vel, t0=T0)[0].event_time - T0 - 0.02)
                      <= 0.02 + 1e-6)
    assert changed >= 4  # segments did leave (or enter) the view during the windows
    # measured: 99.5 % / 96.8 %
    assert tot[0] / tot[1] >= 0.99 and tot[0] / tot[2] >= 0.95, tot


def test_occlusion_and_heavy_clutter():
    rng = np.random.default_rng(7)
    m = random_line_map(rng, 8, "3d")
    tr = random_trajectory(rng, 0.1, 200.0, look_at=m, t0=T_START)
    a_, b_ = T_MID - 0.005, T_MID + 0.005
    occ = [(0, a_, T_MID), (2, T_START, T_START + 0.1)]  # line 0 hidden in the first half, line 2 throughout
    s = event_stream(rng, m, tr, CAM, t_start=a_, t_end=b_, pixel_noise=1.0, clutter_fraction=0.5, occlusions=occ)
    a = frontend.associate(s.events, CAM, m, tr.pose_at(T_MID), tr.velocity_at(T_MID, smoothing=1e-3), t0=T_MID)
    first = s.events.t < T_MID
    n0_hidden, n0_seen = np.count_nonzero((a.label == 0) & first), np.count_nonzero((a.label == 0) & ~first)
    # while hidden only clutter inside its gate (measured 8 events hidden, 1431 seen; line 2: 0.2 %)
    assert n0_seen > 50 and n0_hidden <= 0.02 * n0_seen
    assert np.count_nonzero(a.label == 2) <= 0.005 * np.count_nonzero(a.label >= 0)
    clutter = s.kind == KIND_CLUTTER
    # half of the events are clutter: ~1-2 % of them fall inside a gate with the segment's polarity (measured 1.2 %)
    assert np.mean(a.label[clutter] >= 0) < 0.025
    tp, got, n_line = _scores(a, s)
    assert tp / n_line >= 0.94 and tp / got >= 0.975, (tp / got, tp / n_line)  # measured 96.4 % / 98.6 %


def test_plane_fits_reject_outliers():
    """The compiled slice fit: Tukey IRLS then TLS on the inliers equals the smallest eigenvector of the
    inliers' scatter; gross outliers are flagged, not fitted."""
    from eventgeom.frontend import _kernels

    rng = np.random.default_rng(3)
    n_true = np.array([0.3, -0.8, 0.2])
    n_true /= np.linalg.norm(n_true)
    starts, hs = [0], []
    for k in (60, 200, 1500):  # the last beyond the IRLS sample (256): robust weights from a subsample
        xy = rng.uniform(-0.3, 0.3, (k, 2))
        # points on the plane n . (x, y, 1) = 0 plus 1 px noise at f = 500, then 20 % outliers
        y = -(n_true[0] * xy[:, 0] + n_true[2]) / n_true[1] + rng.normal(0, 1 / 500, k)
        h = np.stack([xy[:, 0], y, np.ones(k)], 1)
        out = rng.random(k) < 0.2
        h[out, 1] += rng.uniform(0.02, 0.1, out.sum()) * rng.choice([-1, 1], out.sum())
        hs.append(h)
        starts.append(starts[-1] + k)
    h = np.concatenate(hs)
    n, sig, C, tm, l1, l2, cnt, inl = _kernels.fit_slices(h, np.linspace(0, 1, len(h)), np.array(starts), 3, 4.685,
                                                          2.5, 0.3 / 500)
    for s in range(3):
        sl = slice(starts[s], starts[s + 1])
        hi = h[sl][inl[sl]]
        hn = hi / np.linalg.norm(hi, axis=1, keepdims=True)
        ref = np.linalg.eigh(hn.T @ hn)[1][:, 0]
        assert abs(abs(ref @ n[s]) - 1) < 1e-12
        assert np.degrees(np.arccos(min(abs(n[s] @ n_true), 1.0))) < 0.1  # measured 0.012-0.017 deg
        k = starts[s + 1] - starts[s]
        assert inl[sl].sum() == cnt[s] and 0.75 * k <= cnt[s] <= 0.85 * k  # 20 % outliers, 1 % of inliers cut
        assert 0.7 / 500 < sig[s] < 1.1 / 500  # 1 px along y, times |n_y| = 0.93, trimmed: measured 0.87-0.93 px


def _two_segment_scene():
    """A camera at the origin looking down +z and segments at depth 2 (1 m = 250 px)."""
    cam = PinholeCamera.from_params(500.0, 500.0, 319.5, 239.5, 640, 480)
    seg = np.array([[[-0.4, 0.0, 2.0], [0.0, 0.0, 2.0]],          # horizontal, u in [219.5, 319.5] at v = 239.5
                    [[0.2, -0.3, 2.0], [0.2, 0.3, 2.0]],          # vertical at u = 369.5
                    [[0.224, -0.3, 2.0], [0.224, 0.3, 2.0]],      # vertical at u = 375.5 (6 px from the last)
                    [[-0.5, 0.35, 2.0], [0.5, 0.35, 2.0]]])       # far away horizontal (v = 327)
    return cam, LineMap(seg)


def test_finite_extent_and_ambiguity():
    cam, m = _two_segment_scene()
    u = np.array([250, 300, 319, 330, 345, 372, 368, 379, 500])
    v = np.array([240, 239, 240, 240, 240, 200, 200, 200, 100])
    ev = EventArray(np.linspace(0, 1e-3, u.size), u, v, np.zeros(u.size, np.int8))
    a = frontend.associate(ev, cam, m, Pose.identity(), Velocity.zero(), t0=0.0, gate_px=4.0, ambiguity_ratio=0.5,
                           polarity=False)
    # on segment 0; beyond its end by 10.5 px and 25.5 px (on its infinite line: still not assigned);
    # 2.5 px and 3.5 px from the two close verticals (ratio 0.71 > 0.5): ambiguous;
    # near one of them only: assigned; nowhere: clutter
    assert a.label[:3].tolist() == [0, 0, 0]
    assert a.label[3] == -1 and a.label[4] == -1 and a.status[3] == frontend.STATUS_CLUTTER
    assert a.status[5] == frontend.STATUS_AMBIGUOUS and a.label[5] == -1
    assert a.label[6] == 1 and a.label[7] == 2
    assert a.status[8] == frontend.STATUS_CLUTTER
    assert np.allclose(a.distance[:3], [0.5, 0.5, 0.5], atol=1e-9)


def _true_normals(m, tr, obs):
    R, t = tr.poses_at(obs.slice_time)
    L = m.lines
    d, mo = L.d[obs.slice_line], L.m[obs.slice_line]
    mc = np.einsum("sij,sj->si", R, mo) + np.cross(t, np.einsum("sij,sj->si", R, d))
    return mc / np.linalg.norm(mc, axis=1, keepdims=True)


@pytest.mark.parametrize("seed, kind", [(20, "3d"), (21, "planar")])
def test_event_planes_observations_and_pose(seed, kind):
    _, m, tr, s, pose, vel = _window(seed, kind, speed=50.0)
    obs, rep = frontend.process_window(s.events, CAM, m, pose, vel, t0=T_MID)
    assert rep.ok and rep.counts["lines"] >= 6 and obs.n_slices == rep.counts["slices"]
    assert obs.t0 == T_MID and np.all(np.abs(obs.event_time - T_MID) <= 0.005 + 1e-12)
    # events in the Observations: their own times, bearings from their pixels
    assert np.all(np.diff(obs.event_time[obs.event_slice == 0]) >= 0)
    n_true = _true_normals(m, tr, obs)
    ang = np.arccos(np.clip(np.abs(np.sum(n_true * obs.slice_normal, 1)), 0, 1))
    std = np.sqrt(np.trace(rep.slice_cov, axis1=1, axis2=2))  # first-order std of the normal's direction (rad)
    # errors consistent with the predicted std: a 2-dof error / its rms std is rarely beyond 3, with a
    # floor for the model's own error (the plane of a moving edge, pixel quantisation): 0.05 deg
    assert np.all(ang <= 4 * std + np.radians(0.05)), np.degrees(ang / std)
    assert np.median(ang / std) < 2.0
    P = abs_pol(m.lines, obs.window(0), refine=True)[0]
    assert np.degrees(np.linalg.norm(so3_log(P.R @ pose.R.T))) < 0.5
    assert np.linalg.norm(P.center - pose.center) < 0.02  # about 1.5 % of the distance to the map (1.5)


def test_time_slices_and_dropped_slices():
    _, m, _, s, pose, vel = _window(30, "3d")
    obs1, rep1 = frontend.process_window(s.events, CAM, m, pose, vel, t0=T_MID)
    obs2, rep2 = frontend.process_window(s.events, CAM, m, pose, vel, t0=T_MID, slice_duration=0.0025)
    assert obs2.n_slices > obs1.n_slices and set(obs2.lines_used) <= set(obs1.lines_used)
    for k in np.unique(obs2.slice_line):
        t = obs2.slice_time[obs2.slice_line == k]
        assert np.all(np.diff(np.sort(t)) > 0.001)  # one slice per 2.5 ms bin
    obs3, rep3 = frontend.process_window(s.events, CAM, m, pose, vel, t0=T_MID,
                                         slice_options={"min_events": 10 ** 6})
    assert obs3.n_slices == 0 and rep3.counts["dropped_few"] >= rep1.counts["slices"] and not rep3.ok
    # 10 ns slices: ~8e6 (line, bin) keys for ~1e4 events; a few events per slice, all dropped, flagged
    obs4, rep4 = frontend.process_window(s.events, CAM, m, pose, vel, t0=T_MID, slice_duration=1e-8)
    assert obs4.n_slices == 0 and not rep4.ok and rep4.counts["dropped_few"] >= 0.5 * rep1.counts["inliers"]


def test_bad_input():
    _, m, _, s, pose, vel = _window(40, "3d", clutter=0.0)
    ev = s.events
    perm = np.random.default_rng(1).permutation(len(ev))
    with pytest.raises(ValueError, match="sorted"):
        frontend.associate(ev.select(perm), CAM, m, pose, vel)
    bad = EventArray(ev.t, np.where(np.arange(len(ev)) == 3, 700, ev.x), ev.y, ev.p)
    with pytest.raises(ValueError, match="events.x"):
        frontend.process_window(bad, CAM, m, pose, vel)
    # an empty window: flagged, no crash
    obs, rep = frontend.process_window(EventArray.empty(), CAM, m, pose, vel, t0=T_MID)
    assert obs.n_slices == 0 and not rep.ok and "no events" in rep.reasons[0]
    # a map of two lines
    with pytest.raises(DegenerateError, match=">= 3"):
        frontend.process_window(ev, CAM, m.subset([0, 1]), pose, vel)
    # map in mm, pose in m: nothing projects into the image -> flagged, nothing used
    mm = LineMap(m.segments * 1000.0)
    obs, rep = frontend.process_window(ev, CAM, mm, pose, vel, t0=T_MID)
    assert not rep.ok and rep.counts["visible_segments"] == 0 and "units" in rep.reasons[0]
    assert obs.n_slices == 0 and rep.counts["assigned"] == 0
    with pytest.raises(ValueError, match="covariance"):
        frontend.associate(ev, CAM, m, pose, vel, covariance=np.eye(5))
    with pytest.raises(ValueError, match="sensor"):
        frontend.associate(ev, PinholeCamera(CAM.K), m, pose, vel)
