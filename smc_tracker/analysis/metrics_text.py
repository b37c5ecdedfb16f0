"""
A run's metrics written out: the ``--json`` object and the printed table.

:func:`json_metrics` is the object ``smc-tracker simulate --json``,
``run --json`` and ``analyze --json`` write (the keys of
:data:`~smc_tracker.core.metrics.METRIC_KEYS` then
:data:`~smc_tracker.core.metrics.SEGMENT_KEYS`, non-finite floats as null);
:func:`format_metrics` the aligned table they print.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from smc_tracker.core.metrics import METRIC_KEYS, METRIC_UNITS, Metrics, SEGMENT_KEYS
from smc_tracker.errors import BadInputError

__all__ = ['json_metrics', 'format_metrics', 'write_metrics_json']

# units of the metrics, for the printed table (one source: core.metrics)
_UNITS = METRIC_UNITS


def _json_value(v: Any) -> Any:
    if isinstance(v, (list, tuple)):
        return [_json_value(x) for x in v]
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    return v


def json_metrics(metrics: Metrics) -> dict[str, object]:
    """Return the keys of ``METRIC_KEYS`` then ``SEGMENT_KEYS``; non-finite floats as null."""
    return {k: _json_value(metrics.get(k)) for k in METRIC_KEYS + SEGMENT_KEYS}


def write_metrics_json(path_text: str, metrics: Metrics) -> None:
    """Write the ``--json`` file (:func:`json_metrics`); BadInputError if it cannot be written."""
    path = Path(path_text)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(json_metrics(metrics), indent=2, allow_nan=False) + '\n')
    except OSError as exc:
        msg = f'--json: cannot write {str(path)!r}: {exc.strerror}'
        raise BadInputError(msg) from None


def _txt(v: Any) -> str:
    if v is None:
        return 'null'
    if isinstance(v, (bool, np.bool_)):
        return 'true' if v else 'false'
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return f'{v:.6g}'


def format_metrics(metrics: Metrics, title: str = '') -> str:
    """Metrics as an aligned two-column text table, then one line per reference segment."""
    lines = [title] if title else []
    width = max(len(k) for k in METRIC_KEYS)
    for k in METRIC_KEYS:
        unit = _UNITS.get(k, '')
        lines.append(f'{k:<{width}}  {_txt(metrics.get(k)):>12}  {unit}'.rstrip())
    starts = metrics.get('segment_starts_s') or []
    if len(starts) > 1:
        reach = metrics.get('segment_reaching_times_s') or [None] * len(starts)
        settle = metrics.get('segment_settling_times_s') or [None] * len(starts)
        lines.append(f'{"per segment":<{width}}  {"start [s]":>12}  {"reaching [s]":>12}  '
                     f'{"settling [s]":>12}')
        for i, (a, r, st) in enumerate(zip(starts, reach, settle)):
            lines.append(f'{"  segment " + str(i):<{width}}  {_txt(a):>12}  {_txt(r):>12}  '
                         f'{_txt(st):>12}')
    return '\n'.join(lines)
