"""
Bags read and measured: each run read, trimmed, its control steps measured (:class:`BagResult`).

The metrics are those of ``smc-tracker simulate --json`` (``core.metrics``)
over the aligned control steps (:mod:`smc_tracker.analysis.align`); s and u
recomputed at the bag's own control period unless told otherwise.
"""

from __future__ import annotations

from typing import Sequence, TypedDict

import numpy as np

from smc_tracker.analysis.metrics import as_sim_run
from smc_tracker.bag.read import read_run
from smc_tracker.bag.run_data import RunData, trim_run
from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.metrics import Metrics, metrics_of_run
from smc_tracker.core.records import RunRecord
from smc_tracker.errors import BadBagError

__all__ = ['MeasuredBag', 'BagResult', 'bag_period', 'with_bag_period',
           'analyze_bags']


class MeasuredBag(TypedDict):
    """A bag and its metrics: what ``report.paper_table`` needs of a :class:`BagResult`."""

    bag: str             # the bag as given
    metrics: Metrics     # core.metrics of its control steps


class BagResult(MeasuredBag):
    """One bag read and measured (:func:`analyze_bags`)."""

    run: RunData         # its numbers as read (trimmed to --duration)
    series: RunRecord    # the control steps (as_sim_run), K rows
    source: str          # where s and u come from (``series.source``)
    samples: int         # K, the control steps measured


def bag_period(run: RunData) -> float | None:
    """Median odometry step [s] of a bag (None with fewer than two samples)."""
    steps = np.diff(run.odom_t)
    steps = steps[steps > 0]
    return float(np.median(steps)) if len(steps) else None


def with_bag_period(prm: ControllerParams, period: float, bag: str) -> ControllerParams:
    """Return ``prm`` at the control period of a bag (BadBagError when it is not one)."""
    try:
        return prm.with_(dt=period)
    except ValueError as exc:  # ControllerParams refuses the median odometry step
        msg = (f'bag {bag!r}: its odometry step {period:g} s is no control period ({exc}); '
               'give --dt')
        raise BadBagError(msg) from None


def analyze_bags(bags: Sequence[str], odom: str = 'odom', reference: str = 'reference',
                 command: str | None = None, state: str | None = 'controller_state',
                 params: ControllerParams | None = None,
                 progress: bool | None = None, salvage: bool = False,
                 auto_dt: bool = True, duration: float | None = None) -> list[BagResult]:
    """
    Read and measure each bag; one :class:`BagResult` per bag.

    ``auto_dt``: when s and u are recomputed, the control period (which
    scales the velocity limits) is the bag's median odometry step.
    ``duration``: only the first ``duration`` [s] after the run start
    (:func:`trim_run`).

    Keys: ``bag``, ``metrics``, ``run`` (:class:`RunData`), ``series``
    (:func:`as_sim_run`), ``source`` of s and u, ``samples``.
    """
    out: list[BagResult] = []
    for bag in bags:
        run = read_run(bag, odom=odom, reference=reference, command=command, state=state,
                       progress=progress, allow_salvage=salvage)
        if duration is not None:
            run = trim_run(run, duration)
        prm = params or ControllerParams()
        period = bag_period(run)
        if auto_dt and not run.has_state and period is not None:
            prm = with_bag_period(prm, period, str(bag))
        series = as_sim_run(run, prm)
        m = metrics_of_run(series, prm)
        out.append({'bag': str(bag), 'run': run, 'series': series, 'metrics': m,
                    'source': series.source, 'samples': series.steps})
    return out
