"""
Offline closed-loop simulation, batched.

One call simulates many runs at once; runs may differ in initial pose, seed,
disturbance and every numeric gain. Runs that share the controller type,
reaching law, limits and robot form one numpy batch; a single run is a batch
of one. ``backend='scalar'`` runs each run alone on Python floats: exactly the
computation a ROS node does per step (it is the baseline of the batched
benchmark, and the twin of a lockstep ROS run). Both run the one control law
of :mod:`smc_tracker.core.controllers` through an :mod:`smc_tracker.core.ops`
backend; there is no second implementation of it (docs/performance.md, "The
batch backend", says why no compiled backend).

Per control step k (t_k = k dt): the controller sees the robot state (heading
optionally through the quaternion round trip of an Odometry message), the
reference at t_k and its memory; it returns torques (9); the robot turns them
into accelerations (7) (its own mass, inertia and joint friction:
``RunSpec.plant``, by default the controller's model ``params.robot``, so
that a model mismatch can be simulated), subtracts the disturbance held at t_k (8), and
:func:`~smc_tracker.core.model.step` integrates over dt.

Actuation delay (``RunSpec.delay_steps`` = d, whole control periods, default
0): the torques computed at step k reach the robot at step k + d, so over
[t_k, t_k+1) the robot integrates the torques computed at step k - d (zero
torque for k < d, before the first command arrives). The controller still
sees the state at t_k and records the command it computed at step k (the
``signals``). It is the odometry-to-command latency of the free-running
nodes (a command computed from odometry at t_k lands one or two periods
later), which the delay-free loop does not have.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
import math
from types import SimpleNamespace
from typing import Any, Sequence

import numpy as np

from smc_tracker.core.controllers import (advance_memory, approach_options, Command, control,
                                          ControllerParams, initial_memory, LAWS, Memory)
from smc_tracker.core.disturbance import DisturbanceParams, DisturbanceSequence
from smc_tracker.core.model import plant_accel, RobotParams, step, yaw_roundtrip
from smc_tracker.core.ops import NUMPY, SCALAR
from smc_tracker.core.records import RunRecord
from smc_tracker.core.references import Reference, Trajectory
from smc_tracker.core.rest import rest_enabled
from smc_tracker.errors import BadConfigError

__all__ = ['RunSpec', 'SimResult', 'RunRecord', 'simulate', 'simulate_one', 'control_period',
           'SIGNALS']

SIGNALS = Command._fields


@dataclass(frozen=True)
class RunSpec:
    """One closed-loop run: controller parameters, initial pose, disturbance."""

    params: ControllerParams = ControllerParams()
    initial_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)   # [m, m, rad]
    initial_velocity: tuple[float, float] = (0.0, 0.0)            # [m/s, rad/s]
    disturbance: DisturbanceParams = DisturbanceParams()
    delay_steps: int = 0                                          # actuation delay [periods]
    plant: RobotParams | None = None   # the simulated robot; None: the controller's model

    def robot(self) -> RobotParams:
        """Return the simulated robot: ``plant``, or the controller's model ``params.robot``."""
        return self.params.robot if self.plant is None else self.plant

    def __post_init__(self) -> None:
        d = self.delay_steps
        if isinstance(d, bool) or not isinstance(d, (int, np.integer)) or d < 0:
            msg = f'delay_steps must be an integer >= 0 (control periods), got {d!r}'
            raise BadConfigError(msg)
        if self.plant is not None and not isinstance(self.plant, RobotParams):
            msg = f'plant must be a RobotParams or None, got {self.plant!r}'
            raise ValueError(msg)  # programming error: a type


@dataclass
class SimResult:
    """
    Arrays of a simulation: N runs, K control steps.

    ``t`` (K+1,) [s]; ``state`` (N, K+1, 5) = x, y, theta, v, w; ``ref`` (K+1, 8)
    in :class:`Reference` field order; ``signals[name]`` (N, K) for every
    :class:`Command` field; ``disturbance`` (N, K, 2); ``diverged_at`` (N,)
    time [s] of the first non-finite value, nan if none. A run that diverged
    holds nan from then on. ``signals`` holds only the names asked for
    (``simulate(..., signals=...)``; all of :data:`SIGNALS` by default).
    """

    t: np.ndarray
    state: np.ndarray
    ref: np.ndarray
    signals: dict[str, np.ndarray]
    disturbance: np.ndarray
    diverged_at: np.ndarray
    runs: list[RunSpec] = field(default_factory=list)

    def run(self, i: int) -> RunRecord:
        """
        Return run ``i`` as a :class:`~smc_tracker.core.records.RunRecord` (views, read-only).

        ValueError for a simulation with ``record=False`` (it kept no series).
        """
        if self.state.shape[1] != len(self.t):
            msg = (f'SimResult.run({i}): the simulation kept only the final states '
                   '(record=False); simulate with record=True for its series')
            raise ValueError(msg)  # programming error: the call
        return RunRecord(self.t, self.state[i], self.ref, self.disturbance[i],
                         float(self.diverged_at[i]), {k: v[i] for k, v in self.signals.items()})


