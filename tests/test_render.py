"""Tests of the event renderer (``eventgeom.realdata.render``) on synthetic textures with known motion.

Geometry of the synthetic scenes: the wall is the world plane ``z = 1`` (``n = (0, 0, 1)``,
``d = 1``), texture axes along world x and y; the camera looks along +z with ``R = I`` and its
centre moves along x at ``v`` m/s, so the world point seen by pixel column ``u`` at time ``t`` is
``x = (u - cx) / f + x0 + v t`` (depth 1 m, no distortion).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from eventgeom import PinholeCamera
from eventgeom.io import EventArray, Trajectory, read_events, write_events
from eventgeom.realdata.render import (
    LABEL,
    EventRenderer,
    PlaneTexture,
    RenderParams,
    compare_streams,
    render_events,
    render_trajectory,
    step_times,
)

F, W, H = 50.0, 64, 48
CAM = PinholeCamera.from_params(F, F, (W - 1) / 2, (H - 1) / 2, W, H)
PLANE = (np.array([0.0, 0.0, 1.0]), 1.0)
TEXEL = 0.005
EXTENT = 2.0  # texture spans [-EXTENT, EXTENT]^2 metres


def make_texture(fn) -> PlaneTexture:
    """A texture of the plane z = 1 with linear intensity ``fn(x)`` (x in metres, world)."""
    n = int(round(2 * EXTENT / TEXEL)) + 1
    x = -EXTENT + TEXEL * np.arange(n)
    img = np.repeat(fn(x)[None, :], n, axis=0).astype(np.float32)
    return PlaneTexture(img, np.array([-EXTENT, -EXTENT, 1.0]), np.eye(3)[:, :2], TEXEL, PLANE[0], PLANE[1],
                        np.ones(img.shape, np.int16), np.zeros(0, np.int64))


def step_edge(x):
    return (x >= 0).astype(float)  # black left of x = 0, white right of it


def translating_rec(x0: float, v: float, T: float, rate: float = 200.0) -> SimpleNamespace:
    """A recording-like object: camera translating along +x at ``v`` m/s from ``x0`` during ``T`` s."""
    ts = np.linspace(0.0, T, int(round(T * rate)) + 1)
    pos = np.column_stack([x0 + v * ts, np.zeros_like(ts), np.zeros_like(ts)])
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (ts.size, 1))
    return SimpleNamespace(camera=CAM, trajectory=Trajectory(ts, pos, quat), image_times=np.zeros(0),
                           image_paths=[])


def run(tex: PlaneTexture, x0: float, v: float, T: float, params: RenderParams, seed: int = 0,
        zero_reference: bool = True):
    """Step the renderer along the translation with adaptive steps; ``zero_reference`` starts every
    pixel's reference at its initial level (instead of a random point inside the threshold band)."""
    rec = translating_rec(x0, v, T)
    ts = step_times(rec, PLANE, 0.0, T, params)
    R, t = rec.trajectory.poses_at(ts)
    r = EventRenderer(CAM, tex, params, np.random.default_rng(seed))
    r.reset(ts[0], R[0], t[0])
    if zero_reference:
        r.L_ref = r.L_prev.copy()
    return r, r.advance(ts[1:], R[1:], t[1:])


QUIET = dict(shot_noise_rate=0.0, refractory_period=0.0, pose_smoothing=0.0)


def test_edge_polarity_places_and_counts():
    # The edge sweeps every pixel from black to white: only ON events, each column's events at the
    # time the edge passes it, and floor(contrast / C) events per pixel with C = 0.5, sigma = 0.
    p = RenderParams(threshold_on=0.5, threshold_off=0.5, threshold_sigma=0.0, **QUIET)
    x0, v, T = -0.8, 1.0, 1.6
    _, (te, x, y, pol) = run(make_texture(step_edge), x0, v, T, p)
    assert te.size > 0 and np.all(pol == 1)
    assert np.all(np.diff(te) >= 0)
    contrast = math.log((1 + p.log_eps) / p.log_eps)
    counts = np.bincount(y.astype(int) * W + x, minlength=W * H)
    assert np.all(counts == math.floor(contrast / 0.5))
    # the edge passes column u at t_u = (0 - (u - cx)/f - x0) / v; the texel-wide bilinear ramp
    # spreads the crossings over TEXEL / v = 5 ms, so every event lies within 5 ms (+ 1 us) of t_u
    t_u = (-(x - CAM.cx) / F - x0) / v
    assert np.max(np.abs(te - t_u)) < TEXEL / v + 1e-6
    # reverse motion: white -> black, only OFF events
    _, (_, _, _, pol2) = run(make_texture(step_edge), 0.8, -1.0, T, p)
    assert pol2.size == pol.size and np.all(pol2 == 0)


