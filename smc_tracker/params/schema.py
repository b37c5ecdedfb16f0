"""
Parameter schema of the nodes (no rclpy here).

One table per node (``SCHEMAS``): every parameter's dotted name, ROS type,
default, description, unit and valid range, declared once. The defaults come
from the core dataclasses (:class:`~smc_tracker.core.controllers.ControllerParams`,
:class:`~smc_tracker.core.controllers.LimitParams`,
:class:`~smc_tracker.core.model.RobotParams`,
:class:`~smc_tracker.core.disturbance.DisturbanceParams`, the trajectories),
so the YAML file, the nodes and the offline simulation share one source.
The builders (:func:`controller_params_from`, ...) turn a node's flat
parameter dict into those frozen dataclasses.

The types are the strict ROS ones: a ``double`` parameter must be written
with a decimal point (``5.0``), as rclpy refuses an integer for a double
parameter. The YAML loader of the node format is :mod:`smc_tracker.params.loader`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
import math
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Collection, Mapping

from smc_tracker import interface as ifc
from smc_tracker.core.controllers import ControllerParams, CONTROLLERS, LAWS, LimitParams
from smc_tracker.core.disturbance import DISTRIBUTIONS, DisturbanceParams
from smc_tracker.core.model import RobotParams
from smc_tracker.core.ranges import (DISTURBANCE_RANGES, LIMIT_RANGES, PARAM_RANGES,
                                     ROBOT_RANGES)
from smc_tracker.core.references import (arrive, Circle, condition1, condition2, Excite,
                                         FigureEight,
                                         load_waypoints_csv, parking, Trajectory)
from smc_tracker.errors import BadConfigError

__all__ = [
    'ParamSpec', 'ParameterError', 'SCHEMAS', 'NODE_NAMES', 'TRAJECTORIES', 'BUILTIN_PARAMS',
    'defaults', 'validate_flat', 'check_value', 'controller_params_from', 'robot_params_from',
    'disturbance_params_from', 'trajectory_from', 'CONTROLLER_DEFAULTS', 'controller_defaults',
    'RECORDED_TOPICS', 'STORAGES',
]

TRAJECTORIES = ('condition1', 'condition2', 'circle', 'figure8', 'arrive', 'parking',
                'waypoints', 'excite')
OUTPUT_MODES = ('torque', 'cmd_vel')
CMD_VEL_TYPES = ('stamped', 'unstamped')
TRIGGERS = ('odom', 'timer')
INPUT_MODES = ('torque', 'velocity')
START_MODES = ('odom', 'time', 'immediate')
REFERENCE_INPUTS = ('trajectory', 'points')
JOINTS = ('right', 'left')
STORAGES = ('mcap', 'sqlite3')
# the control period of a node (also a timer period): inside the core's PARAM_RANGES['dt']
NODE_DT_RANGE = (1e-4, 1.0, False, False)
# a node's disturbance seed (offline batches derive larger ones: inside DISTURBANCE_RANGES)
NODE_SEED_RANGE = (0, 2 ** 31 - 1, False, False)
# what bag_recorder records by default (relative names but the global /clock)
RECORDED_TOPICS = (ifc.REFERENCE, ifc.REFERENCE_PATH, ifc.REFERENCE_FINISHED, ifc.ODOM,
                   ifc.WHEEL_TORQUES, ifc.CMD_VEL, ifc.CONTROLLER_STATE, ifc.CLOCK)
# parameters every rclpy node declares itself; allowed in any block, not in the schema
BUILTIN_PARAMS = ('use_sim_time', 'start_type_description_service')


class ParameterError(BadConfigError):
    """One parameter's value (or name) is not valid; :attr:`name` is the parameter."""

    def __init__(self, msg: str, name: str) -> None:
        super().__init__(msg)
        self.name = name


@dataclass(frozen=True)
class ParamSpec:
    """
    One parameter: ROS type, default, description, unit and valid range.

    ``ptype`` is one of ``double``, ``int``, ``bool``, ``string``,
    ``string_array``. ``lo``/``hi`` bound numbers (``lo_open``/``hi_open``
    exclude the bound); ``choices`` lists the values of a string (or of each
    element of a string array). ``read_only`` parameters are fixed at start-up.
    """

    name: str
    ptype: str
    default: Any
    description: str
    unit: str = ''
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] = ()
    read_only: bool = False

    def range_text(self) -> str:
        """Human-readable valid range, e.g. ``(0.0, 1.0)`` or ``one of sign, power``."""
        if self.choices:
            return 'one of ' + ', '.join(self.choices)
        if self.lo is None and self.hi is None:
            return 'any'
        lb = '(' if self.lo_open else '['
        rb = ')' if self.hi_open else ']'
        return f'{lb}{self.lo}, {self.hi}{rb}'

    def full_description(self) -> str:
        """Return the description with unit and range (the ROS ParameterDescriptor text)."""
        unit = f' [{self.unit}]' if self.unit else ''
        return f'{self.description}{unit}; valid: {self.range_text()}'


