"""Tests of the wall map (eventgeom.realdata.wallmap): synthetic planar scenes for the logic, the real
recording (skipped when absent) for the committed map's validation numbers."""

from __future__ import annotations

import argparse
from types import SimpleNamespace

import numpy as np
import pytest

from eventgeom import PinholeCamera, Pose
from eventgeom.errors import DegenerateError
from eventgeom.geometry import so3_exp
from eventgeom.io import Trajectory
from eventgeom.paths import DataNotFoundError, dataset_dir
from eventgeom.realdata import wallmap as wm
from eventgeom.realdata.wallmap import _geom

# camera axes in the world: x_c -> -y_w, y_c -> -z_w, z_c -> +x_w (looking at a wall x ~ 5)
R_WC0 = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
CAM = PinholeCamera.from_params(200.0, 200.0, 120.0, 90.0, 240, 180)


def _plane(rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """A wall facing -x (towards the cameras), tilted by a few degrees, about 0.85 m away."""
    n = np.array([-1.0, 0.0, 0.0]) + rng.uniform(-0.08, 0.08, 3) * np.array([0.0, 1.0, 1.0])
    n /= np.linalg.norm(n)
    X0 = np.array([5.0, 1.5, 1.4])
    return n, float(n @ X0)


def _scene(rng: np.random.Generator, n_frames: int = 12, n_segments: int = 14,
           camera_offset: np.ndarray | None = None) -> SimpleNamespace:
    """Synthetic recording: cameras 0.8-0.9 m from a plane, spread over ~12 cm, true world segments."""
    n, d = _plane(rng)
    times = np.linspace(0.1, 1.2, n_frames)
    poses, true_poses = [], []
    for _ in times:
        p = np.array([4.15, 1.5, 1.4]) + rng.uniform(-0.06, 0.06, 3)
        R_wc = so3_exp(rng.uniform(-0.08, 0.08, 3)) @ R_WC0
        pose = Pose.from_camera_to_world(R_wc, p)
        poses.append(pose)
        off = np.zeros(3) if camera_offset is None else camera_offset
        true_poses.append(Pose(pose.R, pose.t - off))
    # segments: lift pixel segments of the first camera onto the plane
    a = rng.uniform([30, 25], [210, 155], size=(n_segments, 2))
    ang = rng.uniform(0, 2 * np.pi, n_segments)
    b = np.clip(a + rng.uniform(25, 50, (n_segments, 1)) * np.stack([np.cos(ang), np.sin(ang)], 1),
                [15, 15], [225, 165])
    uv = np.stack([a, b], 1)
    P = true_poses[0]
    segs = _geom.lift(CAM.K, P.R[None], P.t[None], uv[None], n, d)[0]
    # frame times are stored so that frame_poses (time + FRAME_POSE_OFFSET) hits the samples
    traj = Trajectory.from_poses(times + wm.FRAME_POSE_OFFSET, poses)
    return SimpleNamespace(camera=CAM, trajectory=traj, image_times=times, image_paths=[],
                           plane=(n, d), segments=segs, true_poses=true_poses, events=None)


def _detections(rng: np.random.Generator, sc: SimpleNamespace, noise: float = 0.15,
                split: bool = False, spurious: int = 0) -> wm.Detections:
    """Project the true segments into every frame (+ pixel noise); optionally split each detection in
    two fragments (as LSD does) and add spurious one-frame segments."""
    frames, uvs = [], []
    for k, P in enumerate(sc.true_poses):
        p = wm.project_points(CAM.K, P.R[None], P.t[None], sc.segments[None])[0]
        vis = _geom.inside(CAM, p, 3.0).all(axis=1)
        p = p[vis] + rng.normal(0.0, noise, p[vis].shape)
        if split:
            m = p[:, 0] + rng.uniform(0.4, 0.6, (p.shape[0], 1)) * (p[:, 1] - p[:, 0])
            p = np.concatenate([np.stack([p[:, 0], m], 1), np.stack([m, p[:, 1]], 1)])
        uvs.append(p)
        frames.append(np.full(p.shape[0], k))
    for _ in range(spurious):
        k = int(rng.integers(len(sc.true_poses)))
        a = rng.uniform([30, 30], [200, 150])
        uvs.append(np.array([[a, a + rng.uniform(15, 30, 2)]]))
        frames.append(np.array([k]))
    return wm.Detections(np.concatenate(frames).astype(np.int64), np.concatenate(uvs))


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(abs(a @ b), -1, 1))))


