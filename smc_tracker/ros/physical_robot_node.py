"""
Physical differential-drive robot node (``physical_robot``): MuJoCo physics.

A robot the controller does not model (:mod:`smc_tracker.physical.model`:
free-floating chassis, wheels with inertia on hinge joints, casters, contact
friction, joint friction, torque-limited motors). Publishes ``odom``
(``nav_msgs/Odometry``) dead-reckoned from the wheel encoders as
diff_drive_controller computes it, and ``ground_truth`` (the same message
type) from the physics, after every ``dt``.

Inputs, time and lockstep as ``sim_robot``: ``wheel_torques`` (torque mode:
the motor torques) or ``cmd_vel`` (velocity mode: a per-wheel velocity PI
loop at the encoder rate); a stale command or the brake holds the wheels at
rest; with ``publish_clock`` it owns /clock; with ``lockstep`` it steps once
the command answering the last odometry has arrived, so every run is
deterministic. The decisions are
:class:`~smc_tracker.physical.loop.PhysicalLoop`'s (no rclpy); the node
(:class:`~smc_tracker.ros.robot_base.RobotNodeBase`, with the ground truth
besides) converts the messages and publishes what it returns.
"""

from __future__ import annotations

from typing import Any, Sequence

from nav_msgs.msg import Odometry
from smc_tracker.physical.loop import physical_loop_from_flat, PhysicalLoop, PhysicalOut
from smc_tracker.ros import qos as rq
from smc_tracker.ros.node_main import run_node
from smc_tracker.ros.robot_base import RobotNodeBase
from smc_tracker.wire import cdr

__all__ = ['PhysicalRobot', 'main', 'GROUND_TRUTH']

GROUND_TRUTH = 'ground_truth'   # the physics' pose and twist (nav_msgs/Odometry)


class PhysicalRobot(RobotNodeBase[PhysicalLoop]):
    """The MuJoCo robot: motor torques -> encoder odometry, ground truth (and /clock)."""

    def __init__(self, **kwargs: Any) -> None:
        """Create the node; ``kwargs`` go to ``Node`` (namespace, cli_args, context, ...)."""
        super().__init__('physical_robot', physical_loop_from_flat, **kwargs)

    def _more_publishers(self, odom_qos: Any) -> None:
        self.truth_pub = rq.create_publisher(self, Odometry, GROUND_TRUTH, odom_qos)

    def _before_odometry(self, out: PhysicalOut) -> Sequence[tuple[Any, bytes]]:
        # the truth first: a reader of the odometry (the controller) makes time go on
        f = self.pm.flat
        truth = cdr.odom_cdr(out.truth, out.stamp, f['frame_id'], f['child_frame_id'],
                             0.0, 0.0)
        return ((self.truth_pub, truth),)


def main(args: list[str] | None = None) -> None:
    """Entry point of ``physical_robot``."""
    raise SystemExit(run_node(PhysicalRobot, 'physical_robot', args))


if __name__ == '__main__':
    main()
