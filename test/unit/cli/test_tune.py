"""Tests of ``smc-tracker tune``: search space, objective, batch, optimiser, outputs, bad input."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Any

import numpy as np
import pytest

from smc_tracker.cli.main import main as cli_main
from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.limits import LimitParams
from smc_tracker.core.ranges import PARAM_RANGES
from smc_tracker.core.references import Circle, condition2, FigureEight
from smc_tracker.core.simulate import simulate
from smc_tracker.params import load_config
from smc_tracker.tuning import outputs, setup as tune_setup
from smc_tracker.tuning.batch import BatchEvaluator, Case, MultiplexedTrajectory, Scenario
from smc_tracker.tuning.objective import (aggregate_runs, run_cost, run_terms, run_terms_rows,
                                          TERMS, Weights)
from smc_tracker.tuning.space import build_space, DEFAULT_BOXES, ParamBox

ROOT = Path(__file__).resolve().parents[3]
VAL = ROOT / 'docs' / 'figures_tuning'


def _scenario(cases: tuple[Case, ...], dt: float = 0.01, seeds: tuple[int, ...] = (0, 1),
              starts: tuple[tuple[float, float, float], ...] = ((0.0, 0.0, 0.0),)) -> Scenario:
    return Scenario(cases, seeds, starts, DisturbanceParams(), dt)


# --- search space -------------------------------------------------------------------------

def test_boxes_inside_schema() -> None:
    """Every default box lies in the schema range (open ends not reached)."""
    for name, (lo, hi) in DEFAULT_BOXES.items():
        slo, shi, lo_open, hi_open = PARAM_RANGES[name]
        assert slo <= lo < hi <= shi, name
        assert not (lo_open and lo == slo) and not (hi_open and hi == shi), name


def test_encode_decode_roundtrip() -> None:
    """Decode(encode(x)) = x on log and linear boxes; ends map to the box ends."""
    for box in (ParamBox('k1', 0.3, 60.0), ParamBox('l1', 0.0, 5.0)):
        for val in (box.lo, 1.0, 2.5, box.hi):
            assert box.decode(box.encode(val)) == pytest.approx(val, rel=1e-12, abs=1e-15)
        assert box.decode(0.0) == pytest.approx(box.lo)
        assert box.decode(1.0) == pytest.approx(box.hi)
        assert box.decode(-3.0) == pytest.approx(box.lo)   # clipped into the box
    assert ParamBox('k1', 0.3, 60.0).log and not ParamBox('l1', 0.0, 5.0).log


@pytest.mark.parametrize('tune_names,ranges,needle', [
    (['k9'], {}, "unknown parameter to tune 'k9'"),
    (['kx'], {}, "'kx' has no effect on controller 'smc'"),
    (['k1'], {'k1': (-1.0, 10.0)}, 'outside the schema range'),
    (['p'], {'p': (0.5, 1.0)}, 'outside the schema range'),    # P < 1 (open end)
    (['k1'], {'k2': (1.0, 2.0)}, "'k2' is not tuned"),
    (['k1'], {'k1': (5.0, 1.0)}, 'LO < HI'),
])
def test_space_bad_input(tune_names: list[str], ranges: dict[str, Any], needle: str) -> None:
    """Unknown gain, gain of the other controller, range outside the schema: ValueError."""
    with pytest.raises(ValueError, match=needle.replace('(', r'\(').replace(')', r'\)')):
        build_space('smc', 'proposed', tune_names, ranges)


# --- objective ----------------------------------------------------------------------------

def _flat_run(n: int = 200, err: float = 0.01) -> dict[str, np.ndarray]:
    t = np.arange(n) * 0.01
    z = np.zeros(n)
    return {'t': t, 'xe': z + err, 'ye': z, 'the': z, 'u1': z, 'u2': z, 'saturation': z,
            'v': z + 1.0, 'w': z}


def test_run_terms_and_feasibility() -> None:
    """Constant error: RMS terms equal it; too fast, lost or diverged runs are infeasible."""
    r = _flat_run()
    terms = run_terms(**r, v_max=6.0, w_max=10.0, max_final_error=1.0)
    assert terms['feasible']
    assert terms['steady_position'] == pytest.approx(0.01)
    assert terms['transient_position'] == pytest.approx(0.01)
    assert terms['chattering'] == pytest.approx(0.0)
    assert terms['saturation'] == 0.0
    w = Weights({k: (1.0 if k == 'steady_position' else 0.0) for k in TERMS})
    assert run_cost(terms, w) == pytest.approx(0.01 / TERMS['steady_position'][0])
    fast = dict(r, v=r['v'] * 0.0 + 6.5)
    assert not run_terms(**fast, v_max=6.0, w_max=10.0, max_final_error=1.0)['feasible']
    lost = _flat_run(err=2.0)
    assert not run_terms(**lost, v_max=6.0, w_max=10.0, max_final_error=1.0)['feasible']
    bad = dict(r, xe=np.where(r['t'] > 1.0, np.nan, r['xe']))
    out = run_terms(**bad, v_max=6.0, w_max=10.0, max_final_error=1.0)
    assert not out['feasible'] and out['reason'] == 'diverged'
    assert run_cost(out, Weights()) == math.inf


def test_aggregate() -> None:
    """Worst, mean and a quantile over the runs; any infeasible run makes it inf."""
    c = np.array([1.0, 2.0, 3.0, 10.0])
    assert aggregate_runs(c, 'worst') == 10.0
    assert aggregate_runs(c, 'mean') == 4.0
    assert aggregate_runs(c, 0.5) == pytest.approx(2.5)
    assert aggregate_runs(np.append(c, math.inf), 'mean') == math.inf


def test_weights_parse() -> None:
    """NAME=VALUE over the defaults; an unknown term or a negative weight is refused."""
    w = Weights.parse(['chattering=2.5'])
    assert w.values['chattering'] == 2.5
    with pytest.raises(ValueError, match='NAME one of'):
        Weights.parse(['wobble=1'])
    with pytest.raises(ValueError, match='>= 0'):
        Weights.parse(['effort=-1'])


# --- batch --------------------------------------------------------------------------------

def _three_cases(duration: float = 1.0) -> tuple[Case, ...]:
    return (Case('condition2', condition2(), duration), Case('circle', Circle(), duration),
            Case('figure8', FigureEight(), 0.5 * duration))


def test_batch_equals_simulate_per_trajectory() -> None:
    """The evaluator's runs equal one simulate() call per trajectory, to 1e-12."""
    sc = _scenario(_three_cases(), starts=((0.0, 0.0, 0.0), (-0.2, 0.3, 0.4)))
    ev = BatchEvaluator(sc, Weights())
    pop = [ControllerParams(dt=0.01).with_(k1=k) for k in (3.0, 8.0)]
    _, where = ev.evaluate(pop)
    runs, index = ev._runs(pop)
    assert len(where) == len(runs) == 2 * sc.runs_per_candidate
    for j, case in enumerate(sc.cases):
        sel = np.flatnonzero(index == j)
        ref = simulate(case.trajectory, [runs[i] for i in sel], ev.k_case[j] * 0.01, dt=0.01)
        for row, i in enumerate(sel):
            got = ev.run_slice(*where[i], j)
            k = ev.k_case[j]
            assert np.allclose(got['state'], ref.state[row, :k + 1], rtol=0, atol=1e-12)
            assert np.allclose(got['u1'], ref.signals['u1'][row, :k], rtol=0, atol=1e-12)


