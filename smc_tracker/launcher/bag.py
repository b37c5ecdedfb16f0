"""
The bag of a launched run, read back: one robot's run and its metrics.

A run's bag holds every robot's topics under the robot's namespace;
:func:`read_bag_run` reads one robot's (``bag.read.read_run`` on its topic
names), trimmed to the run's duration, and :func:`metrics_of_bag` gives its
``METRIC_KEYS``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, TYPE_CHECKING

from smc_tracker import interface as ifc

if TYPE_CHECKING:  # numpy and the bag reader are imported when a run's metrics are computed
    from smc_tracker.core.metrics import Metrics

__all__ = ['read_bag_run', 'metrics_of_bag']


def read_bag_run(bag: Path, namespace: str = '', duration: float | None = None) -> Any:
    """Read a run of this package from ``bag`` (``bag.read.read_run``), trimmed to ``duration``."""
    from smc_tracker.bag.read import read_run
    from smc_tracker.bag.run_data import trim_run
    ns = namespace.strip('/')
    pre = f'/{ns}/' if ns else ''
    command = None
    if ns:   # a bag of many robots: this robot's command topic
        from rosbags.rosbag2 import Reader
        with Reader(bag) as reader:
            names = {c.topic for c in reader.connections}
        command = next((f'{pre}{c}' for c in ifc.COMMAND_TOPICS if f'{pre}{c}' in names), None)
    run = read_run(bag, odom=f'{pre}{ifc.ODOM}', reference=f'{pre}{ifc.REFERENCE}',
                   command=command, state=f'{pre}{ifc.CONTROLLER_STATE}', progress=False,
                   trajectory=f'{pre}{ifc.ACTIVE_TRAJECTORY}')
    return trim_run(run, duration) if duration is not None else run


def metrics_of_bag(bag: Path, namespace: str = '', duration: float | None = None
                   ) -> Metrics:
    """Metrics (``METRIC_KEYS``) of a recorded run over its first ``duration`` [s]."""
    from smc_tracker.analysis.metrics import metrics_from_run
    return metrics_from_run(read_bag_run(bag, namespace, duration))
