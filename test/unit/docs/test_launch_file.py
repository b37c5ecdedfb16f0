"""
launch/smc_tracker.launch.py through the real launch / launch_ros API.

Where ``launch`` and ``launch_ros`` are installed (a ROS install, or Jazzy's
sources installed beside the package), the file is loaded with launch's own
Python-launch-file loader and its nodes evaluated for given arguments: the
executables, namespaces and parameters ``smc-tracker run`` gives its processes.
Without them the test is skipped (the ROS wheels of the package's ``ros`` extra
do not include launch).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

launch = pytest.importorskip('launch')
pytest.importorskip('launch_ros')

ROOT = Path(__file__).resolve().parents[3]
FILE = ROOT / 'launch' / 'smc_tracker.launch.py'


def _value(ctx: Any, v: Any) -> Any:
    from launch import Substitution
    from launch.utilities import perform_substitutions
    if isinstance(v, (list, tuple)) and v and all(isinstance(x, Substitution) for x in v):
        import yaml   # launch_ros carries a value as its YAML text
        return yaml.safe_load(perform_substitutions(ctx, list(v)))
    return v


def _text(ctx: Any, x: Any) -> str:
    from launch.utilities import perform_substitutions
    return x if isinstance(x, str) else perform_substitutions(ctx, list(x))


def _graph(**args: str) -> list[dict[str, Any]]:
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    from launch.launch_description_sources import get_launch_description_from_python_launch_file
    from launch.utilities import perform_substitutions
    desc = get_launch_description_from_python_launch_file(str(FILE))
    ctx = launch.LaunchContext()
    declared = [e for e in desc.entities if isinstance(e, DeclareLaunchArgument)]
    for d in declared:
        ctx.launch_configurations[d.name] = args.get(d.name, perform_substitutions(
            ctx, d.default_value))
    funcs = [e for e in desc.entities if isinstance(e, OpaqueFunction)]
    assert len(funcs) == 1
    out = []
    for node in funcs[0]._OpaqueFunction__function(ctx):
        params: dict[str, Any] = {}
        files = []
        for p in node._Node__parameters:
            if isinstance(p, dict):
                params.update({perform_substitutions(ctx, list(k)): _value(ctx, v)
                               for k, v in p.items()})
            else:   # a launch_ros ParameterFile
                files.append(str(p.evaluate(ctx)))
        ns = node._Node__node_namespace
        out.append({'package': _text(ctx, node.node_package),
                    'executable': _text(ctx, node.node_executable),
                    'namespace': None if ns is None else _text(ctx, ns),
                    'files': files, 'params': params})
    return out


def test_launch_file_declares_the_run_options() -> None:
    from launch.actions import DeclareLaunchArgument
    from launch.launch_description_sources import get_launch_description_from_python_launch_file
    desc = get_launch_description_from_python_launch_file(str(FILE))
    names = [e.name for e in desc.entities if isinstance(e, DeclareLaunchArgument)]
    assert names == ['namespace', 'params_file', 'robot', 'reference', 'record', 'bag',
                     'managed']


def test_launch_file_nodes_as_smc_tracker_run(tmp_path: Path) -> None:
    cfg = str(ROOT / 'config' / 'smc_tracker.yaml')
    nodes = _graph(namespace='/robot1', params_file=cfg, record='true',
                   bag=str(tmp_path / 'bag'))
    assert [n['executable'] for n in nodes] == ['bag_recorder', 'smc_controller',
                                                'reference_publisher', 'sim_robot']
    assert all(n['package'] == 'smc_tracker' and n['namespace'] == 'robot1'
               and n['files'] == [cfg] for n in nodes)
    assert nodes[0]['params'] == {'bag_path': str(tmp_path / 'bag')}
    assert nodes[1]['params'] == {'managed': False}
    assert nodes[3]['params'] == {'start_subscribers': 3}
    real = _graph(params_file=cfg, robot='none', reference='false', managed='true')
    assert [n['executable'] for n in real] == ['smc_controller']
    assert real[0]['namespace'] is None and real[0]['params'] == {'managed': True}
    with pytest.raises(ValueError, match="launch argument 'robot' must be sim or none"):
        _graph(params_file=cfg, robot='gazebo')
    with pytest.raises(ValueError, match="launch argument 'record' must be true or false"):
        _graph(params_file=cfg, record='yes')


def test_setup_installs_the_launch_file() -> None:
    text = (ROOT / 'setup.py').read_text()
    assert "('share/' + package_name + '/launch', glob('launch/*.launch.py'))" in text
