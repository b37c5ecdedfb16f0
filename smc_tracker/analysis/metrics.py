"""The metrics of a recorded run: its control steps as a RunRecord, measured as a simulation is."""

from __future__ import annotations

import math

import numpy as np

from smc_tracker.analysis.align import aligned_series
from smc_tracker.bag.run_data import RunData
from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.metrics import Metrics, metrics_of_run
from smc_tracker.core.records import RunRecord

__all__ = ['as_sim_run', 'metrics_from_run']


def as_sim_run(run: RunData, params: ControllerParams | None = None) -> RunRecord:
    """
    Return a recorded run as a :class:`~smc_tracker.core.records.RunRecord` (K rows).

    ``t``, ``state`` (K, 5) and ``ref`` (K, 8) at the aligned control steps
    (:func:`aligned_series`), the signals xe, ye, the, s1, s2, u1, u2 (and
    tau_r, tau_l when known), ``disturbance`` nan (not recorded),
    ``diverged_at`` nan, ``source`` that of s and u.
    """
    s = aligned_series(run, params)
    signals = {'xe': s['xe'], 'ye': s['ye'], 'the': s['the'], 's1': s['s1'], 's2': s['s2'],
               'u1': s['u1'], 'u2': s['u2']}
    if 'tau_r' in s and 'tau_l' in s:
        signals['tau_r'], signals['tau_l'] = s['tau_r'], s['tau_l']
    state = np.column_stack([s['x'], s['y'], s['theta'], s['v'], s['w']])
    ref = np.column_stack([s['t'], s['xr'], s['yr'], s['thr'], s['vr'], s['wr'], s['ar'],
                           s['alr']])
    return RunRecord(s['t'], state, ref, np.full((len(s['t']), 2), math.nan), math.nan,
                     signals, source=s['source'])


def metrics_from_run(run: RunData, params: ControllerParams | None = None) -> Metrics:
    """Metrics (``core.metrics.METRIC_KEYS``) of a recorded run; see :func:`aligned_series`."""
    return metrics_of_run(as_sim_run(run, params), params)
