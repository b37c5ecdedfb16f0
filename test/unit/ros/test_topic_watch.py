"""
The recorder's reading of a topic's publishers (ros/topic_watch.py), on an injected time.

The graph is a list of the publishers' types at each check and the time
since the recorder started a number: the no-publisher warning comes once, at
the first check at or after ``no_publisher_warning``, never once a
publisher was seen; a type mismatch asks for the type most publishers offer,
warned once per set of types.
"""

from __future__ import annotations

from smc_tracker.ros.bag_topics import TopicSpec
from smc_tracker.ros.topic_watch import TopicState

ODOM = 'nav_msgs/msg/Odometry'
TWIST = 'geometry_msgs/msg/Twist'
STAMPED = 'geometry_msgs/msg/TwistStamped'


def _state(msgtype: str = ODOM) -> TopicState:
    return TopicState(TopicSpec('odom', msgtype, 'reliable', 'volatile', 10), '/odom', msgtype)


def _levels(st: TopicState) -> list[str]:
    return [level for level, _text in st.log]


def test_no_publisher_is_warned_once_at_the_limit_then_its_arrival_said() -> None:
    st = _state()
    for k in range(20):   # checks every 0.25 s, nothing published
        assert st.on_graph([], 0.25 * k, 4.0) is None
    assert _levels(st) == ['warning']                   # once, at 4 s (k = 16)
    assert 'no publisher after 4 s' in st.log[0][1] and f'subscribed as {ODOM}' in st.log[0][1]
    assert st.on_graph([ODOM], 5.0, 4.0) is None
    assert st.log[-1] == ('info', '/odom: a publisher appeared; recording it')
    assert st.on_graph([], 100.0, 4.0) is None          # it left: not warned again
    assert len(st.log) == 2


def test_the_no_publisher_warning_boundary_and_its_off_switch() -> None:
    st = _state()
    assert st.on_graph([], 4.0 - 1e-9, 4.0) is None and st.log == []
    assert st.on_graph([], 4.0, 4.0) is None and _levels(st) == ['warning']
    off = _state()
    assert off.on_graph([], 1e6, 0.0) is None and off.log == []
    seen = _state()
    seen.on_graph([ODOM], 1.0, 4.0)
    assert seen.on_graph([], 10.0, 4.0) is None and seen.log == []   # seen before: silent


def test_another_type_is_recorded_as_most_publishers_offer_it_warned_once() -> None:
    st = _state(TWIST)
    assert st.on_graph([STAMPED, STAMPED, 'std_msgs/msg/Bool'], 1.0, 4.0) == STAMPED
    assert _levels(st) == ['warning']
    assert 'published as geometry_msgs/msg/TwistStamped, std_msgs/msg/Bool, not' in st.log[0][1]
    assert 'recording it as geometry_msgs/msg/TwistStamped' in st.log[0][1]
    assert st.on_graph([STAMPED, STAMPED, 'std_msgs/msg/Bool'], 1.25, 4.0) == STAMPED
    assert len(st.log) == 1                             # the same set: not warned again
    st.msgtype = STAMPED                                # the node switched
    assert st.on_graph([STAMPED], 1.5, 4.0) is None and len(st.log) == 1


def test_several_types_keep_the_subscribed_one_warned_once() -> None:
    st = _state(TWIST)
    assert st.on_graph([TWIST, STAMPED], 1.0, 4.0) is None
    assert st.log == [('warning', '/odom: published with several types (geometry_msgs/msg/'
                                  'Twist, geometry_msgs/msg/TwistStamped); recording '
                                  'geometry_msgs/msg/Twist only')]
    assert st.on_graph([STAMPED, TWIST], 1.25, 4.0) is None and len(st.log) == 1
    assert st.on_graph([TWIST], 1.5, 4.0) is None and len(st.log) == 1
