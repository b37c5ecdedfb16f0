"""
Helpers for tests that run the nodes as separate processes over DDS.

Every process gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and the test's
own ``ROS_DOMAIN_ID``, so parallel runs do not hear each other. The in-test
rclpy side uses its own :class:`rclpy.context.Context` with the same domain.

Domain ids: :func:`claim_domain` takes a free id of ``SMC_TEST_DOMAINS``
(``first-last``, default 100-119) under an exclusive file lock that it holds
until the test ends, so two test runs on one machine (two engineers, CI and a
developer) never share a domain, whatever tests they run.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

from smc_tracker.launcher.graph_probe import GraphProbe
import zygote

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / 'config' / 'smc_tracker.yaml'

__all__ = ['REPO', 'CONFIG', 'ros_env', 'start_node', 'stop_node', 'TestGraph', 'wait_for',
           'claim_domain', 'domain_range', 'wait_for_controller']

_LOCK_DIR = Path(tempfile.gettempdir()) / 'smc_tracker_test_domains'
_RESEND = 3.0  # [s] a service request unanswered this long is sent again (TestGraph._call)


def domain_range() -> tuple[int, int]:
    """Return the (first, last) domain ids the tests may use (``SMC_TEST_DOMAINS``)."""
    text = os.environ.get('SMC_TEST_DOMAINS', '100-119')
    try:
        first, last = (int(v) for v in text.split('-'))
    except ValueError:
        msg = f'SMC_TEST_DOMAINS must be first-last, e.g. 100-119, got {text!r}'
        raise ValueError(msg) from None
    if not 0 <= first <= last <= 232:
        msg = f'SMC_TEST_DOMAINS = {text!r} is out of range; valid: 0 <= first <= last <= 232'
        raise ValueError(msg)
    return first, last


@contextlib.contextmanager
def claim_domain(timeout: float = 120.0, span: tuple[int, int] | None = None) -> Iterator[int]:
    """
    Hold a free domain id of :func:`domain_range` for the ``with`` block.

    The id is locked with ``flock`` on a file per id, so concurrent test
    processes (any user of this checkout) get different ids; a crashed holder
    releases its lock when it dies. ``span`` (first, last) replaces the range
    (the benchmarks keep to their own, 160-179).
    """
    first, last = span or domain_range()
    _LOCK_DIR.mkdir(exist_ok=True)
    end = time.monotonic() + timeout
    while True:
        for d in _least_recently_used(first, last):
            path = _LOCK_DIR / f'{d}.lock'
            fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                continue
            try:
                yield d
            finally:
                with contextlib.suppress(OSError):
                    os.utime(path)   # released now: the last choice of the next claims
                fcntl.flock(fd, fcntl.LOCK_UN)
                os.close(fd)
            return
        if time.monotonic() > end:
            msg = f'no free ROS domain id in {first}-{last} after {timeout} s'
            raise TimeoutError(msg)
        time.sleep(0.5)


def _least_recently_used(first: int, last: int) -> list[int]:
    """
    Return the ids ``first..last``, the one released longest ago first (lock file mtime).

    A process that exits without a clean shutdown (a killed node) leaves its
    endpoints in the other participants' discovery for its lease time (Fast DDS:
    20 s), and a writer counts such a reader as matched. Taking the id released
    longest ago, not the lowest free one, keeps a test away from its
    predecessor's leftovers.
    """
    def released(d: int) -> float:
        try:
            return (_LOCK_DIR / f'{d}.lock').stat().st_mtime
        except OSError:
            return 0.0
    return sorted(range(first, last + 1), key=released)


def ros_env(domain_id: int) -> dict[str, str]:
    """Environment of a node process: localhost discovery, private domain, repo importable."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_STATIC_PEERS', None)
    env['PYTHONUNBUFFERED'] = '1'
    pp = env.get('PYTHONPATH', '')
    env['PYTHONPATH'] = str(REPO) + (os.pathsep + pp if pp else '')
    return env


