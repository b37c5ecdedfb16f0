"""
smc-tracker run --managed: the lifecycle controller, configured and activated by the run.

The runs are ``smc-tracker run`` in the test's process, their nodes forked
from the zygote (``zygote.run_cli``).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from ros_helpers import claim_domain, ros_env
from smc_tracker.cli import run as run_graph
from smc_tracker.errors import BadInputError
from smc_tracker.launcher.params import node_overrides
import zygote

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]


def _run(tmp_path: Path, name: str, domain: int, extra: list[str]) -> dict[str, object]:
    out = tmp_path / f'{name}.json'
    code, text = zygote.run_cli(
        ['run', '--lockstep', '--duration', '0.5', '--domain-id', str(domain), '--bag',
         str(tmp_path / name), '--json', str(out), '--quiet', *extra],
        ROOT, {**os.environ, **ros_env(domain)})
    assert code == 0, text[-4000:]
    return dict(json.loads(out.read_text()))


@pytest.mark.load_tolerant   # two lockstep runs
def test_run_managed_equals_the_plain_run(tmp_path: Path) -> None:
    with claim_domain() as domain:
        plain = _run(tmp_path, 'plain', domain, [])
        managed = _run(tmp_path, 'managed', domain, ['--managed'])
    assert managed == plain      # lockstep: the same run, step for step
    log = tmp_path / 'managed_logs' / 'smc_controller.log'
    assert 'managed: active' in log.read_text()
    assert 'managed: active' not in (tmp_path / 'plain_logs' / 'smc_controller.log').read_text()


@pytest.mark.load_tolerant   # no node started
def test_managed_is_refused_with_robots() -> None:
    import argparse
    parser = argparse.ArgumentParser()
    run_graph.add_arguments(parser)
    args = parser.parse_args(['--managed', '--robots', '2'])
    with pytest.raises(BadInputError, match='--managed starts one robot'):
        node_overrides(args)
    args = parser.parse_args(['--managed'])
    assert node_overrides(args)['smc_controller']['managed'] is True
