"""Raw-event simulator: events on their segments at their own time, rates, noise, clutter, hot pixels,
refractory period, occlusion, visibility, labels; trajectory and map generators."""

import numpy as np
import pytest

from eventgeom import PinholeCamera, Pose, Velocity
from eventgeom.geometry import so3_exp
from eventgeom.linemap import LineMap
from eventgeom.simulate import (
    KIND_CLUTTER,
    KIND_HOT,
    KIND_LINE,
    constant_velocity_trajectory,
    event_stream,
    random_line_map,
    random_occlusions,
    random_trajectory,
    reference_camera,
)

DISTORTED = PinholeCamera.from_params(200.0, 201.0, 121.0, 88.0, 240, 180, dist=(-0.3, 0.1, 1e-3, -1e-3, 0.0))


def _scene(rng, kind="3d", speed=200.0, duration=0.05, n_lines=15):
    m = random_line_map(rng, n_lines, kind)
    tr = random_trajectory(rng, duration, speed, look_at=m, distance=1.5, t0=rng.uniform(0, 1e4))
    return m, tr


def _true_points_camera(stream, m, tr):
    """Camera-frame points of the line events from the trajectory's own poses at t_true."""
    line = stream.is_line
    i = stream.line_index[line]
    P, Q = m.endpoints
    X = P[i] + stream.segment_param[line, None] * (Q[i] - P[i])
    R, t = tr.poses_at(stream.t_true[line])
    return np.einsum("nij,nj->ni", R, X) + t


@pytest.mark.parametrize("seed, kind, speed, camera", [
    (0, "3d", 50.0, "ref"), (1, "planar", 50.0, "ref"), (2, "3d", 1000.0, "ref"), (3, "planar", 1000.0, "ref"),
    (4, "3d", 300.0, "dist"), (5, "planar", 300.0, "dist"), (6, "3d", 1000.0, "dist"), (7, "planar", 10.0, "ref")])
def test_noise_free_events_lie_on_their_segment(seed, kind, speed, camera):
    rng = np.random.default_rng(seed)
    cam = reference_camera() if camera == "ref" else DISTORTED
    m, tr = _scene(rng, kind, speed, duration=0.2 if speed < 100 else 0.02)
    s = event_stream(rng, m, tr, cam, threshold_px=4.0 if camera == "ref" else 1.0)  # ~1e4-1e5 events
    line = s.is_line
    assert line.sum() > 500 and np.all(line)
    Xc = _true_points_camera(s, m, tr)
    assert np.all(Xc[:, 2] > 0)
    # the bearing is the projection of P + s (Q - P) at t_true (so on the projected segment, finite extent)
    h = Xc / Xc[:, 2:3]
    err_px = cam.fx * np.abs(h - s.bearing_true[line]).max()
    assert err_px < 1e-9
    # and on the image line m_c = R m + [t]x R d of its Plücker line at that time
    R, t = tr.poses_at(s.t_true[line])
    L = m.lines
    d_c = np.einsum("nij,nj->ni", R, L.d[s.line_index[line]])
    m_c = np.einsum("nij,nj->ni", R, L.m[s.line_index[line]]) + np.cross(t, d_c)
    dist = np.abs(np.sum(s.bearing_true[line] * m_c, 1)) / np.linalg.norm(m_c[:, :2], axis=1)
    assert cam.fx * dist.max() < 1e-9
    assert np.all((s.segment_param >= 0) & (s.segment_param <= 1))
    # sensor pixels: the distorted projection, rounded (no noise asked)
    np.testing.assert_allclose(s.uv_true, cam.normalized_to_pixels(s.bearing_true[:, :2]), atol=1e-9)
    np.testing.assert_array_equal(s.uv, s.uv_true)
    np.testing.assert_array_equal(s.events.x, np.rint(s.uv[:, 0]))
    np.testing.assert_array_equal(s.events.y, np.rint(s.uv[:, 1]))
    np.testing.assert_array_equal(s.events.t, s.t_true)
    # both polarities occur (random contrasts, a shaking camera)
    assert 0.05 < s.events.p.mean() < 0.95