_CTRL_DOC = {
    'k1': ('reaching gain of s1 (K of (18), (20), (21))', '1/s^2'),
    'k2': ('reaching gain of s2', '1/s^2'),
    'l1': ('robust gain of s1, above the disturbance bound f_m1', 'm/s^2'),
    'l2': ('robust gain of s2, above f_m2', 'rad/s^2'),
    'alpha': ('exponent alpha of |S| in R(S) of the proposed law (21)', ''),
    'beta': ('rate beta of the exponential in R(S) of (21)', ''),
    'gamma': ('exponent gamma of |S| inside the exponential of (21)', ''),
    'p': ('offset P of (21), 0 < P < 1', ''),
    'alpha_power': ('exponent of the power-rate law (20)', ''),
    'lambda1': ('slope of s1 = xe_dot + lambda1 xe (16)', '1/s'),
    'lambda2': ('slope of s2 = theta_ca_dot + lambda2 theta_ca (16)', '1/s'),
    'lookahead_time': ('look-ahead time tau_L: aim point d = tau_L |v_r| ahead (smc)', 's'),
    'lookahead_filter': ('time constant of the first-order filter on d (smc)', 's'),
    'arrival_radius': ('theta_a := theta_r within this distance of the aim point (13)', 'm'),
    'det_min': ('floor on |det| of the 2x2 acceleration system (smc)', ''),
    'boundary_layer': ('boundary layer n of the switching term of the tracking law: sgn(s_i) '
                       'becomes sat(s_i / B_i), B_i = n dt (k_i + l_i), a layer gain of at '
                       'most 1 / (n dt) (smc, smc-atan; 0 = sgn, as in the paper; for torque '
                       'mode at 10 ms, docs/design.md section 5.5)', 'periods'),
    'observer_bandwidth': ('bandwidth L of the disturbance observer: f_hat follows the '
                           'difference of commanded and measured acceleration (model mismatch, '
                           'friction left after identification) through L / (s + L) and is '
                           'added to the commanded acceleration; 0 = off (every controller; '
                           'meant for torque mode)', '1/s'),
    'kx': ('Kanayama gain kx', '1/s'),
    'ky': ('Kanayama gain ky', '1/m^2'),
    'kth': ('Kanayama gain ktheta', '1/m'),
    'kv': ('Kanayama velocity-loop gain kv', '1/s'),
    'kw': ('Kanayama velocity-loop gain kw', '1/s'),
    'rest_radius': ('park (pose-stabilising law) within this distance of a resting reference; '
                    'latched while it rests (smc, kanayama)', 'm'),
    'rest_k_rho': ('parking law gain gamma: v_c = gamma rho cos(alpha)', '1/s'),
    'rest_k_alpha': ('parking law gain k on the bearing angle alpha', '1/s'),
    'rest_k_phi': ('parking law weight h of the final-heading angle phi', ''),
    'rest_kv': ('parking/hold velocity-loop gain', '1/s'),
    'rest_kw': ('parking/hold turn-rate-loop gain', '1/s'),
    'rest_boundary': ('boundary layer B of the parking/hold robust term l sat(s / B); '
                      '0: B = 4 l dt (a layer gain of a quarter of the control rate)',
                      'm/s, rad/s'),
    'rest_switch': ('margin on V for a forward/backward switch while parking', ''),
    'hold_k_x': ('hold law gain: v_c = hold_k_x x_e', '1/s'),
    'hold_k_theta': ('hold law gain: w_c = hold_k_theta theta_e', '1/s'),
    'hold_radius': ('on the spot within this distance of the resting reference: the hold law '
                    'turns the robot to the rest heading (align) and holds it (left at twice '
                    'it)', 'm'),
    'hold_heading': ('held (cmd_vel mode: the hold law velocities hold_k_x x_e, hold_k_theta '
                     'theta_e) within this heading error once on the spot (left at twice it)',
                     'rad'),
}
_LIMIT_DOC = {
    'v_max': ('linear velocity limit (0 disables)', 'm/s'),
    'w_max': ('angular velocity limit (0 disables)', 'rad/s'),
    'vdot_max': ('linear acceleration limit (0 disables)', 'm/s^2'),
    'wdot_max': ('angular acceleration limit (0 disables)', 'rad/s^2'),
    'tau_max': ('wheel torque limit, per wheel (0 disables)', 'N m'),
    'a_lat_max': ('lateral (centripetal) acceleration limit |v w| of the velocities reached in '
                  'one period, met by cutting the turn rate w (0 disables)', 'm/s^2'),
}
_ROBOT_DOC = {
    'mass': ('robot mass m', 'kg'),
    'inertia': ('moment of inertia I about the vertical axis', 'kg m^2'),
    'wheel_radius': ('wheel radius r', 'm'),
    'half_axle': ("half the distance between the wheels (the paper's R)", 'm'),
}
# the controller's model only: traction (the warning at start) and the joint friction F of (7)
_ROBOT_MODEL_DOC = {
    'mu': ('wheel-ground friction coefficient: a wheel slips beyond m g mu / 2; at start the '
           'controller warns when limits.tau_max, vdot_max, wdot_max or a_lat_max ask more', ''),
    'friction_viscous': ('viscous friction c of each wheel joint, compensated in the torque: '
                         'F_j = c phi_j + f_c sgn(phi_j), phi_j the wheel speed (identify)',
                         'N m s/rad'),
    'friction_coulomb': ('Coulomb friction f_c of each wheel joint, compensated in the torque '
                         '(its sign smoothed over 0.05 rad/s of wheel speed; identify)', 'N m'),
}


# the parameters smc_controller and sim_robot share, declared once
_JOINT_ORDER = ParamSpec('joint_order', 'string_array', ['right', 'left'],
                         'order of the wheels in the wheel_torques array', '', choices=JOINTS,
                         read_only=True)
_DIAGNOSTICS_PERIOD = ParamSpec('diagnostics_period', 'double', 1.0,
                                'period of the /diagnostics messages (0 = none)', 's', 0.0,
                                3600.0)


def _robot_specs(what: str, read_only: bool,
                 docs: Mapping[str, tuple[str, str]] = _ROBOT_DOC) -> list[ParamSpec]:
    rp = RobotParams()
    return [ParamSpec(f'robot.{n}', 'double', float(getattr(rp, n)), f'{d} ({what})', u,
                      *ROBOT_RANGES[n], read_only=read_only)
            for n, (d, u) in docs.items()]


