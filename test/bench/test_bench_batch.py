"""bench/bench_batch.py: the batch figure, and a candidate backend timed beside numpy."""

from __future__ import annotations

import importlib
import json
from pathlib import Path
import sys

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / 'bench'))
bench_batch = importlib.import_module('bench_batch')


def test_quick_run_with_numpy_as_its_own_candidate(tmp_path: Path) -> None:
    """The numpy simulate as its own candidate: identical results, no keep earned."""
    data = bench_batch.run(quick=True, candidate='smc_tracker.core.simulate:simulate',
                           out_dir=tmp_path)
    saved = json.loads((tmp_path / 'batch.json').read_text())
    assert saved['batch_10000']['runs'] == data['batch_10000']['runs'] == 200
    b = saved['batch_10000']
    assert b['max_abs_diff_recorded_long'] == 0.0
    assert saved['tune_population']['max_abs_diff'] == 0.0
    for clock in ('wall', 'cpu'):
        assert b['numpy'][clock]['end_to_end'] > 0.0 and b['candidate'][clock]['end_to_end'] > 0
        assert b['earns_its_keep'][clock] == {'end_to_end': False, 'loop_only': False,
                                              'marginal': False}
    assert saved['machine']['logical_cpus'] >= 1 and 'load_average_before' in saved


def test_numpy_alone_has_no_ratio(tmp_path: Path) -> None:
    """Without a candidate only numpy is timed."""
    data = bench_batch.run(quick=True, out_dir=tmp_path)
    assert 'candidate' not in data['batch_10000'] and 'ratio' not in data['batch_10000']
    assert 'ratio' not in data['tune_population']


@pytest.mark.parametrize('spec', ['numpy', 'smc_tracker.core.simulate:nope',
                                  'smc_tracker.core.nothing:simulate'])
def test_bad_candidate_is_named(spec: str) -> None:
    """A candidate that is no MODULE:FUNCTION, or does not import: SystemExit naming it."""
    with pytest.raises(SystemExit, match=repr(spec).replace('.', r'\.')):
        bench_batch.load_candidate(spec)
