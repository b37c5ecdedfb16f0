"""
The odometry watchdog of the controller's loop (ros/controller_loop.py) on an injected clock.

The node's steady-clock timer only asks the loop (``watchdog_status``,
``tick``) with ``time.monotonic()``; here the wall time is a number, so the
boundary is checked exactly: no valid odometry for more than ``odom_timeout``
[s] is a stop with status ``ODOM_STALE``, not one period earlier; tracking
resumes with the next odometry; a timeout of 0 and lockstep never fire.
"""

from __future__ import annotations

import math

from smc_tracker import interface as cv
from smc_tracker.core.references import Circle
from smc_tracker.core.trajectory import from_reference
from smc_tracker.params import controller_params_from, defaults
from smc_tracker.ros.controller_loop import ControllerLoop, LoopConfig

NS = 1_000_000_000
PERIOD = 10_000_000   # [ns] odometry every 0.01 s


def _loop(**kw: object) -> ControllerLoop:
    flat = defaults('smc_controller')
    cfg = LoopConfig(**{'dt': 0.01, 'cmd_vel_mode': True, **kw})  # type: ignore[arg-type]
    loop = ControllerLoop(controller_params_from(flat).with_(dt=0.01), cfg)
    loop.on_trajectory(0, 'odom', from_reference(Circle(), 30.0, 0.05))
    return loop


def _feed(loop: ControllerLoop, k0: int, n: int) -> float:
    """Odometry k0 .. k0+n-1 (on the circle's start), each answered; return its last wall [s]."""
    wall = 0.0
    for k in range(k0, k0 + n):
        stamp = k * PERIOD
        wall = stamp / NS
        loop.on_odometry(stamp, (2.0, 0.0, math.pi / 2, 0.0, 0.0), 'odom', wall)
        assert loop.tick(stamp, wall).status == cv.STATUS_TRACKING
    return wall


def test_a_stop_after_odom_timeout_without_odometry_not_before() -> None:
    timeout = 0.3
    loop = _loop(odom_timeout=timeout)
    last = _feed(loop, 0, 50)
    stamp = 49 * PERIOD
    # just before the timeout: still tracking (the watchdog and a timer step agree)
    assert loop.watchdog_status(last + timeout - 1e-6)[0] == cv.STATUS_TRACKING
    assert loop.tick(stamp, last + timeout - 1e-6).status == cv.STATUS_TRACKING
    # beyond it: a stop (no command computed, zero velocity), status ODOM_STALE, named
    status, detail = loop.watchdog_status(last + timeout + 1e-6)
    assert status == cv.STATUS_ODOM_STALE and f'{timeout} s' in detail
    step = loop.tick(stamp, last + timeout + 1e-6)
    assert (step.status, step.cmd, step.v, step.w) == (cv.STATUS_ODOM_STALE, None, 0.0, 0.0)
    assert loop.tick(stamp, last + 100.0).status == cv.STATUS_ODOM_STALE
    # the odometry is back: tracking again at once
    _feed(loop, 20_000, 1)
    assert loop.watchdog_status(200.0)[0] == cv.STATUS_TRACKING


def test_no_watchdog_with_a_zero_timeout_nor_in_lockstep() -> None:
    for loop in (_loop(odom_timeout=0.0), _loop(odom_timeout=0.3, lockstep=True)):
        wall = 0.49
        loop.on_odometry(49 * PERIOD, (2.0, 0.0, math.pi / 2, 0.0, 0.0), 'odom', wall)
        assert loop.watchdog_status(wall + 1e6)[0] != cv.STATUS_ODOM_STALE