def _controller_specs() -> tuple[ParamSpec, ...]:
    cp = ControllerParams()
    lp = LimitParams()
    out = [
        ParamSpec('controller', 'string', cp.controller, 'controller type', '',
                  choices=CONTROLLERS),
        ParamSpec('law', 'string', cp.law,
                  'reaching law: sign (18), power (20), proposed (21)', '', choices=LAWS),
    ]
    for name, (doc, unit) in _CTRL_DOC.items():
        out.append(ParamSpec(name, 'double', float(getattr(cp, name)), doc, unit,
                             *PARAM_RANGES[name]))
    for name, (doc, unit) in _LIMIT_DOC.items():
        out.append(ParamSpec(f'limits.{name}', 'double', float(getattr(lp, name)), doc, unit,
                             *LIMIT_RANGES[name]))
    out += _robot_specs('model used by the computed torque (9)', False,
                        {**_ROBOT_DOC, **_ROBOT_MODEL_DOC})
    out += [
        ParamSpec('dt', 'double', 0.01, 'control period: the step of the aim-point memory and '
                  'of the cmd_vel integration, and the timer period with trigger timer', 's',
                  *NODE_DT_RANGE, read_only=True),
        ParamSpec('output_mode', 'string', 'torque',
                  'torque: publish wheel_torques; cmd_vel: velocity commands, the measured '
                  'speed plus the accelerations over one period', '', choices=OUTPUT_MODES,
                  read_only=True),
        ParamSpec('cmd_vel_type', 'string', 'stamped',
                  'cmd_vel message type: stamped (geometry_msgs/TwistStamped) or unstamped '
                  '(geometry_msgs/Twist)', '', choices=CMD_VEL_TYPES, read_only=True),
        _JOINT_ORDER,
        ParamSpec('frame_id', 'string', 'base_link', 'frame id of the TwistStamped commands',
                  read_only=True),
        ParamSpec('lockstep', 'bool', False,
                  'compute exactly once per odometry stamp, with the reference of that stamp',
                  read_only=True),
        ParamSpec('lockstep_command_subscribers', 'int', 1,
                  'lockstep: hold the first command until the command topic has this many '
                  'subscribers (the robot; a recorder too, to record every command)', '', 1,
                  100, read_only=True),
        ParamSpec('lockstep_state_subscribers', 'int', 0,
                  'lockstep: hold the first command until controller_state has this many '
                  'subscribers (a recorder that must get every row; 0 = do not wait)', '', 0,
                  100, read_only=True),
        ParamSpec('trigger', 'string', 'odom',
                  'what starts a control step outside lockstep: odom = the arrival of each '
                  'odometry message, expected every dt (the default: at 100 Hz it measured '
                  'an odometry-to-command latency p50 / p99 of 0.90 / 1.55 ms against 2.13 / '
                  '2.65 ms with timer, docs/performance.md); timer = a timer at dt, on the '
                  'latest odometry', '', choices=TRIGGERS, read_only=True),
        ParamSpec('odom_timeout', 'double', 0.5,
                  'command a stop when no valid odometry came for this long (wall time; '
                  '0 = never; not in lockstep)', 's', 0.0, 1e6),
        ParamSpec('reference_timeout', 'double', 0.5,
                  'command a stop when no valid reference came for this long (wall time; '
                  '0 = never; not in lockstep)', 's', 0.0, 1e6),
        ParamSpec('stop_repeats', 'int', 3,
                  'a stop (stale or rejected input, clock reset, shutdown) publishes the zero '
                  'command this many times (one per status period), then nothing until '
                  'tracking resumes; an idle controller publishes no command (0 = never a '
                  'stop command: the robot relies on its own command timeout)', '', 0, 1000),
        _DIAGNOSTICS_PERIOD,
        ParamSpec('at_end', 'string', 'hold',
                  'after the end of the trajectory, once the robot is within the hold band: '
                  'hold = keep publishing the holding command; stop = send the stop '
                  'stop_repeats times, then no command until the robot leaves the band or a '
                  'new trajectory starts (not in lockstep)', '', choices=('hold', 'stop')),
        ParamSpec('reference_input', 'string', 'trajectory',
                  'trajectory: whole trajectories on trajectory (and plan), sampled at each '
                  'odometry stamp; points: the streamed reference points, interpolated by '
                  'stamp', '', choices=REFERENCE_INPUTS, read_only=True),
        ParamSpec('max_trajectory_points', 'int', 100000,
                  'a trajectory or plan with more points is refused', '', 2, 10000000),
        ParamSpec('measured_period', 'bool', True,
                  'integrate cmd_vel and the memory over the measured odometry period (median '
                  'of the last 8) instead of dt (not in lockstep)', read_only=True),
        ParamSpec('stamp_tolerance', 'double', 1.0,
                  'odometry stamped further than this ahead of or behind the node clock (a '
                  'far-future stamp, a stale message, a stamp never set) is rejected, every '
                  'message; in lockstep, further than this after the previous stamp', 's',
                  0.0, 1e6, True, read_only=True),
        ParamSpec('catch_up_margin', 'double', 1.0,
                  'after a gap (no tracking step for odom_timeout of odometry time, a stop, '
                  'a robot that did not follow its cmd_vel) the linear speed asked is at '
                  'most |v_r| + this until the robot is within 0.1 m of the reference '
                  '(0 = no bound but the limits)', 'm/s', 0.0, 1000.0, read_only=True),
        ParamSpec('follow_tolerance', 'double', 0.5,
                  'cmd_vel: the robot is not following (one log line, a diagnostics '
                  'warning) when over 0.3 s of odometry its commands asked more than this '
                  'change of speed and it made less than a tenth of it (0 = not watched)',
                  'm/s', 0.0, 1000.0,
                  read_only=True),
        ParamSpec('cmd_vel_window', 'double', 0.0,
                  'cmd_vel: 0 = each command is the measured speed plus one period of the '
                  'law acceleration; > 0 = the last command plus that change, kept within '
                  'vdot_max (wdot_max) times this of the measured speed: a robot whose '
                  'velocity loop lags by less than this (without integral action) gets the '
                  'acceleration asked, a blocked one at most vdot_max times this above its '
                  'speed', 's', 0.0, 1.0, read_only=True),
        ParamSpec('plan.v_max', 'double', 1.0, 'speed limit of a timed plan', 'm/s',
                  0.0, 1000.0, True),
        ParamSpec('plan.a_max', 'double', 1.0, 'acceleration limit of a timed plan', 'm/s^2',
                  0.0, 1000.0, True),
        ParamSpec('plan.lateral_a_max', 'double', 1.0,
                  'lateral acceleration limit of a timed plan (v^2 kappa)', 'm/s^2',
                  0.0, 1000.0, True),
        ParamSpec('plan.w_max', 'double', 2.0, 'turn-rate limit of a timed plan', 'rad/s',
                  0.0, 1000.0, True),
        ParamSpec('plan.spacing', 'double', 0.02,
                  'arc-length step of the smoothed plan curve', 'm', 0.001, 10.0, True),
        ParamSpec('plan.smoothing', 'double', 0.0,
                  'smoothing of the plan curve through the poses (0 = interpolate them)', 'm',
                  0.0, 10.0),
        ParamSpec('plan.join_distance', 'double', 0.05,
                  'a plan starting further than this from the robot starts at the robot', 'm',
                  0.0, 1000.0),
        ParamSpec('goto_speed', 'double', 0.5,
                  'speed limit of a one-point trajectory (an untimed go-to): timed as the '
                  'straight segment from the robot to the point, with plan.a_max and '
                  'plan.w_max, then a turn to its heading', 'm/s', 0.0, 1000.0, True),
        ParamSpec('managed', 'bool', False,
                  'a lifecycle (managed) node: no odometry subscription, timers or output '
                  'until activated, one zero command on deactivate (ros/managed.py)',
                  read_only=True),
        ParamSpec('speed_limit', 'double', 0.0,
                  'speed limit: the trajectory in force is re-timed from the current point so '
                  'that its speed stays within it, and the cmd_vel command is bounded by it '
                  '(the lower of this and the speed_limit topic; 0 = none)', 'm/s', 0.0,
                  1000.0),
        # goal and progress checks (ros/goal_checker.py, ros/progress_checker.py)
        ParamSpec('goal.xy_tolerance', 'double', 0.25,
                  'goal_reached: after the end, the robot within this distance of the final '
                  'pose', 'm', 0.0, 1000.0, True),
        ParamSpec('goal.yaw_tolerance', 'double', 0.25,
                  'goal_reached: within this heading error of the final heading', 'rad',
                  0.0, 10.0, True),
        ParamSpec('goal.stateful', 'bool', True,
                  'goal_reached: once within goal.xy_tolerance, only the heading and the '
                  'velocities are checked'),
        ParamSpec('goal.stopped_v', 'double', 0.25,
                  'goal_reached: |v| at most this (stopped)', 'm/s', 0.0, 1000.0, True),
        ParamSpec('goal.stopped_w', 'double', 0.25,
                  'goal_reached: |w| at most this (stopped)', 'rad/s', 0.0, 1000.0, True),
        ParamSpec('progress.radius', 'double', 0.5,
                  'no progress: while tracking, the robot stayed within this distance of '
                  'where it was progress.time before, and its reference moved more than it',
                  'm', 0.0, 1e6, True),
        ParamSpec('progress.time', 'double', 10.0,
                  'no progress after this long within progress.radius (stamp time): stop, '
                  'status no progress (0 = no check)', 's', 0.0, 1e6),
    ]
    return tuple(out)


