"""
The graph launcher: the package's nodes as processes over DDS, recorded to a bag, in-process.

``run_graph(GraphSpec(...))`` starts ``bag_recorder``, ``smc_controller``,
``reference_publisher`` and ``sim_robot`` (or one ``fleet`` process), supervises
them to the end of the run, stops them cleanly and returns the bag and the
exit codes. Used by ``smc-tracker run`` (:mod:`smc_tracker.cli.run`),
by ``smc-tracker experiment --ros`` and by the benchmarks. One idea a module:

- :mod:`.params`: each node's ``-p`` overrides and params files;
- :mod:`.system`: the DDS domain, a node's environment, real-time priority;
- :mod:`.processes`: node processes started with logs and stopped in order;
- :mod:`.graph_probe`: a private rclpy context and node watching the graph;
- :mod:`.monitor`: the launcher's own node (start-up waits, progress);
- :mod:`.graph`: the start order of the package's graph;
- :mod:`.run`: one run, planned, supervised and stopped;
- :mod:`.bag`: the run's bag read back per robot.
"""

from __future__ import annotations

from smc_tracker.launcher.run import GraphPlan, GraphResult, GraphSpec, plan_graph, run_graph, \
    run_plan

__all__ = ['GraphSpec', 'GraphPlan', 'GraphResult', 'plan_graph', 'run_plan', 'run_graph']
