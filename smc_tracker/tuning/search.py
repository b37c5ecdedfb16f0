"""
The search of a tune: CMA-ES over the boxes of a parameter space, a population per batch.

:func:`run_search` asks CMA-ES (the ``cma`` package, the ``tune`` extra) for
a population in the unit cube of the boxes, decodes it into candidate gains,
scores the whole population with one
:class:`~smc_tracker.tuning.batch.BatchEvaluator` batch and tells CMA-ES the
ranks (an infeasible candidate behind every feasible one), until the budget
of evaluations or seconds is spent or Ctrl-C; the default gains are scored in
the first batch. What it reads of a tune is :class:`SearchSetup`.
"""

from __future__ import annotations

from dataclasses import dataclass
import sys
import time
from typing import Protocol

import numpy as np

from smc_tracker.core.controllers import ControllerParams
from smc_tracker.errors import SmcTrackerError
from smc_tracker.tuning.batch import BatchEvaluator, CandidateResult, Scenario
from smc_tracker.tuning.objective import Weights
from smc_tracker.tuning.space import ParamSpace

__all__ = ['SearchSetup', 'SearchResult', 'run_search', 'SIGMA0', 'INFEASIBLE_RANK']

SIGMA0 = 0.2                    # initial CMA step, in the unit cube of the boxes
INFEASIBLE_RANK = 1e6           # rank value of an infeasible candidate (above any feasible J)


class SearchSetup(Protocol):
    """What :func:`run_search` reads of a tune (``smc-tracker tune``'s TuneSetup has it)."""

    base: ControllerParams          # the starting point and the default of the comparison
    space: ParamSpace
    train: Scenario
    weights: Weights
    aggregate: str | float
    max_final_error: float          # [m]
    budget_evals: int | None
    budget_seconds: float | None    # [s]
    popsize: int
    seed: int


class _Progress:
    """A one-line progress bar on stderr (a line per 10 % when not a terminal)."""

    def __init__(self, total: int | None, seconds: float | None, quiet: bool) -> None:
        self.total, self.seconds, self.quiet = total, seconds, quiet
        self.tty = sys.stderr.isatty()
        self._last_decile = -1

    def update(self, evals: int, elapsed: float, best: float, default: float) -> None:
        if self.quiet:
            return
        frac = evals / self.total if self.total else elapsed / (self.seconds or 1.0)
        frac = min(1.0, frac)
        bar = '#' * int(30 * frac) + '-' * (30 - int(30 * frac))
        line = (f'tune [{bar}] {evals} evals  {elapsed:6.1f} s  best J {best:.4g} '
                f'(default {default:.4g})')
        if self.tty:
            print('\r' + line, end='', file=sys.stderr, flush=True)
        elif int(frac * 10) != self._last_decile:
            self._last_decile = int(frac * 10)
            print(line, file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.tty and not self.quiet:
            print(file=sys.stderr)


@dataclass
class SearchResult:
    """What the search found and how it went."""

    default: CandidateResult
    best: CandidateResult
    history: list[tuple[int, float, float]]   # (evaluations, objective of the gen's best, best)
    evaluations: int
    generations: int
    elapsed: float                             # [s]
    interrupted: bool
    robot_steps: int
    sim_seconds: float                         # [s] inside simulate
    batch_size: int
    batching: str


def _rank_values(results: list[CandidateResult]) -> list[float]:
    """Objective for CMA's ranking: infeasible behind every feasible candidate."""
    out = []
    for r in results:
        if r.feasible:
            out.append(min(r.objective, 0.5 * INFEASIBLE_RANK))
        else:
            n = sum(len(row) for row in r.terms)
            out.append(INFEASIBLE_RANK * (1.0 + r.infeasible_runs() / max(1, n)))
    return out


def run_search(setup: SearchSetup, quiet: bool = True) -> SearchResult:
    """CMA-ES over the boxes of ``setup.space``; Ctrl-C ends it with the best so far."""
    try:
        import cma
    except ImportError:
        msg = "smc-tracker tune needs the cma package: pip install -e '.[tune]'"
        raise SmcTrackerError(msg) from None
    ev = BatchEvaluator(setup.train, setup.weights, setup.aggregate, setup.max_final_error)
    space = setup.space
    x0 = np.clip(space.encode(setup.base), 0.02, 0.98)
    opts = {'bounds': [0.0, 1.0], 'seed': setup.seed + 1, 'popsize': setup.popsize,
            'verbose': -9}
    es = cma.CMAEvolutionStrategy(list(x0), SIGMA0, opts)
    progress = _Progress(setup.budget_evals, setup.budget_seconds, quiet)
    history: list[tuple[int, float, float]] = []
    t0 = time.perf_counter()
    evals, gens, interrupted = 0, 0, False
    default: CandidateResult | None = None
    best: CandidateResult | None = None
    try:
        while True:
            left = None if setup.budget_evals is None else setup.budget_evals - evals
            if left is not None and left <= 0:
                break
            if setup.budget_seconds is not None and time.perf_counter() - t0 \
                    >= setup.budget_seconds:
                break
            xs = es.ask()
            partial = left is not None and left < len(xs)
            xs = xs[:left] if partial else xs
            cands = [setup.base.with_(**space.decode(x)) for x in xs]
            first = default is None
            results, _ = ev.evaluate(([setup.base] if first else []) + cands)
            if first:
                default, results = results[0], results[1:]
                best = default
                evals += 1
            evals += len(results)
            gens += 1
            if not partial:
                es.tell(xs, _rank_values(results))
            gen_best = min(results, key=lambda r: r.objective)
            if gen_best.objective < best.objective:   # type: ignore[union-attr]
                best = gen_best
            history.append((evals, gen_best.objective, best.objective))  # type: ignore[union-attr]
            progress.update(evals, time.perf_counter() - t0, best.objective,  # type: ignore
                            default.objective)  # type: ignore[union-attr]
    except KeyboardInterrupt:
        interrupted = True
    progress.close()
    if default is None:   # interrupted before the first batch finished: evaluate the default
        results, _ = ev.evaluate([setup.base])
        default = best = results[0]
    assert best is not None
    return SearchResult(default, best, history, evals, gens, time.perf_counter() - t0,
                        interrupted, ev.robot_steps, ev.sim_seconds, ev.last_batch, ev.batching)
