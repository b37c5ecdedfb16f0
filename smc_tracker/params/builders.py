"""
The core's frozen dataclasses built from a node's flat parameter dict.

:func:`controller_params_from`, :func:`robot_params_from`,
:func:`disturbance_params_from` and :func:`trajectory_from` turn the checked
values of :func:`smc_tracker.params.schema.validate_flat` into what the core
computes with; an invariant of a dataclass that the values break is a
:class:`~smc_tracker.errors.BadConfigError`.
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path
from typing import Any, Mapping

from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.excite import Excite
from smc_tracker.core.limits import LimitParams
from smc_tracker.core.model import RobotParams
from smc_tracker.core.references import (arrive, Circle, condition1, condition2, FigureEight,
                                         load_waypoints_csv, parking, Trajectory)
from smc_tracker.errors import BadConfigError
from smc_tracker.params.reference_schema import TRAJECTORIES

__all__ = ['controller_params_from', 'robot_params_from', 'disturbance_params_from',
           'trajectory_from']


def robot_params_from(flat: Mapping[str, Any]) -> RobotParams:
    """Build the RobotParams from the ``robot.*`` entries of a flat dict (others: defaults)."""
    return RobotParams(**{f.name: float(flat[f'robot.{f.name}']) for f in fields(RobotParams)
                          if f'robot.{f.name}' in flat})


def controller_params_from(flat: Mapping[str, Any]) -> ControllerParams:
    """Build the ControllerParams (limits, robot model, dt) of a smc_controller flat dict."""
    kw: dict[str, Any] = {}
    for f in fields(ControllerParams):
        if f.name == 'limits':
            kw['limits'] = LimitParams(**{g.name: float(flat[f'limits.{g.name}'])
                                          for g in fields(LimitParams)})
        elif f.name == 'robot':
            kw['robot'] = robot_params_from(flat)
        elif f.name in flat:   # a core field without a node parameter keeps its default
            kw[f.name] = flat[f.name]
    try:
        return ControllerParams(**kw)
    except ValueError as exc:
        msg = f'parameter {exc}'
        raise BadConfigError(msg) from None


def disturbance_params_from(flat: Mapping[str, Any]) -> DisturbanceParams:
    """Build the DisturbanceParams from the ``disturbance.*`` entries of a sim_robot flat dict."""
    return DisturbanceParams(enabled=bool(flat['disturbance.enabled']),
                             variance=float(flat['disturbance.variance']),
                             period=float(flat['disturbance.period']),
                             clip=float(flat['disturbance.clip']),
                             seed=int(flat['disturbance.seed']),
                             distribution=str(flat['disturbance.distribution']),
                             bound=float(flat['disturbance.bound']))


def trajectory_from(flat: Mapping[str, Any], base_dir: str | Path | None = None) -> Trajectory:
    """
    Build the core trajectory of a reference_publisher flat dict.

    A relative ``waypoints.file`` is resolved against ``base_dir`` (default:
    the working directory).
    """
    name = flat['trajectory']
    start = (flat['start.x'], flat['start.y'], flat['start.theta'])
    if name == 'condition1':
        return condition1(start, flat['condition1.duration'])
    if name == 'condition2':
        return condition2(start, flat['condition2.w2'])
    if name == 'circle':
        return Circle(flat['circle.radius'], flat['circle.speed'],
                      (flat['circle.center_x'], flat['circle.center_y']), flat['circle.phase'],
                      flat['circle.duration'])
    if name == 'figure8':
        return FigureEight(flat['figure8.size'], flat['figure8.period'],
                           (flat['figure8.center_x'], flat['figure8.center_y']),
                           flat['figure8.duration'])
    if name == 'arrive':
        return arrive(start)
    if name == 'parking':
        return parking(start)
    if name == 'excite':
        return Excite(flat['excite.duration'], flat['excite.v_mean'], flat['excite.v_amp'],
                      flat['excite.w_amp'], flat['excite.f_min'], flat['excite.f_max'],
                      flat['excite.ramp'], start)
    if name == 'waypoints':
        fname = flat['waypoints.file']
        if not fname:
            msg = "parameter 'waypoints.file' must name a CSV file when trajectory is waypoints"
            raise BadConfigError(msg)
        p = Path(fname)
        if not p.is_absolute() and base_dir is not None:
            p = Path(base_dir) / p
        return load_waypoints_csv(p)
    msg = f'parameter trajectory = {name!r} is not valid; valid: one of {", ".join(TRAJECTORIES)}'
    raise BadConfigError(msg)
