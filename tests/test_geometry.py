import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from eventgeom import Pose, Velocity
from eventgeom.geometry import (
    R_to_cayley,
    cayley_to_R,
    cayley_unnormalised,
    cross3,
    project_to_SO3,
    rot_zyx,
    skew,
    so3_exp,
    so3_left_jacobian,
    so3_left_jacobian_T_apply,
    so3_log,
    so3_rotate,
    unskew,
)


def test_skew_is_cross_product_and_batched():
    rng = np.random.default_rng(0)
    w, a = rng.normal(size=(5, 4, 3)), rng.normal(size=(5, 4, 3))
    np.testing.assert_allclose(np.einsum("...ij,...j->...i", skew(w), a), np.cross(w, a), atol=1e-14)
    np.testing.assert_allclose(unskew(skew(w)), w, atol=1e-15)
    np.testing.assert_allclose(cross3(w, a), np.cross(w, a), atol=1e-15)


@pytest.mark.parametrize("scale", [0.0, 1e-12, 1e-6, 1e-3, 0.5, 2.0, np.pi - 1e-9])
def test_exp_log_round_trip_and_scipy(scale):
    rng = np.random.default_rng(1)
    axis = rng.normal(size=(20, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    phi = axis * scale
    R = so3_exp(phi)
    np.testing.assert_allclose(R, Rotation.from_rotvec(phi).as_matrix(), atol=2e-15)
    np.testing.assert_allclose(so3_exp(so3_log(R)), R, atol=1e-12)
    np.testing.assert_allclose(so3_rotate(phi, axis[::-1]), np.einsum("nij,nj->ni", R, axis[::-1]), atol=1e-15)
    if scale < 3:
        np.testing.assert_allclose(so3_log(R), phi, atol=1e-14)


def test_batched_exp_matches_single():
    rng = np.random.default_rng(2)
    phi = rng.normal(size=(3, 4, 3))
    R = so3_exp(phi)
    assert R.shape == (3, 4, 3, 3)
    np.testing.assert_allclose(R[1, 2], so3_exp(phi[1, 2]), atol=0)


def test_left_jacobian_by_finite_differences():
    rng = np.random.default_rng(3)
    for phi in [rng.normal(size=3), 1e-5 * rng.normal(size=3), np.zeros(3)]:
        J = so3_left_jacobian(phi)
        eps = 1e-6
        num = np.empty((3, 3))
        for k in range(3):
            dp = np.zeros(3)
            dp[k] = eps
            D = so3_exp(phi + dp) @ so3_exp(phi).T
            num[:, k] = unskew(D - D.T) / (2 * eps)  # D ~ I + [J dp]x, so D - D' = 2 [J dp]x
        np.testing.assert_allclose(J, num, atol=1e-6)
        u = rng.normal(size=3)
        np.testing.assert_allclose(so3_left_jacobian_T_apply(phi, u), J.T @ u, atol=1e-14)


def test_cayley_round_trip_and_unnormalised():
    rng = np.random.default_rng(4)
    s = rng.normal(size=(50, 3))
    R = cayley_to_R(s)
    np.testing.assert_allclose(np.swapaxes(R, 1, 2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-14)
    np.testing.assert_allclose(R_to_cayley(R), s, rtol=1e-12, atol=1e-12)
    ss = np.sum(s * s, axis=1)[:, None, None]
    np.testing.assert_allclose(cayley_unnormalised(s), (1 + ss) * R, atol=1e-12)
    # Cayley is singular at 180 degrees: s = axis tan(angle/2) blows up
    assert np.linalg.norm(R_to_cayley(so3_exp([np.pi, 0, 0]))) > 1e12


def test_rot_zyx_and_projection():
    R = rot_zyx(0.3, -0.2, 0.9)
    np.testing.assert_allclose(R, Rotation.from_euler("ZYX", [0.3, -0.2, 0.9]).as_matrix(), atol=1e-15)
    rng = np.random.default_rng(5)
    M = R + 1e-3 * rng.normal(size=(3, 3))
    P = project_to_SO3(M)
    assert abs(np.linalg.det(P) - 1) < 1e-12 and np.linalg.norm(P - R) < 1e-2


def test_pose_algebra():
    rng = np.random.default_rng(6)
    A = Pose(so3_exp(rng.normal(size=3)), rng.normal(size=3))
    B = Pose(so3_exp(rng.normal(size=3)), rng.normal(size=3))
    X = rng.normal(size=(10, 3))
    np.testing.assert_allclose((A @ B).transform(X), A.transform(B.transform(X)), atol=1e-14)
    np.testing.assert_allclose(A.inverse().transform(A.transform(X)), X, atol=1e-14)
    np.testing.assert_allclose(A.transform(A.center), 0, atol=1e-14)
    C = Pose.from_camera_to_world(A.R.T, A.center)
    np.testing.assert_allclose(C.R, A.R, atol=1e-15)
    np.testing.assert_allclose(C.t, A.t, atol=1e-14)
    np.testing.assert_allclose(A.matrix()[:3, 3], A.t)


def test_pose_at_constant_velocity():
    rng = np.random.default_rng(7)
    P = Pose(so3_exp(rng.normal(size=3)), rng.normal(size=3))
    V = Velocity(rng.normal(size=3), rng.normal(size=3))
    taus = np.array([0.0, 0.01, -0.3, 1.0])
    Rb, tb = P.at_times(taus, V)
    for k, tau in enumerate(taus):
        Q = P.at(tau, V)
        np.testing.assert_allclose(Q.R, Rb[k], atol=1e-15)
        np.testing.assert_allclose(Q.t, tb[k], atol=1e-15)
    # derivative at 0: dR/dtau = [w]x R, dt/dtau = [w]x t + v
    e = 1e-6
    Rp, Rm = P.at(e, V), P.at(-e, V)
    np.testing.assert_allclose((Rp.R - Rm.R) / (2 * e), skew(V.omega) @ P.R, atol=1e-8)
    np.testing.assert_allclose((Rp.t - Rm.t) / (2 * e), np.cross(V.omega, P.t) + V.v, atol=1e-8)


def test_pose_validation():
    with pytest.raises(ValueError, match=r"R must have shape \(3, 3\), found \(2, 2\)"):
        Pose(np.eye(2), np.zeros(3))
    with pytest.raises(ValueError, match="rotation matrix"):
        Pose(2 * np.eye(3), np.zeros(3))
    with pytest.raises(ValueError, match="rotation matrix"):
        Pose(-np.eye(3), np.zeros(3))
    with pytest.raises(ValueError, match="non-finite"):
        Pose(np.eye(3), [0, np.nan, 0])
    with pytest.raises(ValueError, match=r"omega must have shape \(3,\)"):
        Velocity(np.zeros(2), np.zeros(3))


def test_rodrigues_coefficients_across_the_series_switch():
    mpmath = pytest.importorskip("mpmath")
    from eventgeom.geometry import so3_coeffs

    th = np.array([1e-9, 1e-4, 0.0999999, 0.1, 0.1000001, 0.3, 2.0])
    a, b, g = so3_coeffs(np.c_[th, np.zeros((th.size, 2))])
    mpmath.mp.dps = 40
    for k, t in enumerate(th):
        T = mpmath.mpf(float(t))
        assert a[k] == pytest.approx(float(mpmath.sin(T) / T), rel=2e-16)
        assert b[k] == pytest.approx(float((1 - mpmath.cos(T)) / T**2), rel=2e-16)
        assert g[k] == pytest.approx(float((T - mpmath.sin(T)) / T**3), rel=1e-15)