# ------------------------------------------------------------------------------------ geometry
def test_lift_then_project_round_trip() -> None:
    rng = np.random.default_rng(0)
    sc = _scene(rng, n_frames=3)
    n, d = sc.plane
    R, t = wm.frame_poses(sc, [0, 1, 2])
    uv = rng.uniform([0, 0], [240, 180], size=(3, 7, 2))
    X = _geom.lift(CAM.K, R, t, uv, n, d)
    np.testing.assert_allclose(X @ n, d, atol=1e-9)
    np.testing.assert_allclose(wm.project_points(CAM.K, R, t, X), uv, atol=1e-8)


def test_frame_poses_use_the_offset() -> None:
    rng = np.random.default_rng(1)
    sc = _scene(rng, n_frames=4)
    R, t = wm.frame_poses(sc, [2])
    np.testing.assert_allclose(R[0], sc.true_poses[2].R, atol=1e-9)
    np.testing.assert_allclose(t[0], sc.true_poses[2].t, atol=1e-9)


# ------------------------------------------------------------------------------------ plane
@pytest.mark.parametrize("seed", [2, 3, 4])
def test_estimate_wall_plane_recovers_a_synthetic_plane(seed: int) -> None:
    rng = np.random.default_rng(seed)
    sc = _scene(rng)
    det = _detections(rng, sc, noise=0.15)
    n, d, info = wm.estimate_wall_plane(sc, det=det, min_baseline=0.04, return_info=True)
    n0, d0 = sc.plane
    # 0.15 px noise over ~150 matched segments and 4-12 cm baselines: the plane is known to well
    # under a degree and a few millimetres (a 1 cm depth error is already ~0.3 px of transfer)
    assert _angle_deg(n, n0) < 1.0
    # d is relative to the world origin 5 m away: compare the wall's distance from the cameras
    C = np.mean([P.center for P in sc.true_poses], axis=0)
    assert abs((n @ C - d) - (n0 @ C - d0)) < 0.005
    assert n @ C - d > 0, "normal must point towards the camera side"
    assert info["median_abs_px"] < 0.3


def test_estimate_wall_plane_recovers_a_camera_offset() -> None:
    rng = np.random.default_rng(5)
    delta = np.array([-0.004, 0.012, 0.02])
    sc = _scene(rng, n_frames=14, camera_offset=delta)
    det = _detections(rng, sc, noise=0.1)
    n, d, info = wm.estimate_wall_plane(sc, det=det, min_baseline=0.04, camera_offset=True,
                                        return_info=True)
    # the offset is seen through ~0.1 rad rotations: ~1 mm of offset is ~0.03 px, so 4 mm is a
    # loose bound that still fails if the offset were ignored (|delta| = 2.4 cm)
    assert np.linalg.norm(info["camera_offset"] - delta) < 0.004
    assert _angle_deg(n, sc.plane[0]) < 1.0


def test_estimate_wall_plane_needs_baseline() -> None:
    rng = np.random.default_rng(6)
    sc = _scene(rng, n_frames=4)
    det = _detections(rng, sc)
    with pytest.raises(DegenerateError, match="min_baseline"):
        wm.estimate_wall_plane(sc, det=det, min_baseline=5.0)


