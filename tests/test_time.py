"""Absolute time: an explicit t0 in Observations and the velocity solvers, consistency and unit checks."""

import numpy as np
import pytest

from eventgeom import DegenerateError, Observations, Pose, Velocity
from eventgeom.constraints import event_image_lines, omega_rows, v_rows
from eventgeom.metrics import velocity_error_pct
from eventgeom.simulate import async_scene, reference_scene
from eventgeom.solvers import vel_lin, vel_opt

PROTOCOL = dict(n_lines=20, n_samples=20, n_events=15, max_time=0.1)


def shifted(obs: Observations, T: float, t0: float | None = None) -> Observations:
    """``obs`` with every time on a clock offset by ``T`` seconds, reference time ``t0`` (default ``T``)."""
    return Observations(obs.slice_line, obs.slice_time + T, obs.slice_normal, obs.slice_window, obs.event_slice,
                        obs.event_bearing, obs.event_time + T, t0=T if t0 is None else t0)


def rounded(obs: Observations, T: float) -> Observations:
    """``obs`` with the times the clock offset ``T`` rounds to, back at ``t0 = 0``: ``(t + T) - T``."""
    return Observations(obs.slice_line, (obs.slice_time + T) - T, obs.slice_normal, obs.slice_window,
                        obs.event_slice, obs.event_bearing, (obs.event_time + T) - T)


