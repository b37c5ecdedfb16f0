"""
A second ``--params-file`` is checked as the first one is.

rcl merges the files but keeps an earlier value when a later file gives
another type (a string, ``"true"``, a list for a double), silently. The
controller refuses such a file at start, naming the parameter, the value and
where it came from, exactly as it refuses the same value in the first file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

import pytest
import rclpy
from rclpy.context import Context
from smc_tracker.ros.controller_node import SmcController
from smc_tracker.ros.params import StartupError

pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]

SECTION = '/**/smc_controller:\n  ros__parameters:\n'


@pytest.fixture
def context(ros_domain: int) -> Iterator[Context]:
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        yield ctx
    finally:
        rclpy.shutdown(context=ctx)


def _file(tmp_path: Path, name: str, body: str) -> Path:
    path = tmp_path / name
    path.write_text(SECTION + body)
    return path


def _start(ctx: Context, *files: Path) -> SmcController:
    args = ['--ros-args']
    for f in files:
        args += ['--params-file', str(f)]
    return SmcController(context=ctx, cli_args=args)


def _refusal(ctx: Context, *files: Path) -> str:
    with pytest.raises(StartupError) as info:
        node = _start(ctx, *files)
        node.destroy_node()
    return str(info.value)


@pytest.mark.parametrize('value, shown', [('"abc"', "'abc'"), ('"true"', "'true'"),
                                          ('[1.0, 2.0]', '[1.0, 2.0]')])
def test_a_wrong_type_in_the_second_file_fails_as_in_the_first(
        tmp_path: Path, context: Context, value: str, shown: str) -> None:
    good = _file(tmp_path, 'good.yaml', '    k1: 1.5\n')
    bad = _file(tmp_path, 'bad.yaml', f'    k1: {value}\n')
    first = _refusal(context, bad)
    second = _refusal(context, good, bad)
    for text in (first, second):
        assert "parameter 'k1'" in text and shown in text and 'must be a double' in text, text
    assert str(bad) in second and "'/**/smc_controller'" in second, second
    # the reason is the same words in both
    reason = first.split('invalid parameters: ', 1)[1]
    assert reason in second, (first, second)


def test_a_valid_second_file_overrides_the_first(tmp_path: Path, context: Context) -> None:
    good = _file(tmp_path, 'good.yaml', '    k1: 1.5\n    odom_timeout: 0.5\n')
    later = _file(tmp_path, 'later.yaml', '    k1: 2.5\n    odom_timeout: 2e-1\n')
    node = _start(context, good, later)
    try:
        assert node.pm.flat['k1'] == 2.5
        assert node.pm.flat['odom_timeout'] == pytest.approx(0.2)
    finally:
        node.destroy_node()
