"""The batch path has two backends of one control law: numpy and scalar; others are refused."""

from __future__ import annotations

import numpy as np
import pytest

from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.limits import LimitParams
from smc_tracker.core.references import Circle, condition1, condition2, parking
from smc_tracker.core.rest import MODE_ALIGN, MODE_HELD, MODE_PARK
from smc_tracker.core.simulate import RunSpec, simulate


@pytest.mark.parametrize('backend', ['numba', 'jax', ''])
def test_unknown_backend_is_refused_by_name(backend: str) -> None:
    """A backend other than numpy or scalar: a ValueError naming it and the valid ones."""
    with pytest.raises(ValueError, match=r'backend must be numpy or scalar, got ' + repr(backend)):
        simulate(condition2(), [RunSpec()], 0.05, backend=backend)


def test_numpy_and_scalar_backends_give_one_law() -> None:
    """A batch on numpy and each run alone on floats: the same states, step for step."""
    runs = [RunSpec(initial_pose=(0.1 * i, -0.05 * i, 0.2 * i)) for i in range(3)]
    a = simulate(condition2(), runs, 0.3, backend='numpy')
    for i in range(len(runs)):
        b = simulate(condition2(), [runs[i]], 0.3, backend='scalar')
        assert a.state[i] == pytest.approx(b.state[0], abs=1e-12, rel=0.0)


ND = DisturbanceParams(enabled=False)
SIX = [(0.0, 0.0, 0.0), (-1.0, 1.0, 1.0), (1.0, -2.0, 2.5), (3.0, 3.0, -2.0), (4.0, 0.0, 1.0),
       (2.5, 1.0, -0.3)]
# the runs the closed-loop unit tests put on the float backend: the first steps of each, up
# to the hold (aligned from 0.478 s, held from 0.515 s) and the reversing (from 7.01 s)
CASES = {
    'proposed-gaussian': (condition1(), [RunSpec(disturbance=DisturbanceParams(seed=0))], 0.2),
    'atan': (condition1(), [RunSpec(ControllerParams(controller='smc-atan'), disturbance=ND)],
             0.2),
    'power-limits-off': (condition2(), [RunSpec(ControllerParams(law='power',
                                                                 limits=LimitParams.off()),
                                                disturbance=ND)], 0.2),
    'held-at-rest': (condition1((0.0, 0.0, 0.0), 10.0),
                     [RunSpec(initial_pose=(0.02, 0.0, 0.05), disturbance=ND)], 0.6),
    'reversing-100hz': (parking(), [RunSpec(ControllerParams(dt=0.01),
                                            disturbance=DisturbanceParams(seed=3))], 7.2),
    'six-paper-1e-4': (Circle(), [RunSpec(ControllerParams(controller='smc-paper', dt=1e-4,
                                                           limits=LimitParams.off()),
                                          initial_pose=p, disturbance=ND) for p in SIX], 0.02),
}


@pytest.mark.parametrize('case', sorted(CASES))
def test_float_backend_gives_the_batch_numbers(case: str) -> None:
    """
    Each case on both backends: every state and recorded signal equal (to 1e-12).

    Up to a divergence, if a run diverges (the float backend stops there, the batch
    goes on): the two backends of one law, whatever the law does.
    """
    traj, runs, duration = CASES[case]
    with np.errstate(all='ignore'):
        a = simulate(traj, runs, duration, backend='numpy')
        b = simulate(traj, runs, duration, backend='scalar')
    assert a.diverged_at == pytest.approx(b.diverged_at, abs=1e-12, nan_ok=True)
    dt = runs[0].params.dt
    for i in range(len(runs)):
        k = len(a.t) - 1 if np.isnan(a.diverged_at[i]) else round(a.diverged_at[i] / dt)
        assert a.state[i, :k + 1] == pytest.approx(b.state[i, :k + 1], abs=1e-12, rel=0.0)
        for name in a.signals:
            x, y = a.signals[name][i, :k], b.signals[name][i, :k]
            assert np.array_equal(np.isnan(x), np.isnan(y)), name
            assert x == pytest.approx(y, abs=1e-12, rel=0.0, nan_ok=True), name
    modes = set(np.unique(a.signals['mode']).astype(int))
    if case == 'held-at-rest':      # the parking and hold laws ran, not only tracking
        assert modes >= {MODE_PARK, MODE_ALIGN, MODE_HELD}, modes
    if case == 'reversing-100hz':   # the mirrored frame ran
        assert (a.signals['direction'] < 0).any()