@pytest.mark.parametrize("seed", range(3))
def test_pixel_noise_and_time_jitter_are_what_was_added(seed):
    rng = np.random.default_rng(10 + seed)
    m, tr = _scene(rng)
    sigma, jitter = 0.7, 2e-5
    s = event_stream(rng, m, tr, reference_camera(), pixel_noise=sigma, time_jitter=jitter)
    n = len(s)
    d = s.uv - s.uv_true
    # the std estimate of n Gaussian samples has relative error ~ 1/sqrt(2n); 6 of them
    assert n > 5000
    assert abs(d.std() / sigma - 1) < 6 / np.sqrt(2 * d.size)
    assert abs(d.mean()) < 6 * sigma / np.sqrt(d.size)
    dt = s.events.t - s.t_true
    inner = (s.t_true > tr.time_range[0] + 5 * jitter) & (s.t_true < tr.time_range[1] - 5 * jitter)
    assert abs(dt[inner].std() / jitter - 1) < 6 / np.sqrt(2 * inner.sum())
    np.testing.assert_array_equal(s.events.x, np.rint(s.uv[:, 0]))
    assert np.all(np.diff(s.events.t) >= 0)


@pytest.mark.parametrize("seed, frac", [(0, 0.05), (1, 0.2), (2, 0.5), (3, 0.2)])
def test_clutter_fraction(seed, frac):
    rng = np.random.default_rng(20 + seed)
    m, tr = _scene(rng, "planar" if seed % 2 else "3d")
    s = event_stream(rng, m, tr, reference_camera(), clutter_fraction=frac, pixel_noise=1.0)
    n = len(s)
    got = np.mean(s.kind == KIND_CLUTTER)
    # a few events per clutter/line total fall off the sensor; sampling error of a fraction ~ sqrt(f(1-f)/n)
    assert abs(got - frac) < 5 * np.sqrt(frac * (1 - frac) / n) + 1e-3
    cl = s.kind == KIND_CLUTTER
    assert np.all(s.line_id[cl] == -1) and np.all(np.isnan(s.segment_param[cl]))
    # uniform over the sensor: each image half holds about half of them
    assert abs(np.mean(s.events.x[cl] < 320) - 0.5) < 5 * 0.5 / np.sqrt(cl.sum())


def test_clutter_rate_and_hot_pixels():
    rng = np.random.default_rng(30)
    m, tr = _scene(rng)
    dur = tr.time_range[1] - tr.time_range[0]
    s = event_stream(rng, m, tr, reference_camera(), clutter_rate=2e6, hot_pixels=4, hot_pixel_rate=5e3)
    n_cl = np.sum(s.kind == KIND_CLUTTER)
    assert abs(n_cl - 2e6 * dur) < 5 * np.sqrt(2e6 * dur)
    hot = s.kind == KIND_HOT
    pix = s.events.y[hot] * 640 + s.events.x[hot]
    u = np.unique(pix)
    assert u.size == 4
    for q in u:  # one polarity per hot pixel, Poisson count
        sel = pix == q
        assert np.unique(s.events.p[hot][sel]).size == 1
        assert abs(sel.sum() - 5e3 * dur) < 5 * np.sqrt(5e3 * dur)
    assert s.counts["hot"] == hot.sum()


@pytest.mark.parametrize("seed", range(3))
def test_still_camera_gives_no_line_events(seed):
    rng = np.random.default_rng(40 + seed)
    m = random_line_map(rng, 20, "3d")
    tr = random_trajectory(rng, 0.05, 100.0, look_at=m, distance=1.5)
    still = constant_velocity_trajectory(tr.pose_at(0.0), Velocity(np.zeros(3), np.zeros(3)), 0.2)
    s = event_stream(rng, m, still, reference_camera(), clutter_rate=1e4)
    assert np.sum(s.is_line) == 0 and np.sum(s.kind == KIND_CLUTTER) > 1000
    moving = constant_velocity_trajectory(tr.pose_at(0.0), Velocity(np.radians([0, 2.0, 0]), np.zeros(3)), 0.2)
    assert np.sum(event_stream(rng, m, moving, reference_camera()).is_line) > 1000  # 2 deg/s suffices