def _robot_node_specs() -> tuple[ParamSpec, ...]:
    dp = DisturbanceParams()
    lp = LimitParams()
    out = _robot_specs('the simulated robot', True)
    out += [
        ParamSpec('dt', 'double', 0.01, 'integration step (RK4) and odometry period', 's',
                  1e-4, 1.0, read_only=True),
        ParamSpec('input_mode', 'string', 'torque',
                  'torque: apply wheel_torques; velocity: track cmd_vel with acceleration limits',
                  choices=INPUT_MODES, read_only=True),
        ParamSpec('cmd_vel_type', 'string', 'stamped', 'cmd_vel message type (velocity mode)',
                  choices=CMD_VEL_TYPES, read_only=True),
        _JOINT_ORDER,
        ParamSpec('velocity.vdot_max', 'double', float(lp.vdot_max),
                  'acceleration limit of the velocity tracker and of the stop', 'm/s^2',
                  0.0, 1e6, True, False, read_only=True),
        ParamSpec('velocity.wdot_max', 'double', float(lp.wdot_max),
                  'angular acceleration limit of the velocity tracker and of the stop',
                  'rad/s^2', 0.0, 1e6, True, False, read_only=True),
        ParamSpec('velocity.time_constant', 'double', 0.0,
                  'time constant of the velocity tracker (0 = reach the command in one step)',
                  's', 0.0, 10.0, read_only=True),
        ParamSpec('initial.x', 'double', 0.0, 'initial x', 'm', -1e6, 1e6, read_only=True),
        ParamSpec('initial.y', 'double', 0.0, 'initial y', 'm', -1e6, 1e6, read_only=True),
        ParamSpec('initial.theta', 'double', 0.0, 'initial heading', 'rad', -1e3, 1e3,
                  read_only=True),
        ParamSpec('initial.v', 'double', 0.0, 'initial linear velocity', 'm/s', -1e3, 1e3,
                  read_only=True),
        ParamSpec('initial.w', 'double', 0.0, 'initial angular velocity', 'rad/s', -1e3, 1e3,
                  read_only=True),
        ParamSpec('disturbance.enabled', 'bool', dp.enabled,
                  'add the disturbance f of Assumption 1', read_only=True),
        ParamSpec('disturbance.distribution', 'string', dp.distribution,
                  'gaussian: N(0, variance), unbounded unless clipped (the paper); truncated: '
                  'N(0, variance) restricted to |f_i| <= bound; uniform: U(-bound, bound)', '',
                  choices=DISTRIBUTIONS, read_only=True),
        ParamSpec('disturbance.bound', 'double', float(dp.bound),
                  'f_m of truncated and uniform: |f_i| <= bound (keep it below l)',
                  'm/s^2, rad/s^2', *DISTURBANCE_RANGES['bound'], read_only=True),
        ParamSpec('disturbance.variance', 'double', float(dp.variance),
                  'variance of each component of f', '(m/s^2)^2, (rad/s^2)^2',
                  *DISTURBANCE_RANGES['variance'], read_only=True),
        ParamSpec('disturbance.period', 'double', float(dp.period),
                  'a new disturbance sample is drawn every period', 's',
                  *DISTURBANCE_RANGES['period'], read_only=True),
        ParamSpec('disturbance.clip', 'double', float(dp.clip),
                  'gaussian only: clip |f_i| to this (0 = unbounded)', 'm/s^2, rad/s^2',
                  *DISTURBANCE_RANGES['clip'], read_only=True),
        ParamSpec('disturbance.seed', 'int', int(dp.seed), 'seed of the disturbance sequence',
                  '', *NODE_SEED_RANGE, read_only=True),
        ParamSpec('frame_id', 'string', 'odom', 'odometry frame (header.frame_id)',
                  read_only=True),
        ParamSpec('child_frame_id', 'string', 'base_link', 'robot frame (child_frame_id)',
                  read_only=True),
        ParamSpec('pose_variance', 'double', 1e-6,
                  'variance on the diagonal of the pose covariance (x, y, yaw; z/roll/pitch get '
                  '1e6)', 'm^2, rad^2', 0.0, 1e6, read_only=True),
        ParamSpec('twist_variance', 'double', 1e-6,
                  'variance on the diagonal of the twist covariance (vx, wz; others get 1e6)',
                  'm^2/s^2, rad^2/s^2', 0.0, 1e6, read_only=True),
        ParamSpec('publish_clock', 'bool', False,
                  'publish /clock from the simulation time (run the graph on use_sim_time)',
                  read_only=True),
        ParamSpec('real_time_factor', 'double', 1.0,
                  'simulation speed with publish_clock and no lockstep (0 = as fast as possible)',
                  '', 0.0, 1e3, read_only=True),
        ParamSpec('lockstep', 'bool', False,
                  'step only once the command answering the last odometry has arrived',
                  read_only=True),
        ParamSpec('start_subscribers', 'int', 0,
                  'free-running: wait for this many odom subscribers before the first step '
                  '(0 = start at once)', '', 0, 100, read_only=True),
        ParamSpec('lockstep_subscribers', 'int', 2,
                  'lockstep: wait for this many odom subscribers before the first step',
                  '', 0, 100, read_only=True),
        ParamSpec('lockstep_resend', 'double', 1.0,
                  'lockstep: resend the odometry when no command answered it for this long '
                  '(wall time; 0 = never; commands carry the stamp they answer)', 's', 0.0,
                  1e3, read_only=True),
        ParamSpec('command_timeout', 'double', 0.5,
                  'stop (brake to rest) when no command came for this long (0 = never)', 's',
                  0.0, 1e6, read_only=True),
        ParamSpec('max_duration', 'double', 0.0,
                  'stop simulating after this simulated time (0 = never)', 's', 0.0, 1e6,
                  read_only=True),
        _DIAGNOSTICS_PERIOD,
    ]
    return tuple(out)


