"""
When the controller publishes a status while no control step runs (a steady clock, injected).

On sim time the control timer stands still without /clock (before the robot
starts, or when it died); with ``trigger: odom`` no step runs while no
odometry comes. :class:`Watchdog` says when a steady-clock check publishes
the status (waiting, stale) and a stop instead: once no step ran for more
than ``max(2 dt, wait_period)``, a new status at the first check that sees
it, an unchanged one again every ``wait_period``. :class:`Beat` is the
period of the lockstep controller's waiting status before its first step.
Both read the time from ``clock`` (``time.monotonic`` in the node, a
number in the tests).
"""

from __future__ import annotations

import time
from typing import Callable

from smc_tracker.ros.safety import STATUS_TRACKING

__all__ = ['WAIT_PERIOD', 'Beat', 'Watchdog']

WAIT_PERIOD = 0.05   # [s] steady: status period while no control step runs


def _positive(name: str, value: float) -> float:
    if not (isinstance(value, (int, float)) and value > 0.0):
        msg = f'{name} must be > 0 s, got {value!r}'
        raise ValueError(msg)  # programming error: the node passes its checked periods
    return float(value)


class Watchdog:
    """The steady-clock watchdog's timing: whether a check publishes a stop."""

    def __init__(self, dt: float, clock: Callable[[], float] = time.monotonic,
                 wait_period: float = WAIT_PERIOD) -> None:
        """Watch control steps of period ``dt`` [s] on ``clock`` [s]."""
        self.dt = _positive('dt', dt)
        self.wait_period = _positive('wait_period', wait_period)
        self.clock = clock
        self.last_tick = -1e9                # [s] the last control step
        self.last_status = STATUS_TRACKING   # the status last published by a check
        self.last_sent = 0.0                 # [s] when it was published

    def period(self, odom_triggered: bool) -> float:
        """Return the period [s] of the checks (``trigger: odom``, or a control timer)."""
        return max(self.dt, self.wait_period / 2 if odom_triggered else 0.01)

    def ticked(self) -> float:
        """Note a control step now; return the time [s]."""
        self.last_tick = self.clock()
        return self.last_tick

    def idle(self) -> float | None:
        """Return the time [s] if no control step ran for longer than the bound, else None."""
        wall = self.clock()
        if wall - self.last_tick <= max(2.0 * self.dt, self.wait_period):
            return None
        return wall

    def due(self, wall: float, status: int) -> bool:
        """Say whether the check at ``wall`` [s] publishes ``status`` and a stop (and note it)."""
        if status == STATUS_TRACKING:
            return False
        if status == self.last_status and wall - self.last_sent < self.wait_period:
            return False
        self.last_sent = wall
        self.last_status = status
        return True


class Beat:
    """A steady period: ``due()`` says when it has passed since the last time it said so."""

    def __init__(self, period: float = WAIT_PERIOD,
                 clock: Callable[[], float] = time.monotonic) -> None:
        """Beat every ``period`` [s] of ``clock`` [s]."""
        self.period = _positive('period', period)
        self.clock = clock
        self.last = 0.0

    def due(self) -> float | None:
        """Return the time [s] if a period has passed since the last beat (a beat), else None."""
        now = self.clock()
        if now - self.last < self.period:
            return None
        self.last = now
        return now
