"""``smc-paper`` is the paper's law with lambda = 1 wherever it is selected; a given value wins."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from smc_tracker.cli.simulate import add_arguments, build_setup
from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.limits import LimitParams
from smc_tracker.experiment import cases as ex
from smc_tracker.params import controller_defaults, load_config, validate_flat

ROOT = Path(__file__).resolve().parents[3]
CONFIG = ROOT / 'config' / 'smc_tracker.yaml'


def _args(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    add_arguments(p)
    return p.parse_args(list(argv))


def test_controller_defaults() -> None:
    assert controller_defaults('smc-paper') == {'lambda1': 1.0, 'lambda2': 1.0}
    # back to smc: its own default, unless given
    assert controller_defaults('smc') == {'lambda1': ControllerParams().lambda1,
                                          'lambda2': ControllerParams().lambda2}
    assert controller_defaults('smc-paper', ('lambda1',)) == {'lambda2': 1.0}
    with pytest.raises(ValueError, match="controller must be one of .*'nope'"):
        controller_defaults('nope')


def test_parameter_sets_of_the_nodes() -> None:
    flat = validate_flat('smc_controller', {'controller': 'smc-paper'})
    assert (flat['lambda1'], flat['lambda2']) == (1.0, 1.0)
    flat = validate_flat('smc_controller', {'controller': 'smc-paper', 'lambda2': 3.0})
    assert (flat['lambda1'], flat['lambda2']) == (1.0, 3.0)
    flat = validate_flat('smc_controller', {})
    assert flat['lambda1'] == ControllerParams().lambda1 == 2.0


def test_yaml_file(tmp_path: Path) -> None:
    text = CONFIG.read_text()
    assert 'lambda1:' not in text   # left to the controller's default
    paper = tmp_path / 'p.yaml'
    paper.write_text(text.replace("controller: 'smc'", "controller: 'smc-paper'", 1))
    assert load_config(paper).controller.lambda1 == 1.0
    given = tmp_path / 'g.yaml'
    given.write_text(text.replace("controller: 'smc'", "controller: 'smc-paper'\n    lambda1: 3.0",
                                  1))
    cfg = load_config(given)
    assert (cfg.controller.lambda1, cfg.controller.lambda2) == (3.0, 1.0)
    assert 'lambda1' in cfg.explicit['smc_controller']


def test_simulate_command_line(tmp_path: Path) -> None:
    s = build_setup(_args('--trajectory', 'condition2', '--controller', 'smc-paper'))
    assert s.spec.params.lambda1 == 1.0 and 'lambda=1' in s.label()
    assert build_setup(_args('--trajectory', 'condition2')).spec.params.lambda1 == 2.0
    given = tmp_path / 'g.yaml'
    given.write_text(CONFIG.read_text().replace("controller: 'smc'",
                                                "controller: 'smc'\n    lambda1: 3.0", 1))
    s = build_setup(_args('--config', str(given), '--controller', 'smc-paper'))
    assert (s.spec.params.lambda1, s.spec.params.lambda2) == (3.0, 1.0)


def test_experiment_cases() -> None:
    by = {c.key: c.params(LimitParams(), 0.001) for c in ex.CASES}
    for key in ('paper-sign', 'paper-power', 'paper-proposed', 'smc-proposed-lam1'):
        assert by[key].lambda1 == by[key].lambda2 == 1.0, key
    for key in ('smc-sign', 'smc-power', 'smc-proposed', 'smc-atan'):
        assert by[key].lambda1 == 2.0, key
