"""
The shipped parameter files: they load, their comments are generated, and they say what they hold.

- ``config/robot_minimal.yaml`` (the parameters to set on a real robot in
  velocity mode) loads offline with exactly the values it names, and the run
  it describes tracks its circle on the simulated robot within its limits;
- under each ``ros__parameters`` line of both files, the generated list of
  parameters the section does not set is exactly the schema's other names.
"""

from __future__ import annotations

import json
from pathlib import Path
import re

from docgen import render_yaml, unset_comment
from smc_tracker.cli.main import main
from smc_tracker.params import load_config, SCHEMAS
import yaml

ROOT = Path(__file__).resolve().parents[3]
MINIMAL = ROOT / 'config' / 'robot_minimal.yaml'
FILES = [ROOT / 'config' / 'smc_tracker.yaml', MINIMAL]
UNSET = re.compile(r'^    # not set here \(their defaults: docs/parameters.md\): (.*)$')


def _sections(path: Path) -> dict[str, dict]:
    data = yaml.safe_load(path.read_text())
    return {key.rsplit('/', 1)[-1]: block['ros__parameters'] for key, block in data.items()}


def _unset_lists(path: Path) -> dict[str, list[str]]:
    """Return the generated 'not set here' names of each section, as written in the file."""
    out: dict[str, list[str]] = {}
    node = ''
    lines = path.read_text().splitlines()
    for i, line in enumerate(lines):
        sec = re.match(r'^(/\S*/)?(\w+):\s*$', line)
        if sec:
            node = sec.group(2)
        m = UNSET.match(line)
        if m:
            text = m.group(1)
            for more in lines[i + 1:]:
                if not more.startswith('    #   '):
                    break
                text += ' ' + more[len('    #   '):]
            out[node] = [n.strip() for n in text.split(',')]
    return out


def test_shipped_files_are_in_step_with_the_schema() -> None:
    for path in FILES:
        text = path.read_text()
        assert render_yaml(text) == text, (
            f'{path.name} comments are stale: run python test/support/docgen.py '
            f'--yaml config/{path.name}')


def test_each_section_names_exactly_the_parameters_it_does_not_set() -> None:
    for path in FILES:
        sections = _sections(path)
        unset = _unset_lists(path)
        for node, given in sections.items():
            names = [s.name for s in SCHEMAS[node]]
            set_here = {n for n in given if n != 'use_sim_time'}
            assert set_here <= set(names), (path.name, node, set_here - set(names))
            listed = unset.get(node, [])
            assert sorted(listed) == sorted(set(names) - set_here), (path.name, node)
            assert not set_here & set(listed), (path.name, node)


def test_a_parameter_added_to_the_schema_makes_the_list_stale() -> None:
    text = MINIMAL.read_text()
    stale = text.replace('    circle.duration: 20.0', '    # circle.duration: 20.0', 1)
    assert stale != text
    fixed = render_yaml(stale)
    assert fixed != stale
    assert 'circle.duration' in ''.join(unset_comment('reference_publisher',
                                                      {'trajectory', 'dt'}))


def test_robot_minimal_loads_with_the_values_it_names() -> None:
    cfg = load_config(MINIMAL)
    assert cfg.output_mode == 'cmd_vel' and cfg.cmd_vel_type == 'stamped'
    assert cfg.input_mode == 'velocity'
    assert cfg.trajectory_name == 'circle'
    assert cfg.dt == 0.02 and cfg.reference_dt == 0.02 and cfg.robot_dt == 0.02
    given = _sections(MINIMAL)
    for node, values in given.items():
        for name, value in values.items():
            assert cfg.params[node][name] == value, (node, name)
    ctl = given['smc_controller']
    assert (ctl['limits.v_max'], ctl['limits.w_max']) == (0.5, 1.5)
    assert ctl['at_end'] == 'stop' and ctl['trigger'] == 'odom'


def test_robot_minimal_tracks_its_circle_on_the_simulated_robot(tmp_path: Path) -> None:
    """The file as shipped: the reference starts at the robot (0, 0, 0) and is tracked."""
    out = tmp_path / 'm.json'
    assert main(['simulate', '--config', str(MINIMAL), '--json', str(out)]) == 0
    m = json.loads(out.read_text())
    assert m['finite'] is True and m['control_period_s'] == 0.02
    # a 1 m circle at 0.3 m/s from the robot's own pose: no reaching phase to speak of
    assert m['reaching_time_first_entry_s'] is not None
    assert m['reaching_time_first_entry_s'] < 0.5
    assert m['steady_rms_position_error_m'] < 0.01
    assert m['final_position_error_m'] < 0.01
