import numpy as np
import pytest

from eventgeom import DegenerateError, Lines3D, Observations, Pose
from eventgeom.eventplanes import fit_normals, fit_normals_reference, fit_normals_svd
from eventgeom.geometry import so3_exp


def test_lines_from_endpoints_and_transform():
    rng = np.random.default_rng(0)
    P, Q = rng.normal(size=(7, 3)), rng.normal(size=(7, 3))
    L = Lines3D.from_endpoints(P, Q)
    np.testing.assert_allclose(np.linalg.norm(L.d, axis=1), 1, atol=1e-15)
    np.testing.assert_allclose(np.sum(L.d * L.m, axis=1), 0, atol=1e-15)
    # the moment does not depend on the point chosen on the line
    np.testing.assert_allclose(np.cross(Q, L.d), L.m, atol=1e-14)
    pose = Pose(so3_exp(rng.normal(size=3)), rng.normal(size=3))
    Lc = L.transform(pose)
    np.testing.assert_allclose(Lc.m, Lines3D.from_endpoints(pose.transform(P), pose.transform(Q)).m, atol=1e-13)
    np.testing.assert_allclose(L.image_lines(pose), Lc.m, atol=0)
    # every camera-frame point of the line is on the image line
    np.testing.assert_allclose(np.sum(pose.transform(0.3 * P + 0.7 * Q) * Lc.m, axis=1), 0, atol=1e-13)
    np.testing.assert_allclose(np.cross(L.closest_points(), L.d), L.m, atol=1e-14)
    assert len(L.subset([0, 3])) == 2


def test_lines_validation():
    with pytest.raises(DegenerateError, match=r"zero-length segment\(s\) at index \[1\]"):
        Lines3D.from_endpoints(np.zeros((2, 3)), [[1.0, 0, 0], [0, 0, 0]])
    with pytest.raises(ValueError, match=r"P must have shape \(N, 3\), found \(3,\)"):
        Lines3D.from_endpoints(np.zeros(3), np.ones(3))
    with pytest.raises(ValueError, match="Plücker"):
        Lines3D([[1.0, 0, 0]], [[1.0, 0, 0]])
    with pytest.raises(DegenerateError, match="non-finite"):
        Lines3D.from_endpoints([[np.nan, 0, 0]], [[1.0, 0, 0]])


def _toy_obs():
    h = np.array([[0.0, 0.0, 1], [0.1, 0.0, 1], [0.0, 0.1, 1], [0.0, 0.2, 1], [0.3, 0.3, 1], [0.2, 0.2, 1]])
    return Observations.from_slices([0, 1, 2], [h[:2], h[2:4], h[4:]], slice_time=[0.0, 0.0, 0.1],
                                    slice_window=[0, 0, 1])


def test_observations_select_window_subset():
    obs = _toy_obs()
    assert (obs.n_slices, obs.n_events) == (3, 6)
    np.testing.assert_allclose(np.abs(obs.slice_normal), [[0, 1, 0], [1, 0, 0], [1 / 2**0.5, 1 / 2**0.5, 0]],
                               atol=1e-12)
    w1 = obs.window(1)
    assert w1.n_slices == 1 and w1.n_events == 2 and w1.slice_line.tolist() == [2]
    assert w1.event_slice.tolist() == [0, 0]
    s = obs.subset([0, 2])
    assert s.slice_line.tolist() == [0, 2] and s.event_slice.tolist() == [0, 0, 1, 1]
    np.testing.assert_allclose(s.event_bearing, obs.event_bearing[[0, 1, 4, 5]])
    assert obs.events_select([0, 1, 2]).n_events == 3
    assert obs.windows.tolist() == [0, 1] and obs.events_per_slice().tolist() == [2, 2, 2]
    with pytest.raises(DegenerateError, match="window 5 is empty"):
        obs.window(5)
    assert "3 slices" in repr(obs)
    with pytest.raises(ValueError):
        obs.slice_time[0] = 3.0  # read-only arrays


