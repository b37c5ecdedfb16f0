"""Reading bags: both storage formats, renamed and extra topics, broken bags."""

from __future__ import annotations

import math
from pathlib import Path
import shutil
from typing import Any

import bagfactory as bf
import numpy as np
import pytest

from smc_tracker.analysis.align import aligned_series
from smc_tracker.analysis.metrics import metrics_from_run
from smc_tracker.bag.access import match_topic
from smc_tracker.bag.read import read_run
from smc_tracker.core.metrics import METRIC_KEYS, metrics_of_run, SEGMENT_KEYS
from smc_tracker.interface import CONTROLLER_STATE_FIELDS


def _close(a: Any, b: Any) -> bool:
    if a is None or b is None or isinstance(a, bool):
        return a == b
    return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-9)


@pytest.fixture(scope='module')
def sim() -> tuple[dict[str, Any], Any]:
    """Return an offline run of Condition 2 (proposed law) and its params."""
    return bf.simulated_run(law='proposed', duration=2.0, dt=0.005)


@pytest.fixture(scope='module')
def bags(sim: tuple[dict[str, Any], Any], tmp_path_factory: pytest.TempPathFactory
         ) -> dict[str, Path]:
    """Return the same run written as sqlite3 and MCAP bags."""
    d = tmp_path_factory.mktemp('bags')
    msgs = bf.run_messages(sim[0])
    return {st: bf.write_bag(d / st, msgs, st) for st in ('sqlite3', 'mcap')}


def test_sqlite3_and_mcap_read_identically(bags: dict[str, Path]) -> None:
    a, b = read_run(bags['sqlite3']), read_run(bags['mcap'])
    assert (a.storage, b.storage) == ('sqlite3', 'mcap')
    for name in ('odom_t', 'odom_pose', 'odom_twist', 'ref_t', 'ref_pose', 'ref_vel',
                 'ref_accel', 'state', 'command_t', 'command'):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.counts == b.counts
    assert metrics_from_run(a) == metrics_from_run(b)


def test_bag_metrics_equal_offline_metrics(sim: tuple[dict[str, Any], Any],
                                           bags: dict[str, Path]) -> None:
    run, _ = sim
    want = metrics_of_run(run)
    got = metrics_from_run(read_run(bags['mcap']))
    assert set(got) == set(METRIC_KEYS + SEGMENT_KEYS)
    for k in METRIC_KEYS:
        assert _close(got[k], want[k]), (k, got[k], want[k])
    # the run really moves: a wrong alignment would not reproduce these
    assert want['rms_position_error_m'] > 1.0


def test_counts_and_times_of_the_run(sim: tuple[dict[str, Any], Any],
                                     bags: dict[str, Path]) -> None:
    run, _ = sim
    r = read_run(bags['sqlite3'])
    assert len(r.odom_t) == len(run.t)
    assert len(r.state) == len(run.signal('s1'))
    assert r.t0 == pytest.approx(bf.T0_NS * 1e-9)
    assert np.allclose(r.odom_t - r.t0, run.t, atol=1e-9)
    assert np.allclose(r.odom_pose[:, :2], run.state[:, :2])
    assert r.state_fields == CONTROLLER_STATE_FIELDS
    assert np.allclose(r.command, np.column_stack([run.signal('tau_r'), run.signal('tau_l')]))


def test_recomputed_surfaces_match_recorded(bags: dict[str, Path],
                                            sim: tuple[dict[str, Any], Any]) -> None:
    run, prm = sim
    r = read_run(bags['sqlite3'], state=None)
    assert not r.has_state
    s = aligned_series(r, prm)
    assert s['source'] == 'recomputed'
    k = len(run.signal('s1'))
    for name in ('s1', 's2', 'u1', 'u2'):
        assert np.allclose(s[name][:k], run.signal(name), rtol=1e-7, atol=1e-7), name


def test_extra_and_renamed_topics(sim: tuple[dict[str, Any], Any], tmp_path: Path) -> None:
    run, _ = sim
    names = {'odom': '/robot1/odom', 'reference': '/planner/ref_traj',
             'controller_state': '/robot1/controller_state', 'wheel_torques': '/robot1/tq'}
    msgs = bf.run_messages(run, names) + bf.extra_messages(2.0)
    bag = bf.write_bag(tmp_path / 'renamed', msgs, 'mcap')
    r = read_run(bag, reference='ref_traj', command='tq')
    assert r.odom_topic == '/robot1/odom'  # relative 'odom' matched the namespaced topic
    assert r.reference_topic == '/planner/ref_traj'
    assert r.command_topic == '/robot1/tq'
    assert '/rosout' in r.topics and '/rosout' not in r.counts
    want = metrics_of_run(run)
    got = metrics_from_run(r)
    for k in METRIC_KEYS:
        assert _close(got[k], want[k]), k


