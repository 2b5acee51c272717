"""Nothing silently wrong: point-like slices, wrong poses that used to pass, and the reliable verdict."""

from __future__ import annotations

import numpy as np
import pytest

from eventgeom import DegenerateError, Observations
from eventgeom.metrics import geodesic_error_deg, rotation_error_deg
from eventgeom.simulate import REFERENCE_PROTOCOL, reference_scene
from eventgeom.solvers import abs_lin, abs_pol, abs_pol_minimal
from eventgeom.solvers._common import usable_slices

REF = dict(REFERENCE_PROTOCOL)


def test_abs_pol_refined_on_clean_subsets_is_never_grossly_wrong():
    """6-14 of the reference protocol's 20 lines, 1 px: no refined pose > 10 deg off, and every pose
    the verdict calls reliable is within 2 deg."""
    bad = []
    for i in range(300):
        rng = np.random.default_rng(10_000 + i)
        sc = reference_scene(rng, **REF)
        w0 = sc.obs.window(0)
        ids = rng.choice(20, int(rng.integers(6, 15)), replace=False)
        ps, info = abs_pol(sc.lines, w0.subset(ids), refine=True, return_info=True)
        e = rotation_error_deg(sc.pose.R, ps[0].R)
        if e > 10 or (info.reliable and e > 2):
            bad.append((i, e, info.reliable))
    assert not bad, bad


def _point_like(obs: Observations, slices, rng) -> Observations:
    """``obs`` with the events of ``slices`` moved onto one pixel and their normals made arbitrary (as a
    plane fit of a point gives)."""
    h = obs.event_bearing.copy()
    n = obs.slice_normal.copy()
    for s in slices:
        ev = obs.event_slice == s
        h[ev] = h[np.flatnonzero(ev)[0]]
        n[s] = np.cross(h[np.flatnonzero(ev)[0]], rng.normal(size=3))
    return Observations(obs.slice_line, obs.slice_time, n, obs.slice_window, obs.event_slice, h, obs.event_time)


def test_point_like_slices_are_dropped_and_counted():
    rng = np.random.default_rng(3)
    for seed in range(20):
        sc = reference_scene(np.random.default_rng(seed), n_lines=10, n_samples=1, n_events=8)
        obs = _point_like(sc.obs, [1, 4], rng)
        assert usable_slices(obs).tolist() == [s not in (1, 4) for s in range(10)]
        for f in (abs_lin, abs_pol):
            ps, info = f(sc.lines, obs, return_info=True)
            assert info.detail["dropped_slices"] == 2
            assert geodesic_error_deg(sc.pose.R, ps[0].R) < 1e-6
    sc = reference_scene(np.random.default_rng(0), n_lines=3, n_samples=1, n_events=8)
    with pytest.raises(DegenerateError, match="do not determine an event plane"):
        abs_pol_minimal(sc.lines, _point_like(sc.obs, [2], rng))
    with pytest.raises(DegenerateError, match="determine an event plane"):
        abs_pol(sc.lines, _point_like(sc.obs, [0, 1, 2], rng))


def test_isotropic_blobs_are_not_event_planes():
    """A slice whose events scatter as much across as along (a blob, noise around one pixel) is not usable;
    a 2-event slice and a long noisy one are."""
    rng = np.random.default_rng(5)
    blob = np.concatenate([0.01 + 1e-3 * rng.normal(size=(15, 2)), np.ones((15, 1))], axis=1)
    line = np.concatenate([np.linspace(-0.2, 0.2, 15)[:, None], 1e-3 * rng.normal(size=(15, 1)), np.ones((15, 1))], 1)
    two = np.array([[0.0, 0.0, 1.0], [0.1, 0.05, 1.0]])
    obs = Observations.from_slices([0, 1, 2], [blob, line, two])
    assert usable_slices(obs).tolist() == [False, True, True]


