"""The data model keeps its promises: read-only copies, one array layout at the boundary, float32 maps,
validated derived objects and index arguments."""

import numpy as np
import pytest

from eventgeom import Lines3D, Observations, Pose, Velocity
from eventgeom.simulate import reference_scene
from eventgeom.solvers import abs_lin, abs_pol, abs_pol_minimal, vel_lin, vel_opt

FIELDS = ("slice_line", "slice_time", "slice_normal", "slice_window", "event_slice", "event_bearing", "event_time")


def _arrays(obs):
    return [getattr(obs, f) for f in FIELDS]


def test_objects_store_read_only_copies_and_leave_the_callers_arrays_alone():
    rng = np.random.default_rng(60)
    sc = reference_scene(rng, n_lines=8, n_samples=3, n_events=4)
    d, m = sc.lines.d.copy(), sc.lines.m.copy()
    L = Lines3D(d, m)
    d[0] = np.nan  # the caller's array changes; the object does not
    assert np.all(np.isfinite(L.d))
    with pytest.raises(ValueError):
        L.d[0, 0] = np.nan
    with pytest.raises(ValueError):
        L.m[...] = 0.0
    R, t = sc.pose.R.copy(), sc.pose.t.copy()
    P = Pose(R, t)
    R[:] = 0.0
    assert abs(np.linalg.det(P.R) - 1) < 1e-12
    with pytest.raises(ValueError):
        P.t[0] = 1.0
    w = np.ones(3)
    V = Velocity(w, w)
    w[0] = 5.0
    assert V.omega[0] == 1.0
    with pytest.raises(ValueError):
        V.v[1] = 2.0
    arrays = [a.copy() for a in _arrays(sc.obs)]
    O = Observations(*arrays)
    for a, f in zip(arrays, FIELDS):
        assert a.flags.writeable, f  # the caller's arrays stay writable
        a[...] = 0 if a.dtype.kind == "i" else 7.0
        assert not np.all(getattr(O, f) == a) or f in ("slice_line", "slice_window", "event_slice"), f
        with pytest.raises(ValueError):
            getattr(O, f)[...] = 1
    np.testing.assert_array_equal(O.event_bearing, sc.obs.event_bearing)
    # derived objects from solvers are read-only too
    p = abs_lin(sc.lines, sc.obs.window(0))[0]
    with pytest.raises(ValueError):
        p.R[0, 0] = 2.0
    for o in (sc.obs.window(1), sc.obs.subset([1, 2]), sc.obs.events_select(np.arange(5))):
        for f in FIELDS:
            assert not getattr(o, f).flags.writeable


def test_derived_lines_are_validated():
    rng = np.random.default_rng(61)
    L = reference_scene(rng, n_lines=6).lines
    for k in (np.nan, np.inf, 0.0, "x"):
        with pytest.raises(ValueError, match="k must be"):
            L.scaled(k)
    for c in ([1.0, 2.0], np.zeros((2, 3)), [np.nan, 0, 0]):
        with pytest.raises(ValueError, match="c"):
            L.translated(c)
    c = rng.normal(size=3)
    T = L.translated(c)
    # the same lines: points p of L are p - c of T
    p = L.closest_points()
    np.testing.assert_allclose(np.cross(p - c, T.d), T.m, atol=1e-12)
    np.testing.assert_allclose(L.scaled(2.5).m, 2.5 * L.m)
    assert not T.m.flags.writeable


def test_index_arguments_out_of_range_name_the_argument():
    rng = np.random.default_rng(62)
    sc = reference_scene(rng, n_lines=6, n_samples=3, n_events=3)
    o, L = sc.obs, sc.lines
    with pytest.raises(ValueError, match="idx"):
        L.subset([0, 6])
    with pytest.raises(ValueError, match="idx"):
        L.subset(np.ones(5, bool))
    with pytest.raises(ValueError, match="mask"):
        o.select([o.n_slices])
    with pytest.raises(ValueError, match="mask"):
        o.select(np.ones(o.n_slices + 1, bool))
    with pytest.raises(ValueError, match="mask"):
        o.events_select([o.n_events + 3])
    with pytest.raises(ValueError, match="mask"):
        o.events_select([0.5])
    with pytest.raises(ValueError, match="line_ids"):
        o.subset([-1])
    with pytest.raises(ValueError, match="line_ids"):
        o.subset([0.5, 1.0])
    # in range: NumPy's meaning (negative from the end), order kept
    assert len(L.subset([-1])) == 1 and np.array_equal(L.subset([-1]).d, L.d[-1:])
    assert o.select([-1]).n_slices == 1
    assert o.events_select(np.arange(o.n_events) % 2 == 0).n_events == (o.n_events + 1) // 2