@pytest.mark.parametrize("T", [30.0, 1.7e9])
@pytest.mark.parametrize("solver", [vel_lin, vel_opt])
@pytest.mark.parametrize("scene", ["reference", "async"])
def test_results_do_not_depend_on_the_clock_offset(T, solver, scene):
    """Times shifted by T with t0 = T give the velocity of the unshifted scene: bit for bit the one of the
    times the offset clock can represent ((t + T) - T, formed once in float64), and within the effect of
    that rounding of the original (30 s: ulp 3.6e-15 s, below vel_opt's stopping tolerance: 1e-5 % =
    1e-7 relative; 1.7e9 s: ulp 2.4e-7 s over a 0.1 s span, up to ~1e-5 relative, checked at 1e-3 %)."""
    rng = np.random.default_rng(41)
    make = reference_scene if scene == "reference" else async_scene
    for _ in range(3):
        sc = make(rng, pixel_noise=1.0, time_noise=1e-3, **PROTOCOL)
        ref = solver(sc.lines, sc.obs, sc.pose)[0]
        same = solver(sc.lines, rounded(sc.obs, T), sc.pose)[0]
        got = solver(sc.lines, shifted(sc.obs, T), sc.pose)[0]
        np.testing.assert_allclose(got.omega, same.omega, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(got.v, same.v, rtol=1e-12, atol=1e-14)
        tol = 1e-5 if T < 1e3 else 1e-3
        assert velocity_error_pct(ref.omega, got.omega) < tol
        assert velocity_error_pct(ref.v, got.v) < tol
        # the keyword wins over obs.t0, and t0 = T given either way is the same problem
        kw = solver(sc.lines, shifted(sc.obs, T, t0=0.0), sc.pose, t0=T)[0]
        np.testing.assert_array_equal(kw.omega, got.omega)
        np.testing.assert_array_equal(kw.v, got.v)


def test_noise_free_velocity_on_an_epoch_clock():
    """Noise-free, epoch times (1.7e9 s) with t0 on that clock: the velocity of the times that clock
    represents (bit for bit), near exact: float64 quantises epoch seconds to 2.4e-7 s, windows 5 ms
    apart, so up to ~1e-4 relative (0.05 %) on v; without the explicit t0 it is refused."""
    rng = np.random.default_rng(42)
    T = 1.7e9 + 0.123
    for _ in range(5):
        sc = reference_scene(rng, **PROTOCOL)
        o = shifted(sc.obs, T)
        for f in (vel_lin, vel_opt):
            s = f(sc.lines, o, sc.pose)[0]
            r = f(sc.lines, rounded(sc.obs, T), sc.pose)[0]
            np.testing.assert_array_equal(s.v, r.v)
            assert velocity_error_pct(sc.velocity.v, s.v) < 0.05
            if f is vel_opt:
                assert velocity_error_pct(sc.velocity.omega, s.omega) < 0.05


def test_t0_inside_the_data_uses_the_pose_at_t0():
    """t0 in the middle of the recording, with the pose at that time: the same angular velocity
    (noise-free; the constant-velocity model about another t0 differs from the simulated one at second
    order, |omega| |v| tau^2, measured 2.5e-4 %, checked at 1e-2 %), and t0 by keyword or in obs agree."""
    rng = np.random.default_rng(43)
    sc = reference_scene(rng, **PROTOCOL)
    tm = float(sc.obs.slice_time[sc.obs.slice_window == 10][0])
    pose_m = sc.pose.at(tm, sc.velocity)
    s = vel_opt(sc.lines, sc.obs, pose_m, t0=tm)[0]
    # omega is the same about any t0; v about tm is the velocity of the translation at tm
    assert velocity_error_pct(sc.velocity.omega, s.omega) < 1e-2
    s2 = vel_opt(sc.lines, sc.obs.with_t0(tm), pose_m)[0]
    np.testing.assert_array_equal(s.v, s2.v)


def test_default_t0_far_from_absolute_times_is_refused():
    """Times at 30 s (or an epoch) with t0 left at 0: a ValueError that names t0, not a velocity near zero."""
    rng = np.random.default_rng(44)
    sc = reference_scene(rng, **PROTOCOL)
    for T in (30.0, 1.7e9):
        o = shifted(sc.obs, T, t0=0.0)
        for f in (vel_lin, vel_opt):
            with pytest.raises(ValueError, match="t0"):
                f(sc.lines, o, sc.pose)


def test_mixed_units_and_non_finite_times_are_errors():
    rng = np.random.default_rng(45)
    o = reference_scene(rng, **PROTOCOL).obs
    args = [o.slice_line, o.slice_time, o.slice_normal, o.slice_window, o.event_slice, o.event_bearing,
            o.event_time]
    for T in (0.0, 30.0):
        st, et = o.slice_time + T, o.event_time + T
        for bad in ((st, et * 1e6), (st * 1e6, et), (st, et * 1e3)):  # us / s, s / us, ms / s
            a = list(args)
            a[1], a[6] = bad
            with pytest.raises(ValueError, match="event_time and slice_time"):
                Observations(*a)
    for i, name in ((1, "slice_time"), (6, "event_time")):
        a = list(args)
        a[i] = a[i].copy()
        a[i][3] = np.nan
        with pytest.raises(ValueError, match=name):
            Observations(*a)
    for t0 in (np.nan, np.inf, "noon"):
        with pytest.raises(ValueError, match="t0"):
            Observations(*args, t0=t0)


def test_all_times_at_t0_is_degenerate():
    rng = np.random.default_rng(46)
    sc = reference_scene(rng, **PROTOCOL)
    w = sc.obs.window(3)
    T = float(w.slice_time[0])
    for f in (vel_lin, vel_opt):
        with pytest.raises(DegenerateError, match="equals t0"):
            f(sc.lines, w.with_t0(T), sc.pose)


def test_pose_at_and_constraints_take_t0():
    """Pose.at / at_times and the constraint rows about t0 equal those about 0 with tau = t - t0."""
    rng = np.random.default_rng(47)
    sc = reference_scene(rng, pixel_noise=1.0, **PROTOCOL)
    T = 1.7e9
    tau = np.array([0.0, 0.0125, 0.1])
    vel = Velocity(rng.normal(size=3), rng.normal(size=3))
    R, t = sc.pose.at_times(tau, vel)
    R2, t2 = sc.pose.at_times(T + tau, vel, t0=T)
    tau_r = (T + tau) - T
    R3, t3 = sc.pose.at_times(tau_r, vel)
    np.testing.assert_array_equal(R2, R3)
    np.testing.assert_array_equal(t2, t3)
    np.testing.assert_allclose(R2, R, atol=1e-6)
    p = sc.pose.at(T + 0.05, vel, t0=T)
    q = sc.pose.at((T + 0.05) - T, vel)
    np.testing.assert_allclose(p.R, q.R, atol=1e-12)
    np.testing.assert_allclose(p.t, q.t, atol=1e-12)
    with pytest.raises(ValueError, match="t0"):
        sc.pose.at(1.0, vel, t0=np.nan)
    with pytest.raises(ValueError, match="t"):
        sc.pose.at_times([0.0, np.inf], vel)
    o, o30 = rounded(sc.obs, 30.0), shifted(sc.obs, 30.0)
    w = vel.omega
    for f, args in ((omega_rows, ()), (v_rows, (w,)), (event_image_lines, (w, vel.v))):
        a = f(sc.lines, o, sc.pose, *args)
        b = f(sc.lines, o30, sc.pose, *args)
        c = f(sc.lines, shifted(sc.obs, 30.0, t0=0.0), sc.pose, *args, t0=30.0)
        for x, y, z in zip(np.atleast_1d(a) if f is event_image_lines else a,
                           np.atleast_1d(b) if f is event_image_lines else b,
                           np.atleast_1d(c) if f is event_image_lines else c):
            np.testing.assert_array_equal(x, y)
            np.testing.assert_array_equal(x, z)


def test_helpers_keep_t0_and_positional_construction_works():
    rng = np.random.default_rng(48)
    o = reference_scene(rng, **PROTOCOL).obs
    p = Observations(o.slice_line, o.slice_time, o.slice_normal, o.slice_window, o.event_slice, o.event_bearing,
                     o.event_time)
    assert p.t0 == 0.0
    q = shifted(o, 100.0)
    for r in (q.window(2), q.subset([0, 3]), q.select(q.slice_window < 5), q.events_select(np.arange(10))):
        assert r.t0 == 100.0
    np.testing.assert_array_equal(q.slice_tau, (o.slice_time + 100.0) - 100.0)
    np.testing.assert_array_equal(q.event_tau, (o.event_time + 100.0) - 100.0)
    f = Observations.from_slices([0, 1, 2], [np.c_[rng.normal(size=(4, 2)), np.ones(4)] for _ in range(3)],
                                 slice_time=[5.0, 5.0, 5.01], t0=5.0)
    assert f.t0 == 5.0 and np.all(f.event_tau >= 0)
    assert isinstance(Pose.identity().at(1.0, Velocity.zero(), t0=1.0), Pose)
