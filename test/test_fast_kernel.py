"""
The compiled kernel (``core.fast.simulate_fast``, numba) against the numpy path (the reference).

Every state and every recorded signal of ``simulate_fast`` must equal
``simulate(..., backend='numpy')`` to 1e-12 (absolute), with the same nan
pattern, the same non-finite values and the same ``diverged_at``, on batches
covering every feature the kernel supports: ``smc`` with laws (18), (20),
(21) (one law per batch and mixed), ``kanayama``, limits on and off, resting
references (park, hold), a reversing reference, delays 0-2, several seeds,
diverging runs, a batch of at least 512 runs (the RK4 rotation path), the
heading through the quaternion, a reference of arrays (the tune's), a subset
of signals and ``record=False``.

Two comparisons:

- in a subprocess whose numpy has its AVX-512 dispatch off
  (``NPY_DISABLE_CPU_FEATURES=X86_V4``): numpy's float64 exp, arctan2 and
  power are then libm's, the kernel's math, and the two paths must agree on
  the long batches (the parking manoeuvre to its end and beyond, exploding
  runs included; they are bit-identical on this machine);
- in this process, with numpy as it dispatches here (its SIMD exp, arctan2
  and power differ from libm in the last bit on some arguments): short
  batches with the same features, where those last bits are not amplified.

The kernel's tests are skipped only when numba is not installed; the
refusals without numba are tested always.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
import subprocess
import sys
from typing import Any

import numpy as np
import pytest

from smc_tracker.core import fast
from smc_tracker.core.controllers import ControllerParams, LimitParams
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.references import condition2, parking, Reference, SmoothArcs
from smc_tracker.core.simulate import RunSpec, SimResult, simulate

needs_numba = pytest.mark.skipif(not fast.available(),
                                 reason="numba not installed (the 'fast' extra)")
TOL = 1e-12
ROOT = Path(__file__).resolve().parents[1]
LAW_CASES = (('smc', 'sign'), ('smc', 'power'), ('smc', 'proposed'), ('kanayama', 'proposed'))


def rest_reverse(start: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 rest: float = 0.5) -> SmoothArcs:
    """At rest ``rest`` [s], back a quarter arc (0 -> -0.8 -> 0 m/s in 2 s), at rest 0.5 s."""
    k = -math.pi / 4.0
    return SmoothArcs(start, ((rest, 0.0, 0.0, 0.0), (1.0, 0.0, -0.8, k), (1.0, -0.8, 0.0, k),
                              (0.5, 0.0, 0.0, 0.0)))


def feature_runs(traj: Any, dt: float, seeds: tuple[int, ...] = (0, 1),
                 laws: tuple[tuple[str, str], ...] = LAW_CASES) -> list[RunSpec]:
    """Each controller/law x limits on/off x delay 0-2 x seeds, plus two diverging runs."""
    rng = np.random.default_rng(5)
    r0 = traj.sample(0.0)
    runs = []
    for ctrl, law in laws:
        for lim in (LimitParams(), LimitParams.off()):
            for delay in (0, 1, 2):
                for seed in seeds:
                    prm = ControllerParams(controller=ctrl, law=law, limits=lim, dt=dt)
                    # every third start on the reference itself (held at once at rest)
                    off = 0.0 if (delay + seed) % 3 == 0 else 0.3
                    pose = (r0.x + off * rng.normal(), r0.y + off * rng.normal(),
                            r0.theta + off * rng.uniform(-1.5, 1.5))
                    dist = DisturbanceParams(seed=seed, distribution=('gaussian', 'truncated',
                                                                      'uniform')[seed % 3])
                    runs.append(RunSpec(prm, pose, (0.1 * off, 0.0), dist, delay))
    # diverging: an exploding power law and an unstable velocity loop, limits off
    runs.append(RunSpec(ControllerParams(law='power', alpha_power=10.0, k1=1e6, k2=1e6,
                                         limits=LimitParams.off(), dt=dt),
                        (r0.x - 3.0, r0.y + 2.0, 1.0)))
    runs.append(RunSpec(ControllerParams(controller='kanayama', kv=1e4, kw=1e4, rest_kv=1e4,
                                         rest_kw=1e4, limits=LimitParams.off(), dt=dt),
                        (r0.x - 1.0, r0.y + 1.0, 0.5), delay_steps=1))
    return runs


class _Columns:
    """A reference of arrays (N,): run i follows table ``index[i]`` (as the tune's)."""

    def __init__(self, trajs: list[Any], index: np.ndarray, dt: float, k: int) -> None:
        tabs = np.array([[tuple(tr.sample(j * dt)) for j in range(k + 1)] for tr in trajs])
        self._rows = np.ascontiguousarray(np.transpose(tabs[index], (1, 2, 0)))
        self._dt = dt
        self.duration = k * dt

    def sample(self, t: float) -> Reference:
        """Return every run's reference at ``t`` [s] (a multiple of dt)."""
        return Reference(*self._rows[int(round(t / self._dt))])


def cases(long: bool) -> list[tuple[str, Any, list[RunSpec], float, dict[str, Any]]]:
    """Return the batches: (name, trajectory, runs, duration [s], simulate keywords)."""
    dt = 0.01
    out: list[tuple[str, Any, list[RunSpec], float, dict[str, Any]]] = []
    if long:
        tr = parking()
        end = tr.duration + 2.0
        out.append((f'parking manoeuvre, {end:g} s', tr, feature_runs(tr, dt), end, {}))
    # in-process (numpy's SIMD math) the horizons stop before amplification: the
    # limits-off smc runs explode on the reversing arc (from about 0.3 s after it
    # starts), and an explosion or a long chattering run amplifies the last bits
    tr2 = rest_reverse((1.0, -2.0, 0.3), rest=0.5 if long else 0.1)
    short = 3.5 if long else 0.3
    out.append(('rest, reverse, rest', tr2, feature_runs(tr2, dt), short, {}))
    sign_only = feature_runs(tr2, dt, seeds=(2,), laws=(('smc', 'sign'),))[:-2]
    out.append(('one law per batch (sign)', tr2, sign_only, short, {}))
    c2 = condition2()
    r0 = c2.sample(0.0)
    rng = np.random.default_rng(9)
    big = [RunSpec(ControllerParams(law=('sign', 'power', 'proposed')[i % 3]),
                   (r0.x + rng.normal(0.0, 0.3), r0.y + rng.normal(0.0, 0.3),
                    r0.theta + rng.uniform(-0.5, 0.5)),
                   disturbance=DisturbanceParams(seed=i), delay_steps=i % 3)
           for i in range(600)]
    dur = 0.3 if long else 0.1
    out.append(('600 runs (rotation path), quaternion heading', c2, big, dur,
                {'yaw_through_quaternion': True}))
    out.append(('600 runs, record=False', c2, big, dur, {'record': False}))
    out.append(('600 runs, three signals', c2, big, dur, {'signals': ('s1', 'mode', 'u2')}))
    k = 300 if long else 30
    trajs = [c2, tr2, parking()]
    runs_m = feature_runs(tr2, dt, seeds=(3, 4), laws=(('smc', 'proposed'),))[:6]  # limits on
    index = np.arange(len(runs_m)) % len(trajs)
    out.append(('reference of arrays (the tune)', _Columns(trajs, index, dt, k), runs_m,
                k * dt, {'signals': ('xe', 'ye', 'the', 's1', 's2', 'u1', 'u2', 'saturation')}))
    return out


def compare(a: SimResult, b: SimResult) -> dict[str, float]:
    """Return the max |a - b| per array; assert the same nan/inf pattern and diverged_at."""
    assert a.state.shape == b.state.shape and a.signals.keys() == b.signals.keys()
    np.testing.assert_array_equal(a.diverged_at, b.diverged_at)
    np.testing.assert_array_equal(a.ref, b.ref)
    np.testing.assert_array_equal(a.disturbance, b.disturbance)
    out = {}
    for name, x, y in [('state', a.state, b.state),
                       *[(k, a.signals[k], b.signals[k]) for k in a.signals]]:
        fin = np.isfinite(x)
        np.testing.assert_array_equal(fin, np.isfinite(y), err_msg=name)
        np.testing.assert_array_equal(x[~fin], y[~fin], err_msg=name)
        out[name] = float(np.max(np.abs(x[fin] - y[fin]), initial=0.0))
    return out


def coverage(res: SimResult) -> dict[str, int]:
    """Count what a batch exercised: park, hold, reversing steps, diverged runs."""
    if 'mode' not in res.signals or 'direction' not in res.signals:
        return {}
    m, d = res.signals['mode'], res.signals['direction']
    return {'park': int(np.sum(m == 1)), 'hold': int(np.sum(m == 2)),
            'reverse_track': int(np.sum((m == 0) & (d < 0))),
            'reverse_park': int(np.sum((m == 1) & (d < 0))),
            'diverged': int(np.sum(np.isfinite(res.diverged_at)))}


def max_differences(long: bool) -> dict[str, Any]:
    """Run every case both ways; return the max difference and the coverage per case."""
    out: dict[str, Any] = {}
    with np.errstate(all='ignore'):
        for name, traj, runs, dur, kw in cases(long):
            ref = simulate(traj, runs, dur, **kw)
            got = fast.simulate_fast(traj, runs, dur, **kw)
            diffs = compare(ref, got)
            out[name] = {'max_abs_diff': max(diffs.values()), 'worst': max(diffs, key=diffs.get),
                         'runs': len(runs), 'steps': int(round(dur / runs[0].params.dt)),
                         **coverage(ref)}
    return out


def _check_coverage(res: dict[str, Any]) -> None:
    """Check that the batches exercised park, hold, reversing and divergence."""
    for key in ('park', 'hold', 'reverse_track', 'reverse_park', 'diverged'):
        assert sum(r.get(key, 0) for r in res.values()) > 0, key


def _dispatches_avx512() -> bool:
    """Whether this numpy dispatches X86_V4 (AVX-512) code and this CPU runs it."""
    try:
        from numpy._core import _multiarray_umath as umath
    except ImportError:  # numpy 1.x
        from numpy.core import _multiarray_umath as umath  # type: ignore[no-redef]
    return ('X86_V4' in getattr(umath, '__cpu_dispatch__', ())
            and bool(getattr(umath, '__cpu_features__', {}).get('X86_V4')))


@needs_numba
def test_agrees_with_numpy_as_it_dispatches_here() -> None:
    """Short batches, numpy with its SIMD math: every array within 1e-12."""
    res = max_differences(long=False)
    _check_coverage(res)
    worst = {k: r['max_abs_diff'] for k, r in res.items()}
    assert max(worst.values()) <= TOL, res


@needs_numba
@pytest.mark.slow
def test_agrees_with_numpy_on_libm_math_long_runs() -> None:
    """Long batches, numpy's AVX-512 dispatch off (libm exp/arctan2/power): within 1e-12."""
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES='X86_V4', PYTHONPATH=str(ROOT))
    code = ('import json, sys; sys.path.insert(0, "test"); import test_fast_kernel as t; '
            'print(json.dumps(t.max_differences(long=True)))')
    if not _dispatches_avx512():  # then numpy's float64 exp, arctan2, power are libm's
        env.pop('NPY_DISABLE_CPU_FEATURES')
    p = subprocess.run([sys.executable, '-c', code], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=600, check=False)
    assert p.returncode == 0, p.stderr[-3000:]
    res = json.loads(p.stdout.strip().splitlines()[-1])
    _check_coverage(res)
    worst = {k: r['max_abs_diff'] for k, r in res.items()}
    assert max(worst.values()) <= TOL, res


