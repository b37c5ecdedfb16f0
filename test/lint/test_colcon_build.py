"""
``colcon build`` of the package in a temporary workspace, then its executables run.

The build uses the source tree in place (``--base-paths <repo>``) with build,
install and log directories in a temporary directory. The installed package
must be in the ament index, have its console scripts under
``lib/smc_tracker`` (where ``ros2 run`` looks) and its config under
``share/smc_tracker/config``; started from the install (``source
install/setup.bash``, nothing from the source tree on the path), a node
comes up and exits cleanly on SIGINT.
"""

from __future__ import annotations

import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

import pytest
from rosbags.rosbag2 import Reader

pytestmark = pytest.mark.slow  # every test here takes more than a few seconds

ROOT = Path(__file__).resolve().parents[2]
EXECUTABLES = ('bag_recorder', 'reference_publisher', 'sim_robot', 'smc-tracker',
               'smc_controller')


@pytest.fixture(scope='module')
def install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    # colcon of this interpreter's environment (the venv need not be activated)
    here = Path(sys.executable).parent / 'colcon'
    colcon = str(here) if here.exists() else shutil.which('colcon')
    assert colcon is not None, 'colcon is a test dependency (colcon-common-extensions)'
    ws = tmp_path_factory.mktemp('ws')
    # the package as a workspace holds it: src/smc_tracker, without the venv, bags, caches
    src = ws / 'src' / 'smc_tracker'
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        '.venv', 'venv', '.git', 'bags', 'build', 'install', 'log', '*.egg-info',
        '__pycache__', '.pytest_cache', '.mypy_cache', '.hypothesis'))
    env = dict(os.environ)
    env.pop('PYTHONPATH', None)
    env['PATH'] = f'{Path(sys.executable).parent}{os.pathsep}{env.get("PATH", "")}'
    proc = subprocess.run(
        [colcon, '--log-base', str(ws / 'log'), 'build', '--base-paths', str(ws / 'src'),
         '--build-base', str(ws / 'build'), '--install-base', str(ws / 'install')],
        cwd=ws, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert 'Finished <<< smc_tracker' in proc.stdout
    return ws / 'install'


def shell_env(domain: int | None = None) -> dict[str, str]:
    """Environment without the source tree on the path (the install must suffice)."""
    env = {k: v for k, v in os.environ.items()
           if k not in ('PYTHONPATH', 'AMENT_PREFIX_PATH', 'COLCON_PREFIX_PATH')}
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_DOMAIN_ID', None)
    if domain is not None:   # a node runs: on the claimed domain
        env['ROS_DOMAIN_ID'] = str(domain)
    env['PYTHONUNBUFFERED'] = '1'
    return env


def test_install_layout(install: Path) -> None:
    pkg = install / 'smc_tracker'
    assert (pkg / 'share/ament_index/resource_index/packages/smc_tracker').is_file()
    assert (pkg / 'share/smc_tracker/package.xml').is_file()
    assert (pkg / 'share/smc_tracker/config/smc_tracker.yaml').is_file()
    for exe in EXECUTABLES:
        path = pkg / 'lib' / 'smc_tracker' / exe
        assert path.is_file(), exe
        assert os.access(path, os.X_OK), exe
    assert (install / 'setup.bash').is_file()


def test_cli_from_install(install: Path, tmp_path: Path) -> None:
    proc = subprocess.run(
        ['bash', '-c', f'source {install}/setup.bash && '
         f'{install}/smc_tracker/lib/smc_tracker/smc-tracker --help && {sys.executable} -c '
         '"import smc_tracker, sys; sys.stdout.write(smc_tracker.__file__)"'],
        cwd=tmp_path, env=shell_env(), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert 'run' in proc.stdout and 'simulate' in proc.stdout
    assert proc.stdout.strip().splitlines()[-1].startswith(str(install))


@pytest.mark.ros
@pytest.mark.load_tolerant   # exit codes and a message recorded: no rate
def test_installed_nodes_start_and_stop(install: Path, tmp_path: Path, ros_domain: int) -> None:
    config = install / 'smc_tracker/share/smc_tracker/config/smc_tracker.yaml'
    bag = tmp_path / 'bag'
    lib = install / 'smc_tracker/lib/smc_tracker'
    nodes = {
        'bag_recorder': f'{lib}/bag_recorder --ros-args --params-file {config} '
                        f'-p bag_path:={bag} -p storage:=sqlite3',
        'sim_robot': f'{lib}/sim_robot --ros-args --params-file {config}',
    }
    procs, logs = {}, {}
    for name, cmd in nodes.items():
        logs[name] = tmp_path / f'{name}.log'
        with open(logs[name], 'w') as out:
            procs[name] = subprocess.Popen(
                ['bash', '-c', f'source {install}/setup.bash && exec {cmd}'], cwd=tmp_path,
                env=shell_env(ros_domain), stdout=out, stderr=subprocess.STDOUT,
                start_new_session=True)
    try:
        ready = {'bag_recorder': 'recording', 'sim_robot': 'sim_robot:'}
        deadline = time.monotonic() + 120.0   # a hang
        while time.monotonic() < deadline:
            if all(ready[n] in logs[n].read_text() for n in nodes):
                break
            assert all(p.poll() is None for p in procs.values()), \
                {n: logs[n].read_text() for n in nodes}
            time.sleep(0.1)
        assert all(ready[n] in logs[n].read_text() for n in nodes), \
            {n: logs[n].read_text() for n in nodes}
        # the robot publishes: a probe hears 20 odometry messages (the recorder, up before
        # the robot, has matched it too; the robot's exit waits for its readers' acks)
        from nav_msgs.msg import Odometry
        from ros_helpers import TestGraph
        with TestGraph(ros_domain) as g:
            g.subscribe('odom', Odometry)
            assert len(g.wait_for_messages('odom', 20, 120.0)) >= 20, 'no odometry'
        for p in procs.values():
            p.send_signal(signal.SIGINT)
        codes = {n: p.wait(60) for n, p in procs.items()}
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
    text = {n: logs[n].read_text() for n in nodes}
    assert codes == {'bag_recorder': 0, 'sim_robot': 0}, text
    assert 'Traceback' not in text['bag_recorder'] + text['sim_robot'], text
    with Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts['/odom'] >= 1, counts
