"""
Which of the controller's commands are published: a stop a few times, then silence.

:class:`CommandGate` is the rule of ``stop_repeats`` and ``at_end`` (no
rclpy): a tracking command always goes out; a stop goes out
``stop_repeats`` times in a row, then the command topic stays silent until
tracking resumes, so a teleop or navigation stack sharing the topic is not
fought. An idle controller (one that never tracked) starts silent. With
``at_end: stop`` a held step past the trajectory's end is a stop, so the
robot at its goal gets ``stop_repeats`` stops and then nothing.

:class:`ReaderGate` holds a lockstep run's first command until the per-step
topics have their readers (a recorder whose readers matched late would miss
the first rows: volatile topics keep nothing for a later reader).
"""

from __future__ import annotations

from typing import Callable

from smc_tracker.errors import BadConfigError

__all__ = ['CommandGate', 'ReaderGate']

AT_END = ('hold', 'stop')


class CommandGate:
    """Count the commands and stops sent; say which go out; ``log`` holds (level, text)."""

    def __init__(self, stop_repeats: int, topic: str = 'the command topic') -> None:
        """Gate commands on ``topic`` (its name for the log); ``stop_repeats`` >= 0."""
        if isinstance(stop_repeats, bool) or not isinstance(stop_repeats, int) \
                or stop_repeats < 0:
            msg = f'stop_repeats must be an integer >= 0, got {stop_repeats!r}'
            raise BadConfigError(msg)
        self.stop_repeats = stop_repeats
        self.topic = topic
        self.stops_sent = stop_repeats   # idle: no command until it tracks
        self.sent = 0                    # commands let through
        self.tracked = False             # a tracking command was ever let through
        self.tracking_since_stop = False
        self.log: list[tuple[str, str]] = []

    def admit(self, stop: bool) -> bool:
        """Say whether a command goes out now (``stop``: a zero command) and count it."""
        if not stop:
            if not self.tracking_since_stop:
                self.log.append(('info', f'tracking: commands on {self.topic}'))
            self.tracking_since_stop = True
            self.tracked = True
            self.stops_sent = 0
        elif self.stops_sent >= self.stop_repeats:
            return False
        else:
            self.stops_sent += 1
            if self.stops_sent == self.stop_repeats:
                self.tracking_since_stop = False
                self.log.append(('info', f'stop sent {self.stop_repeats} times: no command on '
                                         f'{self.topic} until tracking resumes'))
        self.sent += 1
        return True

    @staticmethod
    def stops_at_end(at_end: str, lockstep: bool, held: bool, over: bool) -> bool:
        """
        Say whether ``at_end`` turns a tracking step into a stop.

        ``stop``: a step held at rest (``held``) past the trajectory's end
        (``over``) is a stop, outside lockstep (a lockstep run stays the
        offline simulation). ``hold``: never.
        """
        if at_end not in AT_END:
            msg = f'at_end must be one of {AT_END}, got {at_end!r}'
            raise BadConfigError(msg)
        return held and over and not lockstep and at_end == 'stop'

    def silence(self) -> None:
        """Be silent until tracking resumes (a stop was sent another way)."""
        self.stops_sent = self.stop_repeats
        self.tracking_since_stop = False

    def final_stops(self) -> int:
        """
        Return how many final stops to publish at shutdown, and let them through.

        None from a controller that never tracked (the robot was never moved
        by it); else ``stop_repeats`` (at least one: with ``stop_repeats`` 0
        the controller_state alone).
        """
        if not self.tracked:
            return 0
        self.stops_sent = 0
        return max(1, self.stop_repeats)


class ReaderGate:
    """
    Say whether a lockstep run may start: its per-step topics have their readers.

    Open once the command topic has ``command`` and the controller_state
    ``state`` matched subscriptions; once open it stays open (the counts are
    then not asked again).
    """

    def __init__(self, command: int, state: int) -> None:
        """Need ``command`` readers of the commands and ``state`` of controller_state (>= 0)."""
        for name, value in (('lockstep_command_subscribers', command),
                            ('lockstep_state_subscribers', state)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                msg = f'{name} must be an integer >= 0, got {value!r}'
                raise BadConfigError(msg)
        self.need = (command, state)
        self.have = (0, 0)
        self.open = False

    def check(self, counts: Callable[[], tuple[int, int]]) -> bool:
        """Return whether the run may start; ``counts()``: (command, state) readers now."""
        if not self.open:
            self.have = counts()
            self.open = self.have[0] >= self.need[0] and self.have[1] >= self.need[1]
        return self.open
