"""The offline commands: ``smc-tracker simulate`` and ``smc-tracker experiment``."""

from __future__ import annotations

import json
import os
from pathlib import Path
import subprocess
import sys

import pytest

from smc_tracker.cli.main import main
from smc_tracker.core.metrics import METRIC_KEYS, SEGMENT_KEYS

ROOT = Path(__file__).resolve().parents[3]
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


def _sim(tmp_path: Path, *extra: str) -> tuple[int, dict]:
    out = tmp_path / 'm.json'
    rc = main(['simulate', *extra, '--json', str(out)])
    return rc, json.loads(out.read_text())


def test_simulate_json_has_exactly_the_metric_keys(tmp_path, capsys):
    rc, m = _sim(tmp_path, '--trajectory', 'condition1', '--duration', '1.0')
    assert rc == 0
    assert list(m) == list(METRIC_KEYS + SEGMENT_KEYS) and m['schema_version'] == 2
    assert m['finite'] is True and m['diverged_at_s'] is None
    # the robot starts 5.83 m from the reference and moves towards it within 1 s
    assert 0.0 < m['final_position_error_m'] < 5.83
    printed = capsys.readouterr().out
    for key in METRIC_KEYS:
        assert key in printed


@pytest.mark.slow
def test_simulate_options_change_the_run(tmp_path):
    """Seed, disturbance switch, controller and initial pose reach the simulation."""
    base = ['--trajectory', 'circle', '--duration', '0.5']
    _, a = _sim(tmp_path, *base, '--seed', '1')
    _, b = _sim(tmp_path, *base, '--seed', '2')
    _, c = _sim(tmp_path, *base, '--no-disturbance', '--initial-pose', '2,0,1.5707963')
    _, c2 = _sim(tmp_path, *base, '--no-disturbance', '--initial-pose', '2,0,1.5707963')
    _, k = _sim(tmp_path, *base, '--no-disturbance', '--initial-pose', '2,0,1.5707963',
                '--controller', 'kanayama')
    assert a['control_effort'] != b['control_effort']
    assert c == c2  # undisturbed runs are deterministic
    # the default start (0, 0, 0) is 2 m from the circle's start; [2, 0, pi/2] is on it
    # (at rest, the reference moving at 1 m/s): the error stays far below 2 m
    assert a['rms_position_error_m'] > 1.0
    assert c['rms_position_error_m'] < 0.2
    assert c['control_effort'] != k['control_effort']


@pytest.mark.slow
def test_diverging_run_reports_finite_false(tmp_path, capsys):
    rc, m = _sim(tmp_path, '--trajectory', 'condition2', '--controller', 'smc-paper',
                 '--limits-off', '--duration', '4.0')
    assert rc == 0
    assert m['finite'] is False
    assert isinstance(m['diverged_at_s'], float) and 0.0 < m['diverged_at_s'] < 4.0
    assert m['last_band_entry_s'] is None and m['settling_time_s'] is None
    assert 'diverged' in capsys.readouterr().out


@pytest.mark.parametrize('args, field', [
    (['--trajectory', 'condition1', '--initial-pose', '1,2'], '--initial-pose'),
    (['--trajectory', 'condition1', '--initial-pose', '1,x,0'], '--initial-pose'),
    (['--trajectory', 'condition1', '--initial-pose', '1,nan,0'], '--initial-pose'),
    (['--trajectory', 'waypoints', '--waypoints', '/nonexistent/wp.csv'], '--waypoints'),
    (['--trajectory', 'waypoints'], '--waypoints'),
    (['--trajectory', 'condition1', '--duration', '-1'], '--duration'),
    (['--trajectory', 'condition1', '--dt', '0'], '--dt'),
    (['--trajectory', 'condition1', '--seed', '-3'], '--seed'),
    (['--trajectory', 'condition1', '--config', '/nonexistent/c.yaml'], '--config'),
    ([], '--trajectory'),
])
def test_bad_input_exits_2_naming_the_field(args, field, capsys):
    rc = main(['simulate', *args, '--duration', '0.1'] if '--duration' not in args
              else ['simulate', *args])
    assert rc == 2
    err = capsys.readouterr().err
    assert field in err
    assert 'Traceback' not in err


def test_bad_waypoint_csv_names_row_and_column(tmp_path, capsys):
    csv = tmp_path / 'wp.csv'
    csv.write_text('t,x,y\n0,0,0\n1,abc,0\n')
    rc = main(['simulate', '--trajectory', 'waypoints', '--waypoints', str(csv),
               '--duration', '0.1'])
    assert rc == 2
    err = capsys.readouterr().err
    assert '--waypoints' in err and 'row 3' in err and "'x'" in err


