"""
Simulated differential-drive robot node (``sim_robot``).

Integrates the core model (:func:`~smc_tracker.core.model.step`, RK4 with the
accelerations held over ``dt``) with the seeded disturbance
(:class:`~smc_tracker.core.disturbance.DisturbanceSequence`, subtracted as in
(8)) and publishes ``odom`` (``nav_msgs/Odometry``) after every step.

Inputs: ``wheel_torques`` (torque mode: accelerations from (7)) or
``cmd_vel`` (velocity mode: the velocity is tracked with the acceleration
limits ``velocity.*``). Without a command for ``command_timeout`` the robot
brakes to rest (no disturbance while stopped: its brakes hold it); so it does
on a torque command with the ``brake`` flag (the controller's stop). A command
with a non-finite value is ignored.

Time: with ``publish_clock`` the robot owns the simulation time t_k = k dt,
publishes it on ``/clock`` before ``odom(t_k)`` and paces itself on the wall
clock (``real_time_factor``). With ``lockstep`` it steps only when the command
answering the last odometry has arrived (the first command after it), so the
run is deterministic and equals the offline simulation
``simulate(..., backend='scalar', yaw_through_quaternion=True)``.

The decisions (command in force, timeout, brake, refusals, disturbance,
stepping, lockstep, end) are :class:`~smc_tracker.ros.robot_loop.RobotLoop`'s
(no rclpy); the node (:class:`~smc_tracker.ros.robot_base.RobotNodeBase`)
converts the messages and publishes what it returns.
"""

from __future__ import annotations

from typing import Any

from smc_tracker.ros.node_main import run_node
from smc_tracker.ros.robot_base import RobotNodeBase
from smc_tracker.ros.robot_loop import robot_loop_from_flat, RobotLoop

__all__ = ['SimRobot', 'main']


class SimRobot(RobotNodeBase[RobotLoop]):
    """The simulated robot: dynamics + disturbance -> odometry (and /clock)."""

    def __init__(self, **kwargs: Any) -> None:
        """Create the node; ``kwargs`` go to ``Node`` (namespace, cli_args, context, ...)."""
        super().__init__('sim_robot', robot_loop_from_flat, **kwargs)


def main(args: list[str] | None = None) -> None:
    """Entry point of ``sim_robot``."""
    raise SystemExit(run_node(SimRobot, 'sim_robot', args))


if __name__ == '__main__':
    main()
