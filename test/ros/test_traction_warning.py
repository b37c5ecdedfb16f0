"""At start the controller node warns in one line, naming the parameters, beyond traction."""

from __future__ import annotations

from pathlib import Path
import time

import pytest
from ros_helpers import CONFIG, start_node, stop_node

pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]   # a start-up log line

CONTROLLER = 'smc_tracker.ros.controller_node'


def _start_log(domain: int, tmp: Path, name: str, **params: float) -> str:
    log = tmp / f'{name}.log'
    proc = start_node(CONTROLLER, CONFIG, domain, extra_params=params, log_path=log)
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:   # a causal wait: the start-up line is logged
            if log.exists() and 'idle: no command' in log.read_text():
                break
            time.sleep(0.1)
    finally:
        stop_node(proc)
    return log.read_text()


def test_traction_warning_at_start(ros_domain: int, tmp_path: Path) -> None:
    text = _start_log(ros_domain, tmp_path, 'beyond', **{'limits.tau_max': 10.0,
                                                         'limits.vdot_max': 20.0})
    assert 'idle: no command' in text, text
    lines = [ln for ln in text.splitlines() if 'traction' in ln]
    assert len(lines) == 1, text
    line = lines[0]
    assert 'WARN' in line
    for name in ('limits.tau_max = 10 N m', 'limits.vdot_max = 20 m/s^2', 'robot.mass',
                 'robot.mu'):
        assert name in line, line
    assert 'limits.wdot_max' not in line   # 40 rad/s^2 is within 52.3
    quiet = _start_log(ros_domain, tmp_path, 'within')
    assert 'idle: no command' in quiet, quiet
    assert 'traction' not in quiet
