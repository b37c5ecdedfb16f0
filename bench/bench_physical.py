"""
Benchmark: tracking on the physical (MuJoCo) robot, lockstep, the 1 m/s circle.

The loops chained in-process as the lockstep nodes chain them
(:func:`smc_tracker.physical.drive.drive`; test_physical_robot_dds checks
that a DDS run equals it): ``physical_robot`` with its default parameters
(m_eff 11.5 kg, I_eff 0.345 kg m^2, wheel friction; 15 % above the
controller's nominal 10 kg and 0.3 kg m^2), the robot starting on the circle
(radius 2 m, 1 m/s, 20 s) and 3 s at rest after it. Cases, with the limits
set for the robot (v 1.5 m/s, vdot 2 m/s^2, tau 1.3 N m, its motors; the other limits the
package defaults) unless named:

- cmd_vel mode, smc (the robot's per-wheel velocity PI loop);
- torque mode, smc and kanayama: the nominal model; the model identified
  (``identify``'s least squares: mass, inertia and the joint friction, which
  the torque then compensates) from one 60 s ``excite`` run in torque mode
  with the nominal model; the identified model with the disturbance observer
  (``observer_bandwidth`` 20 1/s); smc also the nominal model with it;
- torque mode, smc with the boundary layer (``boundary_layer`` 1: the
  switching term linear within B = dt (k + l), docs/design.md section 5.5):
  the identified model, and the nominal model with the observer;
- the same identified smc (boundary layer) and kanayama on encoders of
  2^22 ticks per revolution: the comparison where the odometry resolves it
  (at 4096 ticks a tick is 0.077 mm of wheel travel, and the error against
  the odometry cannot be smaller than its quantisation);
- (``boundary_sweep``) the identified smc with ``boundary_layer`` 0.5 and 2,
  on both encoders;
- (``encoder_sweep``) ``encoder.ticks_per_rev`` 2^12 to 2^22 (2^16..2^18: a
  motor-shaft encoder behind the gear): smc (``boundary_layer`` 0 and 1) and
  kanayama, with the model identified on that encoder and with the main
  cases' model, and the ratios smc / kanayama;
- (``lateral_sweep``) Condition 2's hold with ``limits.a_lat_max`` off, 7, 6,
  5 and 4 m/s^2 (the shipped configuration otherwise), both modes, and the
  largest |v w| of the run;
- (``cmd_vel_window_sweep``) cmd_vel mode with ``cmd_vel_window`` 0, 0.01 and
  0.05 s: the circle's RMS (the robot's limits and the shipped ones), and
  the circle track's stop (overshoot past the end pose) and hold;
- cmd_vel and torque mode, smc, the shipped default limits (the nominal
  model): the odometry's drift from the ground truth tells whether the
  wheels slip.

The brake (``brake``): the robot driven straight to 2, 4 and 6 m/s, then a
step of the wheel torques to -1.8, -1.5 and -1.3 N m: the wheels' smallest
ground normal force and the largest slip (whether they keep their grip).

The hold (``smc_tracker.physical.hold``, the bounds of ``analysis.park_hold``):
circle, condition2, arrive, parking and the bay track, torque and cmd_vel
mode, the shipped configuration, from 3 s to 13 s after the end: the
distance and heading error from the end pose, the heading's swing from the
rest heading once inside the hold band (and once inside it at rest),
against the odometry and the ground truth.

Per case: the RMS position error against the odometry over the second half
of the circle, the position error 3 s after its end, the encoder odometry's
drift from the ground truth (at the end, and its maximum), and the mean
change of the command from one period to the next over the second half
(wheel torques [N m] or v, w: the chattering).
Simulated time: the numbers are deterministic (no machine dependence; the
machine is recorded with the wall time of each case).

Run: ``python bench/bench_physical.py [--quick | --smoke] [--out-dir DIR]``
(``--smoke``: the quick runs with a 2 s circle and 10 s of identification
data: the script runs and writes its file).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path
import sys
import time
from typing import Any

if __package__ in (None, ''):
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import common  # type: ignore[import-not-found]
else:  # pragma: no cover - imported as bench.bench_physical
    from bench import common

import numpy as np  # noqa: E402

from smc_tracker.analysis.identify import estimate, Series  # noqa: E402
from smc_tracker.analysis.park_hold import (HEAD_TOL, HOLD_FOR, HOLD_FROM,  # noqa: E402
                                            POS_TOL, SWING_TOL, track, TRACKS)
from smc_tracker.core.controllers import ControllerParams  # noqa: E402
from smc_tracker.core.limits import LimitParams  # noqa: E402
from smc_tracker.core.references import Circle  # noqa: E402
from smc_tracker.params import defaults, load_config, trajectory_from  # noqa: E402
from smc_tracker.physical.drive import drive, DriveResult  # noqa: E402
from smc_tracker.physical.hold import physical_hold  # noqa: E402
from smc_tracker.physical.loop import physical_loop_from_flat, physical_params_from  # noqa: E402
from smc_tracker.physical.model import PhysicalModel, PhysicalParams  # noqa: E402

NAME = 'physical'
CONFIG = common.REPO / 'config' / 'smc_tracker.yaml'
ON_CIRCLE = {'initial.x': 2.0, 'initial.y': 0.0, 'initial.theta': math.pi / 2}
REST = 3.0          # [s] after the end of the circle
OBSERVER = 20.0     # [1/s] observer_bandwidth of the '+ observer' cases
BOUNDARY = 1.0      # [periods] boundary_layer of the '+ boundary layer' cases
FINE_TICKS = 2 ** 22   # encoder.ticks_per_rev of the 'fine encoders' cases
# encoder.ticks_per_rev of the encoder sweep; a motor-shaft encoder behind the gear gives
# 2^16..2^18 counts per wheel revolution (4096 counts x 16:1 to 64:1)
SWEEP_TICKS = (2 ** 12, 2 ** 14, 2 ** 16, 2 ** 17, 2 ** 18, 2 ** 20, 2 ** 22)
MOTOR_TICKS = (2 ** 16, 2 ** 17, 2 ** 18)
A_LAT = (0.0, 7.0, 6.0, 5.0, 4.0)     # [m/s^2] limits.a_lat_max of the lateral sweep (0: off)
WINDOWS = (0.0, 0.01, 0.05)           # [s] cmd_vel_window of the cmd_vel window sweep


def robot_limits(base: LimitParams) -> LimitParams:
    """Return the limits set for the robot (v 1.5 m/s, vdot 2 m/s^2, tau 1.3 N m: its motors)."""
    return dataclasses.replace(base, v_max=1.5, vdot_max=2.0,
                               tau_max=defaults('physical_robot')['physical.tau_max'])


def _robot(velocity: bool, **kw: Any) -> Any:
    flat = {**defaults('physical_robot'), 'lockstep': True,
            'input_mode': 'velocity' if velocity else 'torque', **kw}
    return physical_loop_from_flat(flat)


def metrics(run: DriveResult, circle_end: float) -> dict[str, float]:
    """RMS over the second half of the circle, the end error, the odometry's drift [m]."""
    t = run.t
    pos = run.odom[:, :2]
    ref = run.ref[:, :2]
    half = (t >= 0.5 * circle_end) & (t <= circle_end) & np.isfinite(ref).all(axis=1)
    err = np.hypot(*(pos[half] - ref[half]).T)
    end_ref = np.array([np.cos(circle_end / 2.0), np.sin(circle_end / 2.0)]) * 2.0
    drift = np.hypot(*(run.odom[:, :2] - run.truth[:, :2]).T)
    dth = np.abs(np.remainder(run.odom[:, 2] - run.truth[:, 2] + np.pi, 2 * np.pi) - np.pi)
    return {
        'rms_second_half_m': float(np.sqrt(np.mean(err ** 2))),
        'max_second_half_m': float(np.max(err)),
        'error_after_end_m': float(np.hypot(*(pos[-1] - end_ref))),
        'true_error_after_end_m': float(np.hypot(*(run.truth[-1, :2] - end_ref))),
        'odom_drift_end_m': float(drift[-1]),
        'odom_drift_max_m': float(np.max(drift)),
        'odom_heading_drift_end_rad': float(dth[-1]),
        'max_abs_command': float(np.nanmax(np.abs(run.command))),
        # chattering: the mean change of the command from one period to the next
        'command_step_mean': float(np.mean(np.abs(np.diff(run.command[half], axis=0)))),
    }