def test_timestamps_interpolated_on_a_log_linear_ramp():
    # log intensity linear in x over [-0.5, 0.5] m (slope b): crossing k of pixel u happens at
    # x_k = -0.5 + k C / b, i.e. t = (x_k - (u - cx)/f - x0) / v, whatever the render steps are.
    eps, b, C = 0.05, 3.0, 0.25
    p = RenderParams(threshold_on=C, threshold_off=C, threshold_sigma=0.0, log_eps=eps,
                     max_displacement_px=2.0, **QUIET)
    L0 = math.log(0.1)

    def ramp(x):
        return np.exp(L0 + b * (np.clip(x, -0.5, 0.5) + 0.5)) - eps

    x0, v, T = -1.2, 1.0, 2.4
    _, (te, x, y, pol) = run(make_texture(ramp), x0, v, T, p)
    assert np.all(pol == 1)
    order = np.lexsort((te, y, x))
    te, x, y = te[order], x[order], y[order]
    pix = y.astype(int) * W + x
    first = np.r_[True, pix[1:] != pix[:-1]]
    k = np.arange(te.size) - np.maximum.accumulate(np.where(first, np.arange(te.size), 0)) + 1
    # the pixel's own start level: it already sits inside the ramp if it starts right of x = -0.5
    x_start = (x - CAM.cx) / F + x0
    L_start = b * (np.clip(x_start, -0.5, 0.5) + 0.5)
    x_k = -0.5 + (L_start + k * C) / b
    t_pred = (x_k - x_start) / v
    # bilinear sampling of exp() on 5 mm texels: relative error (b * TEXEL)^2 / 8 ~ 3e-5 in L,
    # i.e. 1e-5 m along x, 1e-5 s in time; the render steps themselves add no error here
    assert np.max(np.abs(te - t_pred)) < 1e-4
    assert np.all(np.bincount(pix, minlength=W * H) == math.floor(b * 1.0 / C + 1e-9))


def test_threshold_variation_is_honoured():
    p = RenderParams(threshold_on=0.5, threshold_off=0.5, threshold_sigma=0.1, **QUIET)
    r, (te, x, y, pol) = run(make_texture(step_edge), -0.8, 1.0, 1.6, p, seed=3)
    contrast = math.log((1 + p.log_eps) / p.log_eps)
    counts = np.bincount(y.astype(int) * W + x, minlength=W * H)
    expected = np.floor(contrast / r.C_on.astype(float))
    assert np.std(r.C_on) == pytest.approx(0.1, rel=0.1)  # 3072 draws: std within ~3 %
    assert len(np.unique(expected)) >= 3  # the variation changes the counts ...
    # ... exactly as floor(contrast / C_i) (float32 thresholds: an off-by-one is allowed only
    # where contrast / C_i is within 1e-5 of an integer)
    near = np.abs(contrast / r.C_on - np.round(contrast / r.C_on)) < 1e-5
    assert np.all((counts == expected) | near)


def test_refractory_period_is_respected():
    # fast edge, low threshold: many crossings per pixel within a few ms
    base = dict(threshold_on=0.1, threshold_off=0.1, threshold_sigma=0.0, shot_noise_rate=0.0,
                pose_smoothing=0.0)
    x0, v, T = -0.8, 20.0, 0.08
    _, (t_free, x_free, y_free, _) = run(make_texture(step_edge), x0, v, T, RenderParams(**base,
                                                                                      refractory_period=0.0))
    refr = 2e-4
    _, (te, x, y, _) = run(make_texture(step_edge), x0, v, T, RenderParams(**base, refractory_period=refr))
    pix = y.astype(int) * W + x
    order = np.lexsort((te, pix))
    same = pix[order][1:] == pix[order][:-1]
    gaps = np.diff(te[order])[same]
    assert gaps.size > 0 and gaps.min() >= refr - 1e-9
    assert 0 < te.size < t_free.size  # some crossings were suppressed, not all


