"""
Many robots in one process (``fleet``, ``smc-tracker run --robots N``), issue 12.

- two robots in one fleet process, the recorder in its own: both track their
  own trajectory (robot1 Condition 2, robot2 a circle), no crosstalk (each
  robot's reference is its own and it ends nearer its own end than the
  other's; how closely it tracks on the wall clock is a measurement, not
  checked), ``/diagnostics`` of all four loops in the bag;
- each robot's parameters are its own: read and set through each node's
  parameter service, a ``/robot2/...`` section reaches only robot2;
- bad fleet options are refused naming the option and the value.

The ``fleet`` processes the tests start themselves are forked from the
zygote (``ForkedNode``); ``smc-tracker run`` is a subprocess.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
from rclpy.parameter import Parameter
from ros_helpers import claim_domain, CONFIG, REPO, ros_env, stop_all, TestGraph, wait_for
from rosbags.rosbag2 import Reader
from smc_tracker import interface as ifc
from smc_tracker.analysis.align import aligned_series
from smc_tracker.core.references import Circle
from smc_tracker.launcher.bag import read_bag_run
from smc_tracker.launcher.params import namespaced_params_file
from smc_tracker.params import load_config
from smc_tracker.ros import fleet
from std_msgs.msg import Float64MultiArray
import zygote

# needs the ROS 2 Python packages (rclpy, messages); DDS only on localhost
pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]   # topics, identities, counts

DURATION = 5.0  # [s] the two trajectories' ends 24 m apart


def _fleet(argv: list[str], env: dict[str, str]) -> subprocess.Popen | zygote.ForkedNode:
    """Start ``python -m smc_tracker.ros.fleet ARGV`` (forked; ``SMC_TEST_FORK=0``: not)."""
    if zygote.enabled():
        return zygote.ForkedNode('smc_tracker.ros.fleet', argv, env, REPO)
    return subprocess.Popen([sys.executable, '-m', 'smc_tracker.ros.fleet', *argv], env=env,
                            cwd=str(REPO), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)


@pytest.mark.ros
def test_two_robots_in_one_process_track_without_crosstalk(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    with claim_domain() as domain:
        env = ros_env(domain)
        cmd = [sys.executable, '-m', 'smc_tracker.cli', 'run', '--robots', '2',
               '--trajectories', 'condition2,circle', '--domain-id', str(domain),
               '--duration', str(DURATION), '--quiet', '--bag', str(bag),
               '--json', str(tmp_path / 'm.json')]
        proc = subprocess.run(cmd, env=env, cwd=tmp_path, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout[-3000:]
    assert 'nodes stopped: bag_recorder 0, fleet 0' in proc.stdout, proc.stdout[-2000:]
    logs = sorted(p.name for p in (tmp_path / 'bag_logs').glob('*.log'))
    assert logs == ['bag_recorder.log', 'fleet.log'], logs      # one process for the robots
    with Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        diag = [c for c in reader.connections if c.topic == '/diagnostics']
        from rosbags.typesys import get_typestore, Stores
        ts = get_typestore(Stores.ROS2_JAZZY)
        names = {s.name for _c, _t, raw in reader.messages(connections=diag)
                 for s in ts.deserialize_cdr(raw, diag[0].msgtype).status}
    for ns in ('robot1', 'robot2'):
        for t in ('odom', 'reference', 'wheel_torques', 'controller_state'):
            assert counts[f'/{ns}/{t}'] > 10, counts
        assert {f'/{ns}/smc_controller: control loop', f'/{ns}/sim_robot: simulation'} <= names
    assert all(t.startswith(('/robot1/', '/robot2/')) or t in ('/clock', '/diagnostics')
               for t in counts), counts
    metrics = json.loads((tmp_path / 'm.json').read_text())
    trajectories = {'robot1': load_config(CONFIG).trajectory, 'robot2': Circle()}
    for ns, traj in trajectories.items():
        run = read_bag_run(bag, ns, DURATION)
        tr = run.ref_t - run.t0
        own = np.array([[r.x, r.y] for r in (traj.sample(t) for t in tr)])
        np.testing.assert_allclose(run.ref_pose[:, :2], own, atol=1e-6)
        assert len(aligned_series(run)['t']) > 10            # the controller tracked it
        assert 'final_position_error_m' in metrics[ns], metrics
    # where each robot ends after a real-time run is a measurement, not a check here:
    # bench/bench_realtime_figures.py (fleet_tracking)
    print({ns: round(m['final_position_error_m'], 5) for ns, m in metrics.items()})


@pytest.mark.ros
def test_each_robot_of_the_fleet_has_its_own_parameters(tmp_path: Path) -> None:
    params = namespaced_params_file(CONFIG, tmp_path / 'params.yaml')
    own = tmp_path / 'robot2.yaml'
    own.write_text('/robot2/reference_publisher:\n  ros__parameters:\n    trajectory: circle\n'
                   '/**:\n  ros__parameters:\n    wheel_separation: 0.5\n')   # a foreign key
    with claim_domain() as domain:
        proc = _fleet(['--robots', '2', '--ros-args', '--params-file', str(params),
                       '--params-file', str(own)], ros_env(domain))
        try:
            with TestGraph(domain) as g:
                rows = {ns: g.subscribe(f'/{ns}/controller_state', Float64MultiArray)
                        for ns in ('robot1', 'robot2')}
                assert wait_for(lambda: '/robot2/sim_robot' in
                                {f'{ns.rstrip("/")}/{n}' for n, ns in
                                 g.node.get_node_names_and_namespaces()}, 60.0, g.spin_once)
                traj = [g.get_parameters(f'/{ns}/reference_publisher', ['trajectory'], 60.0)[0]
                        for ns in ('robot1', 'robot2')]
                res = g.set_parameters('/robot2/smc_controller', [Parameter('law', value='sign')],
                                       60.0)
                laws = [g.get_parameters(f'/{ns}/smc_controller', ['law'], 60.0)[0]
                        for ns in ('robot1', 'robot2')]
                # both controllers tracking before the Ctrl-C: only a controller that sent a
                # tracking command sends (and logs) the final stop
                status = ifc.CONTROLLER_STATE_FIELDS.index('status')
                assert wait_for(lambda: all(any(m.data[status] == ifc.STATUS_TRACKING
                                                for m in box) for box in rows.values()),
                                120.0, g.spin_once)
        finally:
            out = stop_all([proc])[0]
    assert proc.returncode == 0, out[-3000:]
    assert traj == ['condition2', 'circle']
    assert res[0].successful and laws == ['proposed', 'sign']
    assert out.count('final stop') >= 2            # both controllers stopped on SIGINT


@pytest.mark.parametrize(('argv', 'words'), [
    (['--robots', '0'], '--robots must be in [1, 1000], got 0'),
    (['--namespaces', 'a,1b'], "namespace '1b' is not a valid ROS namespace"),
    (['--namespaces', 'a,a'], 'listed twice'),
    (['--nodes', 'sim_robot,planner'], "--nodes: unknown node 'planner'"),
])
def test_bad_fleet_options_are_refused_by_name(argv: list[str], words: str) -> None:
    with pytest.raises(ValueError) as exc:
        opts = fleet.parse_args(argv)
        fleet.namespaces_of(opts)
        fleet._node_names(opts.nodes)
    assert words in str(exc.value)


def test_fleet_refuses_a_namespace_remap(tmp_path: Path) -> None:
    env = dict(os.environ)
    env['PYTHONPATH'] = str(REPO)
    proc = _fleet(['--robots', '2', '--ros-args', '-r', '__ns:=/x'], env)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 2 and '__ns:=' in out and '--namespaces' in out, out