# ------------------------------------------------------------------------------------ merging
def test_merge_gives_one_segment_per_edge() -> None:
    rng = np.random.default_rng(7)
    sc = _scene(rng, n_frames=10, n_segments=10)
    det = _detections(rng, sc, noise=0.15, split=True, spurious=6)
    n, d = sc.plane
    wmap, label = wm.merge_detections(sc, det, n, d, min_frames=3, end_quantile=0.5)
    truth = sc.segments
    assert len(wmap) == truth.shape[0], f"expected one segment per edge, found {len(wmap)}"
    # match each true edge to its map segment by midpoints
    mid_t = truth.mean(axis=1)
    mid_m = wmap.segments.mean(axis=1)
    j = np.argmin(np.linalg.norm(mid_t[:, None] - mid_m[None], axis=2), axis=1)
    assert np.unique(j).size == truth.shape[0]
    seg = wmap.segments[j]
    # endpoints (direction kept) within 3 mm (~0.7 px at 0.85 m): noise 0.15 px, detections merged
    err = np.linalg.norm(seg - truth, axis=2)
    assert err.max() < 0.003, err.max()
    np.testing.assert_allclose(seg @ n, d, atol=1e-9)
    assert np.all(wmap.n_frames >= 3)
    assert np.all(label[-6:] == -1), "one-frame spurious detections must be dropped"


def test_merged_lines_fit_their_detections_to_the_noise_level() -> None:
    rng = np.random.default_rng(8)
    sc = _scene(rng, n_frames=10, n_segments=8)
    det = _detections(rng, sc, noise=0.4)
    n, d = sc.plane
    rms, perp = [], []
    for refine in (False, True):
        wmap, label = wm.merge_detections(sc, det, n, d, refine=refine)
        keep = label >= 0
        R, t = wm.frame_poses(sc, det.frame[keep])
        seg = wmap.segments[label[keep]]
        D = seg[:, 1] - seg[:, 0]
        r = _geom.line_pixel_residuals(CAM.K, R, t, seg[:, 0], D / np.linalg.norm(D, axis=1, keepdims=True),
                                     det.uv[keep])
        rms.append(np.sqrt(np.mean(r ** 2)))
        L = wmap.lines()
        dist = np.linalg.norm(np.cross(sc.segments.mean(axis=1)[:, None] - np.cross(L.d, L.m)[None],
                                       L.d[None]), axis=2).min(axis=1)
        perp.append(np.median(dist))
    # with or without the (Huber) refinement the residuals are at the 0.4 px noise level (a wrong
    # merge or a wrong line would leave px-sized residuals)
    assert max(rms) < 0.45
    assert rms[1] <= 1.01 * rms[0]
    # 0.4 px of noise, ~20 detections per edge: the edges are known to well under a millimetre
    assert max(perp) < 0.001


# ------------------------------------------------------------------------------------ events / validation
def test_duplicate_pairs_finds_copies_of_one_edge_only() -> None:
    rng = np.random.default_rng(14)
    sc = _scene(rng, n_frames=3, n_segments=6)
    n, d = sc.plane
    seg = sc.segments
    e = np.cross(n, seg[0, 1] - seg[0, 0])
    e /= np.linalg.norm(e)
    copy = seg[0] + 0.004 * e  # 4 mm beside edge 0, same direction: a copy
    strip = seg[0, ::-1] + 0.004 * e  # same place, opposite LSD direction: the other border of a strip
    far = seg[0] + 0.03 * e  # a parallel edge 3 cm away
    allseg = np.concatenate([seg, copy[None], strip[None], far[None]])
    wmap = wm.WallMap(allseg, n, d, np.full(allseg.shape[0], 3))
    pairs = wm.duplicate_pairs(wmap)
    assert [0, 6] in pairs.tolist()
    assert not np.any(np.isin(pairs, [7, 8]))
    assert wm.duplicate_pairs(wm.WallMap(seg, n, d, np.full(6, 3))).shape == (0, 2)


