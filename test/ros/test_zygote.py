"""The forked node processes of the DDS tests (test/support/zygote.py) behave as Popen does."""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import time

import pytest
from zygote import ForkedNode

# the fork server preloads rclpy; exit codes and output only (the 0.1 s wait is one-sided:
# the child sleeps 60 s)
pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]

SCRIPT = """
import os, sys, time
print('domain', os.environ.get('ROS_DOMAIN_ID'), 'argv', sys.argv[1:], 'cwd', os.getcwd(),
      'session', os.getsid(0) == os.getpid(), flush=True)
if sys.argv[1] == 'nice':
    print('nice', os.getpriority(os.PRIO_PROCESS, 0), flush=True)
    raise SystemExit(0)
if sys.argv[1] == 'sleep':
    try:
        time.sleep(60)
    except KeyboardInterrupt:
        print('interrupted', flush=True)
        raise SystemExit(0)
raise SystemExit(int(sys.argv[1]))
"""


def test_own_environment_argv_output_session_and_exit_code(tmp_path: Path) -> None:
    script = tmp_path / 'child.py'
    script.write_text(SCRIPT)
    env = {**os.environ, 'ROS_DOMAIN_ID': '117'}
    p = ForkedNode(str(script), ['3', '-x'], env, tmp_path, is_path=True)
    out, _ = p.communicate(timeout=60)
    assert p.returncode == 3
    assert out.strip() == f"domain 117 argv ['3', '-x'] cwd {tmp_path} session True", out


def test_sigint_is_a_keyboard_interrupt_and_kill_gives_minus_9(tmp_path: Path) -> None:
    script = tmp_path / 'child.py'
    script.write_text(SCRIPT)
    log = tmp_path / 'out.log'
    p = ForkedNode(str(script), ['sleep'], dict(os.environ), tmp_path, log, is_path=True)
    end = time.monotonic() + 60
    while 'domain' not in (log.read_text() if log.exists() else '') and time.monotonic() < end:
        time.sleep(0.05)
    assert p.poll() is None
    with pytest.raises(subprocess.TimeoutExpired):
        p.wait(0.1)
    p.send_signal(signal.SIGINT)
    assert p.wait(60) == 0
    assert 'interrupted' in log.read_text()
    q = ForkedNode(str(script), ['sleep'], dict(os.environ), tmp_path, tmp_path / 'q.log',
                   is_path=True)
    q.kill()
    assert q.wait(60) == -signal.SIGKILL


@pytest.mark.parametrize('nice', [10, 0])
def test_the_child_has_the_callers_priority(tmp_path: Path, nice: int) -> None:
    """A forked node runs at its caller's nice, as a Popen child does, not at the server's."""
    script = tmp_path / 'child.py'
    script.write_text(SCRIPT)
    if os.geteuid() != 0:   # the test sets the value back, which needs root
        pytest.skip('setting the nice value back needs root')
    before = os.getpriority(os.PRIO_PROCESS, 0)
    os.setpriority(os.PRIO_PROCESS, 0, nice)
    try:
        p = ForkedNode(str(script), ['nice'], dict(os.environ), tmp_path, is_path=True)
        out, _ = p.communicate(timeout=60)
    finally:
        os.setpriority(os.PRIO_PROCESS, 0, before)
    assert p.returncode == 0, out
    assert out.strip().splitlines()[-1] == f'nice {nice}', out
