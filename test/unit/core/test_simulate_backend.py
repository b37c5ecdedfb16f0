"""The batch path has two backends of one control law: numpy and scalar; others are refused."""

from __future__ import annotations

import pytest
from smc_tracker.core.references import condition2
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
