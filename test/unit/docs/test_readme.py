"""
The README: a user's page (at most 12 KB) whose commands are the ones the package runs.

- the two fresh-machine commands stand in it, the test one exactly as
  ``.ci/run`` runs it;
- the files it names for a robot exist (the narrative test checks every cited
  file; here the ones a user starts from).
"""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
README = ROOT / 'README.md'
LIMIT = 12 * 1024   # [bytes]
SETUP = ("python3.11 -m venv .venv && .venv/bin/pip install -e '.[ros,test]' && "
         '.venv/bin/smc-tracker run')


def test_readme_fits_in_12_kb() -> None:
    size = len(README.read_bytes())
    assert size <= LIMIT, f'README.md is {size} bytes; reference text goes to docs/'


def test_the_fresh_machine_commands_are_the_ones_ci_runs() -> None:
    text = README.read_text()
    ci = (ROOT / '.ci' / 'run').read_text().splitlines()
    test_command = next(line for line in ci if line.startswith('python3.11 -m venv'))
    assert f'\n{SETUP}\n' in text
    assert f'\n{test_command}\n' in text


def test_the_robot_section_names_what_a_user_needs() -> None:
    text = README.read_text()
    for needed in ('config/robot_minimal.yaml', 'output_mode: cmd_vel', 'output_mode: torque',
                   '-r odom:=', '-r cmd_vel:=', 'active_trajectory', 'ros2 bag record',
                   'smc-tracker analyze', '--reevaluate', '--rt-priority',
                   'AMENT_PREFIX_PATH', 'docs/parameters.md', 'docs/faults.md'):
        assert needed in text, needed
    assert (ROOT / 'config' / 'robot_minimal.yaml').is_file()
