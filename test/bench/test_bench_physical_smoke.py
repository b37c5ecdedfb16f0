"""Smoke test of bench/bench_physical.py: its shortest runs (``--smoke``), the JSON's shape."""

from __future__ import annotations

import importlib
import math
from pathlib import Path
import sys

from bench_json import load_result
import pytest

pytest.importorskip('mujoco')

BENCH = Path(__file__).resolve().parents[2] / 'bench'
sys.path.insert(0, str(BENCH))
bench_physical = importlib.import_module('bench_physical')


def test_physical_quick(tmp_path: Path) -> None:
    bench_physical.run(smoke=True, out_dir=tmp_path)
    data = load_result(tmp_path, 'physical')
    assert data['machine']['cpu_model'] and data['settings']['lockstep']
    cases = [r['case'] for r in data['rows']]
    assert cases == ['cmd_vel, smc', 'torque, smc, nominal model',
                     'torque, smc, nominal model + observer', 'torque, smc, identified model',
                     'torque, smc, identified model + observer',
                     'torque, smc, identified model + boundary layer',
                     'torque, smc, nominal model + observer + boundary layer',
                     'torque, kanayama, nominal model', 'torque, kanayama, identified model',
                     'torque, kanayama, identified model + observer',
                     'torque, smc, identified model + boundary layer, fine encoders',
                     'torque, kanayama, identified model, fine encoders',
                     'cmd_vel, smc, shipped default limits',
                     'torque, smc, shipped default limits']
    for r in data['rows']:
        for k in ('rms_second_half_m', 'error_after_end_m', 'odom_drift_end_m'):
            assert math.isfinite(r[k]) and r[k] >= 0.0, (r['case'], k)
    ident = data['identification']
    assert set(ident['values']) == {'mass', 'inertia', 'viscous', 'coulomb', 'delay'}
    row = data['rows'][3]
    assert row['model_mass'] == ident['values']['mass']
    assert row['model_friction_viscous'] == max(0.0, ident['values']['viscous'])
    assert data['rows'][4]['observer_bandwidth'] > 0.0
    by = {r['case']: r for r in data['rows']}
    assert by['torque, smc, identified model']['boundary_layer'] == 0.0
    assert by['torque, smc, identified model + boundary layer']['boundary_layer'] > 0.0
    assert by['torque, kanayama, identified model, fine encoders']['encoder_ticks_per_rev'] \
        > by['torque, kanayama, identified model']['encoder_ticks_per_rev']
    (b,) = data['brake']
    assert b['min_wheel_normal_n'] > 0.0 and b['max_slip_m_s'] < 0.01   # 1.3 N m: grip kept
    holds = data['hold']['runs']
    assert [(h['track'], h['mode']) for h in holds] == [('bay', 'torque'), ('bay', 'cmd_vel')]
    assert all(math.isfinite(h['pos_max_m']) for h in holds)
    (enc,) = data['encoder_sweep']
    assert enc['encoder_ticks_per_rev'] == 2 ** 16
    # identified on its own encoder: another model than the rows'
    assert enc['identification']['values'] != ident['values']
    for key in ('own_model', 'default_encoder_model'):
        r = enc[key]
        rms = r['rms_second_half_m']
        assert r['smc_boundary_layer_over_kanayama'] == rms['smc_boundary_layer'] / rms['kanayama']
        assert r['smc_over_kanayama'] == rms['smc'] / rms['kanayama']
    lat = data['lateral_sweep']['runs']
    assert [(r['a_lat_max'], r['mode']) for r in lat] == [(6.0, 'torque'), (6.0, 'cmd_vel')]
    assert all(r['lateral_max_m_s2'] > 0.0 and math.isfinite(r['true_pos_max_m']) for r in lat)
    win = data['cmd_vel_window_sweep']
    assert [w['cmd_vel_window'] for w in win] == [0.0, 0.05]
    # the window reaches the controller of both the circle and the hold: the runs differ
    assert win[0]['rms_second_half_m_robot_limits'] != win[1]['rms_second_half_m_robot_limits']
    assert win[0]['hold']['swing_max_rad'] != win[1]['hold']['swing_max_rad']
    assert all(w['overshoot_m'] > 0.0 for w in win)