def _stack_params(group: list[ControllerParams]) -> Any:
    """
    Return one params object whose numeric fields are arrays (N,) where they differ.

    ``smc-paper`` runs join ``smc`` runs as ``smc`` with their regularisations
    set to zero (:func:`~smc_tracker.core.controllers.approach_options`, and no
    ``boundary_layer``), and
    differing reaching laws become an array of indices into ``LAWS``: the
    same arithmetic, one batch.
    """
    eff = []
    rest_on = [bool(rest_enabled(p)) for p in group]
    for p in group:
        if p.controller == 'smc-paper':
            tl, r_arr, det_min = approach_options(p)
            p = replace(p, controller='smc', lookahead_time=tl, arrival_radius=r_arr,
                        det_min=det_min, boundary_layer=0.0)
        eff.append(p)
    ns = SimpleNamespace()
    for f in fields(eff[0]):
        vals = [getattr(p, f.name) for p in eff]
        if f.name in ('controller', 'limits', 'robot') or all(v == vals[0] for v in vals):
            setattr(ns, f.name, vals[0])
        elif f.name == 'law':
            ns.law = np.asarray([LAWS.index(v) for v in vals])
        else:
            setattr(ns, f.name, np.asarray(vals, dtype=float))
    # the rest/reverse logic follows the run's own controller (off for smc-paper)
    ns.rest_on = rest_on[0] if all(r == rest_on[0] for r in rest_on) else np.asarray(rest_on)
    return ns


def _group_key(r: RunSpec) -> tuple[Any, ...]:
    p = r.params
    family = 'smc' if p.controller == 'smc-paper' else p.controller
    return (family, p.limits, p.robot, r.robot())


def _disturbance_table(runs: Sequence[RunSpec], k_steps: int, dt: float) -> np.ndarray:
    """(N, K, 2) disturbance in force at each control step."""
    out = np.zeros((len(runs), k_steps, 2))
    times = np.arange(k_steps) * dt
    done: dict[DisturbanceParams, int] = {}   # runs with the same model and seed share a row
    for i, r in enumerate(runs):
        if not r.disturbance.enabled:
            continue
        first = done.get(r.disturbance)
        if first is not None:
            out[i] = out[first]
            continue
        done[r.disturbance] = i
        seq = DisturbanceSequence(r.disturbance)
        idx = np.floor(times / r.disturbance.period + 1e-9).astype(int)
        out[i] = seq.samples(int(idx[-1]) + 1 if k_steps else 0)[idx]
    return out


def checked_signals(signals: Sequence[str] | None) -> tuple[str, ...]:
    """Return the signal names to record (None: all of :data:`SIGNALS`); unknown ones refused."""
    names = tuple(SIGNALS) if signals is None else tuple(signals)
    unknown = [nm for nm in names if nm not in SIGNALS]
    if unknown:
        msg = f'unknown signal(s) {", ".join(map(repr, unknown))}; valid: {", ".join(SIGNALS)}'
        raise ValueError(msg)  # programming error: a signal name
    return names


def shared_tables(trajectory: Trajectory, runs: Sequence[RunSpec], duration: float, dt: float,
                  yaw_through_quaternion: bool
                  ) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """
    Return what every backend computes once per call: K, t, the reference and disturbance tables.

    K = round(duration / dt) steps; ``t`` (K+1,) [s]; the reference sampled at
    k dt (K+1, 8) (theta_r through the quaternion round trip if asked);
    the disturbance table of :func:`_disturbance_table`.
    """
    k_steps = int(round(duration / dt))
    t = np.arange(k_steps + 1) * dt
    refs = np.array([tuple(trajectory.sample(float(tk))) for tk in t])
    if yaw_through_quaternion:  # theta_r through the reference message's quaternion too
        refs[:, 3] = yaw_roundtrip(refs[:, 3])
    return k_steps, t, refs, _disturbance_table(runs, k_steps, dt)


