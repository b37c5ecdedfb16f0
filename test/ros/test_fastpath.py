"""smc_tracker.ros.fastpath: the clock read and the cached reader check of the per-step path."""

from __future__ import annotations

import time
from typing import Any, Iterator

import pytest
import rclpy
from rclpy.clock import Clock, ClockType, ROSClock
from rclpy.qos import DurabilityPolicy, QoSProfile
from rclpy.time import Time
from ros_helpers import claim_domain
from smc_tracker.ros.fastpath import now_ns, ReaderCheck
from std_msgs.msg import Bool

# needs the ROS 2 Python packages (rclpy, messages); DDS only on localhost; the check's
# period runs on an injected clock: load-tolerant
pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]


@pytest.fixture
def node() -> Iterator[Any]:
    """Yield a node in a context of its own, on a domain of the lock."""
    with claim_domain() as domain:
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=domain)
        try:
            n = rclpy.create_node('fastpath', context=ctx, enable_rosout=False)
            yield n
            n.destroy_node()
        finally:
            rclpy.shutdown(context=ctx)


@pytest.mark.parametrize('clock_type', [ClockType.SYSTEM_TIME, ClockType.STEADY_TIME])
def test_now_ns_reads_the_clock_now_reads(clock_type: ClockType) -> None:
    clock = Clock(clock_type=clock_type)
    before = clock.now().nanoseconds
    got = now_ns(clock)
    after = clock.now().nanoseconds
    assert isinstance(got, int)
    assert before <= got <= after


def test_now_ns_follows_the_sim_time_override() -> None:
    clock = ROSClock()
    before = time.time_ns()
    wall = now_ns(clock)
    after = time.time_ns()
    assert before <= wall <= after   # no override: ROS time is the system time
    clock._set_ros_time_is_active(True)   # what a TimeSource does with use_sim_time
    clock.set_ros_time_override(Time(nanoseconds=12_345_678_901, clock_type=ClockType.ROS_TIME))
    assert now_ns(clock) == clock.now().nanoseconds == 12_345_678_901


class _Counting:
    """A publisher whose matched-count queries are counted."""

    def __init__(self, pub: Any) -> None:
        self.pub = pub
        self.qos_profile = pub.qos_profile
        self.calls = 0

    def get_subscription_count(self) -> int:
        self.calls += 1
        return int(self.pub.get_subscription_count())


def test_reader_check_sees_a_reader_within_its_period_and_asks_once_per_period(node: Any) -> None:
    pub = _Counting(node.create_publisher(Bool, 'topic', 10))
    now = [100.0]   # [s] the check's clock, moved by hand
    check = ReaderCheck(pub, period=0.25, clock=lambda: now[0])   # binary-exact times
    assert check() is False
    assert pub.calls == 1
    sub = node.create_subscription(Bool, 'topic', lambda m: None, 10)
    deadline = time.monotonic() + 60.0   # a hang
    while pub.pub.get_subscription_count() < 1:   # matched (the writer sees it)
        assert time.monotonic() < deadline, 'the reader never matched'
        time.sleep(0.01)
    # within the period the cached answer stands, however often it is asked
    now[0] += 0.125
    assert [check() for _ in range(100)] == [False] * 100 and pub.calls == 1
    # one period after the last ask: asked again, the matched reader seen
    now[0] += 0.125
    assert check() is True and pub.calls == 2
    # between two asks the answer is cached: one ask per period, not per call
    for _ in range(5):
        assert [check() for _ in range(50)] == [True] * 50
        now[0] += 0.25
    assert pub.calls == 2 + 4
    node.destroy_subscription(sub)


def test_reader_check_keeps_every_publication_of_a_transient_local_publisher(node: Any) -> None:
    qos = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pub = _Counting(node.create_publisher(Bool, 'latched', qos))
    check = ReaderCheck(pub)
    assert check() is True   # no reader now, but a late one still gets it
    assert pub.calls == 0


@pytest.mark.parametrize('period', [0.0, -1.0, float('nan')])
def test_reader_check_refuses_a_period_that_is_not_positive(period: float) -> None:
    class _Pub:
        qos_profile = QoSProfile(depth=1)

    with pytest.raises(ValueError, match='ReaderCheck period must be > 0 s, got'):
        ReaderCheck(_Pub(), period=period)
