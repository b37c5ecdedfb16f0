"""Fixtures shared by the core tests (pure numpy; no DDS traffic)."""

from __future__ import annotations

import os
import sys

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

# make ``import smc_tracker`` work from a source checkout without installing
_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if _ROOT not in sys.path:
    sys.path.insert(0, _ROOT)

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from smc_tracker.core.controllers import ControllerParams, LimitParams  # noqa: E402
from smc_tracker.core.disturbance import DisturbanceParams  # noqa: E402


@pytest.fixture
def rng() -> np.random.Generator:
    """Return a seeded random generator (the same draws on every run)."""
    return np.random.default_rng(20260512)


@pytest.fixture
def no_disturbance() -> DisturbanceParams:
    """Return a disabled disturbance: f = 0."""
    return DisturbanceParams(enabled=False)


@pytest.fixture
def ideal_params() -> ControllerParams:
    """Return the default gains with every actuator limit off."""
    return ControllerParams(limits=LimitParams.off())
