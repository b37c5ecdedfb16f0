"""Options as a user types them, shared through ``parents=``, and the one trajectory factory."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest

from smc_tracker.cli import main as cli, simulate as simulate_cmd
from smc_tracker.core import references as refs
from smc_tracker.errors import BadInputError
from smc_tracker.launcher.params import node_overrides
from smc_tracker.params import defaults, inputs, TRAJECTORIES, trajectory_from

POSE_FORMS = [['--initial-pose', '-1,1,1.0'], ['--initial-pose=-1,1,1.0']]


@pytest.mark.parametrize('form', POSE_FORMS, ids=['space', 'equals'])
def test_simulate_takes_a_negative_initial_pose(form: list[str]) -> None:
    args = cli.build_parser().parse_args(['simulate', '--trajectory', 'circle', *form])
    setup = simulate_cmd.build_setup(args)
    assert setup.spec.initial_pose == (-1.0, 1.0, 1.0)


def test_simulate_negative_pose_runs_end_to_end(capsys: pytest.CaptureFixture[str]) -> None:
    rc = cli.main(['simulate', '--trajectory', 'circle', '--duration', '0.05',
                   '--initial-pose', '-1,-1,-0.5'])
    assert rc == 0
    assert 'rms_position_error_m' in capsys.readouterr().out


@pytest.mark.parametrize('form', POSE_FORMS, ids=['space', 'equals'])
def test_run_sets_the_sim_robot_initial_pose(form: list[str]) -> None:
    args = cli.build_parser().parse_args(['run', *form])
    over = node_overrides(args)['sim_robot']
    assert (over['initial.x'], over['initial.y'], over['initial.theta']) == (-1.0, 1.0, 1.0)
    # and nothing when not given: the config's initial pose stays
    assert 'initial.x' not in node_overrides(cli.build_parser().parse_args(['run']))['sim_robot']


def test_run_refuses_a_bad_initial_pose() -> None:
    args = cli.build_parser().parse_args(['run', '--initial-pose', '1,2'])
    with pytest.raises(BadInputError, match='--initial-pose'):
        node_overrides(args)


def test_negative_lists_in_a_multi_value_option() -> None:
    args = cli.build_parser().parse_args(['tune', '--out', 'x', '--starts', '0,0,0',
                                          '-0.5,0.2,-1'])
    assert args.starts == ['0,0,0', '-0.5,0.2,-1']


@pytest.mark.parametrize('value, expected', [('-1', -1.0), ('-.5', -0.5), ('-2.', -2.0),
                                             ('-1e-3', -1e-3), ('-2.5E+1', -25.0)])
def test_negative_numbers_as_values(value: str, expected: float) -> None:
    args = cli.build_parser().parse_args(['simulate', '--duration', value])
    assert args.duration == expected


def test_an_unknown_option_is_still_an_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.build_parser().parse_args(['simulate', '--intial-pose', '1,1,0'])
    assert exc.value.code == 2
    assert 'unrecognized arguments' in capsys.readouterr().err


def _action(parser: argparse.ArgumentParser, command: str, option: str) -> argparse.Action:
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[command]._option_string_actions[option]


@pytest.mark.parametrize('option, commands', [
    ('--controller', ('simulate', 'run', 'analyze', 'replay')),
    ('--law', ('simulate', 'run', 'analyze', 'replay')),
    ('--odom', ('analyze', 'replay')),
    ('--command', ('analyze', 'replay')),
    ('--trajectory', ('simulate', 'run')),
    ('--waypoints', ('simulate', 'run')),
    ('--initial-pose', ('simulate', 'run')),
])
def test_shared_options_have_one_definition(option: str, commands: tuple[str, ...]) -> None:
    parser = cli.build_parser()
    acts = [_action(parser, c, option) for c in commands]
    assert len({(a.help, tuple(a.choices or ()), a.default) for a in acts}) == 1


def test_add_arguments_alone_still_gives_every_option() -> None:
    p = argparse.ArgumentParser()
    simulate_cmd.add_arguments(p)
    args = p.parse_args(['--trajectory', 'circle', '--controller', 'kanayama',
                         '--initial-pose=0,1,0'])
    assert simulate_cmd.build_setup(args).spec.params.controller == 'kanayama'


OLD = {'condition1': refs.condition1, 'condition2': refs.condition2, 'circle': refs.Circle,
       'figure8': refs.FigureEight, 'arrive': refs.arrive, 'parking': refs.parking}


@pytest.mark.parametrize('name', sorted(OLD))
def test_make_trajectory_is_the_config_factory(name: str) -> None:
    """The references of simulate are trajectory_from's, and the same as before (defaults)."""
    traj = inputs.make_trajectory(name)
    old = OLD[name]()
    ts = np.linspace(0.0, float(old.duration) + 1.0, 57)
    assert math.isclose(traj.duration, old.duration)
    for t in ts:
        assert tuple(traj.sample(float(t))) == tuple(old.sample(float(t)))
    if name not in ('arrive', 'parking'):   # those start at the origin offline
        flat = {**defaults('reference_publisher'), 'trajectory': name}
        same = trajectory_from(flat)
        assert all(tuple(same.sample(float(t))) == tuple(traj.sample(float(t))) for t in ts)


def test_one_list_of_trajectories() -> None:
    assert simulate_cmd.TRAJECTORIES is TRAJECTORIES
