"""
The MuJoCo robot (smc_tracker/physical) against hand-computed cases, its loop in-process.

The model: a torque step gives the accelerations m_eff and I_eff imply
(computed from the parameters by the kinetic energy, not fitted); the
viscous friction gives the terminal wheel speed tau / c; the Coulomb
friction holds the robot below f_c and subtracts f_c above it; the
encoders count whole ticks and the dead reckoning is diff_drive_controller's.
The loop: the lockstep protocol, refusals, the velocity PI loop, and two
runs with the same commands are identical.
"""

from __future__ import annotations

import math

import pytest

mujoco = pytest.importorskip('mujoco')

from smc_tracker.errors import BadConfigError  # noqa: E402
from smc_tracker.interface import sec_to_ns  # noqa: E402
from smc_tracker.params import defaults, validate_flat  # noqa: E402
from smc_tracker.physical.loop import (physical_loop_from_flat, PhysicalConfig,  # noqa: E402
                                       PhysicalLoop)
from smc_tracker.physical.model import (EncoderOdometry, mjcf, PhysicalModel,  # noqa: E402
                                        PhysicalParams, WheelPI)

FRICTIONLESS = PhysicalParams(viscous=0.0, coulomb=0.0)


def test_the_defaults_are_a_10_kg_robot_at_least_10_percent_off_the_nominal() -> None:
    from smc_tracker.core.model import RobotParams
    imp = PhysicalParams().implied()
    nom = RobotParams()
    assert imp.total_mass == pytest.approx(10.0)
    assert imp.mass >= 1.1 * nom.mass and imp.inertia >= 1.1 * nom.inertia
    # by hand: 9 + 2 * 0.5 + 2 (6.25e-4 + 1.25e-3) / 0.05^2 = 11.5 kg
    assert imp.mass == pytest.approx(11.5, rel=1e-12)
    # 0.2443 + 2 (3.5e-4 + 0.5 * 0.04) + 2 * 1.875e-3 * 0.04 / 0.0025 = 0.345 kg m^2
    assert imp.inertia == pytest.approx(0.345, rel=1e-12)


def test_a_torque_step_gives_the_accelerations_m_eff_and_i_eff_imply() -> None:
    p = FRICTIONLESS
    imp = p.implied()
    m = PhysicalModel(p)
    tau = 0.3
    m.advance((tau, tau), 1000)                    # 1 s
    x = m.truth()
    # vdot = (tau_R + tau_L) / (r m_eff) [m/s^2]
    assert x[3] == pytest.approx(2 * tau / (p.wheel_radius * imp.mass), rel=1e-3)
    assert x[0] == pytest.approx(0.5 * 2 * tau / (p.wheel_radius * imp.mass), rel=2e-3)
    # the controller's nominal model would be 15 % off: the test tells them apart
    assert abs(x[3] - 2 * tau / (p.wheel_radius * 10.0)) > 0.1 * x[3]
    m = PhysicalModel(p)
    m.advance((0.1, -0.1), 1000)
    x = m.truth()
    # wdot = b (tau_R - tau_L) / (r I_eff) [rad/s^2]
    assert x[4] == pytest.approx(p.half_axle * 0.2 / (p.wheel_radius * imp.inertia), rel=1e-3)
    assert abs(x[3]) < 1e-6
    # rolling: the wheel speeds are (v +- b w) / r
    wr, wl = m.wheel_speeds()
    assert wr == pytest.approx(p.half_axle * x[4] / p.wheel_radius, rel=1e-3)
    assert wl == pytest.approx(-p.half_axle * x[4] / p.wheel_radius, rel=1e-3)


def test_viscous_friction_gives_the_terminal_wheel_speed_tau_over_c() -> None:
    p = PhysicalParams(viscous=0.01, coulomb=0.0)
    m = PhysicalModel(p)
    tau = 0.02
    m.advance((tau, tau), 30000)                   # 30 s, ten time constants r^2 m / (2 c)
    assert m.wheel_speeds()[0] == pytest.approx(tau / p.viscous, rel=2e-3)
    assert m.truth()[3] == pytest.approx(p.wheel_radius * tau / p.viscous, rel=2e-3)


