"""The typed record of one run (``core.records.RunRecord``) and the typed metrics."""

from __future__ import annotations

from dataclasses import FrozenInstanceError
import math

import numpy as np
import pytest

from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.limits import LimitParams
from smc_tracker.core.metrics import METRIC_KEYS, Metrics, metrics_of_run, SEGMENT_KEYS
from smc_tracker.core.records import MissingSignalError, RunRecord
from smc_tracker.core.references import condition1, condition2
from smc_tracker.core.simulate import RunSpec, SIGNALS, simulate, simulate_one

DT = 0.01        # [s]
DURATION = 0.5   # [s]
K = 50           # control steps of DURATION at DT
SPEC = RunSpec(ControllerParams(dt=DT), initial_pose=(-1.0, 0.5, 0.3),
               disturbance=DisturbanceParams(seed=3))


def _sim(backend: str = 'numpy') -> RunRecord:
    return simulate(condition2(), [SPEC], DURATION, backend=backend).run(0)


def _differing_fields(a: RunRecord, b: RunRecord) -> list[str]:
    """Names of the fields (and signals) in which two records differ."""
    out = [name for name in ('t', 'state', 'ref', 'disturbance')
           if not np.array_equal(getattr(a, name), getattr(b, name))]
    if not ((math.isnan(a.diverged_at) and math.isnan(b.diverged_at))
            or a.diverged_at == b.diverged_at):
        out.append('diverged_at')
    if list(a.signals) != list(b.signals):
        out.append('signal names')
    out += [name for name in a.signals if name in b.signals
            and not np.array_equal(a.signal(name), b.signal(name))]
    if a.source != b.source:
        out.append('source')
    return out


def test_simulated_run_shapes() -> None:
    run = _sim()
    assert run.steps == K
    assert run.t.shape == (K + 1,)
    assert run.state.shape == (K + 1, 5)
    assert run.ref.shape == (K + 1, 8)
    assert run.disturbance.shape == (K, 2)
    assert set(run.signals) == set(SIGNALS)
    assert all(run.signal(n).shape == (K,) for n in SIGNALS)
    np.testing.assert_array_equal(run.step_t, run.t[:-1])
    assert np.allclose(run.t, np.arange(K + 1) * DT)
    assert math.isnan(run.diverged_at) and not run.diverged
    assert run.source == 'simulation'
    assert np.any(run.disturbance != 0.0)   # the seeded disturbance is recorded


@pytest.mark.parametrize('backend', ['numpy', 'scalar'])
def test_simresult_run_and_simulate_one_agree(backend: str) -> None:
    a = _sim(backend)
    b = simulate_one(condition2(), SPEC, DURATION, backend=backend)
    assert _differing_fields(a, b) == []
    # the comparison sees a difference where there is one
    moved = RunSpec(SPEC.params, initial_pose=(0.5, 0.0, 0.0), disturbance=SPEC.disturbance)
    other = simulate_one(condition2(), moved, DURATION, backend=backend)
    assert 'state' in _differing_fields(a, other)


def test_batch_row_is_the_run_of_that_spec() -> None:
    other = RunSpec(ControllerParams(dt=DT, k1=7.0), initial_pose=(2.0, -1.0, 0.0))
    res = simulate(condition2(), [other, SPEC], DURATION)
    run = res.run(1)
    np.testing.assert_array_equal(run.state, res.state[1])
    np.testing.assert_array_equal(run.disturbance, res.disturbance[1])
    for name, arr in res.signals.items():
        np.testing.assert_array_equal(run.signal(name), arr[1])
    assert not np.array_equal(run.state, res.run(0).state)


def test_missing_signal_names_it_and_those_present() -> None:
    run = simulate(condition2(), [SPEC], DURATION, signals=['u1', 's1']).run(0)
    assert list(run.signals) == ['u1', 's1']
    with pytest.raises(MissingSignalError) as info:
        run.signal('tau_r')
    assert isinstance(info.value, KeyError)
    assert info.value.name == 'tau_r'
    assert str(info.value) == "the run has no signal 'tau_r'; it has: u1, s1"
    with pytest.raises(KeyError, match="no signal 'xe'; it has: u1, s1"):
        run.signal('xe')
    assert run.has_signal('u1') and not run.has_signal('xe')
    with pytest.raises(MissingSignalError, match="no signal 'xe'"):
        metrics_of_run(run)   # the metrics need xe, ...: the error says which is missing


