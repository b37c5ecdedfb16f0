"""
What the recorder makes of a topic's publishers on the graph: the type to record, the warnings.

:class:`TopicState` (no rclpy) is told the types the publishers of a
recorded topic offer, at each graph check, with the steady time since the
recorder started. A topic with no publisher after ``no_publisher_warning``
seconds gets one warning (and one line when a publisher appears); a topic
published with another type than the one subscribed is recorded with the
type most of its publishers offer (one warning per set of types); a topic
published with several types keeps its own (one warning). The node
subscribes, destroys and logs as it is told.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

from smc_tracker.ros.bag_topics import TopicSpec

__all__ = ['TopicState']


@dataclass
class TopicState:
    """State of one recorded topic; ``log`` holds (level, text) for the node."""

    spec: TopicSpec
    name: str                 # resolved
    msgtype: str              # type of the current subscription
    sub: Any = None
    pending: str = ''         # type to subscribe with at the next graph check
    publishers_seen: bool = False
    warned_no_publisher: bool = False
    warned_types: frozenset[str] = frozenset()
    log: list[tuple[str, str]] = field(default_factory=list)

    def on_graph(self, types: Sequence[str], elapsed: float,
                 no_publisher_after: float) -> str | None:
        """
        Take the publishers' types now; return a type to record instead (None: keep it).

        ``elapsed`` [s]: steady time since the recorder started;
        ``no_publisher_after`` [s]: when a topic without a publisher is
        warned about (<= 0: never).
        """
        if not types:
            if (not self.publishers_seen and not self.warned_no_publisher
                    and no_publisher_after > 0.0 and elapsed >= no_publisher_after):
                self.warned_no_publisher = True
                self.log.append((
                    'warning', f'{self.name}: no publisher after {no_publisher_after:g} s; '
                               'nothing is recorded on it until one appears (subscribed as '
                               f'{self.msgtype})'))
            return None
        if self.warned_no_publisher and not self.publishers_seen:
            self.log.append(('info', f'{self.name}: a publisher appeared; recording it'))
        self.publishers_seen = True
        kinds = frozenset(types)
        if self.msgtype not in types:
            want = max(set(types), key=list(types).count)
            if kinds != self.warned_types:
                self.warned_types = kinds
                self.log.append((
                    'warning', f'{self.name}: published as {", ".join(sorted(kinds))}, not '
                               f'{self.msgtype} (configured): recording it as {want}'))
            return want
        if len(kinds) > 1 and kinds != self.warned_types:
            self.warned_types = kinds
            self.log.append((
                'warning', f'{self.name}: published with several types '
                           f'({", ".join(sorted(kinds))}); recording {self.msgtype} only'))
        return None