def test_shot_noise_rate_and_polarity():
    # a static camera sees no change: every event is shot noise, Poisson with the given rate
    p = RenderParams(shot_noise_rate=5.0, shot_noise_on_fraction=0.7, pose_smoothing=0.0)
    _, (te, x, y, pol) = run(make_texture(step_edge), -0.8, 0.0, 1.0, p, seed=5)
    mean = 5.0 * W * H * 1.0
    assert abs(te.size - mean) < 5 * math.sqrt(mean)  # 5 sigma of a Poisson count
    assert abs(pol.mean() - 0.7) < 5 * math.sqrt(0.21 / te.size)
    assert np.all((te > 0) & (te <= 1.0)) and np.all(np.diff(te) >= 0)


def test_steps_bound_the_displacement():
    p = RenderParams(max_displacement_px=0.5, pose_smoothing=0.0, base_step=0.01)
    rec = translating_rec(-0.8, 1.0, 1.0)
    ts = step_times(rec, PLANE, 0.0, 1.0, p)
    assert ts[0] == 0.0 and ts[-1] == 1.0 and np.all(np.diff(ts) > 0)
    # translation parallel to the plane at depth 1: every pixel moves f * v * dt
    disp = F * 1.0 * np.diff(ts)
    assert disp.max() <= 0.5 + 1e-9
    assert ts.size - 1 <= math.ceil(F * 1.0 / 0.5) + 100  # no more than one extra step per base step


def test_render_events_determinism_and_range():
    rec = translating_rec(-0.8, 1.0, 1.0)
    tex = make_texture(step_edge)
    p = RenderParams(shot_noise_rate=1.0)
    a = render_events(rec, PLANE, 0.2, 0.7, p, rng=7, progress=False, texture=tex)
    b = render_events(rec, PLANE, 0.2, 0.7, p, rng=np.random.default_rng(7), progress=False, texture=tex)
    c = render_events(rec, PLANE, 0.2, 0.7, p, rng=8, progress=False, texture=tex)
    assert isinstance(a, EventArray) and len(a) > 100
    assert a == b
    assert a != c
    assert a.t.min() > 0.2 and a.t.max() <= 0.7 and np.all(np.diff(a.t) >= 0)
    assert a.x.min() >= 0 and a.x.max() < W and a.y.min() >= 0 and a.y.max() < H
    # start/end are clipped to the ground truth; no overlap raises
    d = render_events(rec, PLANE, -5.0, 0.3, p, rng=7, progress=False, texture=tex)
    assert d.t.min() > 0.0
    with pytest.raises(ValueError, match="does not overlap"):
        render_events(rec, PLANE, 2.0, 3.0, p, rng=7, progress=False, texture=tex)


def test_output_round_trip(tmp_path):
    rec = translating_rec(-0.8, 1.0, 1.0)
    ev = render_events(rec, PLANE, 0.0, 1.0, RenderParams(), rng=1, progress=False,
                       texture=make_texture(step_edge))
    path = tmp_path / "events.txt"
    write_events(path, ev)
    back = read_events(path)
    assert len(back) == len(ev)
    np.testing.assert_array_equal(back.x, ev.x)
    np.testing.assert_array_equal(back.y, ev.y)
    np.testing.assert_array_equal(back.p, ev.p)
    assert np.max(np.abs(back.t - ev.t)) <= 0.5e-9 + 1e-12  # written to whole nanoseconds


def test_bad_inputs():
    with pytest.raises(ValueError, match="threshold_on"):
        RenderParams(threshold_on=-0.1)
    with pytest.raises(ValueError, match="shot_noise_on_fraction"):
        RenderParams(shot_noise_on_fraction=2.0)
    rec = translating_rec(-0.8, 1.0, 1.0)
    with pytest.raises(ValueError, match="wall plane normal"):
        step_times(rec, (np.zeros(2), 1.0), 0.0, 1.0)
    with pytest.raises(ValueError, match="wall_plane_or_map"):
        step_times(rec, 3.0, 0.0, 1.0)
    r = EventRenderer(CAM, make_texture(step_edge), RenderParams(), np.random.default_rng(0))
    with pytest.raises(RuntimeError, match="reset"):
        r.advance([0.1], np.eye(3)[None], np.zeros((1, 3)))
    r.reset(0.0, np.eye(3), np.zeros(3))
    with pytest.raises(ValueError, match="increase"):
        r.advance([0.0], np.eye(3)[None], np.zeros((1, 3)))


