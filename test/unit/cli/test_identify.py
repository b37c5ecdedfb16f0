"""
``smc-tracker identify`` on runs of the physical robot (in-process lockstep, deterministic).

One 60 s excitation run (``excite``, torque mode, the controller's nominal
model 15 % off) is recorded to a bag as the nodes would record it; identify
must find m_eff and I_eff within 5 % and the friction within 20 % of what
the MuJoCo parameters imply (PhysicalParams.implied, computed from them,
not fitted), and write a params file the controller takes. A bag without
the torque commands, or a run that does not excite the dynamics (a
circle), is refused with exit code 2 naming what is missing.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import bagfactory as bf
import numpy as np
import pytest

pytest.importorskip('mujoco')

from smc_tracker.analysis.identify import estimate, read_series  # noqa: E402
from smc_tracker.cli import main as cli  # noqa: E402
from smc_tracker.core.controllers import ControllerParams  # noqa: E402
from smc_tracker.core.limits import LimitParams  # noqa: E402
from smc_tracker.core.references import Circle  # noqa: E402
from smc_tracker.params import defaults, load_config, trajectory_from  # noqa: E402
from smc_tracker.physical.drive import drive, DriveResult  # noqa: E402
from smc_tracker.physical.loop import physical_loop_from_flat, physical_params_from  # noqa: E402

ROOT = Path(__file__).resolve().parents[3]
LIMITS = LimitParams(v_max=1.5, w_max=10.0, vdot_max=2.0, wdot_max=60.0, tau_max=2.0)


def _params() -> ControllerParams:
    return dataclasses.replace(load_config(ROOT / 'config' / 'smc_tracker.yaml').controller,
                               limits=LIMITS)


def _bag(path: Path, run: DriveResult, torques: bool = True) -> Path:
    msgs: list[tuple[str, str, int, Any]] = []
    for k, t in enumerate(run.t):
        ns = bf.T0_NS + int(round(t * 1e9))
        msgs.append(('/odom', 'nav_msgs/msg/Odometry', ns + 10_000,
                     bf.odom_msg(ns, *(float(c) for c in run.odom[k]))))
        if torques and np.isfinite(run.command[k]).all():
            m = bf.array_msg([float(c) for c in run.command[k]], 'right,left')
            m.layout.dim.append(bf.T['std_msgs/msg/MultiArrayDimension'](
                label=f'stamp_ns:{ns}', size=1, stride=1))
            msgs.append(('/wheel_torques', 'std_msgs/msg/Float64MultiArray', ns + 20_000, m))
    return bf.write_bag(path, msgs)


@pytest.fixture(scope='module')
def excite_run() -> DriveResult:
    ref = {**defaults('reference_publisher'), 'trajectory': 'excite', 'start.x': 0.0,
           'start.y': 0.0, 'start.theta': 0.0}
    loop = physical_loop_from_flat({**defaults('physical_robot'), 'lockstep': True})
    return drive(loop, _params(), trajectory_from(ref), 60.0)


def test_identify_finds_what_the_physical_model_implies(excite_run: DriveResult,
                                                        tmp_path: Path) -> None:
    imp = physical_params_from(defaults('physical_robot')).implied()
    bag = _bag(tmp_path / 'excite', excite_run)
    out = tmp_path / 'robot.yaml'
    fig = tmp_path / 'residuals.png'
    assert cli.main(['identify', str(bag), '--out', str(out), '--figure', str(fig)]) == 0
    assert fig.stat().st_size > 0
    cfg = load_config(out)     # a params file of the controller
    assert cfg.controller.robot.mass == pytest.approx(imp.mass, rel=0.05)
    assert cfg.controller.robot.inertia == pytest.approx(imp.inertia, rel=0.05)
    # the friction as parameters: the file switches on the compensation of (7)
    assert cfg.controller.robot.friction_viscous == pytest.approx(imp.viscous, rel=0.2)
    assert cfg.controller.robot.friction_coulomb == pytest.approx(imp.coulomb, rel=0.2)
    est = estimate([read_series(bag)], 0.05, 0.2)
    assert est.values['viscous'] == pytest.approx(imp.viscous, rel=0.2)
    assert est.values['coulomb'] == pytest.approx(imp.coulomb, rel=0.2)
    for name in ('mass', 'inertia', 'viscous', 'coulomb'):   # the intervals are informative
        assert 0.0 < est.ci95[name] < 0.2 * abs(est.values[name])
    # the delay: the encoder velocity is the mean over the last period, dt / 2 late
    assert 0.0 <= est.values['delay'] <= 0.01
    text = out.read_text()
    assert 'viscous' in text and 'coulomb' in text and 'delay' in text


def test_a_bag_without_the_torque_commands_is_refused(excite_run: DriveResult, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    bag = _bag(tmp_path / 'odom_only', excite_run, torques=False)
    assert cli.main(['identify', str(bag), '--out', str(tmp_path / 'r.yaml')]) == 2
    err = capsys.readouterr().err
    assert 'wheel_torques' in err and 'lacks' in err
    assert not (tmp_path / 'r.yaml').exists()


def test_a_run_without_excitation_is_refused(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    loop = physical_loop_from_flat({**defaults('physical_robot'), 'lockstep': True,
                                    'initial.x': 2.0, 'initial.theta': 1.5707963267948966})
    run = drive(loop, _params(), Circle(duration=20.0), 20.0)
    bag = _bag(tmp_path / 'circle', run)
    assert cli.main(['identify', str(bag), '--out', str(tmp_path / 'r.yaml')]) == 2
    err = capsys.readouterr().err
    # the start from rest accelerates it (the mass is known), a steady turn does not
    assert 'do not excite inertia' in err and 'angular accelerations' in err
    assert '--trajectory excite' in err


def test_a_motor_delay_is_found_on_top_of_the_encoder_lag() -> None:
    ref = {**defaults('reference_publisher'), 'trajectory': 'excite', 'start.x': 0.0,
           'start.y': 0.0, 'start.theta': 0.0}
    loop = physical_loop_from_flat({**defaults('physical_robot'), 'lockstep': True,
                                    'motor.delay': 0.02})
    run = drive(loop, _params(), trajectory_from(ref), 60.0)
    from smc_tracker.analysis.identify import Series
    est = estimate([Series(run.t, run.odom[:, 3], run.odom[:, 4], run.command)], 0.05, 0.2)
    # 20 ms of the motors, and the encoder velocity's half period (at most 5 ms)
    assert 0.02 <= est.values['delay'] <= 0.025
    imp = physical_params_from(defaults('physical_robot')).implied()
    assert est.values['mass'] == pytest.approx(imp.mass, rel=0.05)


def test_a_negative_friction_estimate_is_written_as_zero(tmp_path: Path) -> None:
    from smc_tracker.analysis.identify import Estimate, write_params_file
    vals = {'mass': 11.0, 'inertia': 0.33, 'viscous': -1e-4, 'coulomb': 0.03, 'delay': 0.0}
    est = Estimate(vals, dict.fromkeys(vals, 0.01), 30, np.zeros(60), np.zeros(30),
                   np.zeros(1), np.zeros(1))
    out = tmp_path / 'robot.yaml'
    write_params_file(out, est, 0.05, 0.2, ['run'])
    robot = load_config(out).controller.robot
    assert robot.friction_viscous == 0.0     # the range of the parameter: >= 0
    assert robot.friction_coulomb == 0.03
    assert (robot.mass, robot.inertia) == (11.0, 0.33)


def test_window_rows_are_the_integrals_of_each_window() -> None:
    """Each row against np.trapezoid over its own window and the held torque's integral."""
    from smc_tracker.analysis.identify import _window_rows, Series
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.009, 0.011, 400))               # [s] jittered stamps
    v, w = 1.0 + 0.5 * np.sin(t), 0.4 * np.cos(2.0 * t)           # [m/s], [rad/s]
    tau = rng.standard_normal((400, 2))                          # [N m] held until the next
    r, b, delay, m = 0.05, 0.2, 0.004, 20                        # 0.2 s windows of 20 stamps
    x, y, c = _window_rows(Series(t, v, w, tau), r, b, delay, 0.2, 1.0)
    phi = np.stack([(v + b * w) / r, (v - b * w) / r], axis=1)
    knots = np.append(t, t[-1] + float(np.median(np.diff(t))))
    fine = np.linspace(knots[0], knots[-1], 400_001)             # the held torque, sampled
    held = tau[np.clip(np.searchsorted(knots, fine, side='right') - 1, 0, 399)]
    want_x, want_y = [], []
    for i in range(0, 400 - m, m):
        j = i + m
        if t[i] - delay < knots[0]:
            continue
        for k, side in ((0, 1.0), (1, -1.0)):
            want_x.append((0.5 * r * (v[j] - v[i]), side * 0.5 * r / b * (w[j] - w[i]),
                           np.trapezoid(phi[i:j + 1, k], t[i:j + 1]),
                           np.trapezoid(np.sign(phi[i:j + 1, k]), t[i:j + 1])))
            sel = (fine >= t[i] - delay) & (fine < t[j] - delay)
            want_y.append(held[sel, k].sum() * (fine[1] - fine[0]))
    assert x.shape == (len(want_x), 4) and len(c) == len(want_x) // 2
    assert np.allclose(x, np.array(want_x), rtol=1e-12, atol=1e-12)
    assert np.allclose(y, np.array(want_y), rtol=0.0, atol=2e-4)  # the sampled integral's error