def test_one_call_multiplexed_equals_per_trajectory() -> None:
    """With the multiplexed trajectory, ONE simulate call gives the per-trajectory runs."""
    sc = _scenario(_three_cases(0.5))
    ev = BatchEvaluator(sc, Weights())
    pop = [ControllerParams(dt=0.01), ControllerParams(dt=0.01).with_(lambda1=4.0)]
    runs, index = ev._runs(pop)
    traj = MultiplexedTrajectory(ev.tables, index, 0.01)
    try:
        with np.errstate(all='ignore'):
            one = simulate(traj, runs, ev.k_steps * 0.01, dt=0.01)
    except (ValueError, TypeError) as exc:
        pytest.skip(f'this core wants a scalar reference at t = 0 ({exc}); the tune falls back '
                    'to one simulate call per trajectory')
    for j, case in enumerate(sc.cases):
        sel = np.flatnonzero(index == j)
        k = ev.k_case[j]
        ref = simulate(case.trajectory, [runs[i] for i in sel], ev.k_steps * 0.01, dt=0.01)
        assert np.allclose(one.state[sel, :k + 1], ref.state[:, :k + 1], rtol=0, atol=1e-12)


def test_terms_rows_equal_run_terms_exactly() -> None:
    """run_terms_rows (all runs of a trajectory at once) gives run_terms' values bit for bit."""
    sc = _scenario(_three_cases(3.0), seeds=(0, 1, 2))
    ev = BatchEvaluator(sc, Weights())
    pop = [ControllerParams(dt=0.01).with_(k1=k, lambda1=lam) for k, lam in
           ((5.0, 2.0), (60.0, 30.0), (0.5, 0.3))]
    results, where = ev.evaluate(pop)
    i = 0
    for c, prm in zip(results, pop):
        for j, _ in enumerate(sc.cases):
            for q in range(sc.runs_per_case):
                want = ev.terms_of(ev.run_slice(*where[i], j), prm)
                got = c.terms[j][q]
                assert got.keys() == want.keys()
                for key, val in want.items():
                    assert got[key] == val or (val != val and got[key] != got[key]), (i, key)
                i += 1
    # a diverged row, a too fast row and a lost row, beside a good one
    t = np.arange(300) * 0.01
    rng = np.random.default_rng(3)
    xe = 0.01 * rng.standard_normal((4, 300))
    ye, the, u1, u2 = (0.01 * rng.standard_normal((4, 300)) for _ in range(4))
    v = np.ones((4, 300))
    sat = rng.integers(0, 64, size=(4, 300))
    xe[1, 100] = np.nan
    v[2, 50] = 7.0
    xe[3, -1] = 3.0
    rows = run_terms_rows(t, xe, ye, the, u1, u2, sat, v, 0.0 * v, 6.0, 10.0, 1.0)
    for r in range(4):
        want = run_terms(t, xe[r], ye[r], the[r], u1[r], u2[r], sat[r], v[r], 0.0 * v[r], 6.0,
                         10.0, 1.0)
        assert rows[r]['feasible'] == want['feasible'] and rows[r]['reason'] == want['reason']
        for key in TERMS:
            assert rows[r][key] == want[key] or (math.isnan(want[key])
                                                 and math.isnan(rows[r][key])), (r, key)
    assert [r['feasible'] for r in rows] == [True, False, False, False]


