"""smc-tracker run --managed: the lifecycle controller, configured and activated by the run."""

from __future__ import annotations

import json
import os
from pathlib import Path
import subprocess
import sys

import pytest
from ros_helpers import claim_domain, ros_env
from smc_tracker.cli import run as run_graph
from smc_tracker.errors import BadInputError
from smc_tracker.launcher.params import node_overrides

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]


def _start(tmp_path: Path, name: str, domain: int, extra: list[str]) -> subprocess.Popen:
    out = tmp_path / f'{name}.json'
    return subprocess.Popen(
        [sys.executable, '-m', 'smc_tracker.cli', 'run', '--lockstep', '--duration',
         '0.5', '--domain-id', str(domain), '--bag', str(tmp_path / name), '--json', str(out),
         '--quiet', *extra],
        cwd=ROOT, env={**os.environ, **ros_env(domain)}, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True)


def _result(tmp_path: Path, name: str, proc: subprocess.Popen) -> dict[str, object]:
    out, _ = proc.communicate(timeout=240)   # a hang
    assert proc.returncode == 0, out[-4000:]
    return dict(json.loads((tmp_path / f'{name}.json').read_text()))


@pytest.mark.load_tolerant   # two lockstep runs
def test_run_managed_equals_the_plain_run(tmp_path: Path) -> None:
    # side by side, each on its own domain (their start-ups are mostly waits)
    with claim_domain() as d1, claim_domain() as d2:
        procs = {'plain': _start(tmp_path, 'plain', d1, []),
                 'managed': _start(tmp_path, 'managed', d2, ['--managed'])}
        try:
            plain, managed = (_result(tmp_path, n, p) for n, p in procs.items())
        finally:
            for p in procs.values():
                if p.poll() is None:
                    p.kill()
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
