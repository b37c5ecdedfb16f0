"""
Parameter table of the controller node: the law's gains, the limits, the model, the node.

The gains and options come from :class:`~smc_tracker.core.controllers.ControllerParams`,
the limits from :class:`~smc_tracker.core.limits.LimitParams` (their
defaults, and their ranges from :mod:`smc_tracker.core.ranges`); the
model's body is the robot's (:func:`~smc_tracker.params.robot_schema.robot_specs`);
the rest configures the node (period, output, timeouts, goal and progress
checks).
"""

from __future__ import annotations

from smc_tracker.core.controllers import ControllerParams, CONTROLLERS, LAWS
from smc_tracker.core.limits import LimitParams
from smc_tracker.core.ranges import LIMIT_RANGES, PARAM_RANGES
from smc_tracker.params.robot_schema import (CMD_VEL_TYPES, DIAGNOSTICS_PERIOD, JOINT_ORDER,
                                             ROBOT_DOC, robot_specs)
from smc_tracker.params.spec import NODE_DT, NODE_DT_RANGE, ParamSpec

__all__ = ['OUTPUT_MODES', 'TRIGGERS', 'REFERENCE_INPUTS', 'controller_specs']

OUTPUT_MODES = ('torque', 'cmd_vel')
TRIGGERS = ('odom', 'timer')
REFERENCE_INPUTS = ('trajectory', 'points')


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


def controller_specs() -> tuple[ParamSpec, ...]:
    """Return the table of the controller node."""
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
    out += robot_specs('model used by the computed torque (9)', False,
                       {**ROBOT_DOC, **_ROBOT_MODEL_DOC})
    out += [
        ParamSpec('dt', 'double', NODE_DT, 'control period: the step of the aim-point memory and '
                  'of the cmd_vel integration, and the timer period with trigger timer', 's',
                  *NODE_DT_RANGE, read_only=True),
        ParamSpec('output_mode', 'string', 'torque',
                  'torque: publish wheel_torques; cmd_vel: velocity commands, the measured '
                  'speed plus the accelerations over one period', '', choices=OUTPUT_MODES,
                  read_only=True),
        ParamSpec('cmd_vel_type', 'string', 'stamped',
                  'cmd_vel message type: stamped (geometry_msgs/TwistStamped) or unstamped '
                  '(geometry_msgs/Twist)', '', choices=CMD_VEL_TYPES, read_only=True),
        JOINT_ORDER,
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
        DIAGNOSTICS_PERIOD,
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
        ParamSpec('intake_participant', 'bool', True,
                  'read trajectory and plan on a DDS participant of their own (one per '
                  'process, not in lockstep): a large message is reassembled there, not on '
                  'the threads that bring the odometry', read_only=True),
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