# the field defaults of Excite, read without building its pose grid
_EXCITE_DEFAULTS = SimpleNamespace(**{f.name: f.default for f in fields(Excite)})

_PHYSICAL_DOC = {
    'body_mass': ('chassis mass, its centre of mass at the axle midpoint', 'kg'),
    'body_inertia_z': ('chassis moment of inertia about the vertical axis', 'kg m^2'),
    'body_inertia_x': ('chassis moment of inertia about the forward axis (roll)', 'kg m^2'),
    'body_inertia_y': ('chassis moment of inertia about the axle (pitch)', 'kg m^2'),
    'wheel_radius': ('wheel radius r', 'm'),
    'half_axle': ('half the distance between the wheels b', 'm'),
    'wheel_mass': ('mass of each wheel', 'kg'),
    'wheel_inertia_axial': ('moment of inertia of each wheel about its axle', 'kg m^2'),
    'wheel_inertia_radial': ('moment of inertia of each wheel about a diameter', 'kg m^2'),
    'rotor_inertia': ("motor rotor inertia reflected to the wheel (MuJoCo's armature)",
                      'kg m^2'),
    'caster_offset': ('the two frictionless casters are this far ahead of and behind the axle',
                      'm'),
    'caster_radius': ('caster sphere radius (below wheel_radius)', 'm'),
    'friction': ('wheel-ground friction coefficient mu', ''),
    'viscous': ('viscous friction of each wheel joint (joint damping)', 'N m s/rad'),
    'coulomb': ('Coulomb friction of each wheel joint (joint frictionloss)', 'N m'),
    'tau_max': ('motor torque limit, each wheel (the default 1.3 is below the 1.51 N m at '
                'which a slipping wheel grips again, docs/design.md section 6.4)', 'N m'),
    'timestep': ('physics step (a divisor of the encoder period)', 's'),
    'contact_time': ('contact stiffness time constant (MuJoCo solref; at least 2 timestep)', 's'),
}