def test_observations_validation_names_field_and_shape():
    obs = _toy_obs()
    f = dict(slice_line=obs.slice_line, slice_time=obs.slice_time, slice_normal=obs.slice_normal,
             slice_window=obs.slice_window, event_slice=obs.event_slice, event_bearing=obs.event_bearing,
             event_time=obs.event_time)
    cases = [
        (dict(slice_time=np.zeros(2)), ValueError, r"slice_time must have 3 rows .* found shape \(2,\)"),
        (dict(slice_normal=np.zeros((3, 2))), ValueError, r"slice_normal must have shape \(N, 3\), found \(3, 2\)"),
        (dict(slice_normal=np.zeros((3, 3))), DegenerateError, "slice_normal is zero"),
        (dict(slice_normal=np.full((3, 3), np.nan)), DegenerateError, "slice_normal is NaN"),
        (dict(event_slice=np.array([0, 0, 1, 1, 2, 3])), ValueError, r"event_slice must index into \[0, 3\)"),
        (dict(event_bearing=np.ones((6, 2))), ValueError, r"event_bearing must have shape \(N, 3\)"),
        (dict(event_bearing=2 * np.ones((6, 3))), ValueError, r"\(x, y, 1\)"),
        (dict(event_time=np.array([0, 0, 0, 0, 0, np.inf])), DegenerateError, "event_time contains 1 non-finite"),
        (dict(slice_line=np.array([0.5, 1, 2])), ValueError, "slice_line must hold integers"),
    ]
    for change, exc, msg in cases:
        with pytest.raises(exc, match=msg):
            Observations(**{**f, **change})


def test_event_plane_fits_noise_free():
    rng = np.random.default_rng(1)
    l = rng.normal(size=(40, 3))  # image lines a x + b y + c = 0 (normalised)
    x = rng.uniform(-0.4, 0.4, (40, 5))
    y = -(l[:, :1] * x + l[:, 2:]) / l[:, 1:2]
    h = np.stack([x, y, np.ones_like(x)], axis=-1).reshape(-1, 3)
    es = np.repeat(np.arange(40), 5)
    n_true = l / np.linalg.norm(l, axis=1, keepdims=True)
    for n in (fit_normals_svd(h, es, 40), fit_normals_reference(h, es, 40), fit_normals(h, es, 40)):
        np.testing.assert_allclose(np.abs(np.sum(n * n_true, axis=1)), 1, atol=1e-12)
    with pytest.raises(ValueError, match="normal_fit must be"):
        fit_normals(h, es, 40, method="ols")
    with pytest.raises(DegenerateError, match="needs >= 2 events"):
        fit_normals(h[:6], es[:6], 2)


def test_reference_fit_failures_are_faithful():
    # exactly horizontal line y = 0.1: the reference's x = (y - b)/a is 0/0 -> NaN
    h_hor = np.array([[0.0, 0.1, 1], [0.2, 0.1, 1], [0.3, 0.1, 1]])
    # exactly vertical line x = 0.2: MATLAB's singular polyfit still gives the line x = 0.2
    h_ver = np.array([[0.2, 0.0, 1], [0.2, 0.1, 1], [0.2, 0.3, 1]])
    h = np.concatenate([h_hor, h_ver])
    es = np.repeat([0, 1], 3)
    n = fit_normals_reference(h, es, 2)
    assert np.all(np.isnan(n[0]))
    np.testing.assert_allclose(np.abs(n[1] @ np.array([1, 0, -0.2]) / np.linalg.norm([1, 0, -0.2])), 1, atol=1e-12)
    # numpy's minimum-norm polyfit would be about 90 degrees off on the vertical line
    with pytest.warns(np.exceptions.RankWarning):
        a, b = np.polyfit(h_ver[:, 0], h_ver[:, 1], 1)
    n_np = np.array([a, -1.0, b]) / np.linalg.norm([a, -1.0, b])
    assert abs(n_np @ n[1]) < 0.3
    # the SVD fit has neither failure
    n_svd = fit_normals_svd(h, es, 2)
    np.testing.assert_allclose(np.abs(n_svd @ np.array([0, 1, -0.1]) / np.linalg.norm([0, 1, -0.1]))[0], 1,
                               atol=1e-12)
