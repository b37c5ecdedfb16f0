"""
A differential-drive robot built in MuJoCo from parameters, its encoders and its odometry.

The model (:func:`mjcf`, an MJCF text made from :class:`PhysicalParams`, no
file is read): a chassis on a free joint, its centre of mass on the wheel
axle at the axle midpoint; two driven wheels on hinge joints at +-b with
their own mass and inertia, the motor's reflected rotor inertia (MuJoCo
``armature``), viscous (``damping``) and Coulomb (``frictionloss``) joint
friction and torque-limited motors; two frictionless casters (contact
dimension 1) ahead of and behind the axle; wheel-ground contact friction mu.

What the model implies for the reduced dynamics (7) (rolling without slip,
phi_R = (v + b w) / r, phi_L = (v - b w) / r; docs/design.md, "Identifying
the physical robot", derives it from the kinetic energy)::

    m_eff = m_body + 2 m_wheel + 2 (J_wheel + J_rotor) / r^2
    I_eff = I_body + 2 (I_wheel_radial + m_wheel b^2) + 2 (J_wheel + J_rotor) b^2 / r^2
    tau_j = (r / 2) m_eff vdot +- (r / (2 b)) I_eff wdot + c phi_j + f_c sgn(phi_j)

with c the viscous and f_c the Coulomb friction of each wheel joint
(:meth:`PhysicalParams.implied`).

Odometry (:class:`EncoderOdometry`) is computed as ros2_control's
diff_drive_controller does: the wheel angles are read as whole encoder ticks
at the encoder rate, the travelled distances give the linear and angular
increments, the pose is integrated exactly on the arc (second-order
Runge-Kutta for a turn below 1e-6 rad), and the velocities are the
increments over the encoder period, averaged over a rolling window.
The velocity mode's per-wheel PI loop (:class:`WheelPI`) runs at the
encoder rate on those encoder velocities, as a ros2_control diff drive with
velocity-controlled joints would.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
import math
from typing import Any, NamedTuple

from smc_tracker.errors import BadConfigError

__all__ = ['PhysicalParams', 'Implied', 'mjcf', 'EncoderOdometry', 'WheelPI', 'PhysicalModel',
           'PHYSICAL_RANGES', 'GRAVITY']

GRAVITY = 9.81   # [m/s^2]
CASTER_SOFTNESS = 5.0   # caster contact time constant over the wheels' (contact_time)

# name -> (lo, hi, lo_open, hi_open), as core.ranges
PHYSICAL_RANGES: dict[str, tuple[float, float, bool, bool]] = {
    'body_mass': (0.0, 1e4, True, False),
    'body_inertia_z': (0.0, 1e4, True, False),
    'body_inertia_x': (0.0, 1e4, True, False),
    'body_inertia_y': (0.0, 1e4, True, False),
    'wheel_radius': (0.0, 10.0, True, False),
    'half_axle': (0.0, 10.0, True, False),
    'wheel_mass': (0.0, 1e3, True, False),
    'wheel_inertia_axial': (0.0, 1e3, True, False),
    'wheel_inertia_radial': (0.0, 1e3, True, False),
    'rotor_inertia': (0.0, 1e3, False, False),
    'caster_offset': (0.0, 10.0, True, False),
    'caster_radius': (0.0, 10.0, True, False),
    'friction': (0.0, 10.0, True, False),
    'viscous': (0.0, 1e3, False, False),
    'coulomb': (0.0, 1e3, False, False),
    'tau_max': (0.0, 1e4, True, False),
    'timestep': (1e-5, 0.01, False, False),
    'contact_time': (1e-4, 1.0, False, False),
}


def _in_range(val: float, rng: tuple[float, float, bool, bool]) -> bool:
    lo, hi, lo_open, hi_open = rng
    if not math.isfinite(val):
        return False
    return (val > lo if lo_open else val >= lo) and (val < hi if hi_open else val <= hi)


class Implied(NamedTuple):
    """What the physical parameters imply for the reduced model (7) and its friction."""

    mass: float        # [kg] m_eff: translation, wheel and rotor inertia included
    inertia: float     # [kg m^2] I_eff about the vertical axis, wheels and rotors included
    viscous: float     # [N m s/rad] per wheel joint
    coulomb: float     # [N m] per wheel joint
    total_mass: float  # [kg] what the ground carries


@dataclass(frozen=True)
class PhysicalParams:
    """
    Parameters of the MuJoCo robot (a 10 kg robot near the package's default model).

    The defaults put m_eff = 11.5 kg and I_eff = 0.345 kg m^2 (wheels and
    rotors included): 15 % above the controller's nominal 10 kg and 0.3 kg m^2.
    """

    body_mass: float = 9.0                 # [kg] chassis, centre of mass at the axle midpoint
    body_inertia_z: float = 0.2443         # [kg m^2] chassis about the vertical axis
    body_inertia_x: float = 0.15           # [kg m^2] chassis about the forward axis (roll)
    body_inertia_y: float = 0.12           # [kg m^2] chassis about the axle (pitch)
    wheel_radius: float = 0.05             # [m] r
    half_axle: float = 0.2                 # [m] b: half the wheel separation
    wheel_mass: float = 0.5                # [kg] each wheel
    wheel_inertia_axial: float = 6.25e-4   # [kg m^2] each wheel about its axle (m r^2 / 2)
    wheel_inertia_radial: float = 3.5e-4   # [kg m^2] each wheel about a diameter
    rotor_inertia: float = 1.25e-3         # [kg m^2] motor rotor reflected to the wheel
    caster_offset: float = 0.15            # [m] casters this far ahead of and behind the axle
    caster_radius: float = 0.02            # [m]
    friction: float = 0.9                  # wheel-ground friction coefficient mu
    viscous: float = 0.005                 # [N m s/rad] viscous friction of each wheel joint
    coulomb: float = 0.02                  # [N m] Coulomb friction of each wheel joint
    tau_max: float = 1.3                   # [N m] motor torque limit, each wheel (below grip)
    timestep: float = 0.001                # [s] physics step
    contact_time: float = 0.004            # [s] contact stiffness time constant (solref)

    def __post_init__(self) -> None:
        for f in fields(self):
            val = getattr(self, f.name)
            rng = PHYSICAL_RANGES[f.name]
            if isinstance(val, bool) or not isinstance(val, (int, float)) \
                    or not _in_range(float(val), rng):
                lb = '(' if rng[2] else '['
                rb = ')' if rng[3] else ']'
                msg = (f'physical.{f.name} must be a finite number in '
                       f'{lb}{rng[0]}, {rng[1]}{rb}, got {val!r}')
                raise BadConfigError(msg)
        if self.caster_radius >= self.wheel_radius:
            msg = (f'physical.caster_radius = {self.caster_radius} must be below '
                   f'physical.wheel_radius = {self.wheel_radius}')
            raise BadConfigError(msg)
        if self.contact_time < 2.0 * self.timestep:
            msg = (f'physical.contact_time = {self.contact_time} s must be at least twice '
                   f'physical.timestep = {self.timestep} s')
            raise BadConfigError(msg)

    def implied(self) -> Implied:
        """Return m_eff, I_eff and the friction the parameters imply (module text)."""
        r, b = self.wheel_radius, self.half_axle
        spin = self.wheel_inertia_axial + self.rotor_inertia      # [kg m^2] about each axle
        m_eff = self.body_mass + 2.0 * self.wheel_mass + 2.0 * spin / r ** 2
        i_eff = (self.body_inertia_z + 2.0 * (self.wheel_inertia_radial + self.wheel_mass * b * b)
                 + 2.0 * spin * b * b / r ** 2)
        return Implied(m_eff, i_eff, self.viscous, self.coulomb,
                       self.body_mass + 2.0 * self.wheel_mass)


def _f(x: float) -> str:
    return repr(float(x))


def mjcf(p: PhysicalParams, pose: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> str:
    """Return the MJCF text of the robot at ``pose`` (x [m], y [m], theta [rad])."""
    r, b, rc = p.wheel_radius, p.half_axle, p.caster_radius
    half = 0.5 * pose[2]
    quat = f'{_f(math.cos(half))} 0 0 {_f(math.sin(half))}'
    cz = -(r - rc)   # caster centre below the axle: its bottom on the ground with the wheels'
    wheel = ('<inertial pos="0 0 0" mass="{m}" diaginertia="{ir} {ia} {ir}"/>'
             '<geom type="sphere" size="{r}" condim="3" friction="{mu} 0 0"/>').format(
        m=_f(p.wheel_mass), ir=_f(p.wheel_inertia_radial), ia=_f(p.wheel_inertia_axial),
        r=_f(r), mu=_f(p.friction))
    joint = ('type="hinge" axis="0 1 0" damping="{c}" frictionloss="{fc}" '
             'armature="{ja}"').format(c=_f(p.viscous), fc=_f(p.coulomb),
                                       ja=_f(p.rotor_inertia))
    ctrl = f'ctrllimited="true" ctrlrange="{_f(-p.tau_max)} {_f(p.tau_max)}"'
    inertia = f'{_f(p.body_inertia_x)} {_f(p.body_inertia_y)} {_f(p.body_inertia_z)}'
    front = f'{_f(p.caster_offset)} 0 {_f(cz)}'
    back = f'{_f(-p.caster_offset)} 0 {_f(cz)}'
    # the casters' contacts are CASTER_SOFTNESS times slower (softer) than the wheels':
    # the wheels carry most of the weight, as on a robot built for traction
    caster = f'condim="1" solref="{_f(CASTER_SOFTNESS * p.contact_time)} 1"'
    return f"""<mujoco model="smc_tracker_diff_drive">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="{_f(p.timestep)}" integrator="implicitfast" gravity="0 0 {-GRAVITY}"
          cone="elliptic"/>
  <default><geom solref="{_f(p.contact_time)} 1" solimp="0.95 0.99 0.001"/></default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" condim="1" friction="0 0 0"/>
    <body name="chassis" pos="{_f(pose[0])} {_f(pose[1])} {_f(r)}" quat="{quat}">
      <freejoint name="base"/>
      <inertial pos="0 0 0" mass="{_f(p.body_mass)}" diaginertia="{inertia}"/>
      <geom name="caster_front" type="sphere" size="{_f(rc)}" pos="{front}" {caster}/>
      <geom name="caster_back" type="sphere" size="{_f(rc)}" pos="{back}" {caster}/>
      <body name="wheel_right" pos="0 {_f(-b)} 0">
        <joint name="right" {joint}/>
        {wheel}
      </body>
      <body name="wheel_left" pos="0 {_f(b)} 0">
        <joint name="left" {joint}/>
        {wheel}
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="right" joint="right" {ctrl}/>
    <motor name="left" joint="left" {ctrl}/>
  </actuator>
</mujoco>
"""


class EncoderOdometry:
    """
    Dead reckoning from wheel encoders, as ros2_control's diff_drive_controller computes it.

    ``update(angle_r, angle_l, period)`` takes the true wheel angles [rad],
    quantises them to whole ticks (floor), and integrates the pose over the
    arc; :attr:`v`, :attr:`w` are the increments over ``period`` averaged
    over the last ``window`` updates.
    """

    def __init__(self, radius: float, half_axle: float, ticks_per_rev: int, window: int = 1,
                 pose: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        """Start at ``pose`` with the encoders' zero at the first update's angles."""
        self.radius = radius
        self.half_axle = half_axle
        self.tick = 2.0 * math.pi / ticks_per_rev      # [rad] one tick
        self.window = window
        self.x, self.y, self.theta = (float(c) for c in pose)
        self.v = 0.0                                   # [m/s]
        self.w = 0.0                                   # [rad/s]
        self.wheel_speed = (0.0, 0.0)                  # [rad/s] right, left (encoder)
        self._zero: tuple[float, float] | None = None
        self._last = (0.0, 0.0)                        # [rad] quantised angles
        self._hist: list[tuple[float, float, float, float]] = []

    def ticks(self, angle: float, zero: float) -> float:
        """Return the quantised angle [rad] of the encoder whose zero is ``zero``."""
        return math.floor((angle - zero) / self.tick) * self.tick

    def reset(self, angle_r: float, angle_l: float) -> None:
        """Set the encoders' zero at these angles [rad] (no motion)."""
        self._zero = (angle_r, angle_l)
        self._last = (0.0, 0.0)

    def update(self, angle_r: float, angle_l: float, period: float) -> None:
        """Read the encoders over ``period`` [s] and integrate the pose."""
        if self._zero is None:
            self.reset(angle_r, angle_l)
        assert self._zero is not None
        qr = self.ticks(angle_r, self._zero[0])
        ql = self.ticks(angle_l, self._zero[1])
        dr = (qr - self._last[0]) * self.radius       # [m] right wheel travel
        dl = (ql - self._last[1]) * self.radius
        self._last = (qr, ql)
        lin = 0.5 * (dr + dl)                          # [m]
        ang = (dr - dl) / (2.0 * self.half_axle)       # [rad]
        if abs(ang) < 1e-6:   # diff_drive_controller: second-order Runge-Kutta
            mid = self.theta + 0.5 * ang
            self.x += lin * math.cos(mid)
            self.y += lin * math.sin(mid)
            self.theta += ang
        else:                 # exact on the arc
            th0 = self.theta
            self.theta += ang
            rho = lin / ang
            self.x += rho * (math.sin(self.theta) - math.sin(th0))
            self.y += -rho * (math.cos(self.theta) - math.cos(th0))
        self._hist.append((lin / period, ang / period, dr / (self.radius * period),
                           dl / (self.radius * period)))
        if len(self._hist) > self.window:
            del self._hist[0]
        n = len(self._hist)
        self.v = sum(h[0] for h in self._hist) / n
        self.w = sum(h[1] for h in self._hist) / n
        self.wheel_speed = (sum(h[2] for h in self._hist) / n, sum(h[3] for h in self._hist) / n)

    def state(self) -> tuple[float, float, float, float, float]:
        """Return (x [m], y [m], theta [rad], v [m/s], w [rad/s])."""
        return (self.x, self.y, self.theta, self.v, self.w)


class WheelPI:
    """
    Per-wheel velocity PI loop: tau = kp e + ki int(e), clipped, with conditional integration.

    ``e`` is the wheel speed error [rad/s]; the integral stops growing while
    the output saturates in the error's direction (anti-windup).
    """

    def __init__(self, kp: float, ki: float, tau_max: float) -> None:
        """Gains kp [N m s/rad], ki [N m/rad]; output limit tau_max [N m]."""
        self.kp = kp
        self.ki = ki
        self.tau_max = tau_max
        self.integral = [0.0, 0.0]                    # [rad] per wheel

    def update(self, target: tuple[float, float], measured: tuple[float, float],
               period: float) -> tuple[float, float]:
        """Return the torques [N m] for the target wheel speeds [rad/s]."""
        out = []
        for j in range(2):
            e = target[j] - measured[j]
            tau = self.kp * e + self.ki * (self.integral[j] + e * period)
            sat = min(max(tau, -self.tau_max), self.tau_max)
            if sat == tau or (tau > 0.0) != (e > 0.0):
                self.integral[j] += e * period
            else:
                tau = sat
            out.append(min(max(tau, -self.tau_max), self.tau_max))
        return out[0], out[1]


class PhysicalModel:
    """
    The MuJoCo robot: ``advance(torques, duration)`` steps the physics with the torques held.

    ``settle`` [s] of zero torque lets the contacts come to rest before
    t = 0 (not counted in :attr:`time`). :meth:`truth` reads the chassis
    pose and velocities from the physics; :meth:`wheel_angles` the hinge
    angles [rad] (right, left).
    """

    def __init__(self, p: PhysicalParams, pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 settle: float = 0.2) -> None:
        """Build the model from ``p`` at ``pose`` and settle it."""
        import mujoco   # the optional extra 'physical'
        self.mj: Any = mujoco
        self.p = p
        self.model = mujoco.MjModel.from_xml_string(mjcf(p, pose))
        self.data = mujoco.MjData(self.model)
        self._qr = int(self.model.jnt_qposadr[self.model.joint('right').id])
        self._ql = int(self.model.jnt_qposadr[self.model.joint('left').id])
        self._vr = int(self.model.jnt_dofadr[self.model.joint('right').id])
        self._vl = int(self.model.jnt_dofadr[self.model.joint('left').id])
        self._body = int(self.model.body('chassis').id)
        self.steps = 0                                  # physics steps since t = 0
        mujoco.mj_forward(self.model, self.data)
        n = int(round(settle / p.timestep))
        self.data.ctrl[:] = 0.0
        for _ in range(n):
            mujoco.mj_step(self.model, self.data)

    @property
    def time(self) -> float:
        """Return the time since t = 0 [s]."""
        return self.steps * self.p.timestep

    def advance(self, torques: tuple[float, float], steps: int) -> None:
        """Step the physics ``steps`` times with the torques (right, left) [N m] held."""
        self.data.ctrl[0] = torques[0]
        self.data.ctrl[1] = torques[1]
        step = self.mj.mj_step
        m, d = self.model, self.data
        for _ in range(steps):
            step(m, d)
        self.steps += steps

    def wheel_angles(self) -> tuple[float, float]:
        """Return the wheel hinge angles [rad] (right, left)."""
        q = self.data.qpos
        return float(q[self._qr]), float(q[self._ql])

    def wheel_speeds(self) -> tuple[float, float]:
        """Return the wheel hinge speeds [rad/s] (right, left)."""
        qd = self.data.qvel
        return float(qd[self._vr]), float(qd[self._vl])

    def applied(self) -> tuple[float, float]:
        """Return the motor torques [N m] after the limit (right, left)."""
        f = self.data.actuator_force
        return float(f[0]), float(f[1])

    def truth(self) -> tuple[float, float, float, float, float]:
        """Return the chassis (x [m], y [m], theta [rad], v [m/s], w [rad/s]) from the physics."""
        q, qd = self.data.qpos, self.data.qvel
        qw, qx, qy, qz = (float(c) for c in q[3:7])
        th = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        vx, vy = float(qd[0]), float(qd[1])
        rot = self.data.xmat[self._body]      # row-major 3x3, body to world
        # free joint: angular velocity in the body frame; its world z component
        wz = float(rot[6] * qd[3] + rot[7] * qd[4] + rot[8] * qd[5])
        return (float(q[0]), float(q[1]), th, vx * math.cos(th) + vy * math.sin(th), wz)
