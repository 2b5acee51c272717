"""The contract every registered solver keeps (eventgeom.solvers.SOLVERS): noise-free exactness, ranked
results within the registered count, a clear error just below the registered minimum, batch equals single,
and the README's solver table lists the registry's minimum."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from eventgeom import DegenerateError, Pose, Velocity
from eventgeom.metrics import geodesic_error_deg, velocity_error_pct
from eventgeom.simulate import reference_scene
from eventgeom.solvers import SOLVERS, abs_pol_batch, abs_pol_minimal_batch, stack_problems

ROOT = Path(__file__).resolve().parent.parent


def _scene(seed, spec, n_lines=None, noise=0.0):
    return reference_scene(np.random.default_rng(seed), n_lines=n_lines or max(spec.min_lines, 6),
                           n_samples=max(spec.min_windows, 4), n_events=max(spec.min_events, 4), max_time=0.01,
                           pixel_noise=noise)


def _call(spec, sc, obs, **kw):
    if spec.kind == "pose":
        return spec.fn(sc.lines, obs, **kw)
    return spec.fn(sc.lines, obs, sc.pose, **kw)


@pytest.mark.parametrize("name", sorted(SOLVERS))
def test_noise_free_exact_at_the_minimum_and_ranked(name):
    spec = SOLVERS[name]
    for seed in range(15):
        sc = _scene(seed, spec, n_lines=spec.min_lines)
        obs = sc.obs.window(0) if spec.kind == "pose" else sc.obs
        res, info = _call(spec, sc, obs, return_info=True)
        assert 1 <= len(res) <= spec.max_solutions and len(info.costs) == len(res)
        if spec.kind == "pose":
            assert all(isinstance(p, Pose) for p in res)
            # at the minimum several exact poses may exist (3 lines): the truth is among them
            assert min(geodesic_error_deg(sc.pose.R, p.R) for p in res) < 1e-6
        else:
            v = res[0]
            assert isinstance(v, Velocity)
            tol = 1e-6 if name == "vel_opt" else 1.0  # vel_lin: first-order model, bias O(|omega| tau)
            assert velocity_error_pct(sc.velocity.omega, v.omega) < tol


@pytest.mark.parametrize("name", sorted(SOLVERS))
def test_a_clear_error_just_below_the_minimum(name):
    spec = SOLVERS[name]
    sc = _scene(1, spec, n_lines=spec.min_lines)
    obs = sc.obs.window(0) if spec.kind == "pose" else sc.obs
    fewer = obs.subset(np.unique(obs.slice_line)[: spec.min_lines - 1])
    with pytest.raises(DegenerateError):
        _call(spec, sc, fewer)


@pytest.mark.parametrize("name", ["abs_pol", "abs_pol_minimal"])
def test_batch_equals_single(name):
    spec = SOLVERS[name]
    problems, truth = [], []
    for seed in range(6):
        sc = _scene(seed, spec, n_lines=8, noise=0.5)
        w0 = sc.obs.window(0)
        if name == "abs_pol_minimal":
            w0 = w0.subset(np.unique(w0.slice_line)[:3])
        problems.append((sc.lines, w0))
        truth.append(spec.fn(sc.lines, w0, return_info=True))
    lines, obs, slices = stack_problems(problems)
    batch = (abs_pol_batch if name == "abs_pol" else abs_pol_minimal_batch)(lines, obs, slices)
    for b, (poses, _) in enumerate(truth):
        # the single call ranks by cheirality, then cost; the batch by cost: the single best is among the batch's
        Rb = batch.R[b][batch.valid[b]]
        assert min(np.linalg.norm(Rb - poses[0].R, axis=(1, 2))) < 1e-9


def test_readme_table_lists_the_registry():
    text = (ROOT / "README.md").read_text()
    table = text.split("## Solvers", 1)[1].split("###", 1)[0]
    for name, spec in SOLVERS.items():
        rows = [r for r in table.splitlines() if r.startswith(f"| `{name}` |")]
        assert rows, f"README's solver table has no row for {name}"
        assert f"{spec.min_lines} line" in rows[0], (name, spec.min_lines, rows[0][:200])
