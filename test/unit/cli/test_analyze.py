"""``smc-tracker analyze``: the command line over synthetic bags of real simulated runs."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
import shutil
import subprocess
import sys
from typing import Any

import bagfactory as bf
import pytest

from smc_tracker.analysis.metrics_text import json_metrics
from smc_tracker.cli.main import main as cli_main
from smc_tracker.core.metrics import METRIC_KEYS, metrics_of_run, SEGMENT_KEYS

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope='module')
def law_bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, dict[str, Any]]]:
    """Return bags of Condition 2 under the three reaching laws (sqlite3, MCAP, sqlite3)."""
    d = tmp_path_factory.mktemp('laws')
    out = {}
    for law, storage in (('sign', 'sqlite3'), ('power', 'mcap'), ('proposed', 'sqlite3')):
        run, _ = bf.simulated_run(law=law, duration=1.5, dt=0.005)
        out[law] = (bf.write_bag(d / f'run_{law}', bf.run_messages(run), storage), run)
    return out


def _same(a: Any, b: Any) -> bool:
    if a is None or b is None or isinstance(a, bool):
        return a == b
    return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-9)


def test_json_of_one_bag_is_the_simulate_json(law_bags: dict[str, Any], tmp_path: Path) -> None:
    bag, run = law_bags['proposed']
    out = tmp_path / 'm.json'
    assert cli_main(['analyze', str(bag), '--json', str(out)]) == 0
    got = json.loads(out.read_text())
    want = json_metrics(metrics_of_run(run))
    assert list(got) == list(METRIC_KEYS + SEGMENT_KEYS)
    for k in METRIC_KEYS:
        assert _same(got[k], want[k]), (k, got[k], want[k])


@pytest.mark.slow
def test_side_by_side_and_plots(law_bags: dict[str, Any], tmp_path: Path,
                                capsys: pytest.CaptureFixture) -> None:
    bags = [str(law_bags[law][0]) for law in ('sign', 'power', 'proposed')]
    rc = cli_main(['analyze', *bags, '--json', str(tmp_path / 'all.json'),
                   '--plot', str(tmp_path / 'fig'), '--report', str(tmp_path / 'r.md')])
    assert rc == 0
    text = capsys.readouterr().out
    header = next(line for line in text.splitlines() if 'run_sign' in line and 'run_power' in line)
    assert header.index('run_sign') < header.index('run_power') < header.index('run_proposed')
    data = json.loads((tmp_path / 'all.json').read_text())
    assert list(data) == ['run_sign', 'run_power', 'run_proposed']
    for law in ('sign', 'power', 'proposed'):
        want = json_metrics(metrics_of_run(law_bags[law][1]))
        for k in METRIC_KEYS:
            assert _same(data[f'run_{law}'][k], want[k]), (law, k)
    # the laws really differ: the sign law's command varies far more than the proposed one's
    # (1.5 s of Condition 2 with limits: no law reaches the surface, so no chattering RMS)
    assert data['run_sign']['u_total_variation_per_s'] > \
        2 * data['run_proposed']['u_total_variation_per_s']
    for name in ('xy', 'errors', 'surfaces', 'controls'):
        png = tmp_path / 'fig' / f'{name}.png'
        assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 10_000
    report = (tmp_path / 'r.md').read_text()
    rows = [line for line in report.splitlines() if line.startswith('| run_')]
    assert len(rows) == 3
    assert '| sign |' in rows[0] and '6.8 s' in rows[0]
    assert f'{data["run_power"]["u_total_variation_per_s"]:.6g}' in rows[1]


def test_renamed_topics_by_option(law_bags: dict[str, Any], tmp_path: Path) -> None:
    _, run = law_bags['power']
    names = {'odom': '/robot/pose_estimate', 'reference': '/plan/setpoint',
             'controller_state': '/diag/ctrl', 'wheel_torques': '/robot/tau'}
    bag = bf.write_bag(tmp_path / 'real', bf.run_messages(run, names) + bf.extra_messages(1.5),
                       'mcap')
    out = tmp_path / 'm.json'
    assert cli_main(['analyze', str(bag), '--odom', 'pose_estimate', '--reference', 'setpoint',
                     '--command', 'tau', '--state', '/diag/ctrl', '--json', str(out)]) == 0
    got = json.loads(out.read_text())
    want = json_metrics(metrics_of_run(run))
    for k in METRIC_KEYS:
        assert _same(got[k], want[k]), k
    # without the options the default names are not found: exit code 2, topics listed
    assert cli_main(['analyze', str(bag)]) == 2


def test_missing_odom_exit_code_and_topics(law_bags: dict[str, Any], tmp_path: Path,
                                           capsys: pytest.CaptureFixture) -> None:
    _, run = law_bags['sign']
    msgs = [m for m in bf.run_messages(run) if m[0] != '/odom']
    bag = bf.write_bag(tmp_path / 'noodom', msgs, 'mcap')
    assert cli_main(['analyze', str(bag)]) == 2
    err = capsys.readouterr().err
    assert 'no odometry topic' in err and '/reference' in err and '/wheel_torques' in err
    assert 'Traceback' not in err


@pytest.mark.slow
@pytest.mark.parametrize('storage', ['sqlite3', 'mcap'])
def test_truncated_bag_cli_no_traceback(law_bags: dict[str, Any], tmp_path: Path,
                                        storage: str) -> None:
    src = law_bags['sign' if storage == 'sqlite3' else 'power'][0]
    bag = tmp_path / 'cut'
    shutil.copytree(src, bag)
    bf.truncate(bag, 0.5)
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    proc = subprocess.run([sys.executable, '-m', 'smc_tracker.cli', 'analyze', str(bag)],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 2
    assert 'Traceback' not in proc.stderr
    assert 'truncated or corrupt' in proc.stderr
    assert 'what could be read' in proc.stderr and 'messages could be read' in proc.stderr
    # --salvage analyzes the part that could be read
    proc = subprocess.run([sys.executable, '-m', 'smc_tracker.cli', 'analyze', str(bag),
                           '--salvage'], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert 'rms_position_error_m' in proc.stdout


def test_recompute_when_no_controller_state(law_bags: dict[str, Any], tmp_path: Path) -> None:
    _, run = law_bags['sign']
    bag = bf.write_bag(tmp_path / 'nostate', bf.run_messages(run, state=False), 'sqlite3')
    out = tmp_path / 'm.json'
    assert cli_main(['analyze', str(bag), '--law', 'sign', '--json', str(out)]) == 0
    got = json.loads(out.read_text())
    want = json_metrics(metrics_of_run(run))
    for k in METRIC_KEYS:
        assert _same(got[k], want[k]), k
