"""
The record of one closed-loop run: what a simulation or a recorded bag yields.

A run of K control steps: step k acts at ``t[k]`` on ``state[k]`` and
``ref[k]``; ``signals[name][k]`` is what the controller computed there
(:class:`~smc_tracker.core.controllers.Command` fields, by name) and
``disturbance[k]`` what the robot felt over [t_k, t_k+1).

A simulated run also holds the state the last step leads to: ``t``,
``state`` and ``ref`` then have K+1 rows. A recorded run (a bag,
``analysis.metrics.as_sim_run``) has one row per control step: K rows. Either
way :attr:`RunRecord.step_t` is the K step times.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from types import MappingProxyType
from typing import Any, Iterable, Mapping

import numpy as np

__all__ = ['RunRecord', 'MissingSignalError', 'STATE_COLUMNS', 'REF_COLUMNS']

STATE_COLUMNS = 5   # x [m], y [m], theta [rad], v [m/s], w [rad/s]
REF_COLUMNS = 8     # Reference field order: t [s], x, y [m], theta [rad], v, w, a, alpha


class MissingSignalError(KeyError):
    """A signal asked of a :class:`RunRecord` that it does not hold (names the ones it does)."""

    def __init__(self, name: str, present: Iterable[str]) -> None:
        have = ', '.join(present) or 'none'
        msg = f'the run has no signal {name!r}; it has: {have}'
        super().__init__(msg)
        self.name = name

    def __str__(self) -> str:
        """Return the message itself (KeyError would quote it)."""
        return str(self.args[0])


def _frozen(a: Any) -> np.ndarray:
    """Return a read-only float view of ``a`` (the caller's array stays writeable)."""
    view = np.asarray(a, dtype=float).view()
    view.flags.writeable = False
    return view


@dataclass(frozen=True, eq=False, repr=False)
class RunRecord:
    """
    One run, K control steps (arrays read-only; units in the module text).

    ``t`` (K+1,) [s] for a simulated run, (K,) for a recorded one;
    ``state`` (len(t), 5) x [m], y [m], theta [rad], v [m/s], w [rad/s];
    ``ref`` (len(t), 8) in :class:`~smc_tracker.core.references.Reference`
    field order; ``disturbance`` (K, 2) [m/s^2, rad/s^2] (nan: not known, a
    recorded run); ``diverged_at`` [s] the time of the first non-finite
    value, nan if none (a diverged run holds nan from then on);
    ``signals`` name -> (K,) (Command fields, in their units); ``source``
    where s and u come from ('simulation'; for a recorded run, what the bag
    reader says: recorded by the controller, or recomputed).
    """

    t: np.ndarray
    state: np.ndarray
    ref: np.ndarray
    disturbance: np.ndarray
    diverged_at: float
    signals: Mapping[str, np.ndarray]
    source: str = 'simulation'

    def __post_init__(self) -> None:
        """Check the shapes (ValueError naming the array) and freeze the arrays."""
        put = object.__setattr__
        for name in ('t', 'state', 'ref', 'disturbance'):
            put(self, name, _frozen(getattr(self, name)))
        put(self, 'diverged_at', float(self.diverged_at))
        if self.disturbance.ndim != 2:
            msg = f'RunRecord: disturbance has shape {self.disturbance.shape}, expected (K, 2)'
            raise ValueError(msg)  # programming error: arrays of a run
        k = len(self.disturbance)
        n = len(self.t) if self.t.ndim == 1 else -1
        if n not in (k, k + 1):
            msg = (f'RunRecord: t has shape {self.t.shape}, expected ({k + 1},) (a simulated '
                   f'run) or ({k},) (a recorded one) for K = {k} steps (len(disturbance))')
            raise ValueError(msg)  # programming error: arrays of a run
        want = {'state': (n, STATE_COLUMNS), 'ref': (n, REF_COLUMNS), 'disturbance': (k, 2)}
        for name, shape in want.items():
            got = getattr(self, name).shape
            if got != shape:
                msg = f'RunRecord: {name} has shape {got}, expected {shape} (K = {k} steps)'
                raise ValueError(msg)  # programming error: arrays of a run
        sig: dict[str, np.ndarray] = {}
        for name, arr in self.signals.items():
            a = _frozen(arr)
            if a.shape != (k,):
                msg = f'RunRecord: signal {name!r} has shape {a.shape}, expected ({k},)'
                raise ValueError(msg)  # programming error: arrays of a run
            sig[str(name)] = a
        put(self, 'signals', MappingProxyType(sig))

    def __repr__(self) -> str:
        """Return a summary (the arrays would fill the screen)."""
        return (f'RunRecord({self.steps} steps, t {self.t.shape}, signals '
                f'[{", ".join(self.signals)}], diverged_at={self.diverged_at!r}, '
                f'source={self.source!r})')

    @property
    def steps(self) -> int:
        """Return K, the number of control steps."""
        return len(self.disturbance)

    @property
    def step_t(self) -> np.ndarray:
        """Return the (K,) times [s] of the control steps (``t`` without a final state)."""
        return self.t[:self.steps]

    @property
    def diverged(self) -> bool:
        """Return whether a non-finite value ended the run."""
        return not math.isnan(self.diverged_at)

    def signal(self, name: str) -> np.ndarray:
        """Return signal ``name`` (K,); :class:`MissingSignalError` naming those held if absent."""
        try:
            return self.signals[name]
        except KeyError:
            raise MissingSignalError(name, self.signals) from None

    def has_signal(self, name: str) -> bool:
        """Return whether the run holds signal ``name``."""
        return name in self.signals

    def copy(self) -> RunRecord:
        """Return a record with arrays of its own (a run kept after its batch is dropped)."""
        return RunRecord(self.t.copy(), self.state.copy(), self.ref.copy(),
                         self.disturbance.copy(), self.diverged_at,
                         {k: v.copy() for k, v in self.signals.items()}, self.source)
