"""The ``excite`` trajectory (core.excite.Excite) against finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest
from smc_tracker.core.excite import Excite
from smc_tracker.params import defaults, trajectory_from

H = 1e-4   # [s] central differences


@pytest.fixture(scope='module')
def ex() -> Excite:
    return Excite()


def test_accelerations_and_pose_are_the_derivatives(ex: Excite) -> None:
    for t in np.linspace(0.3, 59.7, 97):
        r, a, b = ex.sample(t), ex.sample(t - H), ex.sample(t + H)
        assert (b.v - a.v) / (2 * H) == pytest.approx(r.a, abs=1e-6)
        assert (b.w - a.w) / (2 * H) == pytest.approx(r.alpha, abs=1e-6)
        # the kinematics (2): the pose moves with (v_r, w_r)
        assert (b.x - a.x) / (2 * H) == pytest.approx(r.v * math.cos(r.theta), abs=1e-6)
        assert (b.y - a.y) / (2 * H) == pytest.approx(r.v * math.sin(r.theta), abs=1e-6)
        assert (b.theta - a.theta) / (2 * H) == pytest.approx(r.w, abs=1e-6)


def test_it_starts_and_ends_at_rest_within_its_stated_peaks(ex: Excite) -> None:
    for t in (0.0, ex.duration, ex.duration + 5.0):
        r = ex.sample(t)
        assert (r.v, r.w) == (0.0, 0.0)
    assert ex.sample(ex.duration + 5.0).x == ex.sample(ex.duration).x
    ts = np.arange(0.0, ex.duration, 0.01)
    rs = [ex.sample(t) for t in ts]
    v = np.array([r.v for r in rs])
    assert v.min() < 0.0 < v.max()     # reverses: both signs of wheel speed
    assert max(abs(r.a) for r in rs) <= ex.v_amp * 2 * math.pi * ex.f_max * 1.05
    assert max(abs(r.alpha) for r in rs) <= ex.w_amp * 2 * math.pi * ex.f_max * 1.05


def test_the_reference_publisher_builds_it_from_its_parameters() -> None:
    f = {**defaults('reference_publisher'), 'trajectory': 'excite', 'excite.duration': 10.0,
         'excite.ramp': 1.0, 'start.x': 1.0, 'start.y': 2.0, 'start.theta': 0.5}
    tr = trajectory_from(f)
    assert isinstance(tr, Excite) and tr.duration == 10.0
    r0 = tr.sample(0.0)
    assert (r0.x, r0.y, r0.theta) == (1.0, 2.0, 0.5)
    with pytest.raises(ValueError, match='ramp'):
        Excite(duration=1.0, ramp=1.0)
