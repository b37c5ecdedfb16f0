"""
``smc-tracker``: inputs beyond the stated bounds exit 2 with a message naming the option.

``simulate --dt`` below the core's smallest step, a ``--duration`` of more
than ``MAX_STEPS`` steps and a ``--waypoints`` file of more than
``MAX_WAYPOINT_ROWS`` rows; the error prefix of ``analyze`` and ``replay``
names the command (they have a ``--command`` option of their own).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from smc_tracker.cli import main as cli
from smc_tracker.cli import simulate as simulate_cmd
from smc_tracker.params import inputs


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str]:
    code = cli.main(list(argv))
    return code, capsys.readouterr().err


@pytest.mark.parametrize('dt', ['1e-9', '0', '-0.01', 'nan', '0.5'])
def test_simulate_dt_out_of_range_exits_2(capsys: pytest.CaptureFixture[str], dt: str) -> None:
    code, err = _run(capsys, 'simulate', '--trajectory', 'circle', f'--dt={dt}')
    assert code == 2
    assert err.startswith('smc-tracker simulate: error: --dt must be in [1e-06, 0.1] [s]'), err
    assert 'Traceback' not in err


def test_simulate_too_many_steps_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    code, err = _run(capsys, 'simulate', '--trajectory', 'circle', '--duration', '1e9')
    assert code == 2
    assert '--duration 1e+09 s at --dt 0.001 s' in err and str(simulate_cmd.MAX_STEPS) in err, err
    # the bound itself is a step count: one step more than it is refused, at any dt
    over = (simulate_cmd.MAX_STEPS + 1) * 0.01
    code, err = _run(capsys, 'simulate', '--trajectory', 'circle', '--dt', '0.01',
                     '--duration', str(over))
    assert code == 2 and 'more than 1000000' in err, err


def test_simulate_waypoint_file_beyond_the_bound_exits_2(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    n = inputs.MAX_WAYPOINT_ROWS + 1
    t = 0.01 * np.arange(n)
    path = tmp_path / 'many.csv'
    np.savetxt(path, np.c_[t, np.cos(t), np.sin(t)], delimiter=',', header='t,x,y',
               comments='', fmt='%.3f')
    assert inputs.csv_rows(str(path)) == n
    code, err = _run(capsys, 'simulate', '--waypoints', str(path))
    assert code == 2
    assert f'has {n} rows, more than {inputs.MAX_WAYPOINT_ROWS}' in err, err


def test_csv_rows_counts_a_last_line_without_newline(tmp_path: Path) -> None:
    path = tmp_path / 'w.csv'
    path.write_text('t,x,y\n0,0,0\n1,1,0')
    assert inputs.csv_rows(str(path)) == 2
    path.write_text('t,x,y\n0,0,0\n1,1,0\n')
    assert inputs.csv_rows(str(path)) == 2
    assert inputs.csv_rows(str(tmp_path / 'missing.csv')) == -1


@pytest.mark.parametrize('command', [['analyze'], ['replay', '--reevaluate']])
def test_error_prefix_names_the_command(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                        command: list[str]) -> None:
    empty = tmp_path / 'not_a_bag'
    empty.mkdir()
    code, err = _run(capsys, command[0], str(empty), *command[1:])
    assert code == 2
    assert err.startswith(f'smc-tracker {command[0]}: error: '), err
    # with the --command option given too
    code, err = _run(capsys, command[0], str(empty), *command[1:], '--command', 'cmd_vel')
    assert code == 2 and err.startswith(f'smc-tracker {command[0]}: error: '), err