def simulate(trajectory: Trajectory, runs: Sequence[RunSpec], duration: float,
             dt: float | None = None, backend: str = 'numpy',
             yaw_through_quaternion: bool = False, record: bool = True,
             signals: Sequence[str] | None = None) -> SimResult:
    """
    Simulate ``runs`` against ``trajectory`` for ``duration`` [s] with step ``dt`` [s].

    One control period per run: ``dt`` is the runs' ``params.dt`` (every run
    must have the same); a ``dt`` given that differs from it is refused
    (ValueError naming both), as the rate limits use ``params.dt``.

    ``record=False`` keeps only the final state (and divergence times), for
    throughput measurements. ``signals`` (names of :data:`SIGNALS`) records
    only those controller signals (default: all); the states are always
    recorded. ``yaw_through_quaternion`` makes the controller see the
    heading after the yaw -> quaternion -> yaw round trip, as a node reading
    ``nav_msgs/Odometry`` does. Each run's ``delay_steps`` delays its
    actuation (module text).
    """
    if not (math.isfinite(duration) and duration > 0.0):
        msg = f'duration must be > 0 [s], got {duration!r}'
        raise ValueError(msg)  # programming error: commands check it
    runs = list(runs)
    dt = control_period(runs, dt)
    if backend not in ('numpy', 'scalar'):
        msg = f'backend must be numpy or scalar, got {backend!r}'
        raise ValueError(msg)  # programming error: a backend name
    names = checked_signals(signals)
    n = len(runs)
    k_steps, t, refs, dist = shared_tables(trajectory, runs, duration, dt,
                                           yaw_through_quaternion)
    kk = k_steps + 1 if record else 1
    # the numpy path writes every element of every group (no early stop): no nan fill
    alloc = np.full if backend == 'scalar' else (lambda shape, _v: np.empty(shape))
    state = alloc((n, kk, 5), np.nan)
    sig = {name: alloc((n, k_steps if record else 0), np.nan) for name in names}
    diverged = np.full(n, np.nan)
    if backend == 'scalar':
        groups = [[i] for i in range(n)]
    else:
        by: dict[tuple[Any, ...], list[int]] = {}
        for i, r in enumerate(runs):
            by.setdefault(_group_key(r), []).append(i)
        groups = list(by.values())
    for idx in groups:
        _simulate_group(runs, idx, refs, dist, dt, k_steps, backend, yaw_through_quaternion,
                        record, state, sig, diverged)
    return SimResult(t, state, refs, sig, dist, diverged, runs)


def _simulate_group(runs: Sequence[RunSpec], idx: list[int], refs: np.ndarray, dist: np.ndarray,
                    dt: float, k_steps: int, backend: str, yaw_q: bool, record: bool,
                    state: np.ndarray, signals: dict[str, np.ndarray],
                    diverged: np.ndarray) -> None:
    if backend == 'scalar':
        _simulate_scalar(runs[idx[0]], idx[0], refs, dist, dt, k_steps, yaw_q, record, state,
                         signals, diverged)
        return
    ia = np.asarray(idx)
    ng = len(idx)
    ops = NUMPY
    prm = _stack_params([runs[i].params for i in idx])
    init = np.array([(*runs[i].initial_pose, *runs[i].initial_velocity) for i in idx],
                    dtype=float)
    x: Any = tuple(init[:, j].copy() for j in range(5))
    dist_g = np.ascontiguousarray(np.transpose(dist[ia], (1, 2, 0)))   # (K, 2, n): a row a step
    ref_rows = [Reference(*row) for row in refs]
    plant = runs[idx[0]].robot()
    mem = initial_memory(ref_rows[0], prm)
    mem = Memory(np.full(ng, float(mem.d)) if np.ndim(mem.d) == 0
                 else np.asarray(mem.d, dtype=float),
                 np.full(ng, mem.mode), np.full(ng, mem.direction))
    div_t = np.full(ng, np.nan)
    # actuation delay: ring buffers of the torques of the last d_max + 1 commands
    delay = np.asarray([runs[i].delay_steps for i in idx], dtype=np.int64)
    d_max = int(delay.max()) if ng else 0
    if d_max > 0:
        slots = d_max + 1
        buf_v = np.zeros((slots, ng))   # zero torque until the first command arrives
        buf_w = np.zeros((slots, ng))
        cols = np.arange(ng)
    names = list(signals)
    fields_j = [SIGNALS.index(nm) for nm in names]
    if record:  # preallocated (K, fields, n) and (K+1, 5, n): one row write per step
        rec = np.empty((k_steps, len(names), ng))
        st = np.empty((k_steps + 1, 5, ng))
        st[0] = init.T
    for k in range(k_steps):
        meas = x if not yaw_q else (x[0], x[1], yaw_roundtrip(x[2]), x[3], x[4])
        cmd = control(meas, ref_rows[k], mem, prm, ops)
        tau_r, tau_l = cmd.tau_r, cmd.tau_l
        if d_max > 0:
            buf_v[k % slots] = tau_r
            buf_w[k % slots] = tau_l
            back = (k - delay) % slots
            tau_r, tau_l = buf_v[back, cols], buf_w[back, cols]
        vdot, wdot = plant_accel(tau_r, tau_l, x[3], x[4], plant)
        f_k = dist_g[k]
        x = step(x, (vdot - f_k[0], wdot - f_k[1]), dt)
        mem = advance_memory(mem, cmd, dt)
        if record:
            row = rec[k]
            for jj, fj in enumerate(fields_j):
                row[jj] = cmd[fj]
            row = st[k + 1]
            for j in range(5):
                row[j] = x[j]
        # a non-finite acceleration makes the new state non-finite: one test of their sum
        bad = ~np.isfinite(x[0] + x[1] + x[2] + x[3] + x[4])
        if bad.any():
            new = bad & np.isnan(div_t)
            div_t[new] = k * dt
            x = tuple(np.where(bad, np.nan, c) for c in x)
            mem = mem._replace(d=np.where(bad, np.nan, mem.d))
    diverged[ia] = div_t
    if not record:
        state[ia, 0, :] = np.stack([np.asarray(c, dtype=float) for c in x], axis=-1)
        return
    state[ia] = np.transpose(st, (2, 0, 1))
    for jj, name in enumerate(names):
        signals[name][ia, :] = rec[:, jj, :].T