@pytest.mark.parametrize("seed", range(4))
def test_rate_doubles_when_speed_doubles(seed):
    """The same path at twice the speed: the same expected count in half the time (twice the rate)."""
    rng = np.random.default_rng(50 + seed)
    m = random_line_map(rng, 20, "planar" if seed % 2 else "3d")
    pose = random_trajectory(rng, 0.05, 100.0, look_at=m, distance=1.5).pose_at(0.0)
    w = rng.normal(size=3)
    w *= np.radians(60.0) / np.linalg.norm(w)
    v = rng.normal(size=3) * 0.1
    T = 0.05
    counts = []
    for k in (1.0, 2.0):
        tr = constant_velocity_trajectory(pose, Velocity(k * w, k * v), T / k, sample_rate=2000 * k)
        counts.append(np.sum(event_stream(rng, m, tr, reference_camera(), dt=2.5e-4 / k).is_line))
    n1, n2 = counts
    rate_ratio = (n2 / (T / 2)) / (n1 / T)
    assert n1 > 2000
    assert abs(rate_ratio - 2.0) < 2.0 * 5 * np.sqrt(1 / n1 + 1 / n2)


def test_polarity_follows_motion_sign_and_contrast():
    rng = np.random.default_rng(60)
    # one vertical segment 1 m ahead, camera translating along x: pure normal motion
    m = LineMap(np.array([[[0.0, -0.2, 1.0], [0.0, 0.2, 1.0]]]))
    cam = reference_camera()
    ps = {}
    for c in (1.0, -1.0):
        for sgn in (1.0, -1.0):
            tr = constant_velocity_trajectory(Pose.identity(), Velocity(np.zeros(3), [sgn * 0.5, 0, 0]), 0.05)
            s = event_stream(rng, m, tr, cam, contrast=[c])
            assert len(s) > 1000
            ps[c, sgn] = np.unique(s.events.p)
            assert ps[c, sgn].size == 1
    assert ps[1.0, 1.0] != ps[-1.0, 1.0] and ps[1.0, 1.0] != ps[1.0, -1.0] and ps[1.0, 1.0] == ps[-1.0, -1.0]


@pytest.mark.parametrize("seed", range(3))
def test_refractory_period_respected_per_pixel(seed):
    rng = np.random.default_rng(70 + seed)
    m, tr = _scene(rng, speed=500.0, duration=0.03)
    r = 2e-3
    s = event_stream(rng, m, tr, reference_camera(), refractory=r, hot_pixels=3, hot_pixel_rate=5e4,
                     clutter_fraction=0.1, pixel_noise=0.5, time_jitter=1e-5)
    assert s.counts["refractory"] > 100  # the dead time removed something
    pix = s.events.y.astype(np.int64) * 640 + s.events.x
    order = np.lexsort((s.events.t, pix))
    same = np.diff(pix[order]) == 0
    gaps = np.diff(s.events.t[order])[same]
    assert gaps.size > 0 and gaps.min() >= r * (1 - 1e-12)
    # without the dead time, some pixels fire faster than that
    s0 = event_stream(np.random.default_rng(70 + seed), m, tr, reference_camera(), hot_pixels=3,
                      hot_pixel_rate=5e4)
    pix0 = s0.events.y.astype(np.int64) * 640 + s0.events.x
    o0 = np.lexsort((s0.events.t, pix0))
    assert np.diff(s0.events.t[o0])[np.diff(pix0[o0]) == 0].min() < r


@pytest.mark.parametrize("seed", range(3))
def test_occluded_segment_is_silent_while_hidden(seed):
    rng = np.random.default_rng(80 + seed)
    m, tr = _scene(rng, duration=0.06)
    t0, t1 = tr.time_range
    base = event_stream(np.random.default_rng(1), m, tr, reference_camera())
    busy = np.bincount(base.line_index[base.is_line], minlength=len(m))
    lid = int(m.ids[np.argmax(busy)])
    a, b = t0 + 0.02, t0 + 0.04
    s = event_stream(np.random.default_rng(1), m, tr, reference_camera(), occlusions=[(lid, a, b)],
                     clutter_fraction=0.1)
    mine = s.line_id == lid
    assert not np.any(mine & (s.t_true >= a) & (s.t_true < b))
    assert np.any(mine & (s.t_true < a)) or np.any(mine & (s.t_true >= b))
    assert np.any((base.line_id == lid) & (base.t_true >= a) & (base.t_true < b))
    assert s.counts["occluded"] > 0
    occ = random_occlusions(rng, m, t0, t1, 3, 0.01)
    s2 = event_stream(rng, m, tr, reference_camera(), occlusions=occ)
    for i, u, w in occ:
        assert not np.any((s2.line_id == i) & (s2.t_true >= u) & (s2.t_true < w))
    with pytest.raises(ValueError, match="not in the map"):
        event_stream(rng, m, tr, reference_camera(), occlusions=[(12345, a, b)])