def test_event_distances_and_support() -> None:
    rng = np.random.default_rng(9)
    sc = _scene(rng, n_frames=4, n_segments=5)
    n, d = sc.plane
    wmap = wm.WallMap(sc.segments, n, d, np.full(5, 4))
    # events on segment 0 at 0.3 px off its projection, at the time of frame 1; 5 far-away events
    P = sc.true_poses[1]
    p = wm.project_points(CAM.K, P.R[None], P.t[None], sc.segments[None])[0]
    s = rng.uniform(0.1, 0.9, 40)[:, None]
    a, b = p[0, 0], p[0, 1]
    nrm = np.array([-(b - a)[1], (b - a)[0]]) / np.linalg.norm(b - a)
    uv = a + s * (b - a) + 0.3 * nrm
    # far events: a 5 x 5 px square in the image, checked far from every projected segment
    far = np.array([[3.0, 3.0], [236.0, 3.0], [3.0, 176.0], [236.0, 176.0], [120.0, 3.0]])
    uv_all = np.concatenate([uv, far])
    ev = SimpleNamespace(t=np.full(uv_all.shape[0], sc.image_times[1] + wm.FRAME_POSE_OFFSET),
                         x=uv_all[:, 0], y=uv_all[:, 1], p=np.ones(uv_all.shape[0], int))
    near, D = wm.event_distances(sc, wmap, ev)
    np.testing.assert_allclose(near[:40], 0.3, atol=1e-6)
    far_d = _geom.point_segment_dist(far[:, None], p[None, :, 0], p[None, :, 1]).min(axis=1)
    np.testing.assert_allclose(near[40:], far_d, atol=1e-9)
    lab = wm.label_support(sc, wmap, events=ev)
    assert lab.support[0] == 40
    assert np.all(lab.support[1:] == np.sum(D[:, 1:] < 2.0, axis=0))
    assert len(lab.event_supported(20)) == 1


def test_event_distances_pose_smoothing_is_neutral_on_a_steady_camera() -> None:
    rng = np.random.default_rng(13)
    sc = _scene(rng, n_frames=4, n_segments=5)
    n, d = sc.plane
    wmap = wm.WallMap(sc.segments, n, d, np.full(5, 4))
    P = sc.true_poses[0]
    times = np.linspace(0.0, 1.0, 21)
    steady = SimpleNamespace(camera=CAM, trajectory=Trajectory.from_poses(times, [P] * times.size))
    uv = rng.uniform([20, 20], [220, 160], (30, 2))
    ev = SimpleNamespace(t=rng.uniform(0.1, 0.9, 30), x=uv[:, 0], y=uv[:, 1], p=np.ones(30, int))
    a, _ = wm.event_distances(steady, wmap, ev)
    b, _ = wm.event_distances(steady, wmap, ev, pose_smoothing=0.05)
    assert np.all(np.isfinite(a))
    np.testing.assert_allclose(b, a, atol=1e-6)
    # no held-out frame: no held-out error (validate_map reports NaN)
    err, seg = wm.held_out_errors(steady, wmap, [])
    assert err.shape == (0,) and seg.shape == (0,)


def test_held_out_errors_are_zero_for_the_true_map() -> None:
    rng = np.random.default_rng(10)
    sc = _scene(rng, n_frames=5)
    det = _detections(rng, sc, noise=0.0)
    n, d = sc.plane
    wmap = wm.WallMap(sc.segments, n, d, np.full(len(sc.segments), 5))
    err, seg = wm.held_out_errors(sc, wmap, [1, 3], det)
    assert err.size > 10
    assert np.max(err) < 1e-6
    # a map shifted by 1 cm along the normal misses by a few px in frames away from the shift
    shifted = wm.WallMap(sc.segments + 0.01 * np.array([0.0, 1.0, 0.0]), n, d + 0.01 * n[1],
                         np.full(len(sc.segments), 5))
    err2, _ = wm.held_out_errors(sc, shifted, [1, 3], det)
    assert np.median(err2) > 1.0


