"""
Closed-loop properties of section 4 and a random-start study (docs/convergence.md).

Set ``SMC_WRITE_CONVERGENCE_DOC=1`` to (re)write ``docs/convergence.md`` from the
random-start test.
"""

from __future__ import annotations

from functools import lru_cache
import math
import os
from pathlib import Path
import time
from typing import Any

import numpy as np
import pytest

from smc_tracker.core.controllers import ControllerParams, LAWS
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.references import Circle, condition1, condition2
from smc_tracker.core.simulate import RunSpec, SimResult, simulate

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
    res = simulate(condition1(), [RunSpec(ControllerParams(law='proposed'), disturbance=d)], 10.0)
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
                                          disturbance=NO_DIST)], 10.0)
    assert np.isnan(res.diverged_at[0])
    late = res.t[:-1] >= 5.0
    ye = res.signals['ye'][0][late]
    # measured: y_e settles at 0.0998 m and stays there
    assert np.abs(ye).min() > 0.05, np.abs(ye).min()
    assert np.ptp(ye) < 1e-3
    assert np.abs(res.signals['xe'][0][late][-1]) < 0.01
    assert np.abs(res.signals['the'][0][late][-1]) < 0.02
    # while the proposed approach-angle law converges y_e from the same start
    res = simulate(condition1(), [RunSpec(ControllerParams(), disturbance=NO_DIST)], 10.0)
    assert abs(res.signals['ye'][0][-1]) < 0.01


@lru_cache(maxsize=None)
def _condition2_runs() -> SimResult:
    """Every law x 20 disturbance seeds on Condition 2, one batched call."""
    runs = [RunSpec(ControllerParams(law=law), disturbance=DisturbanceParams(seed=s))
            for law in LAWS for s in range(N_SEEDS)]
    return simulate(condition2(), runs, C2_END)


def test_condition2_finite_for_every_law_and_seed() -> None:
    res = _condition2_runs()
    for i, spec in enumerate(res.runs):
        assert np.isnan(res.diverged_at[i]), (spec.params.law, spec.disturbance.seed)
        assert np.all(np.isfinite(res.state[i]))
        for name in ('vdot', 'wdot', 'tau_r', 'tau_l', 's1', 's2'):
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


# ------------------------------------------------ 1,000 random starts against a circle

N_RANDOM = 1000
CIRCLE = Circle(radius=2.0, speed=1.0)
T_RUN = 20.0        # [s]
T_TAIL = 1.0        # [s] the window the convergence criterion looks at
MEASURED_FRACTION = 1.0   # measured 1000 / 1000 (see docs/convergence.md)


def random_starts(n: int = N_RANDOM, seed: int = 2026) -> list[tuple[float, float, float]]:
    """Return ``n`` poses uniform in the 10 m disc about the circle centre, any heading."""
    rng = np.random.default_rng(seed)
    rad = 10.0 * np.sqrt(rng.uniform(0.0, 1.0, n))
    ang = rng.uniform(-math.pi, math.pi, n)
    th = rng.uniform(-math.pi, math.pi, n)
    return [(float(r * math.cos(a)), float(r * math.sin(a)), float(h))
            for r, a, h in zip(rad, ang, th)]


def random_start_study(n: int = N_RANDOM) -> dict[str, Any]:
    """
    Simulate the random starts; converged = pe < 5 cm and |th_e| < 0.05 rad over the last 1 s.

    One batched ``simulate`` over all starts for the first 19 s without recording (a
    full record of 1,000 runs x 20,000 steps would take ~7 GB), then one batched
    call that continues every run for the last second from its state, recorded.
    The circle's constant speed keeps the aim-point offset at its initial value,
    so the continuation is exact (the reference is the same circle, phase-shifted).
    """
    poses = random_starts(n)
    prm = ControllerParams()
    t0 = time.perf_counter()
    head = simulate(CIRCLE, [RunSpec(prm, initial_pose=p, disturbance=NO_DIST) for p in poses],
                    T_RUN - T_TAIL, record=False)
    fin = head.state[:, 0, :]
    alive = np.all(np.isfinite(fin), axis=1)
    om = CIRCLE.speed / CIRCLE.radius
    tail_ref = Circle(radius=CIRCLE.radius, speed=CIRCLE.speed, center=CIRCLE.center,
                      phase=CIRCLE.phase + om * (T_RUN - T_TAIL))
    specs = [RunSpec(prm, initial_pose=tuple(map(float, f[:3])) if ok else (0.0, 0.0, 0.0),
                     initial_velocity=tuple(map(float, f[3:])) if ok else (0.0, 0.0),
                     disturbance=NO_DIST) for f, ok in zip(fin, alive)]
    tail = simulate(tail_ref, specs, T_TAIL)
    elapsed = time.perf_counter() - t0
    pe = _pos_err(tail)
    he = np.abs(tail.signals['the'])
    with np.errstate(invalid='ignore'):
        conv = alive & np.isnan(tail.diverged_at) & (np.nanmax(pe, axis=1) < 0.05) \
            & (np.nanmax(he, axis=1) < 0.05)
    return {'poses': poses, 'converged': conv, 'alive': alive, 'elapsed_s': elapsed,
            'max_pe': np.nanmax(pe, axis=1), 'max_he': np.nanmax(he, axis=1),
            'diverged_at': head.diverged_at}


