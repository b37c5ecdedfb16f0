"""
``smc-tracker experiment``: the paper's section 4 as a report.

Condition 1 (reference at rest at [5, 3, pi/4]) and Condition 2 (the
'complicated line'), robot from [0, 0, 0], over N disturbance seeds, for the
reaching laws (18) sign, (20) power and (21) proposed of the regularised
``smc`` controller, the paper's surface gain lambda = 1 next to the package's
default 2 for law (21), the literal law ``smc-paper`` (the paper's gains and
lambda = 1, all three laws) and the baselines ``kanayama`` and ``smc-atan``.
Every condition runs with no actuator limits (the paper's setting) and with
the package's default limits, and under two disturbances: the paper's
Gaussian N(0, 0.5) (unbounded, so Assumption 1 fails) and the same Gaussian
truncated to |f_i| <= 0.5 < l = 0.6 (Assumption 1 holds). One batched
:func:`~smc_tracker.core.simulate.simulate` call per condition, limit setting
and disturbance. Writes ``OUT/experiment.md`` (the paper's claims beside the
same quantities measured here, with a verdict argued from the numbers, then
tables of every metric) and ``OUT/figures/*.png`` (the paper's Figs. 3-9).
Metric definitions: :mod:`smc_tracker.core.metrics`; the paper's equations and
the bounds used in the verdicts: ``docs/paper.md``.
"""

from __future__ import annotations

from smc_tracker.experiment.cases import Case, CASES, DISTURBANCES, PAPER_LAMBDA, \
    ROS_DEFAULT_CASES
from smc_tracker.experiment.cli import add_arguments, main
from smc_tracker.experiment.measure import _larger, _time_verdict, extra_metrics, ExtraMetrics, \
    position_bound, RunMetrics, Stat, summarise
from smc_tracker.experiment.offline import run_condition, run_experiment
from smc_tracker.experiment.ros import offline_twin, ros_config, ros_run, RosRun, \
    run_ros_experiment
from smc_tracker.experiment.ros_report import ROS_KEYS

__all__ = ['CASES', 'Case', 'add_arguments', 'main', 'extra_metrics', 'ExtraMetrics',
           'RunMetrics', 'summarise', 'run_condition',
           'run_experiment', 'run_ros_experiment', 'ros_run', 'ros_config', 'offline_twin',
           'RosRun', 'ROS_DEFAULT_CASES', 'ROS_KEYS', 'DISTURBANCES', 'PAPER_LAMBDA',
           'position_bound', 'Stat', '_larger', '_time_verdict']
