"""
Evaluate many candidate gains in one batch of the numpy simulator.

A population of P candidates on J trajectories, S disturbance seeds, T
starts and D actuation delays is P x J x S x T x D runs, simulated by ONE call of
:func:`smc_tracker.core.simulate.simulate`: the runs that follow different
trajectories share the call through a *multiplexed* trajectory whose
``sample(t)`` returns a :class:`~smc_tracker.core.references.Reference` of
arrays, one element per run (the controller and the simulator are written
elementwise, so a reference array is what a per-run reference is; a test
checks the batch against one ``simulate`` call per trajectory to 1e-12).
Every run lasts the longest trajectory; a run is measured over its own
trajectory's duration only.

Starts are offsets ``(dx, dy, dtheta)`` [m, m, rad] from the reference pose at
t = 0, in the reference's frame (dx ahead, dy to the left); the robot starts
at rest. Delays are actuation delays in whole control periods
(``RunSpec.delay_steps``): like the seeds, extra scenarios of every
candidate, combined by the same robust aggregate.

The runs' terms are measured a trajectory at a time over all its runs
(:func:`~smc_tracker.tuning.objective.run_terms_rows`), and simulate records
only the signals the terms and metrics read (:data:`RECORDED`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
import time
from typing import Any, Sequence

import numpy as np

from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.metrics import compute_metrics
from smc_tracker.core.references import Reference, Trajectory
from smc_tracker.core.simulate import RunSpec, SimResult, simulate
from smc_tracker.errors import BadConfigError
from smc_tracker.tuning.objective import (aggregate_runs, run_cost, run_terms, run_terms_rows,
                                          Weights)

__all__ = ['Case', 'Scenario', 'CandidateResult', 'BatchEvaluator', 'MultiplexedTrajectory',
           'RECORDED']

# the controller signals the terms (run_terms) and the metrics (compute_metrics) read
RECORDED = ('xe', 'ye', 'the', 's1', 's2', 'u1', 'u2', 'saturation')


@dataclass(frozen=True)
class Case:
    """One trajectory of a tune (training or validation)."""

    name: str
    trajectory: Trajectory
    duration: float   # [s] measured length of the runs on it


@dataclass(frozen=True)
class Scenario:
    """Trajectories, disturbance seeds, starts, actuation delays and the control period."""

    cases: tuple[Case, ...]
    seeds: tuple[int, ...]
    starts: tuple[tuple[float, float, float], ...]   # [m, m, rad] in the reference frame
    disturbance: DisturbanceParams
    dt: float                                        # [s] control = simulation step
    delays: tuple[int, ...] = (0,)                   # actuation delays [control periods]

    @property
    def runs_per_case(self) -> int:
        """S x T x D: the runs of one candidate on one trajectory (aggregated together)."""
        return len(self.seeds) * len(self.starts) * len(self.delays)

    @property
    def runs_per_candidate(self) -> int:
        """J x S x T x D."""
        return len(self.cases) * self.runs_per_case

    def run_labels(self) -> list[tuple[int, tuple[float, float, float], int]]:
        """(seed, start, delay) of the runs of one case, in batch order."""
        return [(int(s), st, int(d)) for s in self.seeds for st in self.starts
                for d in self.delays]


class MultiplexedTrajectory:
    """
    A trajectory whose sample is a Reference of arrays (N,): run i follows case ``index[i]``.

    ``tables`` (J, K+1, 8) holds each case sampled at k dt; ``sample(t)``
    returns row round(t / dt) (simulate samples exactly at k dt).
    """

    def __init__(self, tables: np.ndarray, index: np.ndarray, dt: float) -> None:
        self._rows = np.ascontiguousarray(np.transpose(tables[index], (1, 2, 0)))  # (K+1, 8, N)
        self._dt = float(dt)
        self._k_max = tables.shape[1] - 1

    @property
    def duration(self) -> float:
        """Length of the tables [s]."""
        return self._k_max * self._dt

    def sample(self, t: float) -> Reference:
        """Return the reference of every run at ``t`` [s] (a multiple of dt)."""
        k = min(self._k_max, max(0, int(round(t / self._dt))))
        return Reference(*self._rows[k])


@dataclass
class CandidateResult:
    """Objective of one candidate and what it is made of."""

    params: ControllerParams
    objective: float                    # mean over cases of the aggregated J_run; inf = infeasible
    per_case: dict[str, float]          # aggregated J_run per trajectory
    terms: list[list[dict[str, Any]]]   # [case][seed x start x delay] run terms
    costs: list[list[float]]            # [case][seed x start x delay] J_run

    @property
    def feasible(self) -> bool:
        """Every run feasible."""
        return math.isfinite(self.objective)

    def infeasible_runs(self) -> int:
        """Count the infeasible runs."""
        return sum(1 for row in self.terms for r in row if not r['feasible'])


class BatchEvaluator:
    """Simulate and score candidates of a scenario, a population per simulate call."""

    def __init__(self, scenario: Scenario, weights: Weights, aggregate: str | float = 'worst',
                 max_final_error: float = 1.0) -> None:
        if not scenario.cases:
            msg = 'a tune needs at least one trajectory'
            raise BadConfigError(msg)
        if not (math.isfinite(scenario.dt) and scenario.dt > 0.0):
            msg = f'dt must be > 0 [s], got {scenario.dt!r}'
            raise BadConfigError(msg)
        if not scenario.delays or any(isinstance(d, bool) or int(d) != d or d < 0
                                      for d in scenario.delays):
            msg = f'delays must be integers >= 0 (control periods), got {scenario.delays!r}'
            raise BadConfigError(msg)
        self.scenario = scenario
        self.weights = weights
        self.aggregate = aggregate
        self.max_final_error = float(max_final_error)
        dt = scenario.dt
        self.k_case = [int(round(c.duration / dt)) for c in scenario.cases]
        if min(self.k_case) < 2:
            bad = scenario.cases[int(np.argmin(self.k_case))].name
            msg = f'trajectory {bad!r}: duration must be at least 2 control periods'
            raise BadConfigError(msg)
        self.k_steps = max(self.k_case)
        times = np.arange(self.k_steps + 1) * dt
        self.tables = np.array([[tuple(c.trajectory.sample(float(t))) for t in times]
                                for c in scenario.cases], dtype=float)   # (J, K+1, 8)
        self.robot_steps = 0        # simulated so far
        self.sim_seconds = 0.0      # [s] wall time inside simulate
        self.last_batch = 0         # runs in the largest simulate call
        self.batching = 'one-call'  # or 'per-trajectory' (see simulate)

    def _runs(self, params: Sequence[ControllerParams]) -> tuple[list[RunSpec], np.ndarray]:
        sc = self.scenario
        runs: list[RunSpec] = []
        index: list[int] = []
        for prm in params:
            if prm.dt != sc.dt:
                msg = (f'ControllerParams.dt = {prm.dt!r} s differs from the simulation step '
                       f'{sc.dt!r} s: tune at the rate the controller runs')
                raise BadConfigError(msg)
            for j, _ in enumerate(sc.cases):
                r0 = self.tables[j, 0]
                c, s = math.cos(r0[3]), math.sin(r0[3])
                for seed in sc.seeds:
                    dist = replace(sc.disturbance, seed=int(seed))
                    for dx, dy, dth in sc.starts:
                        pose = (float(r0[1] + c * dx - s * dy), float(r0[2] + s * dx + c * dy),
                                float(r0[3] + dth))
                        for delay in sc.delays:
                            runs.append(RunSpec(params=prm, initial_pose=pose, disturbance=dist,
                                                delay_steps=int(delay)))
                            index.append(j)
        return runs, np.asarray(index, dtype=int)

    def simulate(self, params: Sequence[ControllerParams]) -> list[tuple[SimResult, int]]:
        """
        Simulate all runs of ``params`` (order: candidate, case, seed, start, delay).

        Returns, per run, (the SimResult holding it, its row there). One
        simulate call (multiplexed trajectories) when the core takes a
        reference of arrays; else one call per trajectory (``batching``
        says which was used).
        """
        runs, index = self._runs(params)
        keys = {(r.params.controller, r.params.limits, r.params.robot) for r in runs}
        if len(keys) > 1:
            msg = 'the candidates of one batch must share controller, limits and robot'
            raise ValueError(msg)  # programming error: the batch
        dt = self.scenario.dt
        t0 = time.perf_counter()
        where: list[tuple[SimResult, int]] = []
        with np.errstate(all='ignore'):
            if self.batching == 'one-call':
                try:
                    traj = MultiplexedTrajectory(self.tables, index, dt)
                    res = simulate(traj, runs, self.k_steps * dt, dt=dt, signals=RECORDED)
                    where = [(res, i) for i in range(len(runs))]
                    self.robot_steps += len(runs) * self.k_steps
                    self.last_batch = max(self.last_batch, len(runs))
                except (ValueError, TypeError):  # a core that wants a scalar reference
                    self.batching = 'per-trajectory'
            if self.batching == 'per-trajectory':
                slots: list[tuple[SimResult, int] | None] = [None] * len(runs)
                for j, case in enumerate(self.scenario.cases):
                    sel = np.flatnonzero(index == j)
                    res = simulate(case.trajectory, [runs[i] for i in sel], self.k_case[j] * dt,
                                   dt=dt, signals=RECORDED)
                    for row, i in enumerate(sel):
                        slots[int(i)] = (res, row)
                    self.robot_steps += len(sel) * self.k_case[j]
                    self.last_batch = max(self.last_batch, len(sel))
                where = [s for s in slots if s is not None]
        self.sim_seconds += time.perf_counter() - t0
        return where

    def run_slice(self, res: SimResult, i: int, j: int) -> dict[str, Any]:
        """Arrays of row ``i`` of ``res`` (a run on case ``j``) over its case's duration."""
        k = self.k_case[j]
        div = float(res.diverged_at[i])
        if div >= k * self.scenario.dt:  # diverged after the end of its own trajectory
            div = math.nan
        out: dict[str, Any] = {'t': res.t[:k + 1], 'state': res.state[i, :k + 1],
                               'ref': self.tables[j, :k + 1], 'diverged_at': div}
        out.update({name: sig[i, :k] for name, sig in res.signals.items()})
        return out

    def terms_of(self, run: dict[str, Any], prm: ControllerParams) -> dict[str, Any]:
        """run_terms of one run slice."""
        t = run['t'][:-1]
        st = run['state'][:-1]
        return run_terms(t, run['xe'], run['ye'], run['the'], run['u1'], run['u2'],
                         run['saturation'], st[:, 3], st[:, 4], prm.limits.v_max,
                         prm.limits.w_max, self.max_final_error)

    def terms_rows(self, where: list[tuple[SimResult, int]], runs: list[int], j: int,
                   prm: ControllerParams | None) -> list[dict[str, Any]]:
        """run_terms of the runs ``runs`` (indices into ``where``), all on case ``j``."""
        out: list[dict[str, Any] | None] = [None] * len(runs)
        if prm is None:
            return []
        k = self.k_case[j]
        groups: dict[int, tuple[SimResult, list[int], list[int]]] = {}
        for pos, i in enumerate(runs):
            res, row = where[i]
            g = groups.setdefault(id(res), (res, [], []))
            g[1].append(pos)
            g[2].append(row)
        for res, poss, rows in groups.values():
            ri = np.asarray(rows)
            sig = {name: res.signals[name][ri, :k] for name in
                   ('xe', 'ye', 'the', 'u1', 'u2', 'saturation')}
            st = res.state[ri, :k]
            got = run_terms_rows(res.t[:k], sig['xe'], sig['ye'], sig['the'], sig['u1'],
                                 sig['u2'], sig['saturation'], st[:, :, 3], st[:, :, 4],
                                 prm.limits.v_max, prm.limits.w_max, self.max_final_error)
            for pos, terms in zip(poss, got):
                out[pos] = terms
        return [t for t in out if t is not None]

    def evaluate(self, params: Sequence[ControllerParams]
                 ) -> tuple[list[CandidateResult], list[tuple[SimResult, int]]]:
        """Objective of each candidate, and where each run is (see :meth:`simulate`)."""
        params = list(params)
        where = self.simulate(params)
        sc = self.scenario
        per = sc.runs_per_case
        n_j = len(sc.cases)
        # terms a trajectory at a time, all candidates' runs on it together
        by_case = [self.terms_rows(where, [p * n_j * per + j * per + q for p in range(len(params))
                                           for q in range(per)], j, params[0] if params else None)
                   for j in range(n_j)]
        out = []
        for c_i, prm in enumerate(params):
            terms: list[list[dict[str, Any]]] = []
            costs: list[list[float]] = []
            for j, _ in enumerate(sc.cases):
                row = by_case[j][c_i * per:(c_i + 1) * per]
                terms.append(row)
                costs.append([run_cost(r, self.weights) for r in row])
            per_case = {c.name: aggregate_runs(np.asarray(cs), self.aggregate)
                        for c, cs in zip(sc.cases, costs)}
            vals = list(per_case.values())
            obj = float(np.mean(vals)) if all(math.isfinite(v) for v in vals) else math.inf
            out.append(CandidateResult(prm, obj, per_case, terms, costs))
        return out, where

    def core_metrics(self, run: dict[str, Any]) -> dict[str, Any]:
        """Return the package metrics (core.metrics.compute_metrics) of one run slice."""
        return dict(compute_metrics(run['t'][:-1], run['xe'], run['ye'], run['the'], run['s1'],
                                    run['s2'], run['u1'], run['u2'], run['diverged_at']))