def identify_model(prm: ControllerParams, duration: float,
                   robot: dict[str, Any] | None = None) -> dict[str, Any]:
    """Identify m_eff, I_eff, friction from one excite run (torque mode, nominal model)."""
    ref = {**defaults('reference_publisher'), 'trajectory': 'excite', 'start.x': 0.0,
           'start.y': 0.0, 'start.theta': 0.0, 'excite.duration': duration}
    t0 = time.perf_counter()
    run = drive(_robot(False, **(robot or {})), prm, trajectory_from(ref), duration)
    est = estimate([Series(run.t, run.odom[:, 3], run.odom[:, 4], run.command)],
                   prm.robot.wheel_radius, prm.robot.half_axle)
    imp = physical_params_from(defaults('physical_robot')).implied()
    return {'duration_s': duration, 'values': est.values, 'ci95': est.ci95,
            'windows': est.windows, 'wall_s': time.perf_counter() - t0,
            'implied': {'mass': imp.mass, 'inertia': imp.inertia, 'viscous': imp.viscous,
                        'coulomb': imp.coulomb},
            'relative_error': {k: est.values[k] / getattr(imp, k) - 1.0
                               for k in ('mass', 'inertia', 'viscous', 'coulomb')}}


def fitted_model(prm: ControllerParams, vals: dict[str, float]) -> ControllerParams:
    """Return ``prm`` with the identified mass, inertia and friction (negative friction: 0)."""
    return dataclasses.replace(prm, robot=dataclasses.replace(
        prm.robot, mass=vals['mass'], inertia=vals['inertia'],
        friction_viscous=max(0.0, vals['viscous']),
        friction_coulomb=max(0.0, vals['coulomb'])))


