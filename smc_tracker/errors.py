"""
Error types of smc_tracker: one per class of failure that the user causes.

The tree::

    SmcTrackerError
    ├── BadInputError        a command-line option or a file it names
    ├── BadBagError          a bag that cannot be read or lacks what is needed
    ├── BadConfigError       a parameter file or a parameter value
    │   └── ParameterError   one named parameter (its name in ``name``)
    ├── TrajectoryError      a trajectory, plan or waypoint set that cannot be tracked
    ├── InputError           an incoming message with a field that is not valid
    ├── NonFiniteError       an outgoing message that would carry NaN or inf
    └── OutOfRangeError      an outgoing message with a stamp its type cannot hold

``smc-tracker`` (:mod:`smc_tracker.cli.main`) turns these, and only these,
into exit code 2 with their message and no traceback; any other exception is
a bug and shows its traceback. Each is also a ``ValueError``, so callers that
catch ``ValueError`` (and the nodes, which refuse a bad parameter the same
way) keep working. A bare ``ValueError`` in the package is a programming
error: arguments that the calling code, not the user, got wrong.
"""

from __future__ import annotations

__all__ = ['SmcTrackerError', 'BadInputError', 'BadBagError', 'BadConfigError',
           'ParameterError', 'TrajectoryError', 'InputError', 'NonFiniteError',
           'OutOfRangeError']


class SmcTrackerError(Exception):
    """Base class: a failure caused by what was given to the package, not a bug in it."""


class BadInputError(SmcTrackerError, ValueError):
    """A command-line option, or a file it names (CSV, output path), that is not valid."""


class BadBagError(SmcTrackerError, ValueError):
    """A bag that cannot be read, or lacks what the command needs (topics, messages)."""


class BadConfigError(SmcTrackerError, ValueError):
    """A parameter file (YAML) or a parameter value that is not valid."""


class ParameterError(BadConfigError):
    """One parameter's value (or name) is not valid; :attr:`name` is the parameter."""

    def __init__(self, msg: str, name: str) -> None:
        super().__init__(msg)
        self.name = name


class TrajectoryError(SmcTrackerError, ValueError):
    """A trajectory, plan or waypoint set that cannot be tracked (names the point and field)."""


class InputError(SmcTrackerError, ValueError):
    """A received message holds a value the controller must not use (names the field)."""


class NonFiniteError(SmcTrackerError, ValueError):
    """An outgoing message would carry a NaN or an infinity: it is not built (names the field)."""


class OutOfRangeError(SmcTrackerError, ValueError):
    """An outgoing message would carry a stamp its type cannot hold (below 0, past 32 bits)."""
