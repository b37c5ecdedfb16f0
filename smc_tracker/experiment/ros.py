"""
The ``--ros`` experiment: each case and seed as a lockstep ROS run, beside its offline twin.

:func:`ros_run` writes the run's parameter file (:func:`ros_config`), runs
the graph of ``smc-tracker run --lockstep`` in this process with the
launcher (:mod:`smc_tracker.launcher`; the nodes run with the interpreter
and the ``smc_tracker`` package of this process, a checkout or an installed
wheel alike), measures the bag with the analyze code and simulates the same
parameter file offline (:func:`offline_twin`); :func:`run_ros_experiment`
runs the plan and writes the report (:mod:`.ros_report`) and figures.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
import time
from typing import Any, Sequence

import numpy as np

from smc_tracker.core.limits import LimitParams
from smc_tracker.core.metrics import metrics_of_run
from smc_tracker.core.records import RunRecord
from smc_tracker.core.simulate import RunSpec, simulate
from smc_tracker.errors import BadConfigError, BadInputError
from smc_tracker.experiment.cases import Case
from smc_tracker.experiment.figures import ros_figures
from smc_tracker.experiment.measure import extra_metrics, RunMetrics
from smc_tracker.experiment.ros_report import ros_report

__all__ = ['RosRun', 'ros_config', 'offline_twin', 'ros_run', 'run_ros_experiment']


@dataclass
class RosRun:
    """One lockstep ROS run and its offline twin: metrics of each, the bag's series."""

    condition: str
    case: Case
    seed: int
    duration: float
    bag: Path
    config: Path
    ros: RunMetrics       # from the bag (analyze)
    offline: RunMetrics   # of the offline twin (simulate)
    series: RunRecord     # the bag's control steps (as_sim_run)
    steps: int
    source: str
    wall_s: float
    domain_id: int = 0
    retried: str = ''   # why a first attempt was discarded ('' = none was)

    @property
    def label(self) -> str:
        """Return 'condition2 smc-proposed seed 0'."""
        return f'{self.condition} {self.case.key} seed {self.seed}'


def ros_config(base: Path, out: Path, condition: str, case: Case, seed: int, duration: float,
               dt: float, limits_off: bool) -> Path:
    """Write the parameter file of one ROS run: ``base`` with the case, seed and condition."""
    import yaml
    data = yaml.safe_load(base.read_text())
    if not isinstance(data, dict):
        msg = f'--config {str(base)!r}: expected a mapping of node names'
        raise BadConfigError(msg)

    def block(node: str) -> dict[str, Any]:
        key = next((k for k in data if str(k).lstrip('/') == node), node)
        data.setdefault(key, {}).setdefault('ros__parameters', {})
        return data[key]['ros__parameters']

    ref, ctl, rob = block('reference_publisher'), block('smc_controller'), block('sim_robot')
    ref.update(trajectory=condition, duration=float(duration), dt=float(dt))
    ctl.update(controller=case.controller, law=case.law, dt=float(dt))
    if case.lam is not None:
        ctl.update(lambda1=float(case.lam), lambda2=float(case.lam))
    lim = LimitParams.off() if limits_off else LimitParams.experiment()
    for name in ('v_max', 'w_max', 'vdot_max', 'wdot_max', 'tau_max', 'a_lat_max'):
        ctl[f'limits.{name}'] = float(getattr(lim, name))
    rob.update({'dt': float(dt), 'disturbance.seed': int(seed)})
    # nested keys ('limits': {'v_max': ...}) and flat ones ('limits.v_max') must not both exist
    for blk in (ref, ctl, rob):
        for k in [k for k, v in blk.items() if isinstance(v, dict)]:
            for sub, val in blk.pop(k).items():
                blk.setdefault(f'{k}.{sub}', val)
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return out


def offline_twin(config: Path, duration: float) -> RunMetrics:
    """
    Metrics of the offline run of a ROS run's parameter file.

    ``simulate(..., backend='scalar', yaw_through_quaternion=True)``: the
    nodes' arithmetic, headings through the messages' quaternions.
    """
    from smc_tracker.params import load_config
    cfg = load_config(config)
    spec = RunSpec(cfg.controller, cfg.initial_pose, cfg.initial_velocity, cfg.disturbance)
    with np.errstate(all='ignore'):
        run = simulate(cfg.trajectory, [spec], duration, cfg.dt, backend='scalar',
                       yaw_through_quaternion=True).run(0)
        core = metrics_of_run(run, cfg.controller)
        m: RunMetrics = {**core, **extra_metrics(run, core, cfg.controller)}
    return m