def _physical_node_specs() -> tuple[ParamSpec, ...]:
    from smc_tracker.physical.loop import PhysicalConfig
    from smc_tracker.physical.model import PHYSICAL_RANGES, PhysicalParams
    pp = PhysicalParams()
    pc = PhysicalConfig()
    out = [ParamSpec(f'physical.{n}', 'double', float(getattr(pp, n)), d, u,
                     *PHYSICAL_RANGES[n], read_only=True)
           for n, (d, u) in _PHYSICAL_DOC.items()]
    sim = {s.name: s for s in _robot_node_specs()}
    out += [
        ParamSpec('dt', 'double', 0.01, 'odometry period: whole encoder periods', 's',
                  1e-4, 1.0, read_only=True),
        ParamSpec('input_mode', 'string', 'torque',
                  'torque: apply wheel_torques to the motors; velocity: cmd_vel through a '
                  'per-wheel velocity PI loop', choices=INPUT_MODES, read_only=True),
        sim['cmd_vel_type'], _JOINT_ORDER,
        ParamSpec('encoder.ticks_per_rev', 'int', 4096, 'encoder resolution', 'ticks/rev',
                  1, 10 ** 9, read_only=True),
        ParamSpec('encoder.rate', 'double', 100.0,
                  'encoder reads per second: the dead reckoning and the PI loop run at it',
                  'Hz', 0.0, 1e5, True, read_only=True),
        ParamSpec('encoder.velocity_window', 'int', 1,
                  'encoder reads averaged into the odometry velocity (diff_drive_controller '
                  'velocity_rolling_window_size)', '', 1, 1000, read_only=True),
        ParamSpec('velocity.kp', 'double', float(pc.kp),
                  'velocity PI proportional gain, each wheel (kp dt over the wheel inertia '
                  'about 0.8 at the defaults: 2 is the bound of the sampled loop)',
                  'N m s/rad', 0.0, 1e4, read_only=True),
        ParamSpec('velocity.ki', 'double', float(pc.ki), 'velocity PI integral gain, each wheel',
                  'N m/rad', 0.0, 1e6, read_only=True),
        ParamSpec('motor.delay', 'double', 0.0,
                  'a command reaches the motors this long after it arrived (whole physics '
                  'steps)', 's', 0.0, 1.0, read_only=True),
        ParamSpec('settle_time', 'double', 0.2,
                  'zero-torque physics before t = 0, to let the contacts come to rest', 's',
                  0.0, 10.0, read_only=True),
        sim['initial.x'], sim['initial.y'], sim['initial.theta'],
        sim['frame_id'], sim['child_frame_id'], sim['pose_variance'], sim['twist_variance'],
        sim['publish_clock'], sim['real_time_factor'], sim['lockstep'],
        sim['start_subscribers'], sim['lockstep_subscribers'], sim['lockstep_resend'],
        sim['command_timeout'], sim['max_duration'], _DIAGNOSTICS_PERIOD,
    ]
    return tuple(out)