def test_camera_offset_view_shifts_translations() -> None:
    rng = np.random.default_rng(11)
    sc = _scene(rng, n_frames=3)
    delta = np.array([0.01, -0.02, 0.03])
    v = sc.trajectory.with_camera_offset(delta)
    R0, t0 = sc.trajectory.poses_at([0.5])
    R1, t1 = v.poses_at([0.5])
    np.testing.assert_allclose(R1, R0)
    np.testing.assert_allclose(t1, t0 - delta)
    assert v.with_camera_offset(np.zeros(3)).with_camera_offset(np.zeros(3)) is not v
    np.testing.assert_allclose(v.with_camera_offset(np.zeros(3)).poses_at([0.5])[1], t0)


# ------------------------------------------------------------------------------------ detection
def test_detect_segments_on_a_rendered_square(tmp_path) -> None:  # noqa: ANN001
    cv2 = pytest.importorskip("cv2")
    img = np.full((180, 240), 90, np.uint8)
    img[60:120, 80:160] = 15  # dark square: edges at x = 79.5, 159.5 and y = 59.5, 119.5 (pixel centres)
    path = tmp_path / "f.png"
    cv2.imwrite(str(path), img)
    rec = SimpleNamespace(camera=CAM, image_paths=[path], image_times=np.array([0.0]))
    for log in (False, True):
        det = wm.detect_segments(rec, [0], min_length=20, log=log)
        assert len(det) == 4, f"log={log}: expected the 4 edges, found {len(det)}"
        mid = det.uv.mean(axis=1)
        vertical = np.abs(det.uv[:, 1, 0] - det.uv[:, 0, 0]) < 1
        xs = np.sort(mid[vertical, 0])
        ys = np.sort(mid[~vertical, 1])
        # LSD on a sharp step edge: within 0.5 px of the pixel-centre convention's edge
        np.testing.assert_allclose(xs, [79.5, 159.5], atol=0.5)
        np.testing.assert_allclose(ys, [59.5, 119.5], atol=0.5)


def test_subpixel_edges_moves_detections_onto_the_log_gradient_peak(tmp_path) -> None:  # noqa: ANN001
    cv2 = pytest.importorskip("cv2")
    # a slanted edge whose log intensity is a tanh step centred on x0(y) = 100.3 + 0.02 (y - 90):
    # the peak of |d log(I + 8) / dx| is exactly on it
    yy, xx = np.mgrid[0:180, 0:240].astype(float)
    x0 = 100.3 + 0.02 * (yy - 90.0)
    L = np.log(60.0) + 1.2 * np.tanh((xx - x0) / 1.2)  # 18..199: no clipping at 255
    img = np.clip(np.rint(np.exp(L) - 8.0), 0, 255).astype(np.uint8)
    path = tmp_path / "edge.png"
    cv2.imwrite(str(path), img)
    rec = SimpleNamespace(camera=CAM, image_paths=[path], image_times=np.array([0.0]))
    y = np.array([40.0, 140.0])
    true = np.stack([100.3 + 0.02 * (y - 90.0), y], axis=1)
    # three detections of the edge, 0.6 px and -0.4 px off, and 1.8 px off (beyond max_shift)
    uv = np.stack([true + [0.6, 0.0], true + [-0.4, 0.0], true + [1.8, 0.0]])
    out = wm.subpixel_edges(rec, wm.Detections(np.zeros(3, np.int64), uv), log_eps=8.0, max_shift=1.5)
    # distance of the moved endpoints to the true edge line: the peaks of single samples are off by
    # up to ~0.15 px (8-bit rounding, cubic-spline sampling), 20 samples average that down: 0.1 px
    u = (true[1] - true[0]) / np.linalg.norm(true[1] - true[0])
    dist = (out.uv[:2] - true[0]) @ np.array([-u[1], u[0]])
    np.testing.assert_allclose(dist, 0.0, atol=0.1)
    np.testing.assert_allclose((out.uv[:2] - uv[:2]) @ u, 0.0, atol=1e-9)  # moved along the normal
    np.testing.assert_array_equal(out.uv[2], uv[2])  # too far: left as it was
    np.testing.assert_array_equal(out.frame, 0)