@needs_numba
@pytest.mark.parametrize('controller', ('smc-paper', 'smc-atan'))
def test_refuses_controllers_it_does_not_cover(controller: str) -> None:
    runs = [RunSpec(ControllerParams()), RunSpec(ControllerParams(controller=controller))]
    with pytest.raises(ValueError, match=rf"controller '{controller}' \(runs\[1\]\)"):
        fast.simulate_fast(condition2(), runs, 0.01)


def test_refuses_fields_it_does_not_know(monkeypatch: pytest.MonkeyPatch) -> None:
    """A ControllerParams field the kernel has no row for is refused, named (never ignored)."""
    monkeypatch.setattr(fast, 'PARAM_FIELDS', tuple(f for f in fast.PARAM_FIELDS
                                                    if f != 'rest_switch'))
    with pytest.raises(ValueError, match='ControllerParams field.*rest_switch'):
        fast._refuse_unknown([RunSpec()])


def test_without_numba_it_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(fast, 'numba', None)
    assert not fast.available()
    with pytest.raises(RuntimeError, match=r'smc_tracker\[fast\]'):
        fast.simulate_fast(condition2(), [RunSpec()], 0.01)


def test_simulate_backend_numba_is_the_kernel() -> None:
    """``simulate(..., backend='numba')`` returns what ``simulate_fast`` returns."""
    pytest.importorskip('numba', reason='the fast extra is not installed')
    runs = [RunSpec(ControllerParams(dt=0.01), initial_pose=(0.2, -0.1, 0.3))]
    a = simulate(condition2(), runs, 0.5, backend='numba')
    b = fast.simulate_fast(condition2(), runs, 0.5)
    np.testing.assert_array_equal(a.state, b.state)
    assert a.signals.keys() == b.signals.keys()
    for name in a.signals:
        np.testing.assert_array_equal(a.signals[name], b.signals[name])