def test_record_is_frozen_and_read_only() -> None:
    res = simulate(condition2(), [SPEC], DURATION)
    run = res.run(0)
    with pytest.raises(FrozenInstanceError):
        run.t = run.t   # type: ignore[misc]
    for arr in (run.t, run.state, run.ref, run.disturbance, run.signal('u1')):
        with pytest.raises(ValueError, match='read-only'):
            arr[0] = 0.0
    with pytest.raises(TypeError):
        run.signals['u1'] = run.signal('u2')   # type: ignore[index]
    assert res.state.flags.writeable   # the SimResult's own arrays stay writeable
    kept = run.copy()
    assert not np.shares_memory(kept.state, res.state)
    assert _differing_fields(kept, run) == []


def test_only_typed_access() -> None:
    """The dict-era item access (run['t'], 'tau_r' in run) is gone: attributes and signal()."""
    run = _sim()
    for key in ('t', 'state', 'diverged_at', 'xe'):
        with pytest.raises(TypeError):
            run[key]   # type: ignore[index]
    with pytest.raises(TypeError):
        'tau_r' in run   # type: ignore[operator]
    assert not hasattr(run, 'keys') and not hasattr(run, '__getitem__')
    assert repr(run).startswith(f'RunRecord({K} steps, t ({K + 1},), signals [vdot, wdot, ')


def test_bad_shapes_are_refused_naming_the_array() -> None:
    t, st, ref = np.arange(K + 1) * DT, np.zeros((K + 1, 5)), np.zeros((K + 1, 8))
    dist, sig = np.zeros((K, 2)), {'u1': np.zeros(K)}
    RunRecord(t, st, ref, dist, math.nan, sig)                       # simulated: K+1 rows
    RunRecord(t[:K], st[:K], ref[:K], dist, math.nan, sig, 'bag')    # recorded: K rows
    with pytest.raises(ValueError, match='state has shape'):
        RunRecord(t, st[:, :4], ref, dist, math.nan, sig)
    with pytest.raises(ValueError, match='ref has shape'):
        RunRecord(t, st, ref[:K], dist, math.nan, sig)
    with pytest.raises(ValueError, match='t has shape'):
        RunRecord(np.arange(K + 2) * DT, st, ref, dist, math.nan, sig)
    with pytest.raises(ValueError, match='t has shape'):
        RunRecord(np.float64(0.0), st, ref, dist, math.nan, sig)
    with pytest.raises(ValueError, match='disturbance has shape'):
        RunRecord(t, st, ref, np.zeros(K), math.nan, sig)
    with pytest.raises(ValueError, match="signal 'u1' has shape"):
        RunRecord(t, st, ref, dist, math.nan, {'u1': np.zeros(K + 1)})


def test_unrecorded_simulation_has_no_run() -> None:
    res = simulate(condition2(), [SPEC], DURATION, record=False)
    with pytest.raises(ValueError, match='record=True'):
        res.run(0)


def test_diverged_run_record() -> None:
    """The paper's literal sign law without limits diverges: nan from then on, time kept."""
    prm = ControllerParams(controller='smc-paper', law='sign', dt=DT, limits=LimitParams.off())
    with np.errstate(all='ignore'):
        run = simulate_one(condition1(), RunSpec(prm), 8.0)
    assert run.diverged and 1.0 < run.diverged_at < 8.0
    k = int(round(run.diverged_at / DT))
    assert np.all(np.isfinite(run.state[:k + 1])) and np.all(np.isnan(run.state[k + 2:]))
    m = metrics_of_run(run, prm)
    assert m['finite'] is False and m['diverged_at_s'] == run.diverged_at


def test_metrics_keys_typed_in_json_order() -> None:
    assert tuple(Metrics.__annotations__) == METRIC_KEYS + SEGMENT_KEYS
    m = metrics_of_run(_sim(), SPEC.params)
    assert tuple(m) == METRIC_KEYS + SEGMENT_KEYS
