"""
One input topic read by two subscriptions: transient local and volatile (no rclpy here).

A transient-local subscription matches only a transient-local (latched)
publisher, and gets its last message even when it was published before the
subscription existed. A volatile subscription matches both kinds of publisher
but gets no history. ``trajectory`` and ``plan`` are therefore read by both:
a latched publisher reaches the first (history included), a plain
``create_publisher(..., 1)`` or ``ros2 topic pub`` with the default QoS the
second.

A message a latched publisher sends while both are matched arrives on both,
the same bytes; :class:`TwinFilter` passes the first copy and drops the
second. A copy is the same serialized message arriving on the *other*
subscription of the pair within ``window`` seconds of the first; the same
message sent again (arriving again on the same subscription) is a new one.
"""

from __future__ import annotations

from collections import deque
import hashlib

__all__ = ['TwinFilter', 'TWIN_WINDOW']

TWIN_WINDOW = 2.0   # [s] wall: a copy arrives within this time of the first (localhost: ms)


class TwinFilter:
    """Pass each message once although it may arrive on both subscriptions of a pair."""

    def __init__(self, window: float = TWIN_WINDOW) -> None:
        """``window`` [s]: how long a passed message waits for its copy on the other side."""
        if not window > 0.0:
            msg = f'window must be > 0 s, got {window!r}'
            raise ValueError(msg)
        self.window = window
        # (wall time [s], digest, side that passed it): copies still expected on the other side
        self._expected: deque[tuple[float, bytes, str]] = deque()
        self.dropped = 0

    def accept(self, side: str, data: bytes, wall: float) -> bool:
        """
        Return whether the message ``data`` that arrived on ``side`` is new.

        ``side`` names the subscription (``'latched'`` or ``'volatile'``),
        ``wall`` [s] is a monotonic time.
        """
        while self._expected and wall - self._expected[0][0] > self.window:
            self._expected.popleft()
        digest = hashlib.blake2b(bytes(data), digest_size=16).digest()
        for i, (_t, d, s) in enumerate(self._expected):
            if d == digest and s != side:   # the copy of a message the other side passed
                del self._expected[i]
                self.dropped += 1
                return False
        self._expected.append((wall, digest, side))
        return True
