"""
Error types of smc_tracker: one per class of failure that the user causes.

``smc-tracker`` (:mod:`smc_tracker.tools.cli`) turns these, and only these,
into exit code 2 with their message and no traceback; any other exception is
a bug and shows its traceback. Each is also a ``ValueError``, so callers that
catch ``ValueError`` (and the nodes, which refuse a bad parameter the same
way) keep working.
"""

from __future__ import annotations

__all__ = ['SmcTrackerError', 'BadInputError', 'BadBagError', 'BadConfigError']


class SmcTrackerError(Exception):
    """Base class: a failure caused by what was given to the package, not a bug in it."""


class BadInputError(SmcTrackerError, ValueError):
    """A command-line option, or a file it names (CSV, output path), that is not valid."""


class BadBagError(SmcTrackerError, ValueError):
    """A bag that cannot be read, or lacks what the command needs (topics, messages)."""


class BadConfigError(SmcTrackerError, ValueError):
    """A parameter file (YAML) or a parameter value that is not valid."""