def encoder_sweep(nominal: ControllerParams, fitted: ControllerParams, ticks: tuple[int, ...],
                  circle: Circle, total: float, ident_s: float) -> list[dict[str, Any]]:
    """
    Run the identified smc (``boundary_layer`` 0 and 1) and kanayama over encoder resolutions.

    Per resolution two models: the one identified on that encoder (its own
    ``excite`` run; what a robot identified with its own encoders has), and
    ``fitted`` (identified on the default encoder, the model of the main
    cases). Per model the RMS of the three and the ratios smc / kanayama.
    """
    out = []
    for n in ticks:
        enc = {'encoder.ticks_per_rev': n}
        ident = identify_model(nominal, ident_s, enc)
        row: dict[str, Any] = {'encoder_ticks_per_rev': n,
                               'tick_m': 2.0 * math.pi * nominal.robot.wheel_radius / n,
                               'identification': {k: ident[k] for k in (
                                   'values', 'relative_error')}}
        for key, model in (('own_model', fitted_model(nominal, ident['values'])),
                           ('default_encoder_model', fitted)):
            rms = {}
            for label, prm in (('smc', model),
                               ('smc_boundary_layer', dataclasses.replace(
                                   model, boundary_layer=BOUNDARY)),
                               ('kanayama', dataclasses.replace(model, controller='kanayama'))):
                res = drive(_robot(False, **ON_CIRCLE, **enc), prm, circle, total)
                rms[label] = metrics(res, circle.duration)['rms_second_half_m']
            row[key] = {'rms_second_half_m': rms,
                        'smc_over_kanayama': rms['smc'] / rms['kanayama'],
                        'smc_boundary_layer_over_kanayama':
                            rms['smc_boundary_layer'] / rms['kanayama']}
        out.append(row)
        print(f'encoder {n:8d} ticks: smc / kanayama (boundary layer 1) '
              f'{row["own_model"]["smc_boundary_layer_over_kanayama"]:.3f} own model, '
              f'{row["default_encoder_model"]["smc_boundary_layer_over_kanayama"]:.3f} '
              f'default-encoder model', flush=True)
    return out