def ros_run(bags: Path, condition: str, case: Case, seed: int, duration: float, dt: float,
            limits_off: bool, base_config: Path, domain_id: int) -> RosRun:
    """
    One lockstep ROS run (``smc-tracker run --lockstep``), measured from its bag.

    The bag is read and measured by the analyze code (``analyze_bags``,
    trimmed to ``duration``: the control steps in [t0, t0 + duration)).
    """
    from smc_tracker.analysis.bags import analyze_bags
    from smc_tracker.launcher import GraphSpec, run_graph
    name = f'{condition}-{case.key}-s{seed}'
    bag = bags / name
    if bag.exists():
        msg = f'--bags: {str(bag)!r} exists already; a bag is never overwritten'
        raise BadInputError(msg)
    cfg = ros_config(base_config, bags / f'{name}.yaml', condition, case, seed, duration, dt,
                     limits_off)
    t0 = time.perf_counter()
    result = run_graph(GraphSpec(config=cfg, duration=float(duration), bag=bag,
                                 domain_id=domain_id, lockstep=True))
    wall = time.perf_counter() - t0
    if result.interrupted:
        raise KeyboardInterrupt
    bad = result.bad_codes
    if result.failed or bad or not bag.exists():
        why = result.failed or (f'nodes exited with errors: {bad}' if bad else f'no bag at {bag}')
        msg = f'ROS run {name} failed; logs in {result.log_dir}: {why}'
        raise RuntimeError(msg)
    res = analyze_bags([str(bag)], duration=duration, progress=False)[0]
    k_steps = int(round(duration / dt))
    if res['samples'] != k_steps:
        msg = (f'ROS run {name}: the bag holds {res["samples"]} control steps in the first '
               f'{duration:g} s, expected {k_steps} (lockstep); bag {bag}')
        raise RuntimeError(msg)
    with np.errstate(all='ignore'):
        ros: RunMetrics = {**res['metrics'], **extra_metrics(res['series'], res['metrics'], None)}
    return RosRun(condition, case, seed, duration, bag, cfg, ros, offline_twin(cfg, duration),
                  res['series'], res['samples'], res['source'], wall, domain_id)


def run_ros_experiment(out: Path, bags: Path, cases: Sequence[Case], conditions: Sequence[str],
                       seeds: int, dt: float, durations: dict[str, float], limits_off: bool,
                       base: Path, domains: Sequence[int], command: str,
                       progress: bool = True) -> tuple[Path, list[RosRun]]:
    """Run every condition x case x seed as a lockstep ROS run; write the report."""
    t_start = time.perf_counter()
    bags.mkdir(parents=True, exist_ok=True)
    plan = []
    for cond in conditions:
        sel = [c for c in cases if cond == 'condition2' or c.law == 'proposed']
        plan += [(cond, c, s) for c in sel for s in range(seeds)]
    if not plan:
        msg = '--ros: nothing to run (Condition 1 runs only the cases with law (21))'
        raise BadInputError(msg)
    runs: list[RosRun] = []
    for i, (cond, case, seed) in enumerate(plan):
        if progress:
            print(f'[{i + 1}/{len(plan)}] {cond} {case.key} seed {seed}: '
                  f'{durations[cond]:g} s lockstep run', flush=True)
        domain = domains[i % len(domains)]
        try:
            runs.append(ros_run(bags, cond, case, seed, durations[cond], dt, limits_off, base,
                                domain))
        except RuntimeError as exc:
            # one more attempt, on the next domain; the report lists the discarded attempt
            first = bags / f'{cond}-{case.key}-s{seed}'
            kept = first.with_name(first.name + '-failed')
            for suffix in ('', '.yaml', '_logs'):
                src = Path(str(first) + suffix)
                if src.exists():
                    src.rename(Path(str(kept) + suffix))
            domain = domains[(i + 1) % len(domains)]
            if progress:
                print(f'  attempt failed ({exc}); kept as {kept.name}; again on domain '
                      f'{domain}', flush=True)
            run = ros_run(bags, cond, case, seed, durations[cond], dt, limits_off, base, domain)
            run.retried = str(exc).splitlines()[0]
            runs.append(run)
    out.mkdir(parents=True, exist_ok=True)
    figs = ros_figures(out, runs)
    wall = time.perf_counter() - t_start
    text = ros_report(runs, figs, command, seeds, dt, limits_off, domains, wall, base, bags)
    path = out / 'ros_reproduction.md'
    path.write_text(text)
    return path, runs
