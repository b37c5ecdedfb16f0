"""
The fast tier is collected without the ROS 2 Python packages.

``pytest -m "not ros and not slow" --collect-only`` is run in a subprocess in
which every import of rclpy or of a message package fails (an import hook
standing in for a venv without the ``ros`` extra): it must collect without an
error, which proves no test module outside the ``ros`` tier imports them and
that the ``ros`` files are left out. The fast tier's tests themselves run once,
in the suite; a test that imports ROS inside its body carries ``ros`` itself.
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[3]

BLOCKER = """
import sys
ROS = ('rclpy', 'rcl_interfaces', 'builtin_interfaces', 'nav_msgs', 'geometry_msgs',
       'std_msgs', 'trajectory_msgs', 'rosgraph_msgs', 'diagnostic_msgs', 'rosidl_runtime_py')
class Blocker:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ROS:
            raise ModuleNotFoundError(f'No module named {name!r} (blocked: no ROS)')
        return None
sys.meta_path.insert(0, Blocker())
import pytest
sys.exit(pytest.main(sys.argv[1:]))
"""


def test_fast_tier_collects_without_ros(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith('PYTEST_')}
    env['PYTHONPATH'] = str(ROOT) + os.pathsep + env.get('PYTHONPATH', '')
    proc = subprocess.run(
        [sys.executable, '-c', BLOCKER, str(ROOT / 'test'), '-q', '-p', 'no:cacheprovider',
         '-p', 'no:xdist', '-m', 'not ros and not slow', '-W', 'ignore', '--collect-only'],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
    tail = proc.stdout[-3000:] + proc.stderr[-2000:]
    assert proc.returncode == 0, tail
    last = tail.splitlines()[-1]
    assert ' tests collected' in last and 'error' not in last, tail
    assert int(last.split('/')[0].split()[0]) > 300, last   # the fast tier, not a remnant


def test_the_policy_modules_import_no_ros() -> None:
    """The output policy and the loop import without rclpy or a message package."""
    blocker = (
        'import sys\n'
        "ROS = ('rclpy', 'rcl_interfaces', 'builtin_interfaces', 'nav_msgs', 'geometry_msgs',\n"
        "       'std_msgs', 'trajectory_msgs', 'rosgraph_msgs', 'diagnostic_msgs')\n"
        'class Blocker:\n'
        '    def find_spec(self, name, path=None, target=None):\n'
        "        if name.split('.')[0] in ROS:\n"
        "            raise ModuleNotFoundError(f'blocked: {name}')\n"
        'sys.meta_path.insert(0, Blocker())\n'
        'import smc_tracker.ros.command_gate, smc_tracker.ros.watchdog\n'
        'import smc_tracker.ros.controller_loop, smc_tracker.ros.loop_reference\n'
        'import smc_tracker.ros.bag_topics, smc_tracker.ros.speed_limit\n'
        'import smc_tracker.ros.topic_watch\n'
        "print('imported', flush=True)\n"
        'import rclpy\n')
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    proc = subprocess.run([sys.executable, '-c', blocker], env=env, capture_output=True,
                          text=True, timeout=120)
    # everything imported; the blocker works (the last import, of rclpy itself, is refused)
    assert proc.stdout == 'imported\n', proc.stderr
    assert proc.returncode == 1 and 'blocked: rclpy' in proc.stderr, proc.stderr
