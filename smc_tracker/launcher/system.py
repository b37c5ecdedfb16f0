"""
Where a graph's processes run: their DDS domain, their environment, their scheduling.

:func:`pick_domain_id` chooses the domain (asked for, else
``$ROS_DOMAIN_ID``, else one where no node is seen); :func:`node_env` is a
node process's environment (localhost discovery, that domain, this process's
``smc_tracker``); :func:`check_rt_priority` refuses a SCHED_FIFO priority this
process may not use before anything starts, and :func:`fifo_preexec` puts a
child under it.
"""

from __future__ import annotations

import os
from pathlib import Path
import random
import site
import time
from typing import Any

import smc_tracker
from smc_tracker.errors import BadInputError

__all__ = ['pick_domain_id', 'node_env', 'check_rt_priority', 'fifo_preexec',
           'RT_PRIORITY_MAX', 'DOMAIN_MAX']

RT_PRIORITY_MAX = 99     # SCHED_FIFO priorities are 1..99 on Linux
DOMAIN_MAX = 232         # the largest ROS_DOMAIN_ID (Fast DDS ports stay below 65535)
QUIET_WAIT = 0.6         # [s] a domain is free when no node is seen on it this long


def _domain_is_quiet(domain_id: int, wait: float = QUIET_WAIT) -> bool:
    """Whether no ROS node is seen on ``domain_id`` (localhost discovery) within ``wait``."""
    from smc_tracker.launcher.graph_probe import GraphProbe
    name = 'smc_tracker_domain_probe'
    with GraphProbe(domain_id, name, enable_rosout=False,
                    start_parameter_services=False) as probe:
        time.sleep(wait)
        return not [n for n in probe.node.get_node_names() if n != name]


def pick_domain_id(requested: int | None) -> int:
    """Choose ``requested``, else ``$ROS_DOMAIN_ID``, else a domain in [1, 101] with no node."""
    if requested is not None:
        if not 0 <= requested <= DOMAIN_MAX:
            msg = f'--domain-id must be in [0, {DOMAIN_MAX}], got {requested}'
            raise BadInputError(msg)
        return requested
    env = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if env:
        try:
            return int(env)
        except ValueError:
            msg = f'ROS_DOMAIN_ID must be an integer, got {env!r}'
            raise BadInputError(msg) from None
    candidates = random.sample(range(1, 102), 8)
    for d in candidates:
        if _domain_is_quiet(d):
            return d
    return candidates[-1]


def node_env(domain_id: int) -> dict[str, str]:
    """
    Return the environment of a node process (localhost discovery, ``domain_id``).

    The node runs ``python -m smc_tracker...`` with this process's
    interpreter; it must import the same ``smc_tracker``. An installed
    package is on that interpreter's path already; a package imported from
    elsewhere (a source tree, by ``PYTHONPATH`` or the current directory)
    has the directory holding it put first on the child's ``PYTHONPATH``.
    """
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['PYTHONUNBUFFERED'] = '1'
    root = Path(smc_tracker.__file__).resolve().parents[1]
    sites = {Path(p).resolve() for p in [*site.getsitepackages(), site.getusersitepackages()]}
    if root not in sites:
        old = env.get('PYTHONPATH')
        env['PYTHONPATH'] = str(root) + (os.pathsep + old if old else '')
    return env


def check_rt_priority(priority: int) -> None:
    """
    Refuse a ``--rt-priority`` that is out of range or that this process may not use.

    The check sets SCHED_FIFO on the calling thread and restores normal
    scheduling at once: what the node processes would be refused is refused
    here, before any node starts.
    """
    if priority == 0:
        return
    if not 1 <= priority <= RT_PRIORITY_MAX:
        msg = f'--rt-priority must be 0 (off) or 1..{RT_PRIORITY_MAX}, got {priority}'
        raise BadInputError(msg)
    if not hasattr(os, 'SCHED_FIFO'):
        msg = f'--rt-priority {priority}: SCHED_FIFO is not available on this system'
        raise BadInputError(msg)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        msg = (f'--rt-priority {priority}: SCHED_FIFO refused ({exc}); run as root, with '
               'CAP_SYS_NICE, or raise the rtprio limit (/etc/security/limits.conf)')
        raise BadInputError(msg) from None
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def fifo_preexec(priority: int) -> Any:
    """Return a ``preexec_fn`` putting the child under SCHED_FIFO ``priority`` (None for 0)."""
    if priority == 0:
        return None

    def setup() -> None:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    return setup
