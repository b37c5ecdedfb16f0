"""
Launch the smc_tracker graph as ``smc-tracker run`` starts it (include it in a bringup).

Arguments (``ros2 launch smc_tracker smc_tracker.launch.py name:=value``):

- ``namespace`` (default empty): every node under it (``/robot1/...``);
- ``params_file`` (default the package's ``config/smc_tracker.yaml``);
- ``robot``: ``sim`` (default: ``sim_robot``, the simulated robot) or ``none``
  (a real robot publishes ``odom`` and takes the commands);
- ``reference``: ``true`` (default: ``reference_publisher`` publishes the
  configured trajectory) or ``false`` (a planner publishes ``plan`` or
  ``trajectory``);
- ``record``: ``false`` (default) or ``true`` (``bag_recorder`` writes a bag);
- ``bag`` (default empty: ``bags/rec-<timestamp>``): the bag directory when recording;
- ``managed``: ``false`` (default) or ``true`` (``smc_controller`` as a
  lifecycle node, to be configured and activated by a lifecycle manager).

As in ``smc-tracker run``, the simulated robot waits until the readers of its
odometry (controller, reference publisher, recorder: those launched) have
matched before its first step (``start_subscribers``).
"""

from __future__ import annotations

import os
from typing import Any

from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = 'smc_tracker'
ARGUMENTS = {   # name: (default, description)
    'namespace': ('', 'namespace of every node (empty: none)'),
    'params_file': ('', "parameter file (empty: the package's config/smc_tracker.yaml)"),
    'robot': ('sim', 'sim: start sim_robot; none: a real robot'),
    'reference': ('true', 'true: start reference_publisher; false: a planner publishes'),
    'record': ('false', 'true: start bag_recorder'),
    'bag': ('', 'bag directory, which must not exist (record:=true; empty: bags/rec-...)'),
    'managed': ('false', 'true: smc_controller as a lifecycle node'),
}


def _flag(context: LaunchContext, name: str) -> bool:
    value = LaunchConfiguration(name).perform(context).strip().lower()
    if value not in ('true', 'false'):
        msg = f'launch argument {name!r} must be true or false, got {value!r}'
        raise ValueError(msg)
    return value == 'true'


def _default_params_file() -> str:
    from ament_index_python.packages import get_package_share_directory
    return os.path.join(get_package_share_directory(PACKAGE), 'config', 'smc_tracker.yaml')


def nodes(context: LaunchContext, *args: Any, **kwargs: Any) -> list[Node]:
    """Return the graph's Node actions for the launch arguments in ``context``."""
    ns = LaunchConfiguration('namespace').perform(context).strip('/')
    params = LaunchConfiguration('params_file').perform(context) or _default_params_file()
    robot = LaunchConfiguration('robot').perform(context)
    if robot not in ('sim', 'none'):
        msg = f"launch argument 'robot' must be sim or none, got {robot!r}"
        raise ValueError(msg)
    record = _flag(context, 'record')
    reference = _flag(context, 'reference')
    managed = _flag(context, 'managed')

    def node(executable: str, extra: dict[str, Any] | None = None) -> Node:
        return Node(package=PACKAGE, executable=executable, name=executable,
                    namespace=ns or None, parameters=[params, *([extra] if extra else [])],
                    output='screen')
    out = []
    if record:   # first, as smc-tracker run: every topic's reader is there before the data
        bag = LaunchConfiguration('bag').perform(context)
        out.append(node('bag_recorder', {'bag_path': bag} if bag else None))
    out.append(node('smc_controller', {'managed': managed}))
    if reference:
        out.append(node('reference_publisher'))
    if robot == 'sim':
        readers = 1 + int(reference) + int(record)   # odometry readers before the first step
        out.append(node('sim_robot', {'start_subscribers': readers}))
    return out


def generate_launch_description() -> LaunchDescription:
    """Return the launch description (the arguments, then the nodes)."""
    return LaunchDescription(
        [DeclareLaunchArgument(n, default_value=d, description=text)
         for n, (d, text) in ARGUMENTS.items()] + [OpaqueFunction(function=nodes)])