def test_config_file_with_command_line_overrides(tmp_path):
    cfg = ROOT / 'config' / 'smc_tracker.yaml'
    if not cfg.is_file():
        pytest.fail('config/smc_tracker.yaml is missing')
    _, from_file = _sim(tmp_path, '--config', str(cfg), '--duration', '0.5', '--no-disturbance')
    _, same = _sim(tmp_path, '--config', str(cfg), '--duration', '0.5', '--no-disturbance',
                   '--trajectory', 'condition2', '--dt', '0.01')
    _, other = _sim(tmp_path, '--config', str(cfg), '--duration', '0.5', '--no-disturbance',
                    '--controller', 'kanayama')
    assert list(from_file) == list(METRIC_KEYS + SEGMENT_KEYS)
    assert from_file == same  # the shipped file: condition2, smc, dt = 10 ms
    assert other['control_effort'] != from_file['control_effort']


def test_bad_config_value_exits_2(tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('smc_controller:\n  ros__parameters:\n    k1: -1.0\n')
    rc = main(['simulate', '--config', str(bad), '--duration', '0.1'])
    assert rc == 2
    err = capsys.readouterr().err
    assert '--config' in err and 'k1' in err


@pytest.mark.slow
def test_plot_writes_png_files(tmp_path):
    out = tmp_path / 'fig'
    csv = tmp_path / 'wp.csv'
    csv.write_text('t,x,y\n0,0,0\n1,1,0\n2,2,1\n')
    rc = main(['simulate', '--trajectory', 'waypoints', '--waypoints', str(csv),
               '--duration', '0.3', '--plot', str(out)])
    assert rc == 0
    pngs = sorted(out.glob('*.png'))
    assert [p.name for p in pngs] == ['controls.png', 'errors.png', 'surfaces.png', 'xy.png']
    for p in pngs:
        data = p.read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 5000


def test_subprocess_bad_pose_exit_code_and_stderr():
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    proc = subprocess.run([sys.executable, '-m', 'smc_tracker.cli', 'simulate',
                           '--trajectory', 'condition1', '--initial-pose', 'oops'],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 2
    assert '--initial-pose' in proc.stderr and 'Traceback' not in proc.stderr


@pytest.mark.slow
def test_experiment_tiny_writes_tables_and_figures(tmp_path):
    out = tmp_path / 'exp'
    rc = main(['experiment', '--out', str(out), '--seeds', '2', '--test-duration', '0.3'])
    assert rc == 0
    text = (out / 'experiment.md').read_text()
    assert '--seeds 2' in text and 'git commit' in text
    for key in METRIC_KEYS:
        assert key in text
    for section in ('Condition 1 (reference at rest), limits off',
                    'Condition 2 (complicated line), default limits',
                    "The paper's claims beside the same quantities measured here"):
        assert section in text
    for label in ('(18) sign', '(20) power', 'lambda=1 (paper)', 'smc-paper', 'kanayama',
                  'smc-atan'):
        assert label in text
    # every table row over 2 seeds has the 2/2 finite count of the 'finite' column
    # (2 conditions x 2 limit settings x 2 disturbances x 2 tables)
    rows = [ln for ln in text.splitlines() if ln.startswith('| smc, (21) proposed, lambda=2 |')]
    assert len(rows) == 16 and any('| 2/2 |' in r for r in rows)
    figs = sorted((out / 'figures').glob('*.png'))
    assert len(figs) >= 9
    for fig in figs:
        assert fig.read_bytes().startswith(PNG_MAGIC)
        assert f'figures/{fig.name}' in text


def test_experiment_rejects_bad_seeds(tmp_path, capsys):
    rc = main(['experiment', '--out', str(tmp_path), '--seeds', '0'])
    assert rc == 2
    assert '--seeds' in capsys.readouterr().err


def test_shipped_yaml_comments_are_the_whole_schema_descriptions():
    """config/smc_tracker.yaml's comments are generated (none cut off mid-sentence)."""
    from docgen import comment_of, render_yaml, unset_comment
    text = (ROOT / 'config' / 'smc_tracker.yaml').read_text()
    assert render_yaml(text) == text, (
        'config/smc_tracker.yaml comments are stale: run python test/support/docgen.py '
        '--yaml config/smc_tracker.yaml')
    assert '# offset P of (21), 0 < P < 1' in text
    assert max(len(line) for line in text.splitlines()) <= 99
    # a cut comment is replaced, its value and the hand-written notes are kept
    cut = ('/**/smc_controller:\n  ros__parameters:\n    # a note\n'
           '    p: 0.25  # offset P of\n    law: sign  # reaching law: sign\n')
    fixed = render_yaml(cut)
    unset = ''.join(f'{line}\n' for line in unset_comment('smc_controller', {'p', 'law'}))
    assert fixed == ('/**/smc_controller:\n  ros__parameters:\n' + unset + '    # a note\n'
                     f'    p: 0.25  # {comment_of("smc_controller", "p")}\n'
                     f'    law: sign  # {comment_of("smc_controller", "law")}\n')
    assert render_yaml(fixed) == fixed
