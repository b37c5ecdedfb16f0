"""
One recorded run of the graph, in-process: plan it, start it, supervise it to its end, stop it.

:func:`plan_graph` checks a :class:`GraphSpec` (the options of
``smc-tracker run``) and works out every node's parameters, the bag and the
domain, before anything starts; :func:`run_plan` starts the graph
(:mod:`.graph`), watches it (:class:`~.monitor.GraphMonitor`) until the
reference says it is finished or the duration is reached, stops the nodes
(robot first, recorder last) and returns the bag and the exit codes
(:class:`GraphResult`). Ctrl-C or SIGTERM stops the run the same way.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from datetime import datetime
from pathlib import Path
import signal
import threading
import time
from typing import Any, Callable, Sequence

from smc_tracker.errors import BadInputError
from smc_tracker.launcher.graph import Graph, launch, launch_fleet, make_graph, ROBOTS
from smc_tracker.launcher.monitor import GraphMonitor, STARTUP_TIMEOUT
from smc_tracker.launcher.params import (find_config, fleet_options, node_overrides,
                                         recorder_overrides)
from smc_tracker.launcher.processes import STOP_TIMEOUT, wait_escalate
from smc_tracker.launcher.system import check_rt_priority, pick_domain_id

__all__ = ['GraphSpec', 'GraphPlan', 'GraphResult', 'plan_graph', 'run_plan', 'run_graph',
           'Progress', 'END_LINGER', 'OK_EXIT_CODES']

END_LINGER = 0.3         # [s] recording continues this long after the robot stopped
PROGRESS_EVERY = 1.0     # [s] of wall time between two progress lines
# a node stopped by SIGINT exits 0, or with -SIGINT / 130 when rclpy let the signal through
OK_EXIT_CODES = (0, -signal.SIGINT, 130)

# progress(kind, text): kind 'progress' (about once a second), 'finished' or 'interrupted'
Progress = Callable[[str, str], None]


@dataclass
class GraphSpec:
    """
    The options of one run (the attribute names of ``smc-tracker run``'s options).

    ``None`` leaves the config's value; ``initial_pose``: 'X,Y,THETA' or three
    numbers; ``trajectories``: 'A,B' or a sequence (with ``robots``).
    """

    config: Path | str | None = None
    bag: Path | str | None = None
    duration: float | None = None
    trajectory: str | None = None
    waypoints: Path | str | None = None
    law: str | None = None
    controller: str | None = None
    initial_pose: Any = None
    namespace: str = ''
    domain_id: int | None = None
    lockstep: bool = False
    robots: int | None = None
    trajectories: str | Sequence[str] | None = None
    rt_priority: int = 0
    robot: str = 'sim'
    managed: bool = False
    storage: str = 'mcap'

    @classmethod
    def from_namespace(cls, args: Any) -> GraphSpec:
        """Return the spec of an ``argparse.Namespace`` (attributes it lacks: the defaults)."""
        given = {f.name: getattr(args, f.name) for f in fields(cls) if hasattr(args, f.name)}
        spec = cls(**given)
        spec.namespace = spec.namespace or ''
        spec.rt_priority = int(spec.rt_priority or 0)
        spec.robot = spec.robot or 'sim'
        return spec


@dataclass
class GraphPlan:
    """A checked run: every node's overrides, the bag, the domain; nothing started."""

    spec: GraphSpec
    config: Path
    overrides: dict[str, dict[str, Any]]
    namespaces: list[str]        # the robots' of a fleet; empty: one robot
    trajectories: list[str]      # a fleet's, in turn
    bag: Path
    domain_id: int
    duration: float              # [s] of run after the start
    label: str                   # 'circle: smc law=proposed'


@dataclass
class GraphResult:
    """What a run left: its bag, the nodes' exit codes, why it failed ('' = it did not)."""

    bag: Path
    log_dir: Path
    codes: dict[str, int] = field(default_factory=dict)
    failed: str = ''
    interrupted: bool = False
    steps: int = 0               # control steps seen by the monitor

    @property
    def bad_codes(self) -> dict[str, int]:
        """Return the nodes that exited otherwise than stopped (code -> not in OK_EXIT_CODES)."""
        return {n: c for n, c in self.codes.items() if c not in OK_EXIT_CODES}


def plan_graph(spec: GraphSpec) -> GraphPlan:
    """Check ``spec`` and work out the run (BadInputError / BadConfigError name the option)."""
    from smc_tracker.params import inputs
    check_rt_priority(spec.rt_priority)   # before anything else: nothing starts if refused
    config = Path(spec.config) if spec.config else find_config()
    cfg = inputs.load_config(str(config))  # fails early, naming the file and line
    overrides = node_overrides(spec)
    namespaces, trajectories = fleet_options(spec)
    if spec.robot not in ROBOTS:
        msg = f'--robot must be one of {", ".join(ROBOTS)}, got {spec.robot!r}'
        raise BadInputError(msg)
    if spec.robot == 'physical':
        if namespaces:
            msg = '--robot physical is not available with --robots'
            raise BadInputError(msg)
        overrides['sim_robot']['input_mode'] = cfg.input_mode
    rec_cfg = dict(getattr(cfg, 'recorder', {}) or {})
    for node, vals in recorder_overrides(rec_cfg, cfg.cmd_vel_type, cfg.output_mode,
                                         spec.robot, namespaces, spec.lockstep).items():
        overrides[node].update(vals)
    bag = Path(spec.bag) if spec.bag else Path('bags') / (
        'run-' + datetime.now().strftime('%Y%m%d-%H%M%S'))
    if bag.exists():
        msg = f'--bag: {str(bag)!r} exists already; a bag is never overwritten'
        raise BadInputError(msg)
    domain = pick_domain_id(spec.domain_id)
    ref_flat = dict(cfg.params.get('reference_publisher', {}))
    ref_flat.update(overrides['reference_publisher'])
    duration = float(spec.duration) if spec.duration is not None else float(cfg.duration)
    ctl = overrides['smc_controller']
    label = (f'{ref_flat.get("trajectory", cfg.trajectory_name)}: '
             f'{ctl.get("controller", cfg.controller.controller)} '
             f'law={ctl.get("law", cfg.controller.law)}')
    return GraphPlan(spec, config, overrides, namespaces, trajectories, bag, domain, duration,
                     label)


def _sigterm(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def run_plan(plan: GraphPlan, progress: Progress | None = None) -> GraphResult:
    """
    Start the planned graph, supervise it to its end, stop it; return what it left.

    A node that exits early, a start-up that times out or a run that does
    not finish is ``failed`` (with the node's log); Ctrl-C (and SIGTERM, when
    called from the main thread) stops the nodes and sets ``interrupted``.
    """
    spec = plan.spec
    main_thread = threading.current_thread() is threading.main_thread()
    old_term = signal.signal(signal.SIGTERM, _sigterm) if main_thread else None
    monitor = GraphMonitor(plan.domain_id)
    graph: Graph | None = None
    result = GraphResult(plan.bag, plan.bag.parent / f'{plan.bag.name}_logs')
    try:
        if plan.namespaces:
            graph = make_graph(plan.config, plan.bag, plan.domain_id, '',
                               force_namespaced=True)
            graph.rt_priority = spec.rt_priority
            monitor.watch([f'/{ns}/' for ns in plan.namespaces])
            launch_fleet(graph, plan.namespaces, plan.overrides, monitor.node, spec.storage,
                         plan.trajectories)
        else:
            graph = make_graph(plan.config, plan.bag, plan.domain_id, spec.namespace)
            graph.rt_priority = spec.rt_priority
            graph.robot = spec.robot
            monitor.watch([graph.topic('')])
            launch(graph, plan.overrides, monitor.node, spec.storage)
        result.log_dir = graph.log_dir
        result.failed = _supervise(graph, monitor, plan.duration, progress)
    except KeyboardInterrupt:
        result.interrupted = True
        if progress is not None:
            progress('interrupted', 'interrupted: stopping the nodes')
    except RuntimeError as exc:
        result.failed = str(exc)
    finally:
        result.codes = graph.stop() if graph is not None else {}
        result.steps = monitor.state_count
        monitor.close()
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
    return result


def run_graph(spec: GraphSpec, progress: Progress | None = None) -> GraphResult:
    """Plan and run one graph (:func:`plan_graph`, :func:`run_plan`)."""
    return run_plan(plan_graph(spec), progress)


def _supervise(graph: Graph, monitor: GraphMonitor, duration: float,
               progress: Progress | None) -> str:
    """Wait for the end of the run; return '' or the reason it failed."""
    start_wall = time.monotonic()
    started_at: float | None = None
    last_print = 0.0
    while True:
        monitor.spin_for(0.1)
        now = time.monotonic()
        for p in graph.dead():
            return (f'node {p.name} exited with code {p.proc.returncode} during the run; '
                    f'its log ({p.log}):\n{p.tail()}')
        if started_at is None and monitor.state_count:
            started_at = now
        if started_at is None and now - start_wall > STARTUP_TIMEOUT:
            return (f'no controller_state within {STARTUP_TIMEOUT} s of the start; '
                    f'logs in {graph.log_dir}')
        if monitor.finished:
            break
        if started_at is not None and monitor.elapsed > duration + 1.0:
            break  # the reference did not say it finished: stop at the duration
        if started_at is not None and now - started_at > max(3.0 * duration, duration + 30.0):
            return (f'the run did not finish: {now - started_at:.1f} s of wall time for '
                    f'{duration:g} s of run; logs in {graph.log_dir}')
        if progress is not None and started_at is not None and now - last_print >= PROGRESS_EVERY:
            last_print = now
            progress('progress', f't = {monitor.elapsed:6.2f} / {duration:g} s   position error '
                                 f'{monitor.pos_err:8.4f} m   control steps {monitor.state_count}')
    for p in graph.procs:  # the robot first: nothing moves after the end
        if p.name == 'sim_robot' and not p.exited():
            p.proc.send_signal(signal.SIGINT)
            wait_escalate(p.proc, STOP_TIMEOUT)
    monitor.spin_for(END_LINGER)
    if progress is not None:
        progress('finished', f'run finished: {monitor.state_count} control steps')
    return ''
