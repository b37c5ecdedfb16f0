"""One control period per run: core.simulate takes it from params.dt or refuses a mismatch."""

from __future__ import annotations

import numpy as np
import pytest
from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.references import condition2
from smc_tracker.core.simulate import control_period, RunSpec, simulate, simulate_one

P100 = ControllerParams(dt=0.01)
NO_DIST = DisturbanceParams(enabled=False)


def test_a_dt_that_differs_from_the_params_is_refused_naming_both() -> None:
    """The case of the issue: default params (1 ms) stepped at 10 ms ran silently, 12.6 cm off."""
    with pytest.raises(ValueError, match=r'dt = 0\.01 s .*params\.dt = 0\.001 s'):
        simulate(condition2(), [RunSpec()], 1.0, dt=0.01)
    with pytest.raises(ValueError, match=r'dt = 0\.001 s .*params\.dt = 0\.01 s'):
        simulate_one(condition2(), RunSpec(P100), 1.0, 0.001)


def test_the_period_comes_from_the_params() -> None:
    res = simulate(condition2(), [RunSpec(P100, disturbance=NO_DIST)], 1.0)
    assert res.t[1] == pytest.approx(0.01) and len(res.t) == 101
    same = simulate(condition2(), [RunSpec(P100, disturbance=NO_DIST)], 1.0, dt=0.01)
    assert np.array_equal(res.state, same.state)
    default = simulate(condition2(), [RunSpec(disturbance=NO_DIST)], 0.1)
    assert default.t[1] == pytest.approx(ControllerParams().dt)


def test_a_batch_runs_one_period() -> None:
    with pytest.raises(ValueError, match=r'different control periods params\.dt = 0\.001, 0\.01'):
        simulate(condition2(), [RunSpec(P100), RunSpec()], 1.0)
    with pytest.raises(ValueError, match='different control periods'):
        simulate(condition2(), [RunSpec(P100), RunSpec()], 1.0, dt=0.01, backend='scalar')


def test_control_period() -> None:
    assert control_period([RunSpec(P100)] * 3) == 0.01
    assert control_period([RunSpec(P100)], 0.01) == 0.01
    assert control_period([], 0.02) == 0.02
    assert control_period([]) == ControllerParams().dt
    with pytest.raises(ValueError, match='dt must be > 0'):
        control_period([RunSpec(P100)], 0.0)
    with pytest.raises(ValueError, match='dt must be > 0'):
        control_period([RunSpec(P100)], float('nan'))