def test_verdict_fields_on_a_good_and_on_a_degenerate_pose():
    sc = reference_scene(np.random.default_rng(1), **REF)
    w0 = sc.obs.window(0)
    for f in (abs_lin, lambda L, o, return_info: abs_pol(L, o, refine=True, return_info=return_info)):
        _, info = f(sc.lines, w0, return_info=True)
        assert info.reliable and info.reasons == ()
        cov = info.detail["covariance"]
        assert cov.shape == (6, 6) and np.all(np.linalg.eigvalsh(cov) > 0)
        assert 0 < info.detail["rotation_bound_deg"] < 0.5
        assert 0.5 < info.detail["sigma"] * 800 < 2.0  # 1 px at f = 800
    # every line through one point: the translation along the ray is not determined
    from eventgeom.experiments.degeneracy import degenerate_scene

    sc = degenerate_scene(np.random.default_rng(2), "concurrent", 0.0)
    for f in (abs_lin, abs_pol):
        try:
            _, info = f(sc.lines, sc.obs.window(0), return_info=True)
        except DegenerateError:
            continue
        assert not info.reliable and any("bound" in r for r in info.reasons)


def test_a_wrong_pose_is_flagged():
    """The mirror pose through a planar map (events behind the camera) and a pose 20 deg off are not reliable."""
    from eventgeom.geometry import Pose, so3_exp
    from eventgeom.simulate import planar_scene
    from eventgeom.solvers._common import pose_scores
    from eventgeom.solvers._planar import fit_plane, mirrored
    from eventgeom.solvers._verdict import pose_verdict

    sc = planar_scene(np.random.default_rng(4), pixel_noise=1.0, n_samples=1)
    w0 = sc.obs.window(0)
    N = fit_plane(sc.lines, w0.lines_used).normal
    Rm = mirrored(sc.pose.R[None], N)[0]
    from eventgeom.solvers._common import translation_lsq

    bad = [Pose(Rm, translation_lsq(sc.lines, w0, Rm)[0]),
           Pose(so3_exp([0.35, 0.0, 0.0]) @ sc.pose.R, sc.pose.t)]
    for p in bad:
        front = float(pose_scores(sc.lines, w0, p.R[None], p.t[None])[1][0])
        v = pose_verdict(sc.lines, w0, p, front)
        assert not v.reliable and v.reasons
    v = pose_verdict(sc.lines, w0, sc.pose, 1.0)
    assert v.reliable


def test_verdict_variants_counts_each_definition():
    """The three verdict variants count wrong/good exactly as documented (hand-built rows)."""
    import pandas as pd

    from eventgeom.experiments.degeneracy import verdict_variants

    df = pd.DataFrame(dict(rot=[0.1, 0.1, 5.0, 179.0], centre_err=[0.01, 3.0, 0.01, 9.0], depth=[1.0] * 4,
                           reliable=[True, False, False, False],
                           reasons=["", "translation bound", "rotation bound", "translation bound"]))
    v = verdict_variants(df)
    assert v.loc["whole pose", "wrong_but_reliable"] == 0.0
    assert v.loc["whole pose", "good_but_unreliable"] == 0.5      # row 1: rotation good, translation flagged
    assert v.loc["rotation only", "wrong_but_reliable"] == 1 / 3  # rows 0, 1, 3 pass; row 3 is 179 deg off
    assert v.loc["rotation only", "good_but_unreliable"] == 0.0
    assert v.loc["whole pose, centre", "good_but_unreliable"] == 0.0  # row 1 is not good once the centre counts


def test_verdict_trials_rows_are_solved_poses():
    from eventgeom.experiments.degeneracy import VERDICT_SETTINGS, verdict_trials

    df = verdict_trials(1, "abs_lin")
    assert 0 < len(df) <= len(VERDICT_SETTINGS)
    assert (df["rot"] >= 0).all() and (df["depth"] > 0).all()
    generic = df[(df["kind"] != "planar") & (df["x"] == 1.0)]
    assert len(generic) == 3 and generic["reliable"].all() and (generic["rot"] < 2).all()