def _simulate_scalar(r0: RunSpec, i0: int, refs: np.ndarray, dist: np.ndarray, dt: float,
                     k_steps: int, yaw_q: bool, record: bool, state: np.ndarray,
                     signals: dict[str, np.ndarray], diverged: np.ndarray) -> None:
    """One run on Python floats (the computation of a node, step by step)."""
    prm: Any = r0.params
    x: Any = (*map(float, r0.initial_pose), *map(float, r0.initial_velocity))
    dist_g: Any = dist[i0].tolist()
    ref_rows = [Reference(*row) for row in refs.tolist()]
    plant = r0.robot()
    mem = initial_memory(ref_rows[0], prm)
    delay = int(r0.delay_steps)
    sent: list[tuple[float, float]] = []   # torques of the commands computed so far
    states: list[Any] = [x]
    cmds: list[Command] = []
    for k in range(k_steps):
        meas = x if not yaw_q else (x[0], x[1], yaw_roundtrip(x[2]), x[3], x[4])
        cmd = control(meas, ref_rows[k], mem, prm, SCALAR)
        tau_r, tau_l = cmd.tau_r, cmd.tau_l
        if delay:
            sent.append((tau_r, tau_l))
            tau_r, tau_l = sent[k - delay] if k >= delay else (0.0, 0.0)
        vdot, wdot = plant_accel(tau_r, tau_l, x[3], x[4], plant)
        f1, f2 = dist_g[k]
        x = step(x, (vdot - f1, wdot - f2), dt)
        mem = advance_memory(mem, cmd, dt)
        if record:
            cmds.append(cmd)
            states.append(x)
        if not (math.isfinite(vdot) and math.isfinite(wdot) and all(map(math.isfinite, x))):
            diverged[i0] = k * dt
            break
    if not record:
        state[i0, 0, :] = np.asarray(x, dtype=float)
        return
    st = np.asarray(states, dtype=float)  # (k+1, 5)
    state[i0, :len(st)] = st
    if not math.isnan(diverged[i0]):
        state[i0, len(st) - 1] = np.nan
    if cmds:
        arr = np.asarray([tuple(c) for c in cmds], dtype=float)  # (k, F)
        for name in signals:
            signals[name][i0, :len(arr)] = arr[:, SIGNALS.index(name)]


def control_period(runs: Sequence[RunSpec], dt: float | None = None) -> float:
    """
    Return the one control period [s] of ``runs``: their ``params.dt``, which ``dt`` must equal.

    ``dt`` None: the runs' period (ControllerParams' default for no runs).
    ValueError if the runs' periods differ, or ``dt`` differs from them.
    """
    periods = sorted({float(r.params.dt) for r in runs})
    if len(periods) > 1:
        msg = (f'the runs have different control periods params.dt = '
               f'{", ".join(map(repr, periods))} [s]: one simulate call runs one period')
        raise ValueError(msg)  # programming error: the runs
    own = periods[0] if periods else ControllerParams().dt
    if dt is None:
        return own
    if not (math.isfinite(dt) and dt > 0.0):
        msg = f'dt must be > 0 [s], got {dt!r}'
        raise ValueError(msg)  # programming error: commands check it
    if periods and dt != own:
        msg = (f'dt = {dt!r} s differs from the control period params.dt = {own!r} s of the '
               f'runs: set params.dt (ControllerParams(dt=...)) instead, or leave dt out')
        raise ValueError(msg)  # programming error: the call
    return float(dt)


def simulate_one(trajectory: Trajectory, spec: RunSpec, duration: float, dt: float | None = None,
                 backend: str = 'numpy', yaw_through_quaternion: bool = False) -> RunRecord:
    """One run (a batch of one); returns its record (:meth:`SimResult.run`)."""
    return simulate(trajectory, [spec], duration, dt, backend, yaw_through_quaternion).run(0)