def lateral_sweep(base: ControllerParams, a_lats: tuple[float, ...]) -> list[dict[str, Any]]:
    """
    Condition 2's hold over ``limits.a_lat_max`` (0: off), both modes, shipped limits.

    With the hold, the largest lateral acceleration |v w| of the odometry
    over the run (whether the limit binds).
    """
    out = []
    traj = track('condition2')
    r0 = traj.sample(0.0)
    start = {'initial.x': r0.x, 'initial.y': r0.y, 'initial.theta': r0.theta}
    for a in a_lats:
        prm = dataclasses.replace(base, limits=dataclasses.replace(base.limits, a_lat_max=a))
        for vel in (False, True):
            h = physical_hold('condition2', prm, vel).as_dict()
            res = drive(_robot(vel, **start), prm, traj, traj.duration + HOLD_FROM + HOLD_FOR,
                        cmd_vel=vel)
            lat = float(np.max(np.abs(res.odom[:, 3] * res.odom[:, 4])))
            out.append({'a_lat_max': a, 'lateral_max_m_s2': lat, **h})
            print(f'a_lat_max {a:3.1f} {h["mode"]:7s} truth {h["true_pos_max_m"] * 1e3:9.1f} '
                  f'mm, passed {h["passed"]}, |v w| at most {lat:.2f} m/s^2', flush=True)
    return out


def window_sweep(nominal: ControllerParams, base: ControllerParams, windows: tuple[float, ...],
                 circle: Circle, total: float) -> list[dict[str, Any]]:
    """
    cmd_vel mode over ``cmd_vel_window``: the circle's RMS and the stop at its end.

    The RMS over the second half of the circle with the limits set for the
    robot and with the shipped ones; the hold of the circle track (shipped
    configuration) and its overshoot: the odometry's largest distance from
    the end pose after the end.
    """
    out = []
    traj = track('circle')
    r0 = traj.sample(0.0)
    end = traj.sample(traj.duration + 1e3)
    for win in windows:
        row: dict[str, Any] = {'cmd_vel_window': win}
        for key, prm in (('robot_limits', nominal), ('shipped_limits', base)):
            res = drive(_robot(True, **ON_CIRCLE), prm, circle, total, cmd_vel=True,
                        cmd_vel_window=win)
            row[f'rms_second_half_m_{key}'] = metrics(res, circle.duration)['rms_second_half_m']
        run_ = drive(_robot(True, **{'initial.x': r0.x, 'initial.y': r0.y,
                                     'initial.theta': r0.theta}),
                     base, traj, traj.duration + HOLD_FROM + HOLD_FOR, cmd_vel=True,
                     cmd_vel_window=win)
        after = run_.t >= traj.duration - 1e-9
        row['overshoot_m'] = float(np.max(np.hypot(run_.odom[after, 0] - end.x,
                                                   run_.odom[after, 1] - end.y)))
        row['hold'] = physical_hold('circle', base, True, cmd_vel_window=win).as_dict()
        out.append(row)
        print(f'cmd_vel_window {win:4.2f} s: rms {row["rms_second_half_m_robot_limits"] * 1e3:.3f}'
              f' / {row["rms_second_half_m_shipped_limits"] * 1e3:.3f} mm, overshoot '
              f'{row["overshoot_m"] * 1e2:.1f} cm, swing {row["hold"]["swing_max_rad"]:.4f} rad',
              flush=True)
    return out


def brake(speed: float, torque: float, p: PhysicalParams | None = None) -> dict[str, float]:
    """
    Brake the robot in a straight line: from ``speed`` [m/s], a step to -``torque`` [N m].

    Driven up at 1.2 N m per wheel and held 0.5 s at the joint friction's
    torque (its speed then, ``speed_m_s``), then 0.5 s of the braking torque
    on both wheels (the motors' limit raised to it). Returns the smallest sum
    of the two wheels' ground normal forces [N] (0: both off the ground at
    once) and the largest slip |v - r (phi_R + phi_L) / 2| [m/s].
    """
    import mujoco
    p = dataclasses.replace(PhysicalParams() if p is None else p,
                            tau_max=max(torque, PhysicalParams().tau_max))
    m = PhysicalModel(p)
    while m.truth()[3] < speed:
        m.advance((1.2, 1.2), 10)
    cruise = p.viscous * speed / p.wheel_radius + p.coulomb   # the joint friction at speed
    m.advance((cruise, cruise), 500)
    v0 = m.truth()[3]
    wheels = {g for g in range(m.model.ngeom)
              if m.model.body(int(m.model.geom_bodyid[g])).name.startswith('wheel')}
    force = np.zeros(6)
    normal, slip = math.inf, 0.0
    for _ in range(500):
        m.advance((-torque, -torque), 1)
        d = m.data
        total = 0.0
        for i in range(d.ncon):
            if {int(d.contact[i].geom1), int(d.contact[i].geom2)} & wheels:
                mujoco.mj_contactForce(m.model, d, i, force)
                total += float(force[0])
        normal = min(normal, total)
        wr, wl = m.wheel_speeds()
        slip = max(slip, abs(m.truth()[3] - 0.5 * (wr + wl) * p.wheel_radius))
    return {'speed_m_s': v0, 'torque_n_m': torque, 'min_wheel_normal_n': normal,
            'max_slip_m_s': slip}


