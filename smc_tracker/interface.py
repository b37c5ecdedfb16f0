"""
The package's ROS interface in one place, as plain data (no rclpy, no messages).

Topic names (relative, so a namespace or a remap applies), their message
types, the field layout of ``controller_state``, the labels carried in
``layout.dim[0].label``, the status codes, and the QoS each topic is
published with. The nodes (through :mod:`smc_tracker.ros.qos` and
:mod:`smc_tracker.wire`), the recorder, the bag reader
(:mod:`smc_tracker.bag.read`), the tests and the benchmarks import these
names instead of writing them again; ``docs/interfaces.md`` describes them.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    'NS', 'sec_to_ns', 'ns_to_sec',
    'ODOM', 'CMD_VEL', 'WHEEL_TORQUES', 'CONTROLLER_STATE', 'REFERENCE', 'REFERENCE_PATH',
    'REFERENCE_FINISHED', 'TRAJECTORY', 'PLAN', 'ACTIVE_TRAJECTORY', 'GOAL_REACHED', 'SPEED_LIMIT',
    'DIAGNOSTICS', 'CLOCK',
    'COMMAND_TOPICS', 'TOPIC_TYPES',
    'ODOM_TYPE', 'ARRAY_TYPE', 'TRAJECTORY_TYPE', 'PATH_TYPE', 'BOOL_TYPE', 'TWIST_TYPE',
    'TWIST_STAMPED_TYPE', 'CLOCK_TYPE', 'DIAGNOSTICS_TYPE',
    'CONTROLLER_STATE_FIELDS', 'CONTROLLER_STATE_LABEL', 'STAMP_LABEL', 'BRAKE_LABEL',
    'STATUS_TRACKING', 'STATUS_WAITING', 'STATUS_ODOM_STALE', 'STATUS_REFERENCE_STALE',
    'STATUS_INPUT_REJECTED', 'STATUS_CLOCK_RESET', 'STATUS_SHUTDOWN', 'STATUS_NOT_FINITE',
    'STATUS_NO_PROGRESS', 'STATUS_TEXT', 'QosSpec', 'QOS_INPUT', 'QOS_LATCHED', 'QOS_CLOCK',
    'QOS_DIAGNOSTICS',
    'qos_stream', 'LOCKSTEP_RECORDER_DEPTH', 'TOPIC_QOS',
]

NS = 1_000_000_000  # nanoseconds per second


def sec_to_ns(t: float) -> int:
    """Seconds [s] -> integer nanoseconds (rounded to the nearest)."""
    return int(round(t * NS))


def ns_to_sec(ns: int) -> float:
    """Integer nanoseconds -> seconds [s]."""
    return ns / NS


# ---- topics (relative names; '/' marks the two global ones) ----
ODOM = 'odom'                            # robot -> controller, reference, recorder
CMD_VEL = 'cmd_vel'                      # controller -> robot (velocity mode)
WHEEL_TORQUES = 'wheel_torques'          # controller -> robot (torque mode)
CONTROLLER_STATE = 'controller_state'    # controller -> recorder: one row per control period
REFERENCE = 'reference'                  # reference -> controller: streamed points
REFERENCE_PATH = 'reference_path'        # reference -> (rviz, recorder): the whole path, latched
REFERENCE_FINISHED = 'reference_finished'  # reference -> controller: the stream ended, latched
TRAJECTORY = 'trajectory'                # anyone -> controller: a whole timed trajectory
PLAN = 'plan'                            # a planner -> controller: nav_msgs/Path, timed here
ACTIVE_TRAJECTORY = 'active_trajectory'  # controller -> anyone: what it tracks now, latched
GOAL_REACHED = 'goal_reached'            # controller -> anyone: the trajectory's goal, latched
SPEED_LIMIT = 'speed_limit'              # anyone -> controller: std_msgs/Float64 [m/s], <= 0 none
DIAGNOSTICS = '/diagnostics'             # controller, robot -> diagnostic aggregators
CLOCK = '/clock'                         # robot (use_sim_time runs) -> every node

# topics tried, in order, when no command topic is given (bag analysis)
COMMAND_TOPICS = (WHEEL_TORQUES, CMD_VEL)

ODOM_TYPE = 'nav_msgs/msg/Odometry'
ARRAY_TYPE = 'std_msgs/msg/Float64MultiArray'
TRAJECTORY_TYPE = 'trajectory_msgs/msg/MultiDOFJointTrajectory'
PATH_TYPE = 'nav_msgs/msg/Path'
BOOL_TYPE = 'std_msgs/msg/Bool'
TWIST_TYPE = 'geometry_msgs/msg/Twist'
TWIST_STAMPED_TYPE = 'geometry_msgs/msg/TwistStamped'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'
DIAGNOSTICS_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'

# the type each topic is published with by this package's nodes (cmd_vel: the
# default, stamped; the controller publishes geometry_msgs/Twist with
# cmd_vel_type: unstamped and the recorder then records that type)
TOPIC_TYPES: dict[str, str] = {
    ODOM: ODOM_TYPE, CMD_VEL: TWIST_STAMPED_TYPE, WHEEL_TORQUES: ARRAY_TYPE,
    CONTROLLER_STATE: ARRAY_TYPE, REFERENCE: TRAJECTORY_TYPE, REFERENCE_PATH: PATH_TYPE,
    REFERENCE_FINISHED: BOOL_TYPE, TRAJECTORY: TRAJECTORY_TYPE, PLAN: PATH_TYPE,
    ACTIVE_TRAJECTORY: TRAJECTORY_TYPE, DIAGNOSTICS: DIAGNOSTICS_TYPE, CLOCK: CLOCK_TYPE,
    GOAL_REACHED: BOOL_TYPE, SPEED_LIMIT: 'std_msgs/msg/Float64',
}

# ---- controller_state: Float64MultiArray, one row per control period ----
CONTROLLER_STATE_FIELDS: tuple[str, ...] = (
    't',          # [s] time of the odometry answered (trajectory time in lockstep)
    'xe', 'ye', 'the',            # [m, m, rad] posture error in the robot frame
    'theta_a', 'theta_ca',        # [rad] approach angle, its commanded value
    's1', 's2',                   # sliding variables
    'r1', 'r2',                   # reaching-law terms
    'u1', 'u2',                   # [m/s^2, rad/s^2] equivalent + reaching + robust
    'vdot', 'wdot',               # [m/s^2, rad/s^2] commanded accelerations
    'tau_r', 'tau_l',             # [N m] wheel torques
    'det',                        # determinant of the decoupling matrix
    'saturation',                 # 1.0 when a limit clipped the command
    'status',                     # STATUS_* below
    'brake',                      # 1.0 when the period commanded a stop
    'rejected',                   # input messages rejected so far
    'mode',                       # 0 track, 1 park, 2 held, 3 align (core.rest.MODE_*)
    'direction',                  # +1 forward frame, -1 mirrored (reversing) frame
    'held',                       # 1.0 while held at a resting reference
    'goal_reached',               # 1.0 once the goal of the trajectory is reached
    # tracking feedback (ros/tracking_feedback.py), 0 on a stop row
    'cross_track', 'along_track',  # [m] error in the reference frame (> 0: left, ahead)
    'heading_error',              # [rad] theta - theta_r, wrapped
    'remaining_distance',         # [m] along the trajectory from the reference point
    'remaining_time',             # [s] to the end, at the time scale in force
    'time_scale',                 # the speed limit's re-timing: 1 = the trajectory's own
)
CONTROLLER_STATE_LABEL = ','.join(CONTROLLER_STATE_FIELDS)  # layout.dim[0].label
STAMP_LABEL = 'stamp_ns:'  # wheel_torques label prefix: the odometry stamp answered [ns]
BRAKE_LABEL = 'brake'      # wheel_torques label of a stop command

# ---- controller_state status ----
STATUS_TRACKING = 0          # a command computed from fresh, valid inputs
STATUS_WAITING = 1           # no valid odometry or reference yet (after start or a reset)
STATUS_ODOM_STALE = 2        # odometry older than odom_timeout: stop commanded
STATUS_REFERENCE_STALE = 3   # reference older than reference_timeout: stop commanded
STATUS_INPUT_REJECTED = 4    # the latest input was rejected (bad value / stamp): stop held
STATUS_CLOCK_RESET = 5       # the clock jumped back: stop, state re-initialised
STATUS_SHUTDOWN = 6          # final stop command on shutdown (SIGINT / SIGTERM)
STATUS_NOT_FINITE = 7        # the controller produced a non-finite value: stop instead
STATUS_NO_PROGRESS = 8       # tracking, the robot stayed within progress.radius: stop
STATUS_TEXT = {
    STATUS_TRACKING: 'tracking',
    STATUS_WAITING: 'waiting for inputs',
    STATUS_ODOM_STALE: 'odometry stale',
    STATUS_REFERENCE_STALE: 'reference stale',
    STATUS_INPUT_REJECTED: 'input rejected',
    STATUS_CLOCK_RESET: 'clock reset',
    STATUS_SHUTDOWN: 'shutdown',
    STATUS_NOT_FINITE: 'command not finite',
    STATUS_NO_PROGRESS: 'no progress',
}


# ---- QoS (ros/qos.py turns a spec into an rclpy QoSProfile) ----
@dataclass(frozen=True)
class QosSpec:
    """A keep-last QoS profile as plain data."""

    depth: int                     # history depth (keep last)
    reliable: bool = True          # reliable, else best effort
    transient_local: bool = False  # latched for late joiners, else volatile

    @property
    def text(self) -> str:
        """Return 'reliability,durability,depth' as the recorder writes it."""
        rel = 'reliable' if self.reliable else 'best_effort'
        dur = 'transient_local' if self.transient_local else 'volatile'
        return f'{rel},{dur},{self.depth}'


QOS_INPUT = QosSpec(10)                            # odometry, commands, streamed points
QOS_LATCHED = QosSpec(1, transient_local=True)     # paths, trajectories, reference_finished
QOS_CLOCK = QosSpec(10, reliable=False)            # /clock, as rosbag2 and Gazebo publish it
QOS_DIAGNOSTICS = QosSpec(10)                      # /diagnostics


def qos_stream(lockstep: bool) -> QosSpec:
    """
    Return the profile of a per-period stream: deep in lockstep, where nothing may drop.

    Lockstep runs the robot and the controller as fast as they answer each other;
    a reader that gets no CPU for a while (the recorder, on a loaded machine)
    falls behind, and a KEEP_LAST writer overwrites what it has not acknowledged.
    A history of 1000 has lost 16 consecutive odometry messages from a bag on a
    loaded machine; 10000 hold several seconds of a stalled reader (a history
    takes memory only for the messages it holds).
    """
    return QosSpec(10000 if lockstep else 10)


# [messages] the recorder's reader of a per-period stream in lockstep: ten writer histories.
# A backlog (points answered before the recorder's reader matched) is published in
# acknowledged bursts of half a writer history (reference_node); a reader this deep holds a
# backlog of ten writer histories while the recorder writes it out
LOCKSTEP_RECORDER_DEPTH = 10 * qos_stream(True).depth


# the profile each topic is published with (recorder defaults, docs/interfaces.md)
TOPIC_QOS: dict[str, QosSpec] = {
    REFERENCE: QOS_INPUT, REFERENCE_PATH: QOS_LATCHED, REFERENCE_FINISHED: QOS_LATCHED,
    ODOM: QOS_INPUT, WHEEL_TORQUES: QOS_INPUT, CMD_VEL: QOS_INPUT,
    CONTROLLER_STATE: QOS_INPUT, CLOCK: QOS_CLOCK, TRAJECTORY: QOS_LATCHED,
    PLAN: QOS_LATCHED, ACTIVE_TRAJECTORY: QOS_LATCHED, DIAGNOSTICS: QOS_DIAGNOSTICS,
    GOAL_REACHED: QOS_LATCHED, SPEED_LIMIT: QOS_INPUT,
}
