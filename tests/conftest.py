"""Shared fixtures: scene factories (each test seeds its own rng)."""

from __future__ import annotations

import numpy as np
import pytest

from eventgeom.simulate import reference_scene

REF_PROTOCOL = dict(n_lines=20, n_samples=20, n_events=15, max_time=0.1, pixel_noise=1.0, time_noise=1e-3)


@pytest.fixture
def demo_scene():
    return reference_scene(np.random.default_rng(12345))


@pytest.fixture
def ref_scene():
    return reference_scene(np.random.default_rng(2024), **REF_PROTOCOL)
