"""
Parameter tables of the robot: the simulated robot node, the physical robot node, the model.

:func:`robot_specs` declares the robot's body (``robot.*``) once, for the
simulated robot and for the controller's model of it; :func:`robot_node_specs`
and :func:`physical_node_specs` are the tables of the two robot nodes. The
defaults come from the core dataclasses (:class:`~smc_tracker.core.model.RobotParams`,
:class:`~smc_tracker.core.disturbance.DisturbanceParams`,
:class:`~smc_tracker.physical.model.PhysicalParams`), the ranges from
:mod:`smc_tracker.core.ranges`.
"""

from __future__ import annotations

from typing import Mapping

from smc_tracker.core.disturbance import DISTRIBUTIONS, DisturbanceParams
from smc_tracker.core.limits import LimitParams
from smc_tracker.core.model import RobotParams
from smc_tracker.core.ranges import DISTURBANCE_RANGES, ROBOT_RANGES
from smc_tracker.params.spec import JOINTS, NODE_DT, ParamSpec

__all__ = ['CMD_VEL_TYPES', 'INPUT_MODES', 'NODE_SEED_RANGE', 'ROBOT_DOC', 'JOINT_ORDER',
           'DIAGNOSTICS_PERIOD', 'robot_specs', 'robot_node_specs', 'physical_node_specs']

CMD_VEL_TYPES = ('stamped', 'unstamped')
INPUT_MODES = ('torque', 'velocity')
# a node's disturbance seed (offline batches derive larger ones: inside DISTURBANCE_RANGES)
NODE_SEED_RANGE = (0, 2 ** 31 - 1, False, False)

ROBOT_DOC = {
    'mass': ('robot mass m', 'kg'),
    'inertia': ('moment of inertia I about the vertical axis', 'kg m^2'),
    'wheel_radius': ('wheel radius r', 'm'),
    'half_axle': ("half the distance between the wheels (the paper's R)", 'm'),
}


# the parameters smc_controller and sim_robot share, declared once
JOINT_ORDER = ParamSpec('joint_order', 'string_array', ['right', 'left'],
                        'order of the wheels in the wheel_torques array', '', choices=JOINTS,
                        read_only=True)
DIAGNOSTICS_PERIOD = ParamSpec('diagnostics_period', 'double', 1.0,
                               'period of the /diagnostics messages (0 = none)', 's', 0.0,
                               3600.0)


def robot_specs(what: str, read_only: bool,
                docs: Mapping[str, tuple[str, str]] = ROBOT_DOC) -> list[ParamSpec]:
    """Return the ``robot.*`` entries of ``docs``, their descriptions ending in ``(what)``."""
    rp = RobotParams()
    return [ParamSpec(f'robot.{n}', 'double', float(getattr(rp, n)), f'{d} ({what})', u,
                      *ROBOT_RANGES[n], read_only=read_only)
            for n, (d, u) in docs.items()]


def robot_node_specs() -> tuple[ParamSpec, ...]:
    """Return the table of the simulated robot node."""
    dp = DisturbanceParams()
    lp = LimitParams()
    out = robot_specs('the simulated robot', True)
    out += [
        ParamSpec('dt', 'double', NODE_DT, 'integration step (RK4) and odometry period', 's',
                  1e-4, 1.0, read_only=True),
        ParamSpec('input_mode', 'string', 'torque',
                  'torque: apply wheel_torques; velocity: track cmd_vel with acceleration limits',
                  choices=INPUT_MODES, read_only=True),
        ParamSpec('cmd_vel_type', 'string', 'stamped', 'cmd_vel message type (velocity mode)',
                  choices=CMD_VEL_TYPES, read_only=True),
        JOINT_ORDER,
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
        DIAGNOSTICS_PERIOD,
    ]
    return tuple(out)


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


def physical_node_specs() -> tuple[ParamSpec, ...]:
    """Return the table of the physical (MuJoCo) robot node."""
    from smc_tracker.physical.loop import PhysicalConfig
    from smc_tracker.physical.model import PHYSICAL_RANGES, PhysicalParams
    pp = PhysicalParams()
    pc = PhysicalConfig()
    out = [ParamSpec(f'physical.{n}', 'double', float(getattr(pp, n)), d, u,
                     *PHYSICAL_RANGES[n], read_only=True)
           for n, (d, u) in _PHYSICAL_DOC.items()]
    sim = {s.name: s for s in robot_node_specs()}
    out += [
        ParamSpec('dt', 'double', NODE_DT, 'odometry period: whole encoder periods', 's',
                  1e-4, 1.0, read_only=True),
        ParamSpec('input_mode', 'string', 'torque',
                  'torque: apply wheel_torques to the motors; velocity: cmd_vel through a '
                  'per-wheel velocity PI loop', choices=INPUT_MODES, read_only=True),
        sim['cmd_vel_type'], JOINT_ORDER,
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
        sim['command_timeout'], sim['max_duration'], DIAGNOSTICS_PERIOD,
    ]
    return tuple(out)