def test_coulomb_friction_holds_below_f_c_and_subtracts_above() -> None:
    p = PhysicalParams(viscous=0.0, coulomb=0.05)
    m = PhysicalModel(p)
    m.advance((0.04, 0.04), 1000)                  # below f_c: held
    imp = p.implied()
    free = 2 * 0.04 / (p.wheel_radius * imp.mass)  # [m/s] what 1 s would give without it
    # MuJoCo's dry friction is a soft constraint: a creep below 1 % of the free motion
    assert abs(m.truth()[3]) < 0.01 * free
    m = PhysicalModel(p)
    m.advance((0.3, 0.3), 1000)
    assert m.truth()[3] == pytest.approx(2 * (0.3 - 0.05) / (p.wheel_radius * imp.mass),
                                         rel=5e-3)


def test_motor_torques_are_limited() -> None:
    p = PhysicalParams(tau_max=0.5)
    m = PhysicalModel(p)
    m.advance((3.0, -7.0), 1)
    assert m.applied() == (0.5, -0.5)


def test_encoders_count_whole_ticks_and_dead_reckon_as_diff_drive_controller() -> None:
    r, b, n = 0.05, 0.2, 100
    tick = 2 * math.pi / n
    od = EncoderOdometry(r, b, n)
    od.update(0.0, 0.0, 0.01)
    od.update(2.5 * tick, 2.5 * tick, 0.01)        # floor: 2 ticks each
    assert od.x == pytest.approx(2 * tick * r, abs=1e-15) and od.y == 0.0 and od.theta == 0.0
    assert od.v == pytest.approx(2 * tick * r / 0.01)
    od = EncoderOdometry(r, b, n)
    od.update(0.0, 0.0, 0.1)
    od.update(10 * tick, 0.0, 0.1)                 # an arc: only the right wheel
    dr = 10 * tick * r
    ang = dr / (2 * b)
    rho = 0.5 * dr / ang
    assert od.theta == pytest.approx(ang, abs=1e-15)
    assert od.x == pytest.approx(rho * math.sin(ang), abs=1e-15)
    assert od.y == pytest.approx(rho * (1 - math.cos(ang)), abs=1e-15)
    assert od.w == pytest.approx(ang / 0.1)


def test_encoder_odometry_follows_the_truth_while_the_wheels_roll() -> None:
    p = FRICTIONLESS
    m = PhysicalModel(p)
    od = EncoderOdometry(p.wheel_radius, p.half_axle, 4096)
    od.reset(*m.wheel_angles())
    for k in range(200):
        m.advance((0.2, 0.15) if k < 100 else (0.0, 0.0), 10)
        od.update(*m.wheel_angles(), 0.01)
    x = m.truth()
    tick = 2 * math.pi / 4096 * p.wheel_radius
    assert math.hypot(od.x - x[0], od.y - x[1]) < 20 * tick
    assert abs(od.theta - x[2]) < 5 * tick / p.half_axle
    assert math.hypot(x[0], x[1]) > 0.2            # it moved


def test_the_pi_loop_limits_and_stops_winding_up() -> None:
    pi = WheelPI(2.0, 20.0, 1.0)
    assert pi.update((10.0, 0.0), (0.0, 0.0), 0.01) == (1.0, 0.0)
    assert pi.integral == [0.0, 0.0]               # saturated in the error's direction
    tr, _ = pi.update((0.1, 0.0), (0.0, 0.0), 0.01)
    assert tr == pytest.approx(2.0 * 0.1 + 20.0 * 0.001)


def test_the_model_text_is_built_from_the_parameters() -> None:
    text = mjcf(PhysicalParams(friction=0.7, viscous=0.003, coulomb=0.01, tau_max=1.5))
    assert 'friction="0.7 0 0"' in text and 'damping="0.003"' in text
    assert 'frictionloss="0.01"' in text and 'ctrlrange="-1.5 1.5"' in text
    assert text.count('condim="1"') == 3           # floor and the two casters: frictionless


