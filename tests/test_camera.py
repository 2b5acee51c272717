import numpy as np
import pytest

from eventgeom import PinholeCamera

ECD = dict(fx=199.092366542, fy=198.82882047, cx=132.192071378, cy=110.712660011,
           dist=(-0.368436311798, 0.150947243557, -0.000296130534385, -0.000759431726241, 0.0))


def ecd_camera():
    return PinholeCamera.from_params(ECD["fx"], ECD["fy"], ECD["cx"], ECD["cy"], 240, 180, ECD["dist"])


def test_pixel_bearing_round_trip_with_distortion():
    cam = ecd_camera()
    rng = np.random.default_rng(0)
    uv = rng.uniform([0, 0], [239, 179], size=(5000, 2))
    h = cam.pixels_to_bearings(uv)
    assert h.shape == (5000, 3) and np.all(h[:, 2] == 1)
    np.testing.assert_allclose(cam.bearings_to_pixels(h), uv, atol=1e-9)
    np.testing.assert_allclose(cam.normalized_to_pixels(cam.pixels_to_normalized(uv)), uv, atol=1e-9)


def test_undistortion_matches_opencv():
    cv2 = pytest.importorskip("cv2")
    cam = ecd_camera()
    rng = np.random.default_rng(1)
    uv = rng.uniform([0, 0], [239, 179], size=(500, 2))
    ref = cv2.undistortPoints(uv.reshape(-1, 1, 2), cam.K, cam.dist, criteria=(3, 100, 1e-14)).reshape(-1, 2)
    ours = cam.pixels_to_normalized(uv)
    np.testing.assert_allclose(ours, ref, atol=1e-7)
    # forward model is OpenCV's projectPoints
    X = np.concatenate([ours, np.ones((500, 1))], axis=1)
    proj, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), cam.K, cam.dist)
    np.testing.assert_allclose(cam.project(X), proj.reshape(-1, 2), atol=1e-9)


def test_ideal_camera_and_batches():
    cam = PinholeCamera.from_params(800, 800, 320, 240, 640, 480)
    assert not cam.has_distortion
    X = np.array([[[0.0, 0.0, 2.0], [1.0, -1.0, 4.0]]])
    np.testing.assert_allclose(cam.project(X), [[[320, 240], [520, 40]]])
    np.testing.assert_allclose(cam.backproject([[520, 40]], [4.0]), [[1.0, -1.0, 4.0]])
    assert cam.in_image([[0, 0], [639.4, 479.4], [-1, 3], [3, 480]]).tolist() == [True, True, False, False]
    np.testing.assert_allclose(cam.undistort_pixels([[10.0, 20.0]]), [[10.0, 20.0]])


def test_pixel_line_from_normalised_line():
    cam = ecd_camera().without_distortion()
    l = np.array([0.3, -1.0, 0.2])
    x = np.array([[0.1, 0.3 * 0.1 + 0.2, 1.0], [-0.4, 0.3 * -0.4 + 0.2, 1.0]])
    uv = cam.bearings_to_pixels(x)
    lp = cam.normalized_line_to_pixel_line(l)
    np.testing.assert_allclose(np.c_[uv, np.ones(2)] @ lp, 0, atol=1e-12)


def test_camera_validation():
    with pytest.raises(ValueError, match=r"K must have shape \(3, 3\)"):
        PinholeCamera(np.eye(2))
    with pytest.raises(ValueError, match="upper triangular"):
        PinholeCamera(np.ones((3, 3)))
    with pytest.raises(ValueError, match="positive focal"):
        PinholeCamera.from_params(-1, 1, 0, 0)
    with pytest.raises(ValueError, match="at most 5"):
        PinholeCamera.from_params(1, 1, 0, 0, dist=np.zeros(6))
    with pytest.raises(ValueError, match="width must be a positive integer"):
        PinholeCamera.from_params(1, 1, 0, 0, width=0)
    with pytest.raises(ValueError, match=r"uv must have shape \(\.\.\., 2\), found \(3,\)"):
        ecd_camera().pixels_to_bearings(np.zeros(3))
