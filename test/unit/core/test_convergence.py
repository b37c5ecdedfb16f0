"""
Closed-loop properties of section 4 and the random-start study.

The study itself is ``docs/scripts/convergence.py`` (``python docs/scripts/convergence.py``
writes ``docs/convergence.md``); these tests run small samples of it. A single run goes
on the float backend (the numbers of a numpy batch of one, about 10x faster:
``test_simulate_backend.py``); many runs in one numpy batch.
"""

from __future__ import annotations

from functools import lru_cache
import importlib.util
import math
from pathlib import Path
import sys
from typing import Any

import numpy as np
import pytest

from smc_tracker.core.controllers import ControllerParams, LAWS
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.references import condition1, condition2
from smc_tracker.core.simulate import RunSpec, SimResult, simulate

pytestmark = pytest.mark.slow  # every test here takes more than a few seconds

NO_DIST = DisturbanceParams(enabled=False)
STEPS = (3.0, 7.7, 10.0, 15.0)   # [s] velocity steps of Condition 2
C2_END = 17.0                    # [s] end of Condition 2
N_SEEDS = 20


def _pos_err(res: SimResult) -> np.ndarray:
    return np.hypot(res.signals['xe'], res.signals['ye'])


@pytest.mark.parametrize('dist', ['none', 'seed0'])
def test_condition1_proposed_reaches_the_pose(dist: str) -> None:
    """From the origin the proposed law reaches [5, 3, pi/4]: < 1 cm, < 0.02 rad by 10 s."""
    d = NO_DIST if dist == 'none' else DisturbanceParams(seed=0)
    res = simulate(condition1(), [RunSpec(ControllerParams(law='proposed'), disturbance=d)], 10.0,
                   backend='scalar')
    assert np.isnan(res.diverged_at[0])
    pe = _pos_err(res)[0]
    he = np.abs(res.signals['the'][0])
    last = res.t[:-1] >= 9.5
    assert pe[-1] < 0.01 and he[-1] < 0.02, (pe[-1], he[-1])
    assert pe[last].max() < 0.01 and he[last].max() < 0.02
    # the robot really started at the polar singular point 5.83 m away
    assert pe[0] == pytest.approx(math.hypot(5.0, 3.0))


def test_atan_surface_cannot_converge_ye_at_rest() -> None:
    """Surface (12) th_e + atan(v_r y_e): with v_r = 0 it loses y_e (x_e, th_e converge)."""
    res = simulate(condition1(), [RunSpec(ControllerParams(controller='smc-atan'),
                                          disturbance=NO_DIST)], 10.0, backend='scalar')
    assert np.isnan(res.diverged_at[0])
    late = res.t[:-1] >= 5.0
    ye = res.signals['ye'][0][late]
    # measured: y_e settles at 0.0998 m and stays there
    assert np.abs(ye).min() > 0.05, np.abs(ye).min()
    assert np.ptp(ye) < 1e-3
    assert np.abs(res.signals['xe'][0][late][-1]) < 0.01
    assert np.abs(res.signals['the'][0][late][-1]) < 0.02
    # while the proposed approach-angle law converges y_e from the same start
    res = simulate(condition1(), [RunSpec(ControllerParams(), disturbance=NO_DIST)], 10.0,
                   backend='scalar')
    assert abs(res.signals['ye'][0][-1]) < 0.01


C2_SIGNALS = ('vdot', 'wdot', 'tau_r', 'tau_l', 's1', 's2', 'xe', 'ye')


@lru_cache(maxsize=None)
def _condition2_runs() -> SimResult:
    """Every law x 20 disturbance seeds on Condition 2, one batched call (the signals read)."""
    runs = [RunSpec(ControllerParams(law=law), disturbance=DisturbanceParams(seed=s))
            for law in LAWS for s in range(N_SEEDS)]
    return simulate(condition2(), runs, C2_END, signals=C2_SIGNALS)


