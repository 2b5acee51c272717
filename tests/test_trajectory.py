"""Trajectory: SLERP / linear interpolation, frame conventions, velocities, real ground truth."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from eventgeom import Pose, Velocity
from eventgeom.geometry import skew, so3_log
from eventgeom.io import Trajectory, read_tum, write_tum_poses
from eventgeom.paths import DataNotFoundError, dataset_dir


def Rz(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


def quat_z(deg: float) -> np.ndarray:
    a = np.radians(deg) / 2
    return np.array([0.0, 0.0, np.sin(a), np.cos(a)])  # Hamilton, scalar last


def rot_deg(R1: np.ndarray, R2: np.ndarray) -> float:
    return float(np.degrees(np.linalg.norm(so3_log(R1.T @ R2))))


# ------------------------------------------------------------------------- interpolation by hand
def test_slerp_and_linear_by_hand():
    # camera-to-world samples: identity at t=0, 90 deg about z at t=2; centre (0,0,0) -> (2,4,-2)
    traj = Trajectory([0.0, 2.0], [[0, 0, 0], [2, 4, -2]], [quat_z(0), quat_z(90)])
    P = traj.pose_at(0.5)  # a quarter of the way: 22.5 deg, centre (0.5, 1, -0.5)
    np.testing.assert_allclose(P.R, Rz(22.5).T, atol=1e-15)  # world-to-camera R_cw = R_wc'
    np.testing.assert_allclose(P.center, [0.5, 1.0, -0.5], atol=1e-15)
    np.testing.assert_allclose(P.t, -Rz(22.5).T @ [0.5, 1.0, -0.5], atol=1e-15)
    # end points are the samples themselves
    np.testing.assert_allclose(traj.pose_at(2.0).R, Rz(90).T, atol=1e-15)
    np.testing.assert_allclose(traj.pose_at(0.0).center, [0, 0, 0], atol=1e-15)
    assert traj.time_range == (0.0, 2.0) and len(traj) == 2


def test_interpolation_uses_the_right_interval_and_short_path():
    times = [0.0, 1.0, 3.0]
    pos = [[0, 0, 0], [1, 0, 0], [1, 2, 0]]
    quats = [quat_z(0), quat_z(10), -quat_z(50)]  # a sign-flipped sample: same rotation
    traj = Trajectory(times, pos, quats)
    P = traj.pose_at(2.0)  # halfway between samples 1 and 2: 30 deg, centre (1, 1, 0)
    np.testing.assert_allclose(P.R, Rz(30).T, atol=1e-14)
    np.testing.assert_allclose(P.center, [1, 1, 0], atol=1e-15)
    R_cw, t_cw = traj.poses_at([0.25, 2.0, 3.0])
    for k, t in enumerate([0.25, 2.0, 3.0]):
        Pk = traj.pose_at(t)
        np.testing.assert_allclose(R_cw[k], Pk.R, atol=1e-15)
        np.testing.assert_allclose(t_cw[k], Pk.t, atol=1e-15)
    np.testing.assert_allclose(R_cw[0], Rz(2.5).T, atol=1e-14)


def test_out_of_range_and_bad_construction():
    traj = Trajectory([0.0, 1.0], np.zeros((2, 3)), [quat_z(0), quat_z(5)])
    for t in (-1e-9, 1.0 + 1e-9, np.nan):
        with pytest.raises(ValueError, match="outside the trajectory's time range"):
            traj.pose_at(t)
    with pytest.raises(ValueError, match="outside"):
        traj.poses_at([0.5, 2.0])
    with pytest.raises(ValueError, match="outside"):
        traj.velocities_at([-1.0])
    with pytest.raises(ValueError, match="at least 3"):
        traj.velocity_at(0.5)
    three = Trajectory([0.0, 1.0, 2.0], np.zeros((3, 3)), [quat_z(0), quat_z(5), quat_z(10)])
    np.testing.assert_allclose(three.velocity_at(0.5).omega, [0, 0, -np.radians(5)], atol=1e-12)
    with pytest.raises(ValueError, match="smoothing"):
        three.velocity_at(0.5, smoothing=0.0)
    with pytest.raises(ValueError, match="increase strictly"):
        Trajectory([0.0, 0.0], np.zeros((2, 3)), [quat_z(0), quat_z(5)])
    with pytest.raises(ValueError, match="at least 2"):
        Trajectory([0.0], np.zeros((1, 3)), [quat_z(0)])
    with pytest.raises(ValueError, match="unit"):
        Trajectory([0.0, 1.0], np.zeros((2, 3)), [quat_z(0), 2 * quat_z(5)])
    with pytest.raises(ValueError, match="shape"):
        Trajectory([0.0, 1.0], np.zeros((3, 3)), [quat_z(0), quat_z(5)])


# ------------------------------------------------------------------------- conventions
def test_pose_convention_round_trip(tmp_path):
    """World-to-camera poses -> TUM camera-to-world file -> Trajectory -> the same poses."""
    rng = np.random.default_rng(20)
    n = 40
    times = np.sort(rng.uniform(0, 2, n))
    poses = [Pose(R, t) for R, t in zip(Rotation.random(n, rng=rng).as_matrix(),
                                         rng.normal(size=(n, 3)))]
    path = tmp_path / "gt.txt"
    write_tum_poses(path, times, poses)
    for traj in (Trajectory.from_tum(path), Trajectory.from_poses(times, poses)):
        R_cw, t_cw = traj.poses_at(times)
        for k, P in enumerate(poses):
            np.testing.assert_allclose(R_cw[k], P.R, atol=1e-12)
            np.testing.assert_allclose(t_cw[k], P.t, atol=1e-12)
    # the stored numbers are camera-to-world: p is the centre, R(q) maps camera to world
    _, p, q = read_tum(path)
    X_c = rng.normal(size=3)
    for k, P in enumerate(poses):
        X_w = Rotation.from_quat(q[k]).as_matrix() @ X_c + p[k]
        np.testing.assert_allclose(P.transform(X_w), X_c, atol=1e-12)
    traj = Trajectory.from_tum(path)
    traj.to_tum(tmp_path / "again.txt")
    np.testing.assert_allclose(Trajectory.from_tum(tmp_path / "again.txt").poses_at(times)[1],
                               traj.poses_at(times)[1], atol=1e-15)


# ------------------------------------------------------------------------- velocities
OMEGA = np.array([0.5, -1.2, 2.0])  # rad/s (|omega| = 2.4 rad/s = 137 deg/s)
V = np.array([0.3, -0.1, 0.2])  # m/s


def constant_velocity_trajectory(rng: np.random.Generator, rot_jitter_deg: float = 0.0):
    """Samples at 200 Hz over [-0.5, 0.5] s of P0.at(tau, Velocity(OMEGA, V))."""
    P0 = Pose(Rotation.random(rng=rng).as_matrix(), rng.normal(size=3))
    vel = Velocity(OMEGA, V)
    times = np.round(np.arange(-100, 101) * 0.005, 12)
    poses = [P0.at(tau, vel) for tau in times]
    if rot_jitter_deg:
        poses = [Pose(Rotation.from_rotvec(np.radians(rot_jitter_deg) * rng.normal(size=3)).as_matrix()
                      @ P.R, P.t) for P in poses]
    return Trajectory.from_poses(times, poses), P0, vel


def test_velocity_recovers_constant_velocity_model():
    rng = np.random.default_rng(21)
    traj, P0, vel = constant_velocity_trajectory(rng)
    # at the model's reference time both local fits are exact: only rounding remains
    got = traj.velocity_at(0.0)
    np.testing.assert_allclose(got.omega, OMEGA, atol=1e-9)
    np.testing.assert_allclose(got.v, V, atol=1e-9)
    # elsewhere omega is the same, and v is the instantaneous v(t1) = V - t1 [OMEGA]x V of the
    # model re-expanded about t1 (d/dt t_cw = [omega]x t_cw + v). The translation fit leaves an
    # O(|omega|^3 h^2 |V| t1) residual: tolerance 1e-3 m/s.
    ts = np.array([-0.47, -0.2, 0.1234, 0.3, 0.5])
    omega, v = traj.velocities_at(ts)
    for k, t1 in enumerate(ts):
        np.testing.assert_allclose(omega[k], OMEGA, atol=1e-8)
        np.testing.assert_allclose(v[k], V - t1 * skew(OMEGA) @ V, atol=1e-3)
    # signs and frames: dR_cw/dt = [omega]x R_cw, checked by a finite difference of pose_at
    t1, dt = 0.2, 1e-4
    Rp, Rm = traj.pose_at(t1 + dt).R, traj.pose_at(t1 - dt).R
    W = (Rp - Rm) / (2 * dt) @ traj.pose_at(t1).R.T
    np.testing.assert_allclose(0.5 * np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]]),
                               OMEGA, atol=1e-5)


def test_velocity_predicts_nearby_poses():
    traj, _, _ = constant_velocity_trajectory(np.random.default_rng(22))
    tau = 0.04
    for t1 in (0.0, 0.2):
        pred = traj.pose_at(t1).at(tau, traj.velocity_at(t1))
        true = traj.pose_at(t1 + tau)
        assert rot_deg(pred.R, true.R) < 1e-6
        # truth - prediction = t1 (I - exp([w]x tau) + [w]x tau) V ~ -t1 [w]x^2 V tau^2 / 2: the
        # model re-expanded about t1 is not constant-velocity in t_cw (zero at t1 = 0)
        bound = 0.5 * t1 * np.linalg.norm(OMEGA) ** 2 * tau**2 * np.linalg.norm(V)
        assert np.linalg.norm(pred.t - true.t) < 1.2 * bound + 1e-8


def test_smoothing_reduces_jitter():
    rng = np.random.default_rng(23)
    traj, _, _ = constant_velocity_trajectory(rng, rot_jitter_deg=0.2)
    ts = np.linspace(-0.4, 0.4, 81)
    err_default = np.linalg.norm(traj.velocities_at(ts)[0] - OMEGA, axis=1)
    err_narrow = np.linalg.norm(traj.velocities_at(ts, smoothing=0.006)[0] - OMEGA, axis=1)
    # 0.2 deg of jitter per 5 ms sample; +-30 ms tricube windows average it down several times
    assert np.median(err_default) < 0.5 * np.median(err_narrow)
    assert np.median(err_default) < 0.1 * np.linalg.norm(OMEGA)


def test_velocity_window_widens_across_gaps():
    times = np.array([0.0, 0.005, 0.01, 0.2, 0.205, 0.21])  # a 190 ms gap
    rotvec = np.outer(times, [0.0, 0.0, 1.0])  # camera turns at 1 rad/s about world z
    traj = Trajectory(times, np.zeros((6, 3)), Rotation.from_rotvec(rotvec).as_quat())
    omega, _ = traj.velocities_at([0.1])
    # R_wc = exp(t [z]x) -> R_cw = exp(-t [z]x): omega = -1 rad/s about z (camera frame = world z)
    np.testing.assert_allclose(omega[0], [0, 0, -1.0], atol=1e-9)


# ------------------------------------------------------------------------- real ground truth
def real_trajectory() -> Trajectory:
    try:
        folder = dataset_dir("ecd_shapes_rotation")
    except DataNotFoundError as e:
        pytest.skip(str(e))
    return Trajectory.from_tum(folder / "groundtruth.txt")


def test_real_groundtruth_speeds_match_readme():
    traj = real_trajectory()
    assert len(traj) == 11883
    speed = traj.angular_speed_deg(traj.times)
    # README: median rotation speed about 200 deg/s (measured here: 199 deg/s)
    assert 150 < np.median(speed) < 250
    # README: the first 0.5 s moves little (about 1.2 deg in total)
    t0 = traj.time_range[0]
    R0 = traj.pose_at(t0).R
    R_cw, _ = traj.poses_at(np.linspace(t0, 0.5, 50))
    drift = max(rot_deg(R0, R) for R in R_cw)
    assert 0.5 < drift < 2.0
    assert np.median(traj.angular_speed_deg(np.linspace(t0, 0.5, 50))) < 20


def test_real_groundtruth_is_camera_to_world():
    """Read as camera-to-world, the camera centres move about 16 cm (README) over the 60 s;
    read the other way (as world-to-camera), the implied centres would swing by metres."""
    traj = real_trajectory()
    centres = np.array([P.center for P in (traj.pose_at(t) for t in traj.times[::50])])
    assert np.ptp(centres, axis=0).max() < 0.3
    R = Rotation.from_quat(traj.quats_xyzw[::50]).as_matrix()
    wrong = -np.einsum("nji,nj->ni", R, traj.positions[::50])  # -R' p
    assert np.ptp(wrong, axis=0).max() > 1.0


# ------------------------------------------------------------------------- offset, smoothing, speed
def translating(T: float = 1.0, rate: float = 200.0) -> Trajectory:
    """Camera translating along +x at 1 m/s, no rotation."""
    ts = np.linspace(0.0, T, int(round(T * rate)) + 1)
    pos = np.column_stack([-0.8 + ts, np.zeros_like(ts), np.zeros_like(ts)])
    return Trajectory(ts, pos, np.tile([0.0, 0.0, 0.0, 1.0], (ts.size, 1)))


def test_smoothed_removes_jitter_keeps_constant_motion():
    traj = translating()
    ts = traj.times
    pos = traj.positions
    pos[100, 1] += 0.01  # one 1 cm spike
    jit = Trajectory(ts, pos, traj.quats_xyzw, camera_offset=[0.0, 0.0, 0.02])
    sm = jit.smoothed(0.01)
    # constant velocity is kept (away from the ends, where the window is one-sided)
    inner = (ts > 0.05) & (ts < 0.95) & (np.abs(ts - ts[100]) > 0.05)
    np.testing.assert_allclose(sm.positions[inner, 0], pos[inner, 0], atol=1e-9)
    # the spike shrinks by the Gaussian's peak weight (5 ms / (sqrt(2 pi) 10 ms) ~ 0.2)
    assert abs(sm.positions[100, 1]) < 0.25 * 0.01
    np.testing.assert_array_equal(sm.camera_offset, [0.0, 0.0, 0.02])
    assert jit.smoothed(0.0) is jit
    with pytest.raises(ValueError, match="sigma"):
        jit.smoothed(-1.0)


def test_camera_offset_moves_the_optical_centre():
    rng = np.random.default_rng(21)
    traj, _, _ = constant_velocity_trajectory(rng)
    delta = np.array([0.01, -0.02, 0.03])
    off = traj.with_camera_offset(delta)
    ts = np.linspace(0.1, 0.4, 7)
    R0, t0 = traj.poses_at(ts)
    R1, t1 = off.poses_at(ts)
    np.testing.assert_array_equal(R1, R0)
    np.testing.assert_allclose(t1, t0 - delta, atol=1e-15)
    # camera centres: p + R_wc delta, consistent with the world-to-camera poses
    R_wc, p = off.camera_to_world_at(ts)
    np.testing.assert_allclose(p, -np.einsum("nji,nj->ni", R1, t1), atol=1e-12)
    # velocities stay those of the moved centre: dt/dtau = [omega]x t + v holds for the offset poses
    w0, v0 = traj.velocities_at(ts)
    w1, v1 = off.velocities_at(ts)
    np.testing.assert_allclose(w1, w0, atol=1e-12)
    np.testing.assert_allclose(v1, v0 + np.cross(w0, delta), atol=1e-5)  # the local fit is exact up to O(tau^2)
    assert off.with_camera_offset(delta) is off
    np.testing.assert_allclose(off.with_camera_offset(np.zeros(3)).poses_at(ts)[1], t0, atol=1e-15)
    with pytest.raises(ValueError, match="offset"):
        traj.with_camera_offset([1.0, 2.0])


def test_angular_speed_and_jitter():
    rng = np.random.default_rng(22)
    traj, _, _ = constant_velocity_trajectory(rng)
    ts = np.linspace(0.05, 0.45, 9)
    # constant rotation rate |OMEGA|: the central difference is exact on it
    np.testing.assert_allclose(traj.angular_speed_deg(ts), np.degrees(np.linalg.norm(OMEGA)), rtol=1e-9)
    # a constant-velocity rotation has no jitter; a 0.5 deg kick on one sample shows up as ~0.5 deg
    assert np.all(traj.jitter_deg(ts) < 1e-6)
    jit, _, _ = constant_velocity_trajectory(np.random.default_rng(22), rot_jitter_deg=0.5)
    assert np.median(jit.jitter_deg(ts)) > 0.3