def test_log_image_range() -> None:
    img = np.array([[0, 10], [100, 255]], np.uint8)
    out = wm.log_image(img)
    assert out.dtype == np.uint8 and out.min() == 0 and out.max() == 255
    assert np.all(np.diff(out.ravel()) > 0)


# ------------------------------------------------------------------------------------ io / api
def test_save_load_round_trip(tmp_path) -> None:  # noqa: ANN001
    rng = np.random.default_rng(12)
    seg = rng.normal(size=(6, 2, 3))
    n = np.array([-1.0, 0.1, 0.05])
    n /= np.linalg.norm(n)
    wmap = wm.WallMap(seg, n, -5.4, np.arange(6) + 2, np.arange(6) * 10, np.array([0.001, -0.002, 0.02]))
    p = tmp_path / "map.txt"
    wm.save_map(p, wmap)
    text = p.read_text()
    assert text.startswith("# eventgeom wall map") and "columns:" in text
    back = wm.load_map(p)
    np.testing.assert_allclose(back.segments, seg, atol=1e-9)
    np.testing.assert_allclose(back.plane_n, n, atol=1e-9)
    assert back.plane_d == pytest.approx(-5.4)
    np.testing.assert_array_equal(back.n_frames, wmap.n_frames)
    np.testing.assert_array_equal(back.support, wmap.support)
    np.testing.assert_allclose(back.camera_offset, wmap.camera_offset, atol=1e-6)
    # the file is a line map: exact round trip, plane and offset in its header, the rest as columns
    from eventgeom.linemap import LineMap

    lm = LineMap.read(p)
    np.testing.assert_array_equal(lm.segments, seg)
    np.testing.assert_array_equal(lm.columns["support"], wmap.support)
    assert "plane" in lm.meta and "camera_offset" in lm.meta
    np.testing.assert_array_equal(back.camera_offset, wmap.camera_offset)
    assert back.plane_d == -5.4 and np.array_equal(back.plane_n, n / np.linalg.norm(n))


def test_load_map_errors(tmp_path) -> None:  # noqa: ANN001
    with pytest.raises(FileNotFoundError):
        wm.load_map(tmp_path / "nope.txt")
    p = tmp_path / "bad.txt"
    p.write_text("# plane: n = 1 0 0  d = 1\n# columns: x0 y0 z0 x1 y1 z1 n_frames support\n1 2 3 4 5 6 7\n")
    with pytest.raises(ValueError, match=r"bad.txt:3: expected 8 fields"):
        wm.load_map(p)
    p.write_text("# plane: n = 1 0 0  d = 1\n1 2 3 4 5 6 7\n")  # a line map, but without n_frames
    with pytest.raises(ValueError, match="n_frames"):
        wm.load_map(p)
    p.write_text("# plane: n = 1 0  d = 1\n# columns: x0 y0 z0 x1 y1 z1 n_frames\n1 2 3 4 5 6 7\n")
    with pytest.raises(ValueError, match="plane"):
        wm.load_map(p)
    p.write_text("1 2 3 4 5 6 7 8\n")
    with pytest.raises(ValueError, match="plane"):
        wm.load_map(p)


