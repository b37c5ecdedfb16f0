"""
The fast tier runs without the ROS 2 Python packages.

``pytest -m "not ros and not slow"`` is run in a subprocess in which every
import of rclpy or of a message package fails (an import hook standing in
for a venv without the ``ros`` extra): it must pass, which proves no test
outside the ``ros`` tier needs them and that the ``ros`` files are left out.
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow  # runs the whole fast tier once more

ROOT = Path(__file__).resolve().parents[1]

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


def test_fast_tier_passes_without_ros(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith('PYTEST_')}
    env['PYTHONPATH'] = str(ROOT) + os.pathsep + env.get('PYTHONPATH', '')
    proc = subprocess.run(
        [sys.executable, '-c', BLOCKER, str(ROOT / 'test'), '-q', '-p', 'no:cacheprovider',
         '-p', 'no:xdist', '-m', 'not ros and not slow', '-W', 'ignore'],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
    tail = proc.stdout[-3000:] + proc.stderr[-2000:]
    assert proc.returncode == 0, tail
    assert ' passed' in tail and 'error' not in tail.splitlines()[-1], tail