def _write_doc(study: dict[str, Any]) -> None:
    conv = study['converged']
    n = len(conv)
    lines = [
        '# Random starts against a moving reference (circle)',
        '',
        'Made by `SMC_WRITE_CONVERGENCE_DOC=1 python -m pytest '
        'test/test_convergence.py -k random_starts` (the test `test_random_starts_converge`).',
        '',
        f'- {n} starts, positions uniform in the disc of radius 10 m about the circle centre, '
        'heading uniform in [-pi, pi) (`numpy.random.default_rng(2026)`).',
        '- Reference: circle of radius 2 m at 1 m/s, centre (0, 0), starting at (2, 0) heading '
        '+y (counter-clockwise).',
        '- Controller: `smc`, law (21) `proposed`, default gains and default limits; '
        'no disturbance; dt = 1 ms; 20 s.',
        '- Converged: position error < 5 cm and |th_e| < 0.05 rad at every control step of '
        'the last second (19-20 s), and finite throughout.',
        '',
        f'**Converged: {int(conv.sum())} / {n} = {conv.mean():.3f}**',
        '',
        f'Wall time of the two batched `simulate` calls: {study["elapsed_s"]:.1f} s.',
        '',
        f'Worst position error over the last second among converged runs: '
        f'{study["max_pe"][conv].max() if conv.any() else math.nan:.2e} m; worst |th_e|: '
        f'{study["max_he"][conv].max() if conv.any() else math.nan:.2e} rad.',
        '',
        '## Failing starts',
        '',
    ]
    bad = np.flatnonzero(~conv)
    if len(bad) == 0:
        lines.append('None.')
    else:
        lines.append('| # | x [m] | y [m] | theta [rad] | max pe last 1 s [m] | max |th_e| [rad] '
                     '| diverged at [s] |')
        lines.append('|---|---|---|---|---|---|---|')
        for i in bad:
            x, y, th = study['poses'][i]
            lines.append(f'| {i} | {x:.4f} | {y:.4f} | {th:.4f} | {study["max_pe"][i]:.3g} | '
                         f'{study["max_he"][i]:.3g} | {study["diverged_at"][i]:.3g} |')
    path = Path(__file__).resolve().parent.parent / 'docs' / 'convergence.md'
    path.write_text('\n'.join(lines) + '\n')


def test_random_starts_converge() -> None:
    study = random_start_study()
    if os.environ.get('SMC_WRITE_CONVERGENCE_DOC') == '1':
        _write_doc(study)
    conv = study['converged']
    bad = [study['poses'][i] for i in np.flatnonzero(~conv)]
    assert conv.mean() >= MEASURED_FRACTION, (f'{conv.sum()} / {len(conv)} converged; '
                                              f'failing starts: {bad[:20]}')


def test_random_starts_include_hard_cases() -> None:
    """The sample covers reference behind the robot, far starts and all headings."""
    poses = np.array(random_starts())
    assert len(poses) == N_RANDOM
    r = np.hypot(poses[:, 0], poses[:, 1])
    assert r.max() <= 10.0 and r.max() > 9.9 and r.min() < 0.5
    # heading away from the circle centre direction (reference roughly behind)
    away = np.cos(poses[:, 2] - np.arctan2(poses[:, 1], poses[:, 0])) > 0.9
    assert away.sum() > 50