def test_float32_line_maps_are_accepted():
    """A valid map stored in float32 passes the Plücker check (float64 with a float32 tolerance); a
    moment clearly off the constraint still fails, and float64 keeps its 1e-9 tolerance."""
    rng = np.random.default_rng(63)
    for _ in range(20):
        L = reference_scene(rng, n_lines=30).lines
        L32 = Lines3D(L.d.astype(np.float32), L.m.astype(np.float32))
        assert L32.d.dtype == np.float64
        np.testing.assert_allclose(L32.m, L.m, atol=1e-5 * np.abs(L.m).max())
        Lu = Lines3D(L.d.astype(np.float32) * 3, L.m.astype(np.float32) * 3, unit=False)
        assert Lu.d.dtype == np.float64
    bad = L.m.astype(np.float32) + 1e-3 * L.d.astype(np.float32)
    with pytest.raises(ValueError, match="Plücker"):
        Lines3D(L.d.astype(np.float32), bad)
    with pytest.raises(ValueError, match="Plücker"):
        Lines3D(L.d, L.m + 1e-7 * L.d)


def _variants(scene):
    """The scene's arrays in other layouts: Fortran order, strided views, float32 / int32 copies."""
    L, o = scene.lines, scene.obs

    def fortran(a):
        return np.asfortranarray(a)

    def strided(a):
        big = np.zeros((2 * a.shape[0],) + a.shape[1:], a.dtype)
        big[::2] = a
        return big[::2]

    def low(a):
        return a.astype(np.float32) if a.dtype.kind == "f" else a.astype(np.int32)

    out = {}
    for name, f in (("fortran", fortran), ("strided", strided), ("float32", low)):
        Lv = Lines3D(f(L.d), f(L.m))
        ov = Observations(*[f(a) for a in _arrays(o)])
        if name == "float32":  # compare with float64 observations holding the same (rounded) values; the
            # float32 map itself is accepted only with its dtype's tolerance, so it is its own reference
            ref = (Lv, Observations(*[low(a).astype(a.dtype) for a in _arrays(o)]))
        else:  # built the same way (unit directions renormalised), from C-contiguous arrays
            ref = (Lines3D(L.d, L.m), Observations(*_arrays(o)))
        out[name] = (Lv, ov, ref)
    return out


def test_every_solver_same_answer_whatever_the_input_layout():
    """Fortran-order, strided and float32 inputs reach the solvers as C-contiguous float64 / int64:
    the same answers as the equivalent float64 arrays, bit for bit, and no new compiled signature."""
    from eventgeom.solvers._common import _kernels

    rng = np.random.default_rng(64)
    sc = reference_scene(rng, n_lines=10, n_samples=4, n_events=6, pixel_noise=1.0, time_noise=1e-3)
    pose = sc.pose
    solvers = {
        "abs_lin": lambda L, o: abs_lin(L, o.window(0)),
        "abs_pol": lambda L, o: abs_pol(L, o.window(0), refine=True),
        "abs_pol_minimal": lambda L, o: abs_pol_minimal(L, o.window(0).subset([0, 1, 2])),
        "vel_lin": lambda L, o: vel_lin(L, o, pose),
        "vel_opt": lambda L, o: vel_opt(L, o, pose),
    }
    for f in solvers.values():
        f(sc.lines, sc.obs)  # compile the C-contiguous float64 signatures
    n_sigs = {k: len(getattr(_kernels, k).signatures) for k in ("abs_lin_solve", "pol_slice_arrays",
                                                                  "velocity_residuals_jacobian", "pose_scores")}
    for name, (Lv, ov, (Lr, orf)) in _variants(sc).items():
        for a in (Lv.d, Lv.m, *_arrays(ov)):
            assert a.flags.c_contiguous and a.dtype in (np.float64, np.int64), name
        for sname, f in solvers.items():
            got, want = f(Lv, ov)[0], f(Lr, orf)[0]
            for x, y in ((got.R, want.R), (got.t, want.t)) if hasattr(got, "R") else \
                    ((got.omega, want.omega), (got.v, want.v)):
                np.testing.assert_array_equal(x, y, err_msg=f"{sname} on {name} input")
    for k, n in n_sigs.items():
        assert len(getattr(_kernels, k).signatures) == n, k


def test_other_integer_dtypes_and_layouts_become_int64():
    rng = np.random.default_rng(65)
    o = reference_scene(rng, n_lines=6, n_samples=2, n_events=3).obs
    a = _arrays(o)
    for dt in (np.int8, np.uint16, np.int32):
        p = Observations(a[0].astype(dt), a[1], a[2], a[3].astype(dt), a[4].astype(np.int32), a[5], a[6])
        assert p.slice_line.dtype == p.event_slice.dtype == p.slice_window.dtype == np.int64