@pytest.mark.parametrize("seed, cam", [(0, "ref"), (1, "dist"), (2, "ref"), (3, "dist")])
def test_segments_leaving_the_view_and_behind_the_camera(seed, cam):
    rng = np.random.default_rng(90 + seed)
    camera = reference_camera() if cam == "ref" else DISTORTED
    # long segments around a close camera: most cross the image border, some pass behind the camera
    m = random_line_map(rng, 25, "3d", size=4.0, world_offset=0.0)
    tr = random_trajectory(rng, 0.03, 400.0, look_at=m, distance=0.8, max_angle_deg=30.0)
    s = event_stream(rng, m, tr, camera, pixel_noise=1.0, threshold_px=2.0)
    W, H = camera.width, camera.height
    assert len(s) > 1000
    assert np.all((s.events.x >= 0) & (s.events.x < W) & (s.events.y >= 0) & (s.events.y < H))
    assert np.all(camera.in_image(s.uv_true))
    Xc = _true_points_camera(s, m, tr)
    assert np.all(Xc[:, 2] >= 0.01)
    # segments seen only in part: an endpoint outside the view at an event's time
    i = s.line_index[s.is_line]
    R, t = tr.poses_at(s.t_true[s.is_line])
    ends = np.einsum("nij,nkj->nki", R, m.segments[i]) + t[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv_end = camera.project(ends, distort=False)
    partial = (ends[..., 2] <= 0).any(1) | ~camera.without_distortion().in_image(uv_end).all(1)
    assert partial.mean() > 0.2


def test_labels_times_and_counts_consistent():
    rng = np.random.default_rng(100)
    m0, tr = _scene(rng)
    m = LineMap(m0.segments, ids=rng.permutation(1000)[: len(m0)] + 17)
    s = event_stream(rng, m, tr, reference_camera(), clutter_fraction=0.2, hot_pixels=2, pixel_noise=1.0,
                     refractory=1e-4)
    assert np.all(np.diff(s.events.t) >= 0)
    line = s.kind == KIND_LINE
    np.testing.assert_array_equal(s.line_id[line], m.ids[s.line_index[line]])
    assert np.all(s.line_id[~line] == -1) and np.all(s.line_index[~line] == -1)
    assert set(np.unique(s.kind)) == {KIND_LINE, KIND_CLUTTER, KIND_HOT}
    assert np.all(np.isfinite(s.segment_param[line])) and np.all(np.isnan(s.segment_param[~line]))
    c = s.counts
    assert len(s) == c["line"] + c["clutter"] + c["hot"] - c["refractory"] - c["outside"]
    sub = s.between(tr.time_range[0] + 0.01, tr.time_range[0] + 0.02)
    assert np.all((sub.events.t >= tr.time_range[0] + 0.01) & (sub.events.t < tr.time_range[0] + 0.02))
    assert 0 < len(sub) < len(s)
    np.testing.assert_array_equal(s.select(s.is_line).line_id, s.line_id[line])


@pytest.mark.parametrize("seed, speed", [(0, 5.0), (1, 100.0), (2, 1000.0)])
def test_random_trajectory(seed, speed):
    rng = np.random.default_rng(110 + seed)
    m = random_line_map(rng, 10, "planar")
    tr = random_trajectory(rng, 0.5, speed, look_at=m, distance=2.0, max_angle_deg=10.0, t0=100.0)
    assert tr.time_range == (100.0, 100.5)
    q = tr.quats_xyzw
    # peak angular speed of the SLERP interpolation, from consecutive samples
    ang = 2 * np.arccos(np.clip(np.abs(np.sum(q[1:] * q[:-1], 1)), 0, 1))
    peak = np.degrees(np.max(ang / np.diff(tr.times)))
    assert abs(peak / speed - 1) < 5e-3
    # the camera looks at the map: its centroid stays within the rotation amplitude of the optical axis
    R, t = tr.poses_at(tr.times)
    c = np.einsum("nij,j->ni", R, m.centroid()) + t
    off_axis = np.degrees(np.arccos(c[:, 2] / np.linalg.norm(c, axis=1)))
    assert off_axis.max() < 40.0
    assert np.all(np.abs(np.linalg.norm(c, axis=1) - 2.0) < 0.3)


def test_constant_velocity_trajectory_matches_the_model():
    rng = np.random.default_rng(120)
    pose = Pose(so3_exp(rng.normal(size=3)), rng.normal(size=3))
    vel = Velocity(rng.normal(size=3), rng.normal(size=3))
    tr = constant_velocity_trajectory(pose, vel, 0.1, t0=5.0, sample_rate=2000.0)
    ts = 5.0 + np.sort(rng.uniform(0, 0.1, 50))
    R, t = tr.poses_at(ts)
    R2, t2 = pose.at_times(ts, vel, t0=5.0)
    np.testing.assert_allclose(R, R2, atol=1e-12)
    np.testing.assert_allclose(t, t2, atol=1e-6)  # linear centre between samples: O(|w||v| dt^2)


@pytest.mark.parametrize("seed", range(3))
def test_random_line_map(seed):
    rng = np.random.default_rng(130 + seed)
    p = random_line_map(rng, 30, "planar", size=2.0)
    assert p.is_planar(1e-9) and p.meta["kind"] == "planar" and len(p) == 30
    q = random_line_map(rng, 30, "3d", size=2.0)
    assert not q.is_planar(0.1)
    assert p.lengths().min() >= 0.25 - 1e-12 and q.lengths().min() >= 0.25 - 1e-12
    assert abs(np.linalg.norm(q.centroid()) - 5.0) < 1.0  # placed away from the world origin
    noisy = random_line_map(rng, 30, "planar", off_plane=1e-3)
    assert 3e-4 < noisy.plane().rms < 3e-3


def test_bad_arguments():
    rng = np.random.default_rng(140)
    m, tr = _scene(rng)
    cam = reference_camera()
    t0, t1 = tr.time_range
    with pytest.raises(ValueError, match="width and a height"):
        event_stream(rng, m, tr, PinholeCamera.from_params(800, 800, 320, 240))
    with pytest.raises(ValueError, match="trajectory's range"):
        event_stream(rng, m, tr, cam, t_start=t0 - 1.0)
    with pytest.raises(ValueError, match="not both"):
        event_stream(rng, m, tr, cam, clutter_fraction=0.1, clutter_rate=10.0)
    with pytest.raises(ValueError, match="clutter_fraction"):
        event_stream(rng, m, tr, cam, clutter_fraction=1.0)
    with pytest.raises(ValueError, match="contrast"):
        event_stream(rng, m, tr, cam, contrast=np.zeros(len(m)))
    with pytest.raises(ValueError, match="pixel_noise"):
        event_stream(rng, m, tr, cam, pixel_noise=-1.0)
    with pytest.raises(ValueError, match="max_events"):
        event_stream(rng, m, tr, cam, max_events=10)
    with pytest.raises(ValueError, match="trajectory must be"):
        event_stream(rng, m, None, cam)
    with pytest.raises(ValueError, match="max_speed_deg_s"):
        random_trajectory(rng, 1.0, 0.0)
    with pytest.raises(ValueError, match="kind"):
        random_line_map(rng, 5, "sphere")


@pytest.mark.parametrize("seed, threshold", [(0, 1.0), (1, 0.5), (2, 2.0)])
def test_rate_is_length_times_normal_speed_over_threshold(seed, threshold):
    """A fronto-parallel segment translating across itself: rate = length_px |v_n| / threshold_px."""
    rng = np.random.default_rng(150 + seed)
    Z, half, v = rng.uniform(0.8, 1.5), 0.1, rng.uniform(0.2, 0.6)
    m = LineMap(np.array([[[-half, 0.0, Z], [half, 0.0, Z]]]))
    cam = reference_camera()
    T = 0.05
    tr = constant_velocity_trajectory(Pose.identity(), Velocity(np.zeros(3), [0.0, v, 0.0]), T)
    s = event_stream(rng, m, tr, cam, threshold_px=threshold, contrast=[1.0])
    expected = (cam.fx * 2 * half / Z) * (cam.fy * v / Z) * T / threshold
    assert abs(len(s) - expected) < 5 * np.sqrt(expected)
    # moving down (+v in the image): the left side of P -> Q (+x) is the upper one; one polarity only
    assert np.unique(s.events.p).size == 1


def test_contrast_from_the_map_column():
    rng = np.random.default_rng(160)
    seg = np.array([[[-0.1, 0.0, 1.0], [0.1, 0.0, 1.0]], [[-0.1, 0.1, 1.0], [0.1, 0.1, 1.0]]])
    tr = constant_velocity_trajectory(Pose.identity(), Velocity(np.zeros(3), [0.0, 0.3, 0.0]), 0.03)
    m = LineMap(seg, ids=[4, 9], columns={"contrast": np.array([1, -1])})
    s = event_stream(rng, m, tr, reference_camera())
    p4, p9 = np.unique(s.events.p[s.line_id == 4]), np.unique(s.events.p[s.line_id == 9])
    assert p4.size == 1 and p9.size == 1 and p4[0] != p9[0]


def test_committed_wall_map_along_the_recorded_trajectory():
    """The wall map (read as a LineMap) along the recording's ground truth, through its distorted camera."""
    from pathlib import Path

    from eventgeom import dataset_dir
    from eventgeom.io import Trajectory, read_calib
    from eventgeom.paths import DataNotFoundError

    try:
        d = dataset_dir()
    except DataNotFoundError as e:
        pytest.skip(str(e))
    if not (d / "calib.txt").is_file() or not (d / "groundtruth.txt").is_file():
        pytest.skip(f"no calib.txt / groundtruth.txt in {d}")
    cam = read_calib(d / "calib.txt")
    m = LineMap.read(Path(__file__).resolve().parent.parent / "eventgeom" / "data" / "ecd_shapes_rotation_map.txt")
    off = np.array([float(v) for v in m.meta["camera_offset"].split()[:3]])
    tr = Trajectory.from_tum(d / "groundtruth.txt").with_camera_offset(off)
    rng = np.random.default_rng(170)
    for t0 in (5.0, 55.0):  # slow (~40 deg/s) and fast (~370 deg/s) parts of the recording
        s = event_stream(rng, m, tr, cam, t_start=t0, t_end=t0 + 0.05)
        assert len(s) > 1000 and np.unique(s.line_id).size > 20
        Xc = _true_points_camera(s, m, tr)
        err = cam.fx * np.abs(Xc / Xc[:, 2:3] - s.bearing_true).max()
        assert err < 1e-9
        assert np.all((s.events.x >= 0) & (s.events.x < 240) & (s.events.y >= 0) & (s.events.y < 180))


def test_event_windows_behave_as_one_stream():
    from eventgeom.simulate import event_windows, random_hot_pixels

    rng = np.random.default_rng(180)
    m, tr = _scene(rng, speed=300.0, duration=0.06)
    cam = reference_camera()
    r = 1e-3
    wins = list(event_windows(rng, m, tr, cam, 0.007, refractory=r, hot_pixels=3, hot_pixel_rate=2e4,
                              clutter_fraction=0.1))
    assert len(wins) == 9  # 0.06 / 0.007, the last one shorter
    t = np.concatenate([w.events.t for w in wins])
    assert np.all(np.diff(t) >= 0) and t[0] >= tr.time_range[0] and t[-1] <= tr.time_range[1]
    x = np.concatenate([w.events.x for w in wins]).astype(np.int64)
    y = np.concatenate([w.events.y for w in wins]).astype(np.int64)
    pix = y * 640 + x
    o = np.lexsort((t, pix))
    gaps = np.diff(t[o])[np.diff(pix[o]) == 0]
    assert gaps.min() >= r * (1 - 1e-12)  # the dead time holds across window borders
    hot = [set(zip(w.events.x[w.kind == KIND_HOT], w.events.y[w.kind == KIND_HOT])) for w in wins]
    assert all(h == hot[0] for h in hot) and len(hot[0]) == 3  # the same hot pixels in every window
    # as many line events as one call over the whole range (same rates; Poisson error)
    whole = event_stream(rng, m, tr, cam, clutter_fraction=0.1)
    n_w = sum(w.counts["line"] for w in wins)
    n_1 = whole.counts["line"]
    assert abs(n_w - n_1) < 5 * np.sqrt(n_w + n_1)
    fixed = random_hot_pixels(rng, cam, 2)
    s = event_stream(rng, m, tr, cam, hot_pixels=fixed, hot_pixel_rate=1e4)
    hp = s.kind == KIND_HOT
    assert set(zip(s.events.x[hp], s.events.y[hp], s.events.p[hp])) == set(map(tuple, fixed.tolist()))
    with pytest.raises(ValueError, match="hot_pixels"):
        event_stream(rng, m, tr, cam, hot_pixels=[[700, 0, 1]])
    with pytest.raises(ValueError, match="pixel_state"):
        event_stream(rng, m, tr, cam, refractory=r, pixel_state=np.zeros(10))