def _param_arg(name: str, value: Any) -> str:
    if isinstance(value, bool):
        text = 'true' if value else 'false'
    elif isinstance(value, float):
        text = repr(value)
    elif isinstance(value, (list, tuple)):
        text = '[' + ','.join(f"'{v}'" if isinstance(v, str) else repr(v) for v in value) + ']'
    else:
        text = str(value)
    return f'{name}:={text}'


def start_node(module: str, params_file: str | os.PathLike[str] | None, domain_id: int,
               ns: str | None = None, remaps: Iterable[tuple[str, str]] = (),
               extra_params: Mapping[str, Any] | None = None,
               log_path: str | os.PathLike[str] | None = None
               ) -> subprocess.Popen | zygote.ForkedNode:
    """
    Start ``python -m <module> --ros-args ...`` with a private domain id.

    ``params_file`` is passed with ``--params-file``; ``extra_params`` as
    ``-p name:=value`` (after the file, so they win); ``remaps`` as ``-r from:=to``;
    ``ns`` as ``-r __ns:=/ns``. stdout and stderr go to ``log_path`` (default:
    a pipe, read them with ``communicate()`` after :func:`stop_node`). The process
    is forked from the test worker's zygote (``test/support/zygote.py``; ``SMC_TEST_FORK=0``
    starts a fresh interpreter instead).
    """
    args = ['--ros-args']
    if params_file is not None:
        args += ['--params-file', str(params_file)]
    for name, value in (extra_params or {}).items():
        args += ['-p', _param_arg(name, value)]
    for src, dst in remaps:
        args += ['-r', f'{src}:={dst}']
    if ns:
        args += ['-r', f'__ns:=/{ns.strip("/")}']
    if zygote.enabled():   # forked from a parent that has imported rclpy (test/support/zygote.py)
        return zygote.ForkedNode(module, args, ros_env(domain_id), REPO, log_path)
    cmd = [sys.executable, '-m', module, *args]
    if log_path is not None:
        out: Any = open(log_path, 'w')  # noqa: SIM115 (closed by the child's exit)
        return subprocess.Popen(cmd, env=ros_env(domain_id), stdout=out,
                                stderr=subprocess.STDOUT, cwd=str(REPO),
                                start_new_session=True)
    return subprocess.Popen(cmd, env=ros_env(domain_id), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, cwd=str(REPO),
                            start_new_session=True)


def stop_node(proc: subprocess.Popen, timeout: float = 5.0) -> int:
    """SIGINT the node (Ctrl-C), then SIGKILL after ``timeout`` [s]; returns the exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout)
    return int(proc.returncode)


def wait_for(cond: Callable[[], bool], timeout: float, spin: Callable[[], None] | None = None,
             period: float = 0.02) -> bool:
    """Spin (or sleep) until ``cond()`` is true or ``timeout`` [s] passes."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if spin is not None:
            spin()
        else:
            time.sleep(period)
        if cond():
            return True
    return bool(cond())


