"""
Parameter files under any namespace, and shared (bringup) files (issue 12).

- which sections rcl gives a node is decided by rcl: :func:`section_matches`
  is compared with the overrides rclpy really hands a node;
- ``config/smc_tracker.yaml`` (``/**/NODE`` keys) reaches the controller
  started with ``-r __ns:=/robot1 --params-file``, read back through its
  parameter service over DDS; the same file with bare keys does not (why
  the keys changed);
- a bringup file with a ``/**`` section of foreign keys starts every node; an
  unknown name in a node's own section stops it (exit 2) naming it.

The nodes are forked from the zygote (test/support/zygote.py; ``SMC_TEST_FORK=0``:
the console scripts, fresh interpreters).
"""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys
import tempfile
from typing import Iterator

import pytest
import rclpy
from ros_helpers import claim_domain, CONFIG, REPO, ros_env, stop_node, TestGraph
from smc_tracker.params import defaults, load_config
from smc_tracker.ros.params import (is_wildcard_section, override_sources, params_files,
                                    section_matches)
import zygote

# needs the ROS 2 Python packages (rclpy, messages); DDS only on localhost; parameter values
# read through the services and exit codes only, hang time-outs: load-tolerant
pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]

SECTIONS = ['/**', '/**/n', 'n', '/n', '/robot1/n', '/*/n', '/robot1/*', '/**/*', '/a/b/n',
            '/robot2/n', 'm', '/**/m']
NODES = {'smc_controller': 'smc_tracker.ros.controller_node',
         'sim_robot': 'smc_tracker.ros.robot_node',
         'reference_publisher': 'smc_tracker.ros.reference_node',
         'bag_recorder': 'smc_tracker.ros.recorder_node'}


def _sections_file(path: Path) -> Path:
    text = ''.join(f'{key}:\n  ros__parameters:\n    p{i}: {i}\n'
                   for i, key in enumerate(SECTIONS))
    path.write_text(text)
    return path


def test_section_matches_by_hand() -> None:
    assert section_matches('/**', '/robot1/smc_controller')
    assert section_matches('/**/smc_controller', '/robot1/smc_controller')
    assert section_matches('/**/smc_controller', '/smc_controller')
    assert not section_matches('smc_controller', '/robot1/smc_controller')
    assert section_matches('smc_controller', '/smc_controller')
    assert not section_matches('/**/sim_robot', '/robot1/smc_controller')
    assert is_wildcard_section('/**') and is_wildcard_section('/robot1/*')
    assert not is_wildcard_section('/**/smc_controller') and not is_wildcard_section('x')
    args = ['prog', '--ros-args', '--params-file', 'a.yaml', '-r', '__ns:=/r', '--',
            '--params-file', 'not_ros.yaml', '--ros-args', '--params-file', 'b.yaml']
    assert params_files(args) == [Path('a.yaml'), Path('b.yaml')]


@pytest.mark.ros
@pytest.mark.parametrize('ns', ['', '/robot1', '/a/b', '/robot2'])
def test_section_matching_equals_rcl(tmp_path: Path, ns: str) -> None:
    """The sections override_sources assigns to a node are those rcl gave it."""
    f = _sections_file(tmp_path / 'sections.yaml')
    with claim_domain() as domain:
        ctx = rclpy.Context()
        rclpy.init(args=['x', '--ros-args', '--params-file', str(f)], context=ctx,
                   domain_id=domain)
        try:
            node = rclpy.create_node('n', namespace=ns or None, context=ctx,
                                     start_parameter_services=False, enable_rosout=False)
            from_rcl = set(node._parameter_overrides)
            fqn = node.get_fully_qualified_name()
            node.destroy_node()
        finally:
            rclpy.try_shutdown(context=ctx)
    mine = set(override_sources([f], fqn))
    assert mine == from_rcl, (fqn, sorted(mine ^ from_rcl))
    assert 'p0' in mine            # /** applies everywhere


def test_load_config_reads_wildcard_sections(tmp_path: Path) -> None:
    text = CONFIG.read_text()
    f = tmp_path / 'bringup.yaml'
    f.write_text('/**:\n  ros__parameters:\n    wheel_separation: 0.5\n'
                 "    robot_model: 'diff'\n    use_sim_time: false\n" + text.replace(
                     '    k1: 5.0', '    k1: 7.25'))
    cfg = load_config(f)
    assert cfg.controller.k1 == 7.25
    bad = tmp_path / 'typo.yaml'
    bad.write_text(text.replace('    k1: 5.0', '    k1: 5.0\n    k1x: 1.0'))
    with pytest.raises(ValueError, match="unknown parameter 'k1x'") as exc:
        load_config(bad)
    line = 1 + next(i for i, t in enumerate(bad.read_text().splitlines())
                    if t.startswith('    k1x: 1.0'))
    assert f'{bad}:{line}:' in str(exc.value)


def _start(module: str, domain: int, params_file: Path, ns: str = 'robot1',
           *extra: str) -> subprocess.Popen | zygote.ForkedNode:
    args = ['--ros-args', '-r', f'__ns:=/{ns}', '--params-file', str(params_file), *extra]
    if zygote.enabled():   # its output to a file of its own (read by _output)
        return zygote.ForkedNode(module, args, ros_env(domain), REPO)
    script = Path(sys.executable).parent / {v: k for k, v in NODES.items()}[module]
    cmd = ([str(script)] if script.exists() else [sys.executable, '-m', module])
    # output to a file, not a pipe: a node logging at debug level fills a pipe that is
    # read only at the end, blocks on its next write and stops answering services
    log = tempfile.TemporaryFile(mode='w+')
    proc = subprocess.Popen([*cmd, *args], env=ros_env(domain), stdout=log,
                            stderr=subprocess.STDOUT, text=True, cwd=str(REPO),
                            start_new_session=True)
    proc.log_file = log  # type: ignore[attr-defined]
    return proc