def test_delays_are_scenarios_like_seeds() -> None:
    """Scenario delays (0, 2): twice the runs, each simulated with its delay, worst over both."""
    sc = Scenario(_three_cases(1.0), (0,), ((0.0, 0.0, 0.0),), DisturbanceParams(), 0.01,
                  delays=(0, 2))
    assert sc.runs_per_candidate == 6 and sc.runs_per_case == 2
    ev = BatchEvaluator(sc, Weights())
    # condition2's 5 m/s start needs the experiment's 2 g limits to be feasible in 1 s
    prm = ControllerParams(dt=0.01, limits=LimitParams.experiment()).with_(k1=30.0,
                                                                           lambda1=15.0)
    (res,), where = ev.evaluate([prm])
    runs, index = ev._runs([prm])
    assert [r.delay_steps for r in runs] == [0, 2] * 3
    for i, run in enumerate(runs):
        j = int(index[i])
        alone = simulate(sc.cases[j].trajectory, [run], ev.k_case[j] * 0.01, dt=0.01)
        got = ev.run_slice(*where[i], j)
        assert np.allclose(got['state'], alone.state[0], rtol=0, atol=1e-12)
    costs = res.costs[0]
    assert costs[1] != costs[0]   # the delay changes the run
    assert res.per_case['condition2'] == max(costs)
    with pytest.raises(ValueError, match='delays'):
        BatchEvaluator(Scenario(_three_cases(1.0), (0,), ((0.0, 0.0, 0.0),),
                                DisturbanceParams(), 0.01, delays=(-1,)), Weights())


