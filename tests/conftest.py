"""Shared fixtures: scene factories (each test seeds its own rng)."""

from __future__ import annotations

import numpy as np
import pytest

from eventgeom.simulate import REFERENCE_PROTOCOL, reference_scene

REF_PROTOCOL = dict(REFERENCE_PROTOCOL)


@pytest.fixture
def demo_scene():
    return reference_scene(np.random.default_rng(12345))


@pytest.fixture
def ref_scene():
    return reference_scene(np.random.default_rng(2024), **REF_PROTOCOL)