def test_compare_streams():
    rng = np.random.default_rng(11)
    n = 5000
    t = np.sort(rng.uniform(0, 1, n))
    x = rng.integers(10, 30, n)
    y = rng.integers(5, 20, n)
    p = (rng.random(n) < 0.4).astype(np.int8)
    a = EventArray(t, x, y, p)
    s = compare_streams(a, a, CAM, bin_width=0.1)
    assert s["rate_ratio"] == 1.0 and s["spatial_corr"] == pytest.approx(1.0)
    assert s["spatial_tv"] == pytest.approx(0.0, abs=1e-12) and s["on_fraction_diff"] == 0.0
    assert LABEL in s["label"]
    shifted = EventArray(t, x + 30, y, 1 - p)
    s2 = compare_streams(a, shifted, CAM, bin_width=0.1)
    assert s2["spatial_corr"] < 0.3 and s2["spatial_tv"] > 0.8
    assert s2["on_fraction_diff"] == pytest.approx(1 - 2 * p.mean())
    assert s2["centroid_shift_px"] == pytest.approx(30.0)
    with pytest.raises(ValueError, match="no events"):
        compare_streams(a, shifted, CAM, t_range=(2.0, 3.0))


@pytest.mark.slow
def test_real_slice_statistics():
    # rendered vs real over the real first 0.5 s (needs the data; builds or loads the texture)
    from eventgeom.paths import DataNotFoundError, dataset_dir

    try:
        dataset_dir()
    except DataNotFoundError as e:
        pytest.skip(str(e))
    from eventgeom.io import load_ecd
    from eventgeom.realdata.render import cached_texture
    from eventgeom.realdata.wallmap import load_map

    rec = load_ecd()
    wmap = load_map()
    tex = cached_texture(rec, wmap)
    ev = render_events(rec, wmap, 0.0, 0.5, rng=0, progress=False, texture=tex)
    s = compare_streams(rec.events, ev, rec.camera)
    # the defaults are calibrated on this slice (rate ratio 0.99, ON 42.5 % vs 41.3 %); the
    # bounds leave room for a rebuilt map / texture, and would catch a broken geometry (a wrong
    # pose convention puts the edges elsewhere: spatial correlation near 0)
    assert 0.6 < s["rate_ratio"] < 1.6
    assert abs(s["on_fraction_diff"]) < 0.06
    assert s["spatial_corr"] > 0.8


def test_render_trajectory_applies_the_maps_camera_offset():
    rec = translating_rec(-0.8, 1.0, 1.0)
    p = RenderParams(pose_smoothing=0.0)
    ts = np.array([0.1, 0.5])
    R0, t0 = render_trajectory(rec, PLANE, p).poses_at(ts)
    wmap = SimpleNamespace(plane_n=PLANE[0], plane_d=PLANE[1], camera_offset=np.array([0.01, 0.0, 0.0]))
    R1, t1 = render_trajectory(rec, wmap, p).poses_at(ts)
    np.testing.assert_allclose(R1, R0)
    np.testing.assert_allclose(t1, t0 - [0.01, 0.0, 0.0])
    # the offset moves the rendered edge: f * 1 cm at depth 1 m = 0.5 px of the 64-px sensor
    tex = make_texture(step_edge)
    a = render_events(rec, PLANE, 0.0, 1.0, RenderParams(shot_noise_rate=0.0), rng=0, progress=False, texture=tex)
    b = render_events(rec, wmap, 0.0, 1.0, RenderParams(shot_noise_rate=0.0), rng=0, progress=False, texture=tex)
    # t_cw -> t_cw - offset moves the camera centre by +1 cm along x: the edge passes 10 ms earlier
    assert np.median(b.t) == pytest.approx(np.median(a.t) - 0.01, abs=2e-3)
    # a recording whose trajectory already has the offset renders the same poses from a plain plane
    rec_off = SimpleNamespace(**{**vars(rec), "trajectory": rec.trajectory.with_camera_offset([0.01, 0.0, 0.0])})
    R2, t2 = render_trajectory(rec_off, PLANE, p).poses_at(ts)
    np.testing.assert_allclose(t2, t1, atol=1e-15)


