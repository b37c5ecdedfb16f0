"""
The steady-clock watchdog's timing (ros/watchdog.py) on an injected clock.

A check publishes nothing while control steps run (within ``max(2 dt,
wait_period)`` of the last one), a new status at the first check that sees
it, an unchanged one again only after ``wait_period``; the waiting beat of a
lockstep controller comes once per period.
"""

from __future__ import annotations

import pytest
from smc_tracker import interface as cv
from smc_tracker.ros.watchdog import Beat, WAIT_PERIOD, Watchdog


class FakeClock:
    """A steady clock [s] that moves only when told."""

    def __init__(self, t: float = 50.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


@pytest.mark.parametrize('dt', [0.01, 0.04, 0.1])
def test_no_check_fires_while_steps_run_one_fires_just_beyond_the_bound(dt: float) -> None:
    clock = FakeClock(0.0)
    wd = Watchdog(dt, clock)
    assert wd.idle() == 0.0            # no step ever ran
    assert wd.ticked() == 0.0
    bound = max(2.0 * dt, WAIT_PERIOD)
    clock.t = bound                    # exactly the bound: steps still count as running
    assert wd.idle() is None
    clock.t = bound + 1e-9
    assert wd.idle() == clock.t
    clock.t = 1.0
    wd.ticked()                        # a step ran again
    clock.t = 1.0 + 0.9 * bound
    assert wd.idle() is None


def test_a_new_status_at_once_an_unchanged_one_every_wait_period() -> None:
    clock = FakeClock()
    wd = Watchdog(0.01, clock)
    assert not wd.due(10.0, cv.STATUS_TRACKING)        # tracking: the steps publish it
    assert wd.due(10.0, cv.STATUS_ODOM_STALE)          # new: at once
    assert not wd.due(10.0 + WAIT_PERIOD - 1e-9, cv.STATUS_ODOM_STALE)
    assert wd.due(10.0 + WAIT_PERIOD, cv.STATUS_ODOM_STALE)
    assert wd.due(10.0 + WAIT_PERIOD + 1e-3, cv.STATUS_WAITING)   # changed: at once
    assert not wd.due(10.0 + WAIT_PERIOD + 2e-3, cv.STATUS_WAITING)
    # over 1 s of checks every 10 ms: one status per wait period, the first at once
    wd = Watchdog(0.01, clock)
    fired = [k for k in range(100) if wd.due(20.0 + 0.01 * k, cv.STATUS_ODOM_STALE)]
    assert fired[0] == 0 and len(fired) == pytest.approx(1.0 / WAIT_PERIOD, abs=1)
    period = round(WAIT_PERIOD / 0.01)   # checks
    assert all(period <= b - a <= period + 1 for a, b in zip(fired, fired[1:]))


def test_the_check_period_follows_the_trigger() -> None:
    assert Watchdog(0.01).period(odom_triggered=True) == WAIT_PERIOD / 2
    assert Watchdog(0.01).period(odom_triggered=False) == 0.01
    assert Watchdog(0.002).period(odom_triggered=False) == 0.01
    assert Watchdog(0.2).period(odom_triggered=True) == 0.2


def test_the_waiting_beat_comes_once_per_period() -> None:
    clock = FakeClock(1.0)
    beat = Beat(0.0625, clock)   # a period exact in binary: the boundary itself is checked
    assert beat.due() == 1.0
    clock.t = 1.0625 - 1e-9
    assert beat.due() is None
    clock.t = 1.0625
    assert beat.due() == 1.0625 and beat.due() is None


@pytest.mark.parametrize('bad', [0.0, -0.01, float('nan')])
def test_a_period_that_is_not_positive_is_refused(bad: float) -> None:
    with pytest.raises(ValueError, match=f'dt must be > 0 s, got {bad!r}'):
        Watchdog(bad)
    with pytest.raises(ValueError, match=f'period must be > 0 s, got {bad!r}'):
        Beat(bad)
