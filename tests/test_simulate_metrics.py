import numpy as np
import pytest

from eventgeom import DegenerateError
from eventgeom.constraints import collinearity_residual, event_image_lines, orthogonality_residual
from eventgeom.geometry import Pose, so3_exp
from eventgeom.metrics import geodesic_error_deg, rotation_error_deg, translation_error_pct, velocity_error_pct
from eventgeom.simulate import async_scene, reference_camera, reference_scene


def test_reference_protocol():
    rng = np.random.default_rng(0)
    cam = reference_camera()
    assert (cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy) == (640, 480, 800, 800, 320, 240)
    omegas, vs, ts, angles = [], [], [], []
    for _ in range(300):
        sc = reference_scene(rng, n_lines=4, n_samples=5, n_events=3, max_time=0.05)
        # endpoints: integer pixels at depth U(5, 10) through the initial pose
        Xc = sc.pose.transform(sc.segments.reshape(-1, 3))
        assert np.all((Xc[:, 2] >= 5) & (Xc[:, 2] <= 10))
        uv = cam.project(Xc)
        np.testing.assert_allclose(uv, np.round(uv), atol=1e-8)
        assert np.all((uv > -1e-6) & (uv < [640 + 1e-6, 480 + 1e-6]))
        wt = sc.window_times
        assert wt[0] == 0 and np.all(np.diff(wt) >= 0) and wt[-1] <= 0.05
        omegas.append(sc.velocity.omega)
        vs.append(sc.velocity.v)
        ts.append(sc.pose.t)
        angles.append(np.arctan2(sc.pose.R[1, 0], sc.pose.R[0, 0]))  # the Rz angle of Rz Ry Rx
    omegas, vs, ts = np.array(omegas), np.array(vs), np.array(ts)
    assert np.all(np.abs(omegas) <= 0.125) and np.abs(omegas).max() > 0.12
    assert np.all(np.abs(vs) <= 5) and np.abs(vs).max() > 4.9
    assert np.all((ts >= 0) & (ts <= 2.5)) and ts.max() > 2.45
    assert np.all(np.abs(angles) <= 1) and np.abs(angles).max() > 0.98
    # uniform: means near the centre of the ranges (300 draws, 4-sigma bounds)
    assert np.all(np.abs(vs.mean(0)) < 4 * 10 / np.sqrt(12 * 300))
    assert np.all(np.abs(ts.mean(0) - 1.25) < 4 * 2.5 / np.sqrt(12 * 300))


def test_reference_scene_events_on_lines_noise_free():
    rng = np.random.default_rng(1)
    sc = reference_scene(rng, n_lines=5, n_samples=4, n_events=6, max_time=0.1)
    obs = sc.obs
    assert obs.n_slices == 20 and obs.n_events == 120
    for k in range(4):
        P = sc.pose.at(sc.window_times[k], sc.velocity)
        w = obs.window(k)
        np.testing.assert_allclose(collinearity_residual(sc.lines, w, P.R, P.t), 0, atol=1e-12)
        np.testing.assert_allclose(orthogonality_residual(sc.lines, w, P.R), 0, atol=1e-12)
    # per-event times equal their window's stored time
    np.testing.assert_array_equal(obs.event_time, obs.slice_time[obs.event_slice])


def test_noise_is_applied_as_documented():
    a = reference_scene(np.random.default_rng(2), n_lines=20, n_samples=5, n_events=50, pixel_noise=2.0,
                        time_noise=1e-3)
    w0 = a.obs.window(0)
    d = collinearity_residual(a.lines, w0, a.pose.R, a.pose.t)
    l = a.lines.image_lines(a.pose)[w0.slice_line[w0.event_slice]]
    px = d / np.hypot(l[:, 0], l[:, 1]) * 800
    assert 1.8 < np.std(px) < 2.2  # 1000 events, pixel noise 2 px
    dt = a.obs.slice_time[a.obs.slice_line == 0] - a.window_times
    assert np.all(np.abs(dt) < 5e-3) and np.any(dt != 0)


def test_async_scene_each_event_at_its_own_time():
    sc = async_scene(np.random.default_rng(3), n_lines=4, n_samples=3, n_events=7, max_time=0.3)
    obs = sc.obs
    assert np.unique(obs.event_time).size == obs.n_events
    l = event_image_lines(sc.lines, obs, sc.pose, sc.velocity.omega, sc.velocity.v)
    np.testing.assert_allclose(np.einsum("ei,ei->e", obs.event_bearing, l), 0, atol=1e-12)
    w = obs.slice_window[obs.event_slice]
    assert np.all((obs.event_time >= w * 0.1) & (obs.event_time <= (w + 1) * 0.1))


def test_simulator_input_checks():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="n_events must be an integer >= 2"):
        reference_scene(rng, n_events=1)
    with pytest.raises(ValueError, match="pixel_noise must be finite"):
        reference_scene(rng, pixel_noise=-1)
    with pytest.raises(ValueError, match="normal_fit"):
        reference_scene(rng, normal_fit="ols")


def test_reference_fit_nan_becomes_a_clear_error():
    # a noise-free scene where one line is exactly horizontal in window 0: find one by seed search
    for seed in range(3000):
        rng = np.random.default_rng(seed)
        try:
            reference_scene(rng, n_lines=6, n_samples=1, n_events=4, normal_fit="reference")
        except DegenerateError as exc:
            assert "slice_normal is NaN" in str(exc)
            return
    pytest.fail("no exactly horizontal line in 3000 scenes (expected about 1 in 480 lines)")


def test_metrics_hand_computed():
    R = so3_exp([0.0, 0.0, np.radians(10.0)])
    assert rotation_error_deg(np.eye(3), R) == pytest.approx(10.0, abs=1e-12)
    assert geodesic_error_deg(np.eye(3), R) == pytest.approx(10.0, abs=1e-12)
    # the column metric is the largest column angle: for a rotation about z, x and y columns move 10 deg
    R2 = so3_exp(np.radians(10.0) * np.array([1.0, 1.0, 0.0]) / np.sqrt(2))
    assert rotation_error_deg(np.eye(3), R2) > geodesic_error_deg(np.eye(3), R2) - 1e-12
    # exact near zero (acos would bottom out near 1e-6 deg)
    tiny = so3_exp([1e-12, 0, 0])
    assert rotation_error_deg(np.eye(3), tiny) == pytest.approx(np.degrees(1e-12), rel=1e-3)
    assert geodesic_error_deg(np.eye(3), tiny) == pytest.approx(np.degrees(1e-12), rel=1e-3)
    assert translation_error_pct([3.0, 4.0, 0.0], [3.0, 4.0, 1.0]) == pytest.approx(20.0)
    assert velocity_error_pct([1.0, 0, 0], [0, 1.0, 0]) == pytest.approx(np.sqrt(2) / 2 * 100)
    assert velocity_error_pct([1.0, 0, 0], [-1.0, 0, 0]) == pytest.approx(100.0)
    # batched
    Rs = np.stack([np.eye(3), R])
    np.testing.assert_allclose(rotation_error_deg(Rs, Rs[::-1]), [10, 10], atol=1e-12)
    _ = Pose