def test_figures_carry_the_label():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from eventgeom.realdata.render import comparison_figure, event_frame_figure, sequence_figure, texture_figure

    rec = translating_rec(-0.8, 1.0, 1.0)
    rec.events = EventArray.empty()
    tex = make_texture(step_edge)
    ev = render_events(rec, PLANE, 0.0, 1.0, RenderParams(shot_noise_rate=1.0), rng=2, progress=False, texture=tex)
    wmap = SimpleNamespace(plane_n=PLANE[0], plane_d=PLANE[1], camera_offset=np.zeros(3),
                           segments=np.array([[[0.0, -0.5, 1.0], [0.0, 0.5, 1.0]]]))
    figs = [comparison_figure(ev, ev.select(np.arange(0, len(ev), 2)), CAM, bin_width=0.1),
            texture_figure(tex), sequence_figure(rec, ev), event_frame_figure(rec, ev, 0.5, 0.01, wmap)]
    for fig in figs:
        texts = [fig._suptitle.get_text() if fig._suptitle else ""] + [a.get_title() for a in fig.axes]
        assert any(LABEL in s.lower() for s in texts)
        plt.close(fig)


def test_render_to_dir_builds_the_texture_with_the_maps_camera_offset(tmp_path, monkeypatch):
    # the texture must be built along the same poses as the events: from the map itself (its
    # camera offset), never from its bare plane
    from eventgeom.realdata.render import run as run_mod

    seen = []

    def fake_cached_texture(rec, wall, params=None, cache=True, progress=False):
        seen.append(render_trajectory(rec, wall, RenderParams(pose_smoothing=0.0)).camera_offset)
        return make_texture(step_edge)

    monkeypatch.setattr(run_mod, "cached_texture", fake_cached_texture)
    rec = translating_rec(-0.8, 1.0, 1.0)
    wmap = SimpleNamespace(plane_n=PLANE[0], plane_d=PLANE[1], camera_offset=np.array([0.01, 0.0, 0.0]))
    meta = run_mod.render_to_dir(rec, wmap, 0.0, 0.5, tmp_path, RenderParams(shot_noise_rate=0.0),
                                 progress=False, cache=False)
    np.testing.assert_array_equal(seen, [[0.01, 0.0, 0.0]])
    assert meta["camera_offset_m"] == [0.01, 0.0, 0.0] and meta["n_events"] == len(read_events(tmp_path / "events.txt"))


@pytest.mark.slow
def test_rendered_events_fit_the_map_like_the_real_events(tmp_path):
    # what `python -m eventgeom realdata render` writes, over the real first 0.5 s, scored as the
    # real events are: median distance (undistorted px) to the nearest map segment projected at the
    # ground-truth pose with the map's camera offset. Measured: real 0.562 px, rendered 0.724 px
    # (the remainder is a 0.3 px one-sided shift of the rendered edges, mostly OFF events, at the
    # real events' spread); with the texture built from the bare plane (no offset) 2.29 px.
    from eventgeom.paths import DataNotFoundError, dataset_dir

    try:
        dataset_dir()
    except DataNotFoundError as e:
        pytest.skip(str(e))
    from eventgeom.io import load_ecd
    from eventgeom.realdata.render import render_to_dir
    from eventgeom.realdata.wallmap import event_distances, load_map

    rec = load_ecd()
    wmap = load_map()
    render_to_dir(rec, wmap, 0.0, 0.5, tmp_path, seed=0, progress=False)
    rendered = read_events(tmp_path / "events.txt")
    recc = rec.with_camera_offset(wmap.camera_offset)
    d_real, _ = event_distances(recc, wmap, rec.events)
    d_rend, _ = event_distances(recc, wmap, rendered)
    assert 0.8 < len(rendered) / len(rec.events) < 1.25  # same event rate (calibrated: 0.95 here)
    assert np.median(d_rend) < np.median(d_real) + 0.25
    assert np.median(d_rend) < 0.8
    assert np.mean(d_rend < 2.0) > 0.75  # real: 93 %, rendered 84 %; from the bare plane: 44 %