def test_dt_mismatch_refused() -> None:
    """ControllerParams.dt must be the simulation step."""
    ev = BatchEvaluator(_scenario(_three_cases(0.2)), Weights())
    with pytest.raises(ValueError, match='differs from the simulation step'):
        ev.evaluate([ControllerParams(dt=0.001)])


def test_objective_orders_gains() -> None:
    """Gains that track worse score worse: k1 = k2 = 0.3 and lambda 0.3 against the defaults."""
    sc = _scenario((Case('circle', Circle(), 6.0),), seeds=(0,),
                   starts=((-0.5, 0.5, 0.3),))
    ev = BatchEvaluator(sc, Weights())
    base = ControllerParams(dt=0.01)
    slow = base.with_(k1=0.3, k2=0.3, lambda1=0.3, lambda2=0.3)
    res, _ = ev.evaluate([base, slow])
    assert res[0].terms[0][0]['transient_position'] < res[1].terms[0][0]['transient_position']


# --- optimiser ----------------------------------------------------------------------------

def test_cma_finds_known_optimum() -> None:
    """The optimiser, through the gain boxes, finds the minimum of a known objective."""
    import cma
    space = build_space('smc', 'proposed', ['k1', 'lambda1', 'l1'])
    target = {'k1': 12.0, 'lambda1': 3.0, 'l1': 1.5}

    def f(u: np.ndarray) -> float:
        g = space.decode(u)
        return sum((math.log(g[n] + 1.0) - math.log(v + 1.0)) ** 2 for n, v in target.items())

    es = cma.CMAEvolutionStrategy([0.5] * 3, 0.2, {'bounds': [0, 1], 'seed': 3, 'popsize': 8,
                                                   'verbose': -9})
    for _ in range(80):
        xs = es.ask()
        es.tell(xs, [f(x) for x in xs])
    got = space.decode(es.result.xbest)
    for n, v in target.items():
        assert got[n] == pytest.approx(v, rel=1e-3), (n, got)


# --- the command --------------------------------------------------------------------------

def _tune_args(out: Path, *extra: str) -> list[str]:
    return ['tune', '--trajectory', 'circle', '--duration', '2', '--seeds', '1',
            '--budget', '10', '--popsize', '4', '--quiet', '--out', str(out), *extra]


def test_tune_outputs_and_yaml_roundtrip(tmp_path: Path) -> None:
    """A small tune writes the three outputs; tuned.yaml loads back into ControllerParams."""
    out = tmp_path / 'out'
    rc = cli_main(_tune_args(out, '--validate', str(VAL / 'val_loop.csv')))
    assert rc == 0
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['search']['evaluations'] == 10
    for key in ('objective_default', 'objective_tuned'):
        assert set(summary[key]) == {'train', 'validation'}
    assert set(summary['train']['trajectories']) == {'circle'}
    assert set(summary['validation']['trajectories']) == {'val_loop'}
    # the search starts from the default gains, so its best is never worse on the train set
    assert summary['objective_tuned']['train'] <= summary['objective_default']['train']
    cfg = load_config(out / 'tuned.yaml')
    for name, val in summary['tuned_params'].items():
        assert getattr(cfg.controller, name) == val, name
    text = (out / 'tuned.yaml').read_text()
    assert text.startswith('# tuned by: smc-tracker tune')
    keys = [ln.split(':')[0].strip() for ln in text.splitlines()
            if ln.startswith('    ') and ':' in ln]
    assert keys == ['controller', 'law', *summary['tuned_params']]
    report = (out / 'report.md').read_text()
    for fig in ('objective_vs_evaluations.png', 'error_vs_chattering.png',
                'xy_before_after.png'):
        assert fig in report and (out / fig).stat().st_size > 1000


