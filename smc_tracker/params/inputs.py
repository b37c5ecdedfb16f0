"""
The user's inputs as package objects, each error naming the option it came from.

:func:`load_config` reads a parameter file named by an option (``--config``;
errors as BadConfigError naming it); :func:`parse_pose` reads a pose typed as
``X,Y,THETA``; :func:`make_trajectory` builds a named reference with the
reference_publisher's defaults (arrive and parking from the origin). The
commands (:mod:`smc_tracker.cli`), the launcher and the tuner call them.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from smc_tracker.core.references import Trajectory
from smc_tracker.errors import BadConfigError, BadInputError
from smc_tracker.params import loader
from smc_tracker.params.builders import trajectory_from
from smc_tracker.params.reference_schema import TRAJECTORIES
from smc_tracker.params.schema import defaults

__all__ = ['load_config', 'parse_pose', 'make_trajectory', 'csv_rows', 'MAX_WAYPOINT_ROWS']

MAX_WAYPOINT_ROWS = 100_000    # data rows of a --waypoints file


def csv_rows(path: str) -> int:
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
    if name not in TRAJECTORIES:
        msg = f'--trajectory must be one of {", ".join(TRAJECTORIES)}, got {name!r}'
        raise BadInputError(msg)
    if name == 'waypoints' and not waypoints:
        msg = '--waypoints FILE.csv is required with --trajectory waypoints'
        raise BadInputError(msg)
    if waypoints:
        rows = csv_rows(waypoints)
        if rows > MAX_WAYPOINT_ROWS:
            msg = (f'--waypoints: file {waypoints!r} has {rows} rows, more than '
                   f'{MAX_WAYPOINT_ROWS} (the bound of an offline run)')
            raise BadInputError(msg)
    flat = defaults('reference_publisher')
    flat['trajectory'] = name
    flat['waypoints.file'] = waypoints or ''
    if name in _OWN_START:
        flat['start.x'], flat['start.y'], flat['start.theta'] = _OWN_START[name]
    try:
        return trajectory_from(flat)
    except ValueError as exc:  # only a waypoint file can be bad here
        msg = f'--waypoints: {exc}'
        raise BadInputError(msg) from None


def parse_pose(text: str, name: str = '--initial-pose') -> tuple[float, float, float]:
    """Parse ``X,Y,THETA`` [m, m, rad] into three finite floats (BadInputError if not)."""
    parts = [p.strip() for p in str(text).split(',')]
    msg = f'{name} must be X,Y,THETA (three comma-separated numbers), got {text!r}'
    if len(parts) != 3:
        raise BadInputError(msg)
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        raise BadInputError(msg) from None
    if not all(math.isfinite(v) for v in vals):
        msg = f'{name} values must be finite, got {text!r}'
        raise BadInputError(msg)
    return vals[0], vals[1], vals[2]


def load_config(path: str, option: str = '--config') -> Any:
    """Read a parameter file (``params.load_config``); BadConfigError naming ``option``."""
    if not Path(path).is_file():
        msg = f'{option}: file {str(path)!r} does not exist'
        raise BadConfigError(msg)
    try:
        return loader.load_config(path)
    except ValueError as exc:  # load_config's message names the file and line
        msg = f'{option} {str(path)!r}: {exc}'
        raise BadConfigError(msg) from None
