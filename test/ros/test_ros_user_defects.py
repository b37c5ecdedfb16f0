"""
smc_controller as a ROS user meets it.

Plan and trajectory from any publisher, QoS hints, run-time controller switches, one log line
per change, a quiet exit, --help, advertised ranges of accepted values only.
"""

from __future__ import annotations

import math
import time
from types import SimpleNamespace
from typing import Any, Iterator

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSPolicyKind, QoSProfile
from smc_tracker.params import check_value, SCHEMAS
from smc_tracker.ros import qos as rq
from smc_tracker.ros.node_main import run_node
from smc_tracker.ros.params import descriptor

pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]   # in-process nodes, counts


class _Log:
    """A logger recording (level, text)."""

    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def info(self, text: str, **_kw: Any) -> None:
        self.lines.append(('info', text))

    def warning(self, text: str, **_kw: Any) -> None:
        self.lines.append(('warning', text))

    def error(self, text: str, **_kw: Any) -> None:
        self.lines.append(('error', text))

    def debug(self, text: str, **_kw: Any) -> None:
        self.lines.append(('debug', text))


@pytest.fixture
def ctx(ros_domain: int) -> Iterator[rclpy.Context]:
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


def _controller(ctx: rclpy.Context, **params: Any) -> Any:
    from smc_tracker.ros.controller_node import SmcController
    return SmcController(context=ctx, enable_rosout=False,
                         parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def _path(n: int = 5) -> Path:
    msg = Path()
    msg.header.frame_id = 'odom'
    for i in range(n):
        ps = PoseStamped()
        ps.header.frame_id = 'odom'
        ps.pose.position.x = 0.2 * i
        ps.pose.orientation.w = 1.0
        msg.poses.append(ps)
    return msg


def _spin(ex: SingleThreadedExecutor, cond: Any, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.02)
        if cond():
            return True
    return cond()


# plan / trajectory from a volatile and from a latched publisher ---------------------------
HANG = 60.0   # [s] only a hang takes this long


def _count_copies(node: Any) -> list[str]:
    """Record the side of every copy the node's twin subscriptions hand on (before the filter)."""
    sides: list[str] = []
    real = node._on_raw

    def on_raw(source: str, raw: Any, twin: Any) -> None:
        sides.append(twin[1] if twin is not None else 'none')
        real(source, raw, twin)
    node._on_raw = on_raw
    return sides


@pytest.mark.parametrize('durability', ['volatile', 'transient_local'])
def test_plan_from_a_volatile_or_latched_publisher_is_taken_once(
        ctx: rclpy.Context, durability: str) -> None:
    node = _controller(ctx)
    copies = _count_copies(node)
    src = rclpy.create_node('planner', context=ctx, enable_rosout=False)
    qos = QoSProfile(depth=1, durability=(DurabilityPolicy.VOLATILE if durability == 'volatile'
                                          else DurabilityPolicy.TRANSIENT_LOCAL))
    pub = src.create_publisher(Path, 'plan', qos)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(src)
    try:
        # a latched publisher matches both subscriptions, a volatile one only the volatile;
        # matched seen from both ends (the publisher's count alone may include the readers
        # a previous user of the domain left in discovery for their lease time)
        want = 2 if durability == 'transient_local' else 1
        mine = [s for s in node._raw_subs if s.topic_name == '/plan']
        assert _spin(ex, lambda: pub.get_subscription_count() >= want
                     and sum(s.get_publisher_count() for s in mine) >= want, HANG)
        for k, n in enumerate((5, 6), start=1):   # a new plan: taken
            pub.publish(_path(n))
            # every copy of it handed on (one per matched subscription): the filter has
            # judged them all, so a second copy cannot come later
            assert _spin(ex, lambda: len(copies) >= k * want and node.loop.seq >= k, HANG), \
                (copies, node.loop.seq)
            assert node.loop.seq == k and len(copies) == k * want, (copies, node.loop.seq)
    finally:
        ex.shutdown()
        node.destroy_node()
        src.destroy_node()


def test_latched_plan_published_before_the_controller_reaches_it(ctx: rclpy.Context) -> None:
    src = rclpy.create_node('planner', context=ctx, enable_rosout=False)
    pub = src.create_publisher(Path, 'plan',
                               QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    pub.publish(_path())
    node = _controller(ctx)
    copies = _count_copies(node)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(src)
    try:
        # the history, on the latched side (a volatile reader gets no past sample): one copy
        assert _spin(ex, lambda: node.loop.seq >= 1, HANG)
        mine = [s for s in node._raw_subs if s.topic_name == '/plan']
        assert _spin(ex, lambda: sum(s.get_publisher_count() for s in mine) >= 2, HANG)
        assert node.loop.seq == 1 and copies == ['latched'], copies
    finally:
        ex.shutdown()
        node.destroy_node()
        src.destroy_node()


def test_twin_filter_drops_the_copy_only() -> None:
    from smc_tracker.ros.twin_inputs import TwinFilter
    f = TwinFilter(window=2.0)
    assert f.accept('latched', b'a', 0.0)
    assert not f.accept('volatile', b'a', 0.01)     # the copy on the other subscription
    assert f.accept('latched', b'a', 0.02)          # sent again: new
    assert f.accept('latched', b'b', 0.03)
    assert not f.accept('volatile', b'b', 0.04)
    assert not f.accept('volatile', b'a', 0.05)     # the resend's copy
    assert f.accept('volatile', b'c', 0.06)         # a volatile publisher: no copy comes
    assert f.accept('volatile', b'c', 0.07)
    assert f.accept('latched', b'c', 5.0)           # long after: not a copy
    assert f.dropped == 3
    with pytest.raises(ValueError, match='window must be > 0 s, got 0.0'):
        TwinFilter(0.0)


# the incompatible-QoS hint names values of the policy ---------------------------------------
def test_incompatible_qos_hint_names_valid_values() -> None:
    log = _Log()
    node = SimpleNamespace(resolve_topic_name=lambda t: f'/robot1/{t}', get_logger=lambda: log)

    def hint(topic: str, kind: str, policy: int) -> str:
        log.lines.clear()
        rq._incompatible_logger(node, topic, kind, None)(  # type: ignore[arg-type]
            SimpleNamespace(last_policy_kind=policy))
        assert len(log.lines) == 1 and log.lines[0][0] == 'warning'
        return log.lines[0][1]
    text = hint('plan', 'subscription', int(QoSPolicyKind.DURABILITY))
    assert 'qos_overrides./robot1/plan.subscription.durability' in text
    assert 'volatile or transient_local' in text and 'best_effort' not in text
    text = hint('odom', 'subscription', int(QoSPolicyKind.RELIABILITY))
    assert 'qos_overrides./robot1/odom.subscription.reliability to reliable or best_effort' \
        in text
    text = hint('odom', 'publisher', int(QoSPolicyKind.DEADLINE))
    assert 'not overridable' in text and 'qos_overrides' not in text


# run-time controller switches: the start-up's controller defaults -------------------------
def test_controller_switch_at_run_time_applies_the_controllers_defaults(
        ctx: rclpy.Context) -> None:
    started = _controller(ctx, controller='smc-paper')
    ref = started.pm.flat['lambda1'], started.pm.flat['lambda2']
    started.destroy_node()
    assert ref == (1.0, 1.0)
    node = _controller(ctx)
    try:
        assert node.get_parameter('lambda1').value == 2.0
        assert node.set_parameters([Parameter('controller', value='smc-paper')])[0].successful
        assert (node.pm.flat['lambda1'], node.pm.flat['lambda2']) == ref
        assert node.get_parameter('lambda1').value == 1.0      # the parameter says it too
        assert node.pm.value.lambda1 == 1.0 and node.loop.prm.lambda1 == 1.0
        assert node.set_parameters([Parameter('controller', value='smc')])[0].successful
        assert node.get_parameter('lambda2').value == 2.0
        # a value set explicitly is kept across a switch (as -p lambda1:=3.0 at start-up)
        assert node.set_parameters([Parameter('lambda1', value=3.0)])[0].successful
        assert node.set_parameters([Parameter('controller', value='smc-paper')])[0].successful
        assert node.get_parameter('lambda1').value == 3.0
        assert node.get_parameter('lambda2').value == 1.0
    finally:
        node.destroy_node()


def test_explicit_start_up_value_survives_a_switch(ctx: rclpy.Context) -> None:
    node = _controller(ctx, lambda2=4.0)
    try:
        assert node.set_parameters([Parameter('controller', value='smc-paper')])[0].successful
        assert node.get_parameter('lambda2').value == 4.0
        assert node.get_parameter('lambda1').value == 1.0
    finally:
        node.destroy_node()


# one log line per change ------------------------------------------------------------------
def test_one_log_line_per_parameter_change(ctx: rclpy.Context) -> None:
    node = _controller(ctx)
    log = _Log()
    node.get_logger = lambda: log   # type: ignore[method-assign]
    try:
        assert node.set_parameters([Parameter('k1', value=7.5)])[0].successful
        assert log.lines == [('info', 'parameters set: k1=7.5')]
        log.lines.clear()
        res = node.set_parameters([Parameter('k2', value=3.0), Parameter('l1', value=0.9),
                                   Parameter('k1', value=7.5)])     # k1 unchanged
        assert all(r.successful for r in res)
        assert log.lines == [('info', 'parameters set: k2=3.0'),
                             ('info', 'parameters set: l1=0.9')]
        log.lines.clear()
        assert node.set_parameters([Parameter('controller', value='smc-paper')])[0].successful
        assert len(log.lines) == 1
        assert log.lines[0][1].startswith("parameters set: controller='smc-paper', lambda1=1.0")
        log.lines.clear()
        assert not node.set_parameters([Parameter('k1', value=0.0)])[0].successful
        assert log.lines == []
    finally:
        node.destroy_node()


# a controller that never tracked exits quietly -------------------------------------------
def test_idle_controller_exits_without_command_or_warning(ctx: rclpy.Context) -> None:
    from std_msgs.msg import Float64MultiArray
    node = _controller(ctx)
    log = _Log()
    node.get_logger = lambda: log   # type: ignore[method-assign]
    sent: list[Any] = []
    node.cmd_pub.publish = sent.append   # type: ignore[method-assign]
    states: list[Any] = []
    node.state_pub.publish = states.append   # type: ignore[method-assign]
    try:
        node.on_shutdown()
        assert sent == [] and states == []
        assert [ln for ln in log.lines if ln[0] in ('warning', 'error')] == []
        # once it has tracked, the final stop is sent (stop_repeats times)
        node.gate.tracked = True
        node.on_shutdown()
        assert len(sent) == node.gate.stop_repeats == 3
        assert all(isinstance(m, Float64MultiArray) for m in sent)
    finally:
        node.destroy_node()


# --help ---------------------------------------------------------------------------------
def test_help_prints_and_exits_zero_without_starting(capsys: pytest.CaptureFixture[str]) -> None:
    built: list[int] = []

    def factory() -> Any:
        built.append(1)
        raise AssertionError('the node must not be built')
    assert run_node(factory, 'smc_controller', ['smc_controller', '--help']) == 0
    out = capsys.readouterr().out
    assert out.startswith('usage: ros2 run smc_tracker smc_controller')
    assert '  k1 (double, default ' in out and 'lambda1' in out
    assert built == []


def test_help_flag_only_outside_ros_args() -> None:
    from smc_tracker.ros.node_main import wants_help
    assert wants_help(['x', '-h'])
    assert not wants_help(['x', '--ros-args', '-r', '__node:=h', '--', 'y'])
    assert not wants_help(['x', '--ros-args', '--help'])   # rcl's own, inside --ros-args


# advertised ranges hold only accepted values --------------------------------------------
def test_advertised_ranges_hold_only_accepted_values() -> None:
    checked = 0
    for node, specs in SCHEMAS.items():
        for spec in specs:
            d = descriptor(spec)
            ranges = list(d.floating_point_range) + list(d.integer_range)
            if not ranges:
                continue
            lo, hi = ranges[0].from_value, ranges[0].to_value
            for v in (lo, hi):
                check_value(spec, v)    # raises if the advertised bound is refused
            if spec.lo_open:
                assert lo > spec.lo, (node, spec.name)
                assert f'> {spec.lo}' in d.description
                with pytest.raises(ValueError):
                    check_value(spec, type(lo)(spec.lo))
            if spec.hi_open:
                assert hi < spec.hi, (node, spec.name)
            checked += 1
    assert checked > 50
    k1 = next(s for s in SCHEMAS['smc_controller'] if s.name == 'k1')
    assert descriptor(k1).floating_point_range[0].from_value == math.nextafter(0.0, 1.0)
    p = next(s for s in SCHEMAS['smc_controller'] if s.name == 'p')
    rng = descriptor(p).floating_point_range[0]
    assert 0.0 < rng.from_value and rng.to_value < 1.0