def _reference_specs() -> tuple[ParamSpec, ...]:
    c = Circle()
    f8 = FigureEight()
    ex = _EXCITE_DEFAULTS
    ro = True
    return (
        ParamSpec('trajectory', 'string', 'condition2', 'trajectory type', '',
                  choices=TRAJECTORIES, read_only=ro),
        ParamSpec('dt', 'double', 0.01,
                  'publication period; in lockstep the control period that snaps stamps to '
                  'k dt', 's', 1e-4, 10.0, read_only=ro),
        ParamSpec('duration', 'double', 0.0,
                  "length of the run after the start (0 = the trajectory's own duration)", 's',
                  0.0, 1e6, read_only=ro),
        ParamSpec('start_mode', 'string', 'odom',
                  'odom: start at the first odometry; time: at start_time; immediate: at once',
                  '', choices=START_MODES, read_only=ro),
        ParamSpec('start_time', 'double', 0.0, 'clock time of the start (start_mode time)', 's',
                  0.0, 1e12, read_only=ro),
        ParamSpec('lockstep', 'bool', False,
                  'publish one reference per odometry message, stamped with its stamp',
                  read_only=ro),
        ParamSpec('frame_id', 'string', 'odom', 'frame of the reference and the path',
                  read_only=ro),
        ParamSpec('child_frame_id', 'string', 'base_link',
                  'joint name of the reference point (the robot frame it is for)', read_only=ro),
        ParamSpec('path_resolution', 'double', 0.05, 'time between the poses of reference_path',
                  's', 1e-3, 100.0, read_only=ro),
        ParamSpec('trajectory_resolution', 'double', 0.05,
                  'time between the points of the trajectory message (the velocity steps and '
                  'waypoint knots are added)', 's', 1e-3, 100.0, read_only=ro),
        ParamSpec('start.x', 'double', 5.0, 'reference start x (condition1/2, arrive, parking)',
                  'm', -1e6, 1e6, read_only=ro),
        ParamSpec('start.y', 'double', 3.0, 'reference start y (condition1/2, arrive, parking)',
                  'm', -1e6, 1e6, read_only=ro),
        ParamSpec('start.theta', 'double', math.pi / 4,
                  'reference start heading (condition1/2, arrive, parking)',
                  'rad', -1e3, 1e3, read_only=ro),
        ParamSpec('condition1.duration', 'double', 10.0, 'duration of condition 1', 's', 0.0,
                  1e6, True, read_only=ro),
        ParamSpec('condition2.w2', 'double', -0.5,
                  'w_r of condition 2 on 3 s <= t < 7.7 s (a digit is lost in the paper)',
                  'rad/s', -100.0, 100.0, read_only=ro),
        ParamSpec('circle.radius', 'double', float(c.radius), 'circle radius', 'm', 0.0, 1e6,
                  True, read_only=ro),
        ParamSpec('circle.speed', 'double', float(c.speed), 'speed along the circle', 'm/s',
                  -1e3, 1e3, read_only=ro),
        ParamSpec('circle.center_x', 'double', float(c.center[0]), 'circle centre x', 'm',
                  -1e6, 1e6, read_only=ro),
        ParamSpec('circle.center_y', 'double', float(c.center[1]), 'circle centre y', 'm',
                  -1e6, 1e6, read_only=ro),
        ParamSpec('circle.phase', 'double', float(c.phase), 'start angle on the circle', 'rad',
                  -1e3, 1e3, read_only=ro),
        ParamSpec('circle.duration', 'double', float(c.duration), 'duration of the circle', 's',
                  0.0, 1e6, True, read_only=ro),
        ParamSpec('figure8.size', 'double', float(f8.size), 'half-width A of the eight', 'm',
                  0.0, 1e6, True, read_only=ro),
        ParamSpec('figure8.period', 'double', float(f8.period), 'time of one full eight', 's',
                  0.0, 1e6, True, read_only=ro),
        ParamSpec('figure8.center_x', 'double', float(f8.center[0]), 'centre x', 'm', -1e6,
                  1e6, read_only=ro),
        ParamSpec('figure8.center_y', 'double', float(f8.center[1]), 'centre y', 'm', -1e6,
                  1e6, read_only=ro),
        ParamSpec('figure8.duration', 'double', float(f8.duration), 'duration of the eight',
                  's', 0.0, 1e6, True, read_only=ro),
        ParamSpec('excite.duration', 'double', float(ex.duration),
                  'duration of the identification chirps (excite)', 's', 0.0, 1e6, True,
                  read_only=ro),
        ParamSpec('excite.v_mean', 'double', float(ex.v_mean), 'mean of the v_r chirp', 'm/s',
                  -100.0, 100.0, read_only=ro),
        ParamSpec('excite.v_amp', 'double', float(ex.v_amp), 'amplitude of the v_r chirp', 'm/s',
                  0.0, 100.0, read_only=ro),
        ParamSpec('excite.w_amp', 'double', float(ex.w_amp), 'amplitude of the w_r chirp',
                  'rad/s', 0.0, 100.0, read_only=ro),
        ParamSpec('excite.f_min', 'double', float(ex.f_min),
                  'lowest chirp frequency (v_r sweeps up from it, w_r down to it)', 'Hz',
                  0.0, 100.0, True, read_only=ro),
        ParamSpec('excite.f_max', 'double', float(ex.f_max),
                  'highest chirp frequency: peak accelerations about amp 2 pi f_max', 'Hz',
                  0.0, 100.0, True, read_only=ro),
        ParamSpec('excite.ramp', 'double', float(ex.ramp),
                  'the chirps ramp up (sin^2) over this at the start and down at the end', 's',
                  0.0, 1e6, True, read_only=ro),
        ParamSpec('waypoints.file', 'string', '',
                  "waypoint CSV (t,x,y[,theta]); a relative path is taken from the YAML file's "
                  'folder (load_config) or the working directory (node)', read_only=ro),
    )


def _recorder_specs() -> tuple[ParamSpec, ...]:
    ro = True
    return (
        ParamSpec('bag_path', 'string', '',
                  "bag directory to create, which must not exist ('' = bags/rec-<timestamp>)",
                  read_only=ro),
        ParamSpec('storage', 'string', 'mcap', "storage plugin (mcap: as Jazzy's rosbag2)",
                  choices=STORAGES, read_only=ro),
        ParamSpec('topics', 'string_array', list(RECORDED_TOPICS),
                  "topics to record; relative names resolve in the node's namespace",
                  read_only=ro),
        ParamSpec('types', 'string_array', [''],
                  'message type per topic (e.g. nav_msgs/msg/Odometry) to subscribe with until '
                  "the graph shows the publishers' type; [''] or '' entries = the package "
                  'default for that topic', read_only=ro),
        ParamSpec('qos', 'string_array', [''],
                  "publisher QoS per topic, 'reliability[,durability[,depth]]' "
                  "(reliable|best_effort, volatile|transient_local); [''] or '' entries = the "
                  'default of docs/interfaces.md; qos_overrides.<topic>.subscription.<policy> '
                  'parameters win', read_only=ro),
        ParamSpec('flush_interval', 'double', 1.0,
                  'period of durable flushes: a SIGKILL loses at most this much', 's',
                  0.05, 3600.0, read_only=ro),
        ParamSpec('queue_depth', 'int', 1000,
                  'subscription history depth, large so nothing is dropped', 'messages',
                  1, 1000000, read_only=ro),
        ParamSpec('no_publisher_warning', 'double', 5.0,
                  'warn once per topic that has no publisher this long after the start '
                  '(0 = never)', 's', 0.0, 1e6, read_only=ro),
    )


SCHEMAS: dict[str, tuple[ParamSpec, ...]] = {
    'reference_publisher': _reference_specs(),
    'smc_controller': _controller_specs(),
    'sim_robot': _robot_node_specs(),
    'bag_recorder': _recorder_specs(),
    'physical_robot': _physical_node_specs(),
}
NODE_NAMES = tuple(SCHEMAS)


def _spec_map(node: str) -> dict[str, ParamSpec]:
    if node not in SCHEMAS:
        msg = f'node must be one of {", ".join(SCHEMAS)}, got {node!r}'
        raise BadConfigError(msg)
    return {s.name: s for s in SCHEMAS[node]}