def test_tune_with_delays(tmp_path: Path) -> None:
    """--delays 0 2: every candidate at both delays; the summary and report give each apart."""
    out = tmp_path / 'out'
    rc = cli_main(_tune_args(out, '--delays', '0', '2', '--validate', str(VAL / 'val_loop.csv')))
    assert rc == 0
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['delays_steps'] == [0, 2]
    assert '2 actuation delays' in summary['objective']['text']
    for block in ('train', 'validation'):
        for row in summary[block]['trajectories'].values():
            for g in ('default', 'tuned'):
                r = row[g]
                assert r['runs'] == 2 and set(r['by_delay']) == {'0', '2'}
                # worst case over the runs = the worse of the two delays
                assert r['objective'] == max(b['objective'] for b in r['by_delay'].values())
    assert '| circle | 2 |' in (out / 'report.md').read_text()


def test_tune_kanayama_same_budget(tmp_path: Path) -> None:
    """--controller kanayama tunes the Kanayama gains with the same budget."""
    out = tmp_path / 'kan'
    assert cli_main(_tune_args(out, '--controller', 'kanayama')) == 0
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['controller'] == 'kanayama'
    assert set(summary['tuned_params']) == {'kx', 'ky', 'kth', 'kv', 'kw'}
    assert summary['search']['evaluations'] == 10
    assert load_config(out / 'tuned.yaml').controller.controller == 'kanayama'


def test_yaml_values_roundtrip() -> None:
    """Doubles keep a decimal point and read back exactly (tiny, huge and integral values)."""
    import yaml
    for v in (1e-5, 3.0, 0.1, 123456789.0, 2.5e-12, 1e22, 0.30000000000000004):
        text = outputs.format_yaml_value(v)
        back = yaml.safe_load(f'a: {text}')['a']
        assert isinstance(back, float) and back == v, (v, text)


@pytest.mark.parametrize('extra,needle', [
    (['--tune', 'k9'], "unknown parameter to tune 'k9'"),
    (['--tune', 'k1', '--range', 'k1=-1:5'], 'outside the schema range'),
    (['--waypoints', '/nonexistent/path.csv'], 'cannot be read'),
    (['--validate', '/nonexistent/val.csv'], 'cannot be read'),
    (['--budget', '0'], 'at least 1 evaluation'),
    (['--trajectory', 'nowhere'], "unknown trajectory 'nowhere'"),
    (['--weight', 'wobble=1'], 'NAME one of'),
    (['--delays', '0', '-1'], '--delays must be'),
])
def test_bad_input_exit_2_nothing_written(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                          extra: list[str], needle: str) -> None:
    """Bad input: a message naming it, exit 2, no output directory."""
    out = tmp_path / 'never'
    args = _tune_args(out)
    # later options win in argparse: the bad one is appended
    rc = cli_main(args + extra)
    err = capsys.readouterr().err
    assert rc == 2
    assert needle in err, err
    assert not out.exists()


def test_dt_mismatch_with_config(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--dt other than the config's control period is refused (exit 2, nothing written)."""
    out = tmp_path / 'never'
    rc = cli_main(_tune_args(out, '--config', str(ROOT / 'config' / 'smc_tracker.yaml'),
                             '--dt', '0.001'))
    assert rc == 2
    assert 'tune at the rate the controller runs' in capsys.readouterr().err
    assert not out.exists()


def test_ctrl_c_keeps_best_and_writes(tmp_path: Path) -> None:
    """SIGINT during the search: the outputs are written with the best so far, exit 130."""
    out = tmp_path / 'int'
    cmd = [sys.executable, '-m', 'smc_tracker.cli', *_tune_args(out)]
    cmd[cmd.index('--budget') + 1] = '100000'
    cmd.remove('--quiet')
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, cwd=str(ROOT))
    assert proc.stderr is not None
    deadline = time.monotonic() + 120.0
    line = ''
    while time.monotonic() < deadline:   # the first progress line: a batch is done
        line = proc.stderr.readline()
        if line.startswith('tune [') or not line:
            break
    assert line.startswith('tune ['), line
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['search']['interrupted'] is True
    assert 0 < summary['search']['evaluations'] < 100000
    assert 'interrupted' in (out / 'tuned.yaml').read_text()