def _output(proc: subprocess.Popen | zygote.ForkedNode, timeout: float | None = None) -> str:
    """Wait for ``proc`` and return everything it wrote."""
    if isinstance(proc, zygote.ForkedNode):
        return proc.communicate(timeout)[0]
    proc.wait(timeout=timeout)
    log = proc.log_file  # type: ignore[attr-defined]
    log.seek(0)
    return str(log.read())


@pytest.fixture
def graph() -> Iterator[TestGraph]:
    with claim_domain() as domain:
        g = TestGraph(domain, 'params_probe')
        try:
            yield g
        finally:
            g.close()


@pytest.mark.ros
def test_namespaced_controller_reads_the_shipped_key_form(tmp_path: Path,
                                                          graph: TestGraph) -> None:
    """``-r __ns:=/robot1 --params-file``: /**/smc_controller keys reach it; bare keys do not."""
    assert defaults('smc_controller')['k1'] == 5.0 and '/**/smc_controller:' in \
        CONFIG.read_text().splitlines()
    text = CONFIG.read_text().replace('    k1: 5.0', '    k1: 7.25')
    shipped = tmp_path / 'shipped_form.yaml'
    shipped.write_text(text)
    bare = tmp_path / 'bare_keys.yaml'
    bare.write_text(text.replace('/**/smc_controller:', 'smc_controller:'))
    domain = graph.context.get_domain_id()
    procs = [_start(NODES['smc_controller'], domain, shipped, 'robot1'),
             _start(NODES['smc_controller'], domain, bare, 'robot2')]
    try:
        got = graph.get_parameters('/robot1/smc_controller', ['k1', 'k2'], timeout=60.0)
        got_bare = graph.get_parameters('/robot2/smc_controller', ['k1'], timeout=60.0)
    finally:
        outs = []
        for p in procs:
            stop_node(p)
            outs.append(_output(p))
    assert got == [7.25, 5.0], outs[0]
    assert got_bare == [5.0], outs[1]   # a bare key does not match /robot2/smc_controller


@pytest.mark.ros
@pytest.mark.slow
def test_bringup_file_with_foreign_keys_starts_every_node(tmp_path: Path,
                                                          graph: TestGraph) -> None:
    """A /** section of foreign keys: ignored (debug line); an own-section typo: exit 2."""
    text = CONFIG.read_text().replace('    k1: 5.0', '    k1: 7.25')
    bringup = tmp_path / 'bringup.yaml'
    bringup.write_text('/**:\n  ros__parameters:\n    wheel_separation: 0.5\n'
                       "    robot_model: 'diff'\n    use_sim_time: false\n" + text)
    domain = graph.context.get_domain_id()
    # debug for the node's own logger only (a global debug level makes rcl and the DDS layer
    # log every event, and a loaded machine then answers the parameter services late)
    procs = {name: _start(mod, domain, bringup, 'robot1', '-p',
                          f'bag_path:={tmp_path / "bag"}', '--log-level',
                          f'robot1.{name}:=debug')
             if name == 'bag_recorder' else _start(mod, domain, bringup, 'robot1',
                                                   '--log-level', f'robot1.{name}:=debug')
             for name, mod in NODES.items()}
    try:
        values = {name: graph.get_parameters(f'/robot1/{name}', ['use_sim_time'],
                                             timeout=60.0) for name in NODES}
        k1 = graph.get_parameters('/robot1/smc_controller', ['k1'], timeout=60.0)
        alive = {name: p.poll() is None for name, p in procs.items()}
    finally:
        outs = {}
        for name, p in procs.items():
            stop_node(p, timeout=10.0)
            outs[name] = _output(p)
    assert alive == dict.fromkeys(NODES, True), outs
    assert values == dict.fromkeys(NODES, [False]), outs
    assert k1 == [7.25]
    for name in NODES:
        assert 'ignored 2 parameters of wildcard sections' in outs[name], outs[name]
        assert 'wheel_separation (/** in' in outs[name], outs[name]
    # a typo in a node's own section stops it, naming the name, the value and the section
    typo = tmp_path / 'typo.yaml'
    typo.write_text(bringup.read_text().replace('    k1: 7.25', '    k1: 7.25\n    kl: 3.0'))
    proc = _start(NODES['smc_controller'], domain, typo, 'robot1')
    try:
        out = _output(proc, timeout=60.0)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 2, out
    assert "unknown parameter 'kl' = 3.0" in out and "section '/**/smc_controller'" in out, out
    rec_typo = tmp_path / 'rec_typo.yaml'
    rec_typo.write_text(bringup.read_text().replace(
        '/**/bag_recorder:\n  ros__parameters:\n',
        '/**/bag_recorder:\n  ros__parameters:\n    storrage: mcap\n'))
    proc = _start(NODES['bag_recorder'], domain, rec_typo, 'robot1')
    out = _output(proc, timeout=60.0)
    assert proc.returncode == 2, out
    assert "unknown parameter 'storrage'" in out, out