class TestGraph(GraphProbe):
    """
    An rclpy context + node in the test process on a private domain (a context manager).

    ``subscribe(topic, type, qos=None)`` records every message into a list (default
    reader history 1000: a lockstep run outpaces a probe spun by hand);
    ``wait_for_messages(topic, n, timeout)`` spins until n arrived. Its executor is
    rclpy's ``EventsExecutor`` (``SMC_TEST_EVENTS=0``: the ``SingleThreadedExecutor``).
    """

    __test__ = False  # not a pytest class

    def __init__(self, domain_id: int, name: str = 'test_probe') -> None:
        """Create the context and the node (localhost discovery, ``domain_id``)."""
        super().__init__(domain_id, name, events=os.environ.get('SMC_TEST_EVENTS', '1') != '0')
        self.messages: dict[str, list[Any]] = {}
        self.subscriptions: dict[str, Any] = {}

    def subscribe(self, topic: str, msg_type: Any, qos: Any = None) -> list[Any]:
        """Record every message on ``topic``; returns the (growing) list."""
        from rclpy.qos import QoSProfile
        box: list[Any] = self.messages.setdefault(topic, [])
        self.subscriptions[topic] = self.node.create_subscription(
            msg_type, topic, box.append, qos if qos is not None else QoSProfile(depth=1000))
        return box

    def wait_for_publishers(self, topic: str, n: int = 1, timeout: float = 30.0) -> bool:
        """Spin until the subscription on ``topic`` has matched ``n`` publishers."""
        sub = self.subscriptions[topic]
        return wait_for(lambda: sub.get_publisher_count() >= n, timeout, self.spin_once)

    def wait_for_messages(self, topic: str, n: int, timeout: float) -> list[Any]:
        """Spin until ``n`` messages arrived on a subscribed ``topic`` (or timeout)."""
        box = self.messages[topic]
        wait_for(lambda: len(box) >= n, timeout, self.spin_once)
        return box

    def spin_for(self, seconds: float) -> None:
        """Spin for ``seconds`` [s] of wall time."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.spin_once()

    def _call(self, node_name: str, service: str, srv_type: Any, request: Any,
              timeout: float) -> Any:
        """Call ``<node_name>/<service>`` and return its first response (TimeoutError if none)."""
        cli = self.node.create_client(srv_type, f'{node_name}/{service}')
        try:
            if not wait_for(cli.service_is_ready, timeout, self.spin_once):
                msg = f'service {node_name}/{service} not available'
                raise TimeoutError(msg)
            # the request again every _RESEND s until one is answered: "ready" means the
            # request topic matched; an answer sent before the response topic had matched
            # is lost (a CI run: set_parameters unanswered for 10 s on a slow moment). Only
            # for requests that may be repeated (the parameter services here)
            end = time.monotonic() + timeout
            futs = [cli.call_async(request)]
            while not any(f.done() for f in futs):
                left = end - time.monotonic()
                if left <= 0.0:
                    msg = f'{node_name}/{service} did not answer ({len(futs)} requests)'
                    raise TimeoutError(msg)
                if not wait_for(lambda: any(f.done() for f in futs), min(left, _RESEND),
                                self.spin_once):
                    futs.append(cli.call_async(request))
            return next(f for f in futs if f.done()).result()
        finally:
            self.node.destroy_client(cli)

    def set_parameters(self, node_name: str, params: Sequence[Any],
                       timeout: float = 10.0) -> list[Any]:
        """Call ``<node_name>/set_parameters`` with rclpy Parameters; returns the results."""
        from rcl_interfaces.srv import SetParameters
        req = SetParameters.Request(parameters=[p.to_parameter_msg() for p in params])
        return list(self._call(node_name, 'set_parameters', SetParameters, req, timeout).results)

    def get_parameters(self, node_name: str, names: Sequence[str],
                       timeout: float = 10.0) -> list[Any]:
        """Call ``<node_name>/get_parameters``; returns the plain values."""
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        req = GetParameters.Request(names=list(names))
        res = self._call(node_name, 'get_parameters', GetParameters, req, timeout)
        return [parameter_value_to_python(v) for v in res.values]


def wait_for_controller(g: TestGraph, timeout: float = 30.0) -> bool:
    """
    Spin until a ``controller_state`` message (status 1, waiting) came from the controller.

    Hearing it proves the controller's writer has matched the probe's reader
    (a match seen from the reader's side only, as ``wait_for_publishers``
    sees it, does not: the first messages of the run could be lost). Needs
    ``g.subscribe('controller_state', ...)`` first.
    """
    box = g.messages['controller_state']
    return wait_for(lambda: len(box) > 0, timeout, g.spin_once)


def stop_all(procs: list) -> list[str]:
    """Stop every node process (:func:`stop_node`); return their outputs."""
    outs = []
    for p in procs:
        stop_node(p)
        outs.append(p.communicate()[0] or '')
    return outs