def test_wallmap_checks_shapes() -> None:
    with pytest.raises(ValueError, match="segments"):
        wm.WallMap(np.zeros((3, 3)), np.array([1.0, 0, 0]), 1.0, np.zeros(3))
    with pytest.raises(ValueError, match="n_frames"):
        wm.WallMap(np.zeros((3, 2, 3)), np.array([1.0, 0, 0]), 1.0, np.zeros(2))
    with pytest.raises(ValueError, match="unit"):
        wm.WallMap(np.zeros((3, 2, 3)), np.array([2.0, 0, 0]), 1.0, np.zeros(3))
    m = wm.WallMap(np.ones((3, 2, 3)) * np.array([[[0.0]], [[1.0]]]).reshape(1, 2, 1), np.array([1.0, 0, 0]),
                   1.0, np.zeros(3))
    with pytest.raises(ValueError, match="support is unknown"):
        m.event_supported()
    assert len(m.subset(np.array([True, False, True]))) == 2


def test_register_cli() -> None:
    ap = argparse.ArgumentParser()
    sp = ap.add_subparsers()
    wm.register_cli(sp)
    a = ap.parse_args(["map", "--out", "x.txt", "--no-cache"])
    assert a.out == "x.txt" and a.no_cache and callable(a.func)


def test_build_map_rejects_unknown_parameters() -> None:
    with pytest.raises(ValueError, match="unknown build_map parameter"):
        wm.build_map(SimpleNamespace(), progress=False, cache=False, min_frame=3)


# ------------------------------------------------------------------------------------ real data
@pytest.fixture(scope="module")
def rec():  # noqa: ANN201
    try:
        dataset_dir()
    except DataNotFoundError as e:
        pytest.skip(str(e))
    from eventgeom.io import load_ecd

    return load_ecd()


@pytest.fixture(scope="module")
def committed_validation(rec):  # noqa: ANN001, ANN201
    wmap = wm.load_map()
    return wmap, wm.validate_map(rec, wmap)


def test_committed_map_held_out_target(committed_validation) -> None:  # noqa: ANN001
    wmap, v = committed_validation
    assert len(wmap) >= 30
    # every segment labelled with its event support; the white-sheet borders have little
    assert np.all(wmap.support >= 0)
    np.testing.assert_allclose(wmap.support, v["support"], atol=2)  # text rounding of endpoints
    assert np.sum(wmap.support < 20) >= 1
    # the held-out target, on the 13 held-out slow frames (repeated detections are merged: one
    # segment per edge, checked by the synthetic merge test)
    assert v["held_out_n"] > 200
    assert v["held_out_median_px"] <= wm.TARGETS["held_out_median_px"]
    # one segment per edge on the real map too: no two segments look like copies of one edge
    assert wm.duplicate_pairs(wmap).shape == (0, 2)


def test_committed_map_events_within_2px_target(committed_validation) -> None:  # noqa: ANN001
    _, v = committed_validation
    # the 2 px target on all 9,058 real events of the first 0.5 s (measured 93.2 %)
    assert v["n_events"] == 9058
    assert v["events_within_2px"] >= wm.TARGETS["events_within_2px"]
    # regression bound on the median (measured 0.562 px; the target is in the xfail below)
    assert v["events_median_px"] <= 0.59


@pytest.mark.xfail(reason="the target for the real events' median (<= 0.45 px) is not reached: "
                          "0.562 px; even lines fitted to these very events (circular) only reach "
                          "0.500 px at the plain interpolated ground truth, whose jitter in the "
                          "first 0.5 s sets the floor (benchmarks/wallmap_validation.py)", strict=False)
def test_committed_map_event_median_target(committed_validation) -> None:  # noqa: ANN001
    _, v = committed_validation
    assert v["events_median_px"] <= wm.TARGETS["events_median_px"]


def test_realdata_figures(rec, committed_validation) -> None:  # noqa: ANN001
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from eventgeom.experiments import realdata

    wmap, v = committed_validation
    figs = [realdata.fig_frames_with_map(rec, wmap, v["held_out_frames"][:2]),
            realdata.fig_events_with_map(rec, wmap),
            realdata.fig_validation(rec, wmap, validation=v)]
    for f in figs:
        assert len(f.axes) >= 2
        plt.close(f)
