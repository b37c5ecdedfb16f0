"""Actuation delay of core.simulate (``RunSpec.delay_steps``), against a hand-built loop."""

from __future__ import annotations

import numpy as np
import pytest

from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.model import accel_from_torque, step
from smc_tracker.core.references import Circle, condition2
from smc_tracker.core.simulate import RunSpec, simulate

DT = 0.01
PRM = ControllerParams(dt=DT)


def _spec(delay: int, seed: int = 0, disturbance: bool = True) -> RunSpec:
    dist = DisturbanceParams(seed=seed) if disturbance else DisturbanceParams(enabled=False)
    return RunSpec(params=PRM, initial_pose=(0.1, -0.2, 0.3), disturbance=dist,
                   delay_steps=delay)


@pytest.mark.parametrize('backend', ['numpy', 'scalar'])
@pytest.mark.parametrize('delay', [1, 2, 3])
def test_applied_command_is_the_one_of_step_k_minus_d(backend: str, delay: int) -> None:
    """x[k+1] = step(x[k], accel(tau computed at k - d) - f[k]); zero torque before k = d."""
    res = simulate(Circle(), [_spec(delay)], 2.0, DT, backend=backend)
    st, f = res.state[0], res.disturbance[0]
    tau_r, tau_l = res.signals['tau_r'][0], res.signals['tau_l'][0]
    robot = PRM.robot
    for k in range(len(tau_r)):
        if k >= delay:
            a_v, a_w = accel_from_torque(float(tau_r[k - delay]), float(tau_l[k - delay]), robot)
        else:
            a_v, a_w = 0.0, 0.0
        x = tuple(float(c) for c in st[k])
        if backend == 'numpy':   # the batch integrates arrays: check with the same arithmetic
            acc = (np.array([a_v - f[k, 0]]), np.array([a_w - f[k, 1]]))
            got = step(tuple(np.array([c]) for c in x), acc, DT)
            want = np.array([float(c[0]) for c in got])
        else:
            want = np.array(step(x, (a_v - f[k, 0], a_w - f[k, 1]), DT))
        assert np.array_equal(st[k + 1], want), k


def test_robot_waits_for_the_first_command() -> None:
    """Without disturbance, a robot at rest does not move during the first d periods."""
    res = simulate(condition2(), [_spec(3, disturbance=False)], 0.5, DT)
    st = res.state[0]
    assert np.array_equal(st[1], st[0]) and np.array_equal(st[3], st[0])
    assert not np.array_equal(st[4], st[0])   # the command of step 0 acts from step 3 on


def test_delay_zero_is_the_undelayed_loop_and_a_delay_changes_it() -> None:
    """delay_steps = 0 (the default) gives the loop without delay; 1 gives another run."""
    base = simulate(Circle(), [RunSpec(params=PRM, initial_pose=(0.1, -0.2, 0.3))], 2.0, DT)
    zero = simulate(Circle(), [_spec(0)], 2.0, DT)
    one = simulate(Circle(), [_spec(1)], 2.0, DT)
    assert np.array_equal(base.state, zero.state)
    assert not np.allclose(one.state, zero.state, rtol=0, atol=1e-6)


def test_mixed_delays_in_one_batch_equal_separate_runs() -> None:
    """A batch mixing delays 0..2 gives each run as alone, and as the scalar backend does."""
    specs = [_spec(d, seed=s) for d in (0, 2, 1) for s in (0, 1)]
    batch = simulate(Circle(), specs, 3.0, DT)
    for i, spec in enumerate(specs):
        alone = simulate(Circle(), [spec], 3.0, DT)
        scalar = simulate(Circle(), [spec], 3.0, DT, backend='scalar')
        assert np.array_equal(batch.state[i], alone.state[0])
        assert np.allclose(batch.state[i], scalar.state[0], rtol=0, atol=1e-12)
        assert np.allclose(batch.signals['u1'][i], scalar.signals['u1'][0], rtol=0, atol=1e-9)


@pytest.mark.parametrize('bad', [-1, 1.5, True, '1'])
def test_bad_delay_refused(bad: object) -> None:
    """delay_steps must be an integer >= 0."""
    with pytest.raises(ValueError, match='delay_steps'):
        RunSpec(delay_steps=bad)  # type: ignore[arg-type]


def test_signal_subset() -> None:
    """simulate(signals=...) records those signals only, equal to the full record."""
    full = simulate(Circle(), [_spec(1)], 1.0, DT)
    part = simulate(Circle(), [_spec(1)], 1.0, DT, signals=('u1', 'xe'))
    assert set(part.signals) == {'u1', 'xe'}
    assert np.array_equal(part.signals['u1'], full.signals['u1'])
    assert np.array_equal(part.state, full.state)
    with pytest.raises(ValueError, match='unknown signal'):
        simulate(Circle(), [_spec(0)], 1.0, DT, signals=('wobble',))
