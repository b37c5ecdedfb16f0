"""
Odometry much slower than ``dt`` (5 Hz against 0.01 s) gets one warning, not one per message.

The controller node is fed serialized odometry in-process (``_on_odom``);
the warning is counted among the lines it logs.
"""

from __future__ import annotations

from typing import Iterator

import pytest
import rclpy
from rclpy.context import Context
from smc_tracker.ros.controller_node import SmcController
from smc_tracker.wire import cdr

pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]   # fed in-process: no timing

NS = 1_000_000_000


@pytest.fixture
def node(ros_domain: int) -> Iterator[SmcController]:
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    # the stamps run ahead of the wall clock (5 Hz for 6 s): the clock check is widened
    n = SmcController(context=ctx, cli_args=['--ros-args', '-p', 'stamp_tolerance:=1000000.0'])
    try:
        yield n
    finally:
        n.destroy_node()
        rclpy.shutdown(context=ctx)


def _feed(node: SmcController, logged: list[tuple[str, str]], t0: int, period_ns: int,
          count: int) -> int:
    for k in range(count):
        stamp = t0 + k * period_ns
        node._on_odom(cdr.odom_cdr((0.0, 0.0, 0.0, 0.0, 0.0), stamp))
    return t0 + count * period_ns


def test_slow_odometry_is_warned_once(node: SmcController,
                                      monkeypatch: pytest.MonkeyPatch) -> None:
    logged: list[tuple[str, str]] = []
    monkeypatch.setattr(node, '_drain_log', lambda: (logged.extend(node.loop.log),
                                                     node.loop.log.clear()))
    assert node.dt == 0.01
    t0 = node.get_clock().now().nanoseconds
    t = _feed(node, logged, t0, 10_000_000, 20)           # 100 Hz: no warning
    assert not [w for w in logged if 'odometry period' in w[1]]
    t = _feed(node, logged, t, 200_000_000, 30)           # 5 Hz
    slow = [w for w in logged if 'odometry period' in w[1]]
    assert len(slow) == 1, logged
    assert slow[0][0] == 'warning' and 'odometry period 0.2 s' in slow[0][1]
    assert 'more than 2 x dt = 0.02 s' in slow[0][1]
    # back to 100 Hz, then slow again: a second warning
    t = _feed(node, logged, t, 10_000_000, 20)
    _feed(node, logged, t, 200_000_000, 30)
    assert len([w for w in logged if 'odometry period' in w[1]]) == 2