def _truth(holds: list[dict[str, Any]], name: str, mode: str) -> float:
    """Return the ground truth's largest distance [m] of a hold run (inf: not run)."""
    return next((h['true_pos_max_m'] for h in holds if (h['track'], h['mode']) == (name, mode)),
                math.inf)


def run(quick: bool = False, out_dir: Path | None = None, smoke: bool = False) -> Path:
    """Run every case; write ``physical.json``; return its path (``smoke``: shorter quick runs)."""
    quick = quick or smoke
    cfg = load_config(CONFIG)
    base = cfg.controller
    circle_t = 2.0 if smoke else 4.0 if quick else 20.0
    circle = Circle(duration=circle_t)
    total = circle_t + REST
    nominal = dataclasses.replace(base, limits=robot_limits(base.limits))
    ident_s = 10.0 if smoke else 20.0 if quick else 60.0
    ident = identify_model(nominal, ident_s)
    fitted = fitted_model(nominal, ident['values'])
    observed = dataclasses.replace(fitted, observer_bandwidth=OBSERVER)
    nominal_obs = dataclasses.replace(nominal, observer_bandwidth=OBSERVER)
    layer = dataclasses.replace(fitted, boundary_layer=BOUNDARY)
    kan = {'controller': 'kanayama'}
    fine = {'encoder.ticks_per_rev': FINE_TICKS}
    cases: list[tuple[str, ControllerParams, bool, dict[str, Any]]] = [
        ('cmd_vel, smc', nominal, True, {}),
        ('torque, smc, nominal model', nominal, False, {}),
        ('torque, smc, nominal model + observer', nominal_obs, False, {}),
        ('torque, smc, identified model', fitted, False, {}),
        ('torque, smc, identified model + observer', observed, False, {}),
        ('torque, smc, identified model + boundary layer', layer, False, {}),
        ('torque, smc, nominal model + observer + boundary layer',
         dataclasses.replace(nominal_obs, boundary_layer=BOUNDARY), False, {}),
        ('torque, kanayama, nominal model', dataclasses.replace(nominal, **kan), False, {}),
        ('torque, kanayama, identified model', dataclasses.replace(fitted, **kan), False, {}),
        ('torque, kanayama, identified model + observer',
         dataclasses.replace(observed, **kan), False, {}),
        ('torque, smc, identified model + boundary layer, fine encoders', layer, False, fine),
        ('torque, kanayama, identified model, fine encoders',
         dataclasses.replace(fitted, **kan), False, fine),
        ('cmd_vel, smc, shipped default limits', base, True, {}),
        ('torque, smc, shipped default limits', base, False, {}),
    ]
    rows = []
    for label, prm, vel, enc in cases:
        t0 = time.perf_counter()
        res = drive(_robot(vel, **ON_CIRCLE, **enc), prm, circle, total, cmd_vel=vel)
        row = {'case': label, 'mode': 'cmd_vel' if vel else 'torque',
               'controller': prm.controller, 'law': prm.law,
               'boundary_layer': prm.boundary_layer,
               'encoder_ticks_per_rev': enc.get('encoder.ticks_per_rev',
                                                defaults('physical_robot')[
                                                    'encoder.ticks_per_rev']),
               'model_mass': prm.robot.mass, 'model_inertia': prm.robot.inertia,
               'model_friction_viscous': prm.robot.friction_viscous,
               'model_friction_coulomb': prm.robot.friction_coulomb,
               'observer_bandwidth': prm.observer_bandwidth,
               'limits': dataclasses.asdict(prm.limits), **metrics(res, circle_t),
               'wall_s': time.perf_counter() - t0}
        rows.append(row)
        print(f'{label:54s} rms {row["rms_second_half_m"] * 1e3:8.3f} mm  after end '
              f'{row["error_after_end_m"] * 1e3:8.3f} mm  drift '
              f'{row["odom_drift_end_m"] * 1e3:8.3f} mm  ({row["wall_s"]:.1f} s)', flush=True)
    sweep = []   # the layer's width: identified smc, boundary_layer n, both encoders
    for n in (() if quick else (0.5, 2.0)):
        for enc in ({}, fine):
            prm = dataclasses.replace(fitted, boundary_layer=n)
            res = drive(_robot(False, **ON_CIRCLE, **enc), prm, circle, total)
            sweep.append({'boundary_layer': n, 'encoder_ticks_per_rev': enc.get(
                'encoder.ticks_per_rev', defaults('physical_robot')['encoder.ticks_per_rev']),
                **metrics(res, circle_t)})
    enc_sweep = encoder_sweep(nominal, fitted, (2 ** 16,) if quick else SWEEP_TICKS, circle,
                              total, ident_s)
    lat_sweep = lateral_sweep(base, (6.0,) if quick else A_LAT)
    win_sweep = window_sweep(nominal, base, (0.0, 0.05) if quick else WINDOWS, circle, total)
    brakes = [brake(v, tau) for tau in (1.8, 1.5, 1.3) for v in (2.0, 4.0, 6.0)] \
        if not quick else [brake(2.0, 1.3)]
    for b in brakes:
        print(f'brake from {b["speed_m_s"]:.2f} m/s at {b["torque_n_m"]} N m: wheel normal '
              f'{b["min_wheel_normal_n"]:.1f} N at least, slip {b["max_slip_m_s"]:.3f} m/s',
              flush=True)
    holds = []
    for name in (('bay',) if quick else TRACKS):
        for vel in (False, True):
            t0 = time.perf_counter()
            h = {**physical_hold(name, base, vel).as_dict(), 'wall_s': time.perf_counter() - t0}
            holds.append(h)
            print(f'hold {name:10s} {h["mode"]:7s} passed {h["passed"]!s:5s} pos '
                  f'{h["pos_max_m"] * 1e3:7.3f} mm head {h["head_max_rad"]:.4f} swing '
                  f'{h["swing_max_rad"]:.4f} (at rest {h["rest_swing_max_rad"]:.4f}) rad; '
                  f'truth {h["true_pos_max_m"] * 1e3:.3f} mm', flush=True)
    by = {r['case']: r for r in rows}
    ident_t = by['torque, smc, identified model']
    ident_o = by['torque, smc, identified model + observer']
    kan = by['torque, kanayama, identified model']
    kan_nom = by['torque, kanayama, nominal model']
    ident_b = by['torque, smc, identified model + boundary layer']
    fine_b = by['torque, smc, identified model + boundary layer, fine encoders']
    fine_k = by['torque, kanayama, identified model, fine encoders']
    vel = by['cmd_vel, smc']
    rel = ident['relative_error']
    # the odometry's resolution: a tick of wheel travel q = 2 pi r / ticks, its quantisation
    # uniform over a tick on each wheel, (q / sqrt 12) / sqrt 2 along the track
    ticks = defaults('physical_robot')['encoder.ticks_per_rev']
    tick_m = 2.0 * math.pi * base.robot.wheel_radius / ticks
    goal = {
        'torque_smc_identified_rms_at_most_m': 1e-3,
        'torque_smc_identified_rms_met': ident_t['rms_second_half_m'] <= 1e-3,
        'torque_smc_identified_observer_rms_met': ident_o['rms_second_half_m'] <= 1e-3,
        # kanayama with the model the controller has without identification, and with the
        # identified one (the same model as the smc row)
        'torque_smc_at_most_half_kanayama_nominal_met':
            ident_t['rms_second_half_m'] <= 0.5 * kan_nom['rms_second_half_m'],
        'torque_smc_at_most_half_kanayama_identified_met':
            ident_t['rms_second_half_m'] <= 0.5 * kan['rms_second_half_m'],
        'torque_smc_boundary_at_most_half_kanayama_identified_met':
            ident_b['rms_second_half_m'] <= 0.5 * kan['rms_second_half_m'],
        'encoder_tick_m': tick_m,
        'encoder_quantisation_rms_m': tick_m / math.sqrt(24.0),
        'torque_smc_boundary_at_most_half_kanayama_fine_encoders_met':
            fine_b['rms_second_half_m'] <= 0.5 * fine_k['rms_second_half_m'],
        'cmd_vel_rms_at_most_m': 0.5e-3,
        'cmd_vel_rms_met': vel['rms_second_half_m'] <= 0.5e-3,
        'torque_drift_at_most_twice_cmd_vel_met':
            by['torque, smc, nominal model']['odom_drift_end_m'] <= 2 * vel['odom_drift_end_m'],
        'default_limits_drift_at_most_twice_cmd_vel_met':
            by['torque, smc, shipped default limits']['odom_drift_end_m']
            <= 2 * by['cmd_vel, smc, shipped default limits']['odom_drift_end_m'],
        'identify_mass_inertia_within_5_percent_met':
            abs(rel['mass']) <= 0.05 and abs(rel['inertia']) <= 0.05,
        'identify_friction_within_20_percent_met':
            abs(rel['viscous']) <= 0.2 and abs(rel['coulomb']) <= 0.2,
        # condition2 (its braking steps at up to 6 m/s): the ground truth over the hold,
        # torque mode against cmd_vel mode, the shipped configuration
        'condition2_truth_torque_at_most_twice_cmd_vel_met':
            _truth(holds, 'condition2', 'torque') <= 2.0 * _truth(holds, 'condition2', 'cmd_vel'),
        # the encoder sweep, the model identified on each encoder: the motor encoders
        'encoder_sweep_motor_encoder_ticks': list(MOTOR_TICKS),
        'torque_smc_boundary_at_most_half_kanayama_motor_encoders_met': any(
            e['own_model']['smc_boundary_layer_over_kanayama'] <= 0.5 for e in enc_sweep
            if e['encoder_ticks_per_rev'] in MOTOR_TICKS),
        'hold_passed': sum(h['passed'] for h in holds),
        'hold_runs': len(holds),
    }
    data = {
        'goal': goal,
        'settings': {'quick': quick, 'trajectory': 'circle radius 2 m, 1 m/s',
                     'circle_s': circle_t, 'rest_after_s': REST, 'dt': base.dt,
                     'robot': 'physical_robot defaults (MuJoCo)', 'lockstep': True,
                     'robot_limits': dataclasses.asdict(robot_limits(base.limits)),
                     **({'smoke': True, 'identification_s': ident_s} if smoke else {})},
        'identification': ident,
        'rows': rows,
        'boundary_sweep': sweep,
        'encoder_sweep': enc_sweep,
        'lateral_sweep': {'track': 'condition2', 'config': 'shipped (config/smc_tracker.yaml), '
                          'limits.a_lat_max varied (0: off)', 'runs': lat_sweep},
        'cmd_vel_window_sweep': win_sweep,
        'brake': brakes,
        'hold': {'bounds': {'pos_m': POS_TOL, 'head_rad': HEAD_TOL, 'swing_rad': SWING_TOL,
                            'hold_s': [3.0, 13.0]},
                 'config': 'shipped (config/smc_tracker.yaml), nominal model', 'runs': holds},
    }
    path = common.write_json(NAME, data, out_dir)
    print(f'wrote {path}')
    return path


def main(argv: list[str] | None = None) -> int:
    """Entry point."""
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='short runs')
    ap.add_argument('--smoke', action='store_true', help='shorter runs (the smoke test)')
    ap.add_argument('--out-dir', type=Path, default=None, help='JSON directory')
    a = ap.parse_args(argv)
    run(a.quick, a.out_dir, a.smoke)
    return 0


if __name__ == '__main__':
    sys.exit(main())
