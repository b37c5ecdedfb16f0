"""Fixtures shared by the core tests (pure numpy; no DDS traffic)."""

from __future__ import annotations

import os
import pathlib
import re
import signal
import sys
from typing import Iterator

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
# a suite started in the background of a shell without job control inherits SIGINT ignored,
# and so would every process it starts: the Ctrl-C tests then see no Ctrl-C
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

# make ``import smc_tracker`` work from a source checkout without installing
_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if _ROOT not in sys.path:
    sys.path.insert(0, _ROOT)
# the test helpers (test/support/: the independent robot, the DDS helpers, the bag factory)
_SUPPORT = os.path.join(_ROOT, 'test', 'support')
if _SUPPORT not in sys.path:
    sys.path.insert(0, _SUPPORT)

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from smc_tracker.core.controllers import ControllerParams  # noqa: E402
from smc_tracker.core.disturbance import DisturbanceParams  # noqa: E402
from smc_tracker.core.limits import LimitParams  # noqa: E402


@pytest.fixture
def ros_domain() -> Iterator[int]:
    """Return a ROS domain id held for the test (``ros_helpers.claim_domain``, flock)."""
    from ros_helpers import claim_domain
    with claim_domain() as domain:
        yield domain


@pytest.fixture
def rng() -> np.random.Generator:
    """Return a seeded random generator (the same draws on every run)."""
    return np.random.default_rng(20260512)


@pytest.fixture
def no_disturbance() -> DisturbanceParams:
    """Return a disabled disturbance: f = 0."""
    return DisturbanceParams(enabled=False)


@pytest.fixture
def ideal_params() -> ControllerParams:
    """Return the default gains with every actuator limit off."""
    return ControllerParams(limits=LimitParams.off())


# ---- test tiers: the fast tier runs without the ROS 2 Python packages ----
def _ros_installed() -> bool:
    """Return True when rclpy and the message packages import."""
    try:
        import nav_msgs.msg  # noqa: F401
        import rclpy  # noqa: F401
    except ImportError:
        return False
    return True


_FILE_MARK = re.compile(r'^pytestmark\s*=.*\bpytest\.mark\.ros\b', re.M)


def pytest_ignore_collect(collection_path: pathlib.Path,
                          config: pytest.Config) -> bool | None:
    """
    Leave out the files marked ``ros`` when ROS is not installed and ``ros`` is deselected.

    ``pytest -m "not ros and not slow"`` in a venv without the ``ros`` extra
    then never imports a file that needs rclpy or the messages (a file marks
    itself with a module-level ``pytestmark = pytest.mark.ros``). Any other
    run without ROS still collects them and fails loudly on the import.
    """
    if collection_path.suffix != '.py' or not collection_path.name.startswith('test_'):
        return None
    if 'not ros' not in (config.getoption('markexpr') or '') or _ros_installed():
        return None
    return bool(_FILE_MARK.search(collection_path.read_text())) or None


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """
    Run the ``slow`` tests first; put every ``ros`` test not ``load_tolerant`` in one group.

    The longest tests first: the xdist workers then share out the short ones
    as they finish, instead of one long test starting last and running on
    alone (the order within each kind is kept). A test not marked
    ``load_tolerant`` (its checks would depend on the CPU's latency) runs one
    after the other with the others of its kind, in one worker. Every test of
    the suite is ``load_tolerant`` (docs/testing.md, the rule); the group is
    the fallback for a new test that is not.
    """
    items.sort(key=lambda item: item.get_closest_marker('slow') is None)
    group = pytest.mark.xdist_group('ros')
    for item in items:
        if _realtime(item):
            item.add_marker(group)


def _realtime(item: pytest.Item) -> bool:
    """Say whether ``item`` is a ``ros`` test whose checks depend on the CPU's latency."""
    return (item.get_closest_marker('ros') is not None
            and item.get_closest_marker('load_tolerant') is None)
