"""
A stopgap around :class:`smc_tracker.ros.params.ParameterManager` for the QoS parameters.

Creating an endpoint with ``QoSOverridingOptions`` declares its
``qos_overrides.*`` parameters, which runs the manager's set callbacks: each
declaration was logged as ``parameters set: ...`` and passed to the node's
``on_change`` (28 lines at the controller's start). Inside :func:`declaring`
the manager treats them as its own start-up declarations (no log, no
``on_change``). To be replaced by the manager ignoring names outside its
schema (issue 12). An invalid override (``depth: 0``) stops the node with
:class:`~smc_tracker.ros.params.StartupError` (exit code 2, a message naming
the parameters), not a traceback.
"""

from __future__ import annotations

import contextlib
from typing import Any, Iterator

__all__ = ['declaring']


@contextlib.contextmanager
def declaring(pm: Any) -> Iterator[None]:
    """Run the block as the manager's own declarations (endpoints with QoS overrides)."""
    from rclpy.qos_overriding_options import InvalidQosOverridesError
    from smc_tracker.ros.params import StartupError
    before = getattr(pm, '_declaring', False)
    pm._declaring = True
    try:
        yield
    except InvalidQosOverridesError as exc:
        node = pm.node
        msg = (f'node {node.get_name()!r}: invalid parameters: {exc} '
               '(the qos_overrides.<topic>.<publisher|subscription>.<policy> parameters)')
        raise StartupError(msg) from None
    finally:
        pm._declaring = before
