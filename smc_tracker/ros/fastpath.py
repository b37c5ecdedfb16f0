"""
The per-step calls into rclpy, made cheaper: the clock's time and "has this topic a reader".

A node at 100 Hz makes these calls a few times a step; a ``fleet`` of 16
robots makes them about 6,000 times a second in one Python thread, where
they took about a tenth of the thread (py-spy, docs/performance.md section 7):

- ``node.get_clock().now().nanoseconds`` builds an ``rclpy.time.Time`` (with its
  range checks) to read one integer; :func:`now_ns` reads the integer from the
  same rcl clock (sim time included: the ``/clock`` override lives in rcl).
- ``publisher.get_subscription_count()`` takes the publisher's lock and asks
  the middleware every step, though the answer changes only when a reader
  matches or leaves; :class:`ReaderCheck` asks at most every ``period``.
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable

from rclpy.clock import Clock
from rclpy.qos import DurabilityPolicy

__all__ = ['READER_CHECK_PERIOD', 'now_ns', 'ReaderCheck']

READER_CHECK_PERIOD = 0.05   # [s] wall: longest time a new reader goes unseen


def now_ns(clock: Clock) -> int:
    """Return ``clock.now().nanoseconds`` without building a ``Time`` [ns]."""
    handle = clock.handle
    with handle:
        return int(handle.get_now().nanoseconds)


class ReaderCheck:
    """
    Say whether a per-step message on a publisher can reach anyone (asked at most every period).

    A volatile topic with no matched subscription delivers a sample to nobody,
    now or later (a late reader gets nothing of a volatile writer's past), so
    such a message need not be built nor published; a transient-local
    publisher (a ``qos_overrides`` durability) keeps every publication. The
    matched count is asked again after ``period`` [s] of wall time, so a reader
    that matched is served from at most ``period`` after its match, as if its
    discovery had taken that much longer. The time is read from ``clock``
    [s] (``time.monotonic`` by default).
    """

    def __init__(self, pub: Any, period: float = READER_CHECK_PERIOD,
                 clock: Callable[[], float] = time.monotonic) -> None:
        """Check ``pub`` (an rclpy Publisher); ``period`` [s] > 0 between two counts."""
        if not period > 0.0:
            msg = f'ReaderCheck period must be > 0 s, got {period!r}'
            raise ValueError(msg)  # programming error: the period is the node's constant
        self.pub = pub
        self.period = period
        self.clock = clock
        self.always = pub.qos_profile.durability != DurabilityPolicy.VOLATILE
        self.value = False
        self.next_check = -math.inf   # [s] monotonic

    def __call__(self) -> bool:
        """Return whether a message published now can reach a reader."""
        if self.always:
            return True
        now = self.clock()
        if now >= self.next_check:
            self.value = self.pub.get_subscription_count() > 0
            self.next_check = now + self.period
        return self.value