def test_condition2_finite_for_every_law_and_seed() -> None:
    res = _condition2_runs()
    for i, spec in enumerate(res.runs):
        assert np.isnan(res.diverged_at[i]), (spec.params.law, spec.disturbance.seed)
        assert np.all(np.isfinite(res.state[i]))
        for name in C2_SIGNALS[:6]:
            assert np.all(np.isfinite(res.signals[name][i])), (name, spec.params.law)


def _recovery_times(t: np.ndarray, pe: np.ndarray) -> list[float | None]:
    """
    Time [s] from each velocity step after which the position error stays below 5 cm.

    Stays: up to the next step (or the end of Condition 2). The clock of the first
    step starts when the robot first caught up (pe < 5 cm) if that is later than
    the step. None if the error is still >= 5 cm at the end of the segment.
    """
    caught = np.flatnonzero(pe < 0.05)
    t_caught = t[caught[0]] if len(caught) else math.inf
    out: list[float | None] = []
    ends = list(STEPS[1:]) + [C2_END]
    for ts, te in zip(STEPS, ends):
        t0 = max(ts, t_caught)
        idx = np.flatnonzero((t >= t0) & (t < te))
        if len(idx) == 0:
            out.append(None)
            continue
        bad = np.flatnonzero(pe[idx] >= 0.05)
        if len(bad) == 0:
            out.append(0.0)
        elif bad[-1] == len(idx) - 1:
            out.append(None)
        else:
            out.append(float(t[idx[bad[-1] + 1]] - t0))
    return out


def test_condition2_proposed_recovers_after_each_step() -> None:
    res = _condition2_runs()
    t = res.t[:-1]
    pe = _pos_err(res)
    worst = 0.0
    for i, spec in enumerate(res.runs):
        if spec.params.law != 'proposed':
            continue
        rec = _recovery_times(t, pe[i])
        assert all(r is not None and r <= 3.0 for r in rec), (spec.disturbance.seed, rec)
        worst = max(worst, max(r for r in rec if r is not None))
        # each step really disturbed the tracking (the check is not vacuous)
        for ts in STEPS[1:]:
            assert pe[i][(t >= ts) & (t < ts + 1.0)].max() > 0.05
        # it did catch up before the first step's window closed
        assert t[np.flatnonzero(pe[i] < 0.05)[0]] < STEPS[1]
    assert 0.0 < worst <= 3.0


# ------------------------------------------------ random starts against a circle

def _study_module() -> Any:
    """docs/scripts/convergence.py (it writes docs/convergence.md), imported by path."""
    path = Path(__file__).resolve().parents[3] / 'docs' / 'scripts' / 'convergence.py'
    spec = importlib.util.spec_from_file_location('smc_convergence_study', path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def test_random_starts_converge_with_the_limits() -> None:
    """With the default limits every one of 40 random starts converges (docs: all of 500)."""
    res = _study_module().study(40, 'on', None)
    bad = [res['poses'][i] for i in np.flatnonzero(~res['converged'])]
    assert res['converged'].all(), bad
    assert np.nanmax(res['max_pe']) < 0.05


def test_random_starts_fail_in_the_paper_setting() -> None:
    """Without limits some starts do not converge (measured 5 of the first 20)."""
    res = _study_module().study(20, 'off', None)
    assert 0 < int((~res['converged']).sum()) < 20
    assert set(res['outcome']) <= {'converged', 'not converged', 'diverged'}


def test_random_starts_include_hard_cases() -> None:
    """The sample covers reference behind the robot, far starts and all headings."""
    poses = np.array(_study_module().random_starts(1000))
    assert len(poses) == 1000
    r = np.hypot(poses[:, 0], poses[:, 1])
    assert r.max() <= 10.0 and r.max() > 9.9 and r.min() < 0.5
    # heading away from the circle centre direction (reference roughly behind)
    away = np.cos(poses[:, 2] - np.arctan2(poses[:, 1], poses[:, 0])) > 0.9
    assert away.sum() > 50