def test_missing_odometry_lists_topics(sim: tuple[dict[str, Any], Any], tmp_path: Path) -> None:
    msgs = [m for m in bf.run_messages(sim[0]) if m[0] != '/odom'] + bf.extra_messages(1.0)
    bag = bf.write_bag(tmp_path / 'noodom', msgs, 'sqlite3')
    with pytest.raises(ValueError, match='no odometry topic') as exc:
        read_run(bag)
    text = str(exc.value)
    for topic in ('/reference', '/controller_state', '/rosout', '/tf', '/battery'):
        assert topic in text


@pytest.mark.parametrize('storage', ['sqlite3', 'mcap'])
@pytest.mark.parametrize('fraction', [0.5, 0.95])
def test_truncated_bag_says_what_was_read(bags: dict[str, Path], tmp_path: Path,
                                          storage: str, fraction: float) -> None:
    bag = tmp_path / 'cut'
    shutil.copytree(bags[storage], bag)
    bf.truncate(bag, fraction)
    with pytest.raises(ValueError, match='truncated or corrupt') as exc:
        read_run(bag)
    text = str(exc.value)
    assert str(bag) in text
    assert 'what could be read' in text and '/odom: ' in text


def test_corrupt_bag_is_an_error(bags: dict[str, Path], tmp_path: Path) -> None:
    for storage in ('sqlite3', 'mcap'):
        bag = tmp_path / f'bad_{storage}'
        shutil.copytree(bags[storage], bag)
        f = bf.storage_file(bag)
        data = bytearray(f.read_bytes())
        n = len(data) // 3
        data[n:n + 4000] = bytes([0xA5]) * 4000
        f.write_bytes(bytes(data))
        with pytest.raises(ValueError, match='truncated or corrupt'):
            read_run(bag)


def test_not_a_bag(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match='does not exist'):
        read_run(tmp_path / 'nothing')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(ValueError, match='no metadata.yaml'):
        read_run(tmp_path / 'empty')


def test_storage_file_without_metadata(bags: dict[str, Path], tmp_path: Path) -> None:
    bag = tmp_path / 'nometa'
    shutil.copytree(bags['mcap'], bag)
    (bag / 'metadata.yaml').unlink()
    r = read_run(bag)
    assert len(r.odom_t) == len(read_run(bags['mcap']).odom_t)


def test_match_topic() -> None:
    topics = ['/odom', '/robot1/odom_filtered', '/a/reference', '/b/reference', '/rosout']
    assert match_topic('odom', topics) == '/odom'
    assert match_topic('/odom', topics) == '/odom'
    assert match_topic('odom_filtered', topics) == '/robot1/odom_filtered'
    assert match_topic('/odom_filtered', topics) is None
    assert match_topic('cmd_vel', topics) is None
    with pytest.raises(ValueError, match='ambiguous'):
        match_topic('reference', topics)
    assert match_topic('a/reference', topics) == '/a/reference'


@pytest.mark.parametrize('storage', ['sqlite3', 'mcap'])
def test_salvage_reads_the_intact_prefix(bags: dict[str, Path], tmp_path: Path,
                                         storage: str) -> None:
    full = read_run(bags[storage])
    bag = tmp_path / 'cut'
    shutil.copytree(bags[storage], bag)
    bf.truncate(bag, 0.6)
    part = read_run(bag, allow_salvage=True)
    n = len(part.odom_t)
    assert 0.3 * len(full.odom_t) < n < len(full.odom_t)
    assert np.array_equal(part.odom_t, full.odom_t[:n])
    assert np.array_equal(part.odom_pose, full.odom_pose[:n])
    assert np.array_equal(part.state, full.state[:len(part.state)])


def test_a_resent_stamp_is_read_once_the_first_kept(sim: tuple[dict[str, Any], Any],
                                                    bags: dict[str, Path],
                                                    tmp_path: Path) -> None:
    # lockstep: a start held longer than lockstep_resend leaves the first odometry (and the
    # reference's answer to it) twice in the bag, the copy received a second later; the copy
    # here carries another pose, so keeping the wrong one would show
    msgs = bf.run_messages(sim[0])
    first = {topic: m for topic, _typ, _ns, m in msgs[:2]}
    ns0 = min(ns for _t, _typ, ns, _m in msgs)
    od = first['/odom']
    copy_odom = bf.odom_msg(od.header.stamp.sec * 1_000_000_000 + od.header.stamp.nanosec,
                            od.pose.pose.position.x + 0.5, od.pose.pose.position.y, 0.0, 0.0, 0.0)
    dup = [('/odom', 'nav_msgs/msg/Odometry', ns0 + 1_000_000_000 + 7, copy_odom),
           ('/reference', 'trajectory_msgs/msg/MultiDOFJointTrajectory',
            ns0 + 1_000_000_000 + 8, first['/reference'])]
    bag = bf.write_bag(tmp_path / 'resent', msgs + dup, 'mcap')
    got, want = read_run(bag), read_run(bags['mcap'])
    assert got.counts['/odom'] == want.counts['/odom'] + 1   # the copy is in the bag
    assert np.array_equal(got.odom_t, want.odom_t)
    assert np.array_equal(got.odom_pose, want.odom_pose)
    assert np.array_equal(got.ref_t, want.ref_t)
    assert metrics_from_run(got) == metrics_from_run(want)