def defaults(node: str) -> dict[str, Any]:
    """Flat ``{name: default}`` of a node's schema."""
    return {s.name: (list(s.default) if isinstance(s.default, list) else s.default)
            for s in SCHEMAS[node]}


def _type_name(val: Any) -> str:
    return type(val).__name__


def check_value(spec: ParamSpec, val: Any) -> Any:
    """Check one value against its spec; returns it (lists as lists), else BadConfigError."""
    where = f'parameter {spec.name!r}'
    if spec.ptype == 'double':
        if isinstance(val, bool) or not isinstance(val, float):
            hint = ' (write it with a decimal point, e.g. 5.0)' if isinstance(val, int) else ''
            msg = (f'{where} must be a double{hint}, got {_type_name(val)} {val!r}; '
                   f'valid: {spec.range_text()}')
            raise BadConfigError(msg)
        if not math.isfinite(val):
            msg = f'{where} must be finite, got {val!r}; valid: {spec.range_text()}'
            raise BadConfigError(msg)
    elif spec.ptype == 'int':
        if isinstance(val, bool) or not isinstance(val, int):
            msg = f'{where} must be an integer, got {_type_name(val)} {val!r}'
            raise BadConfigError(msg)
    elif spec.ptype == 'bool':
        if not isinstance(val, bool):
            msg = f'{where} must be true or false, got {_type_name(val)} {val!r}'
            raise BadConfigError(msg)
    elif spec.ptype == 'string':
        if not isinstance(val, str):
            msg = f'{where} must be a string, got {_type_name(val)} {val!r}'
            raise BadConfigError(msg)
    elif spec.ptype == 'string_array':
        if not isinstance(val, (list, tuple)) or not all(isinstance(v, str) for v in val):
            msg = f'{where} must be a list of strings, got {val!r}'
            raise BadConfigError(msg)
        val = list(val)
    if spec.ptype in ('double', 'int') and (spec.lo is not None or spec.hi is not None):
        lo = -math.inf if spec.lo is None else spec.lo
        hi = math.inf if spec.hi is None else spec.hi
        if (val < lo or val > hi or (spec.lo_open and val == lo)
                or (spec.hi_open and val == hi)):
            msg = f'{where} = {val!r} is out of range; valid: {spec.range_text()}'
            raise BadConfigError(msg)
    if spec.choices:
        items = val if spec.ptype == 'string_array' else [val]
        for item in items:
            if item not in spec.choices:
                msg = f'{where} = {val!r} is not valid; valid: {spec.range_text()}'
                raise BadConfigError(msg)
    if spec.name == 'joint_order' and sorted(val) != sorted(JOINTS):
        msg = f'{where} = {val!r} must name right and left once each'
        raise BadConfigError(msg)
    return val


# Defaults that depend on the controller: ``smc-paper`` is the paper's literal law with the
# paper's gains, and the paper's surfaces (15)/(16) have lambda = 1 (docs/paper.md); the
# regularised ``smc`` keeps ControllerParams' own (lambda = 2). A value given explicitly wins.
CONTROLLER_DEFAULTS: dict[str, dict[str, float]] = {
    'smc-paper': {'lambda1': 1.0, 'lambda2': 1.0},
}


def controller_defaults(controller: str, explicit: Collection[str] = ()) -> dict[str, float]:
    """
    Defaults of every controller-dependent parameter for ``controller``, less ``explicit`` ones.

    A name any controller sets (:data:`CONTROLLER_DEFAULTS`) gets that
    controller's value, else the ControllerParams default: switching from
    ``smc-paper`` back to ``smc`` restores lambda = 2 unless it was given.
    """
    if controller not in CONTROLLERS:
        msg = f'controller must be one of {", ".join(CONTROLLERS)}; got {controller!r}'
        raise BadConfigError(msg)
    base = ControllerParams()
    names = sorted({k for d in CONTROLLER_DEFAULTS.values() for k in d})
    own = CONTROLLER_DEFAULTS.get(controller, {})
    return {k: float(own.get(k, getattr(base, k))) for k in names if k not in explicit}


def validate_flat(node: str, values: Mapping[str, Any]) -> dict[str, Any]:
    """
    Merge ``values`` over the node's defaults and check every one.

    Unknown names are an error (rclpy built-ins such as ``use_sim_time`` are
    allowed and dropped). For ``smc_controller``, the defaults of the chosen
    controller (:data:`CONTROLLER_DEFAULTS`) replace the schema defaults of the
    names that ``values`` does not give. Returns the complete flat dict.
    """
    specs = _spec_map(node)
    out = defaults(node)
    ctrl = values.get('controller', out.get('controller'))
    if node == 'smc_controller' and ctrl in CONTROLLERS:   # a bad name is refused below
        out.update(controller_defaults(str(ctrl), values))
    for name, val in values.items():
        if name in BUILTIN_PARAMS or name.startswith('qos_overrides.'):
            continue
        if name not in specs:
            msg = f'unknown parameter {name!r} for node {node!r}'
            raise ParameterError(msg, name)
        try:
            out[name] = check_value(specs[name], val)
        except BadConfigError as exc:
            raise ParameterError(str(exc), name) from None
    _cross_check(node, out)
    return out


def _cross_check(node: str, flat: Mapping[str, Any]) -> None:
    """Check what involves the core dataclasses (their own invariants)."""
    if node == 'smc_controller':
        controller_params_from(flat)
    elif node == 'sim_robot':
        robot_params_from(flat)
        disturbance_params_from(flat)
    elif node == 'physical_robot':
        from smc_tracker.physical.loop import check_timing, physical_params_from, PhysicalConfig
        check_timing(physical_params_from(flat), PhysicalConfig.from_flat(flat))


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
