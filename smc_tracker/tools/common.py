"""
What the ``smc-tracker`` commands share: a parameter file and a named reference.

:func:`load_config` reads ``--config`` (errors as BadConfigError naming the
option); :func:`make_trajectory` builds a named reference with the
reference_publisher's defaults (arrive and parking from the origin).
``simulate`` and ``tune`` both call them.
"""

from __future__ import annotations

from typing import Any

from smc_tracker import params as config
from smc_tracker.core.references import Trajectory
from smc_tracker.errors import BadInputError
from smc_tracker.tools import options

__all__ = ['load_config', 'make_trajectory', 'MAX_WAYPOINT_ROWS']

MAX_WAYPOINT_ROWS = 100_000    # data rows of a --waypoints file


def _csv_rows(path: str) -> int:
    """Return the data rows (lines after the header) of a CSV file, -1 if it cannot be read."""
    try:
        with open(path, 'rb') as fh:
            lines = sum(chunk.count(b'\n') for chunk in iter(lambda: fh.read(1 << 20), b''))
            fh.seek(0, 2)
            size = fh.tell()
            if size:
                fh.seek(size - 1)
                lines += fh.read(1) != b'\n'   # a last line without its newline
    except OSError:
        return -1   # the loader names the error
    return max(0, lines - 1)


# arrive and parking start at the origin offline, not at the conditions' [5, 3, pi/4]
_OWN_START = {'arrive': (0.0, 0.0, 0.0), 'parking': (0.0, 0.0, 0.0)}


def make_trajectory(name: str, waypoints: str | None = None) -> Trajectory:
    """
    Build the named reference with its default parameters.

    The one factory is :func:`smc_tracker.params.schema.trajectory_from`, given
    the reference_publisher defaults (arrive and parking from the origin).
    """
    if name not in config.TRAJECTORIES:
        msg = f'--trajectory must be one of {", ".join(config.TRAJECTORIES)}, got {name!r}'
        raise BadInputError(msg)
    if name == 'waypoints' and not waypoints:
        msg = '--waypoints FILE.csv is required with --trajectory waypoints'
        raise BadInputError(msg)
    if waypoints:
        rows = _csv_rows(waypoints)
        if rows > MAX_WAYPOINT_ROWS:
            msg = (f'--waypoints: file {waypoints!r} has {rows} rows, more than '
                   f'{MAX_WAYPOINT_ROWS} (the bound of an offline run)')
            raise BadInputError(msg)
    flat = config.defaults('reference_publisher')
    flat['trajectory'] = name
    flat['waypoints.file'] = waypoints or ''
    if name in _OWN_START:
        flat['start.x'], flat['start.y'], flat['start.theta'] = _OWN_START[name]
    try:
        return config.trajectory_from(flat)
    except ValueError as exc:  # only a waypoint file can be bad here
        msg = f'--waypoints: {exc}'
        raise BadInputError(msg) from None


def load_config(path: str) -> Any:
    """Read a parameter file (smc_tracker.params), errors as BadConfigError naming --config."""
    return options.load_config(path)