def test_bad_parameters_are_refused_by_name() -> None:
    with pytest.raises(BadConfigError, match='physical.wheel_mass'):
        PhysicalParams(wheel_mass=-1.0)
    with pytest.raises(BadConfigError, match='caster_radius'):
        PhysicalParams(caster_radius=0.06)
    with pytest.raises(BadConfigError, match='encoder.rate'):
        validate_flat('physical_robot', {'encoder.rate': 30.0})
    with pytest.raises(BadConfigError, match='motor.delay'):
        validate_flat('physical_robot', {'motor.delay': 0.0005})
    with pytest.raises(BadConfigError, match="'physical.friction'"):
        validate_flat('physical_robot', {'physical.friction': 0.0})


def _lockstep(**kw: object) -> PhysicalLoop:
    return physical_loop_from_flat({**defaults('physical_robot'), 'lockstep': True, **kw})


def test_lockstep_steps_only_on_the_answer_to_the_last_odometry() -> None:
    loop = _lockstep()
    assert loop.on_command((0.1, 0.1), None, 0, 0.0) is None       # before the start
    out = loop.start(0, 0.0)
    assert out.stamp == 0 and out.state == (0.0, 0.0, 0.0, 0.0, 0.0)
    assert loop.on_command((0.1, 0.1), sec_to_ns(0.5), 0, 0.0) is None   # another stamp
    assert loop.on_command((math.nan, 0.0), 0, 0, 0.0) is None
    assert loop.on_command((2e6, 0.0), 0, 0, 0.0) is None
    assert [lv for lv, _ in loop.log] == ['warning', 'warning']
    nxt = loop.on_command((0.3, 0.3), 0, 0, 0.0)
    assert nxt is not None and nxt.stamp == sec_to_ns(0.01) and loop.k == 1
    assert nxt.truth[3] > 0.0 and loop.model.steps == 10
    assert loop.on_command((0.3, 0.3), 0, 0, 0.0) is None           # answered already
    assert loop.resend(0, 0.5) is None and loop.resend(0, 2.0) is not None


def test_two_runs_with_the_same_commands_are_identical() -> None:
    def run() -> list[tuple[float, ...]]:
        loop = _lockstep()
        out = loop.start(0, 0.0)
        states = []
        for k in range(100):
            tau = (0.3 * math.sin(0.1 * k), 0.2 * math.cos(0.07 * k))
            nxt = loop.on_command(tau, out.stamp, 0, 0.0)
            assert nxt is not None
            out = nxt
            states.append(out.state + out.truth)
        return states
    a, b = run(), run()
    assert a == b and a[-1][0] != 0.0


def test_velocity_mode_reaches_the_commanded_velocities_through_the_pi_loop() -> None:
    loop = _lockstep(input_mode='velocity')
    out = loop.start(0, 0.0)
    late = []
    for k in range(400):                                             # 4 s
        nxt = loop.on_command((0.5, 0.4), out.stamp, 0, 0.0)
        assert nxt is not None
        out = nxt
        if k >= 300:
            late.append(out.truth)
    # the PI loop on whole encoder ticks dithers by about a tick per period around the
    # command: its mean over the last second
    assert sum(x[3] for x in late) / 100 == pytest.approx(0.5, abs=2e-3)
    assert sum(x[4] for x in late) / 100 == pytest.approx(0.4, abs=5e-3)


def test_a_stale_command_holds_the_wheels_at_rest() -> None:
    cfg = PhysicalConfig(sim_clock=True, command_timeout=0.05)
    loop = PhysicalLoop(PhysicalParams(), cfg)
    loop.start(0, 0.0)
    loop.on_command((0.5, 0.5), None, 0, 0.0)
    for _ in range(50):
        loop.step(0, 0.0)
    assert ('warning', 'command timeout: braking to rest') in loop.log
    xs = []
    for _ in range(200):
        out = loop.step(0, 0.0)
        assert out is not None
        xs.append(out.truth[0])
    # held: over the last second it moves less than a millimetre (the PI loop dithers by
    # about a tick of wheel speed around zero)
    assert abs(xs[-1] - xs[-101]) < 1e-3 and xs[-1] > 0.0
