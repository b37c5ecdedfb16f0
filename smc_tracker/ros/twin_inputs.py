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

A message is known by its digest: :func:`digest` of all its bytes, or
:func:`sampled_digest` of its length and its first and last
``SAMPLE_BYTES`` (constant time: for a message that is refused from its
size, whose whole digest would cost as much as reading it, some 75 ms for
37 MB).
"""

from __future__ import annotations

from collections import deque
import hashlib
import threading

__all__ = ['SAMPLE_BYTES', 'TwinFilter', 'TWIN_WINDOW', 'digest', 'sampled_digest']

TWIN_WINDOW = 2.0   # [s] wall: a copy arrives within this time of the first (localhost: ms)
SAMPLE_BYTES = 65536   # [bytes] read from each end of a message by sampled_digest


def digest(data: bytes | memoryview) -> bytes:
    """Return the digest of all of ``data`` (16 bytes; hashlib lets other threads run)."""
    return b'a' + hashlib.blake2b(data, digest_size=16).digest()


def sampled_digest(data: bytes | memoryview) -> bytes:
    """Return a digest of the length and the first and last ``SAMPLE_BYTES`` of ``data``."""
    h = hashlib.blake2b(len(data).to_bytes(8, 'little'), digest_size=16)
    view = memoryview(data)
    h.update(view[:SAMPLE_BYTES])
    h.update(view[max(SAMPLE_BYTES, len(view) - SAMPLE_BYTES):])
    return b's' + h.digest()


class TwinFilter:
    """
    Pass each message once although it may arrive on both subscriptions of a pair.

    Thread-safe: a large message is judged by the thread that converts it.
    """

    def __init__(self, window: float = TWIN_WINDOW) -> None:
        """``window`` [s]: how long a passed message waits for its copy on the other side."""
        if not window > 0.0:
            msg = f'window must be > 0 s, got {window!r}'
            raise ValueError(msg)  # programming error: the window is the node's constant
        self.window = window
        # (wall time [s], digest, side that passed it): copies still expected on the other side
        self._expected: deque[tuple[float, bytes, str]] = deque()
        self._lock = threading.Lock()
        self.dropped = 0

    def accept(self, side: str, data: bytes | memoryview, wall: float,
               key: bytes | None = None) -> bool:
        """
        Return whether the message ``data`` that arrived on ``side`` is new.

        ``side`` names the subscription (``'latched'`` or ``'volatile'``),
        ``wall`` [s] is a monotonic time (its arrival), ``key`` its digest
        (None: :func:`digest` of ``data``, computed before the lock is taken).
        """
        key = digest(data) if key is None else key
        with self._lock:
            while self._expected and wall - self._expected[0][0] > self.window:
                self._expected.popleft()
            for i, (_t, d, s) in enumerate(self._expected):
                if d == key and s != side:   # the copy of a message the other side passed
                    del self._expected[i]
                    self.dropped += 1
                    return False
            self._expected.append((wall, key, side))
            return True
