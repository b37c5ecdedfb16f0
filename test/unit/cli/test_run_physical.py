"""``smc-tracker run --robot physical``: the robot's module and what is refused (no DDS)."""

from __future__ import annotations

import pytest
from smc_tracker.cli import main as cli
from smc_tracker.launcher.graph import ROBOTS


def test_the_physical_robot_plays_the_robot() -> None:
    assert ROBOTS['physical'] == 'smc_tracker.ros.physical_robot_node'
    args = cli.build_parser().parse_args(['run', '--robot', 'physical'])
    assert args.robot == 'physical'
    assert cli.build_parser().parse_args(['run']).robot == 'sim'


def test_physical_with_a_fleet_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(['run', '--robot', 'physical', '--robots', '2']) == 2
    assert '--robot physical is not available with --robots' in capsys.readouterr().err
