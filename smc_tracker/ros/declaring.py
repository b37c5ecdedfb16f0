"""
Endpoints with QoS overrides, created inside :func:`declaring`.

Creating an endpoint with ``QoSOverridingOptions`` declares its
``qos_overrides.*`` parameters; the :class:`~smc_tracker.ros.params.ParameterManager`
ignores names outside its schema (no check, no log, no ``on_change``). What
this block adds: an invalid override (``depth: 0``) stops the node with
:class:`~smc_tracker.ros.params.StartupError` (exit code 2, a message naming
the parameters), not a traceback.
"""

from __future__ import annotations

import contextlib
from typing import Any, Iterator

__all__ = ['declaring']


@contextlib.contextmanager
def declaring(pm: Any) -> Iterator[None]:
    """Turn an invalid QoS override of an endpoint made in the block into a StartupError."""
    from rclpy.qos_overriding_options import InvalidQosOverridesError
    from smc_tracker.ros.params import StartupError
    try:
        yield
    except InvalidQosOverridesError as exc:
        node = pm.node
        msg = (f'node {node.get_name()!r}: invalid parameters: {exc} '
               '(the qos_overrides.<topic>.<publisher|subscription>.<policy> parameters)')
        raise StartupError(msg) from None