def test_starts_in_reference_frame() -> None:
    """A start DX,DY,DTH is an offset in the reference's frame at t = 0; the robot at rest."""
    sc = _scenario((Case('condition2', condition2(), 0.2),), seeds=(0,),
                   starts=((1.0, 0.0, 0.0), (0.0, 1.0, 0.5)))
    ev = BatchEvaluator(sc, Weights())
    runs, _ = ev._runs([ControllerParams(dt=0.01)])
    r0 = condition2().sample(0.0)
    c, s = math.cos(r0.theta), math.sin(r0.theta)
    assert runs[0].initial_pose == pytest.approx((r0.x + c, r0.y + s, r0.theta))
    assert runs[1].initial_pose == pytest.approx((r0.x - s, r0.y + c, r0.theta + 0.5))
    assert runs[0].initial_velocity == (0.0, 0.0)


def test_budget_in_seconds(tmp_path: Path) -> None:
    """--budget Ts stops the search after about T seconds (whole batches)."""
    out = tmp_path / 'sec'
    args = _tune_args(out)
    args[args.index('--budget') + 1] = '1s'
    t0 = time.perf_counter()
    assert cli_main(args) == 0
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['search']['budget_seconds'] == 1.0
    assert summary['search']['evaluations'] >= 1
    assert time.perf_counter() - t0 < 60.0


def test_tune_on_recorded_reference(tmp_path: Path) -> None:
    """--bag tunes on the reference recorded in a bag; it matches the trajectory that made it."""
    import bagfactory as bf
    run, _ = bf.simulated_run(duration=2.0, dt=0.01)
    bag = bf.write_bag(tmp_path / 'rec', bf.run_messages(run), 'mcap')
    case = tune_setup.bag_case(str(bag), None)
    for t in (0.0, 0.5, 1.23, 1.9):   # the recorded Condition 2 reference, re-sampled
        got, want = case.trajectory.sample(t), condition2().sample(t)
        assert math.hypot(got.x - want.x, got.y - want.y) < 1e-6, t
    out = tmp_path / 'out'
    args = ['tune', '--bag', str(bag), '--seeds', '1', '--budget', '4', '--popsize', '3',
            '--quiet', '--out', str(out)]
    assert cli_main(args) == 0
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['train_trajectories'] == ['rec']


def test_bad_bag_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A bag that cannot be read: exit 2, the message names it, nothing written."""
    out = tmp_path / 'never'
    rc = cli_main(['tune', '--bag', str(tmp_path / 'nobag'), '--out', str(out)])
    assert rc == 2
    assert 'nobag' in capsys.readouterr().err
    assert not out.exists()


def test_bench_tune_quick(tmp_path: Path) -> None:
    """bench_tune --quick: a tiny tune, its JSON with positive time and throughput."""
    sys.path.insert(0, str(ROOT / 'bench'))
    import bench_tune
    data = bench_tune.run(quick=True, out_dir=tmp_path)
    saved = json.loads((tmp_path / 'tune.json').read_text())
    assert saved['evaluations'] == data['evaluations'] == 8
    assert saved['throughput_robot_steps_per_s'] > 0
    assert saved['batching'] in ('one-call', 'per-trajectory')
    assert saved['goal']['met'] is False   # a quick run never claims the goal


def test_multiplexed_trajectory_rows() -> None:
    """MultiplexedTrajectory.sample(k dt) gives run i the row k of its own case's table."""
    ev = BatchEvaluator(_scenario(_three_cases(0.3)), Weights())
    index = np.array([2, 0, 1, 1])
    traj = MultiplexedTrajectory(ev.tables, index, 0.01)
    assert traj.duration == pytest.approx(ev.k_steps * 0.01)
    for k in (0, 7, ev.k_steps):
        ref = traj.sample(k * 0.01)
        for i, j in enumerate(index):
            assert np.array_equal(np.array([f[i] for f in ref]), ev.tables[j, k])
    case = ev.scenario.cases[1]
    assert np.array_equal(ev.tables[1, 5], np.array(tuple(case.trajectory.sample(0.05))))
