"""
``ReaderCheck`` (ros/fastpath.py) and ``drain`` (ros/node_main.py) on an injected clock.

No DDS here: a publisher whose matched count is a number, an executor whose
spin takes one queued message and moves the clock; every time is exact, so
the period of the reader check and the quiet time, the limit and the
no-publisher rule of the drain are checked at their boundaries.
"""

from __future__ import annotations

from typing import Any

import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile
from smc_tracker.ros.fastpath import ReaderCheck
from smc_tracker.ros.node_main import drain

pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]   # injected clocks


class FakeClock:
    """A steady clock [s] that moves only when told."""

    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


class FakePub:
    """A publisher with a settable matched count; the queries are counted."""

    def __init__(self, durability: DurabilityPolicy = DurabilityPolicy.VOLATILE) -> None:
        self.qos_profile = QoSProfile(depth=1, durability=durability)
        self.readers = 0
        self.calls = 0

    def get_subscription_count(self) -> int:
        self.calls += 1
        return self.readers


def test_reader_check_asks_once_per_period_and_sees_a_reader_within_it() -> None:
    clock, pub = FakeClock(), FakePub()
    check = ReaderCheck(pub, period=0.25, clock=clock)
    assert check() is False and pub.calls == 1
    pub.readers = 1               # a reader matches just after the count
    clock.t = 0.25 - 1e-9         # within the period: the cached answer, not asked again
    assert check() is False and pub.calls == 1
    clock.t = 0.25                # the period is over: asked, seen
    assert check() is True and pub.calls == 2
    for k in range(100):          # 100 calls within the next period: one answer
        clock.t = 0.25 + 0.002 * k
        assert check() is True
    assert pub.calls == 2
    pub.readers = 0               # the reader left: seen at the next period
    clock.t = 0.5
    assert check() is False and pub.calls == 3


def test_reader_check_never_asks_for_a_transient_local_publisher() -> None:
    clock, pub = FakeClock(), FakePub(DurabilityPolicy.TRANSIENT_LOCAL)
    check = ReaderCheck(pub, clock=clock)
    for k in range(10):
        clock.t = float(k)
        assert check() is True
    assert pub.calls == 0


class Backlog:
    """An executor: each spin takes one queued message (``more`` new ones come first)."""

    def __init__(self, clock: FakeClock, queued: int, more: int = 0,
                 spin: float = 0.01) -> None:
        self.clock, self.queued, self.more, self.spin = clock, queued, more, spin
        self.taken = 0
        self.last_take = clock.t

    def spin_once(self, timeout_sec: float) -> None:
        self.queued += self.more
        if self.queued:
            self.queued -= 1
            self.taken += 1
            self.clock.t += self.spin
            self.last_take = self.clock.t
        else:
            self.clock.t += timeout_sec   # waited for nothing


def _drain(ex: Backlog, **kw: Any) -> float:
    """Drain ``ex``; return the time it took [s] on its clock."""
    t0 = ex.clock.t
    drain(ex, lambda: ex.taken, ok=lambda: True, clock=ex.clock, **kw)  # type: ignore[arg-type]
    return ex.clock.t - t0


def test_drain_takes_a_whole_backlog_and_stops_after_the_quiet_time() -> None:
    clock = FakeClock()
    ex = Backlog(clock, 500, spin=0.001)
    took = _drain(ex, quiet=0.2, most=3.0)
    assert (ex.taken, ex.queued) == (500, 0)
    quiet = clock.t - ex.last_take
    assert 0.2 <= quiet < 0.2 + 0.011, quiet     # ended by quiet, at its first check after it
    assert took < 3.0


def test_drain_ends_at_its_limit_while_publishers_keep_publishing() -> None:
    clock = FakeClock()
    ex = Backlog(clock, 0, more=1)
    took = _drain(ex, quiet=0.2, most=0.5, sources=lambda: True)
    assert 0.5 <= took < 0.5 + 0.011 and ex.taken == round(took / 0.01)


def test_drain_with_no_publisher_left_takes_the_backlog_whole_asking_the_graph_once() -> None:
    clock = FakeClock()
    asked: list[int] = []
    ex = Backlog(clock, 300, spin=0.01)   # 3 s of backlog against a 0.5 s limit
    took = _drain(ex, quiet=0.2, most=0.5, sources=lambda: bool(asked.append(1)),
                  most_no_source=60.0)
    assert (ex.taken, ex.queued) == (300, 0) and len(asked) == 1
    assert took >= 3.0 + 0.2
    # the same backlog with a publisher still matched: cut at the limit
    clock = FakeClock()
    ex = Backlog(clock, 300, spin=0.01)
    took = _drain(ex, quiet=0.2, most=0.5, sources=lambda: True)
    assert 0.5 <= took < 0.5 + 0.011 and 0 < ex.taken < 300
    # and the no-publisher drain is bounded too (a stalled backlog)
    clock = FakeClock()
    ex = Backlog(clock, 0, more=1)
    took = _drain(ex, quiet=0.2, most=0.5, sources=lambda: False, most_no_source=2.0)
    assert 2.0 <= took < 2.0 + 0.011
