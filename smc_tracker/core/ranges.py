"""
The valid range of every numeric field of the core's frozen parameter dataclasses, in one place.

A range is ``(low, high, low open, high open)``. The dataclasses check their
fields against these tables (:class:`~smc_tracker.core.controllers.ControllerParams`,
:class:`~smc_tracker.core.limits.LimitParams`,
:class:`~smc_tracker.core.model.RobotParams`,
:class:`~smc_tracker.core.disturbance.DisturbanceParams`), and the parameter
schema (:mod:`smc_tracker.params.schema`) takes the range of each parameter
that sets such a field from here, so the offline checks and the parameter
file's cannot disagree.
"""

from __future__ import annotations

import math

__all__ = ['Range', 'PARAM_RANGES', 'LIMIT_RANGES', 'ROBOT_RANGES', 'DISTURBANCE_RANGES',
           'in_range', 'range_text']

Range = tuple[float, float, bool, bool]

# ControllerParams: name -> range (dt: offline runs step down to 1e-6 s; a node's control
# period, a timer period too, is the narrower range of its own dt parameter)
PARAM_RANGES: dict[str, Range] = {
    'k1': (0.0, 1e6, True, False), 'k2': (0.0, 1e6, True, False),
    'l1': (0.0, 1e6, False, False), 'l2': (0.0, 1e6, False, False),
    'alpha': (0.0, 10.0, True, False), 'beta': (0.0, 100.0, True, False),
    'gamma': (0.0, 10.0, True, False), 'p': (0.0, 1.0, True, True),
    'alpha_power': (0.0, 10.0, True, False),
    'lambda1': (0.0, 100.0, True, False), 'lambda2': (0.0, 100.0, True, False),
    'lookahead_time': (0.0, 10.0, False, False), 'lookahead_filter': (0.0, 10.0, True, False),
    'arrival_radius': (0.0, 10.0, False, False), 'det_min': (0.0, 1.0, False, False),
    'boundary_layer': (0.0, 100.0, False, False),
    'observer_bandwidth': (0.0, 1e4, False, False),
    'kx': (0.0, 1e4, False, False), 'ky': (0.0, 1e4, False, False),
    'kth': (0.0, 1e4, False, False), 'kv': (0.0, 1e4, True, False),
    'kw': (0.0, 1e4, True, False), 'dt': (1e-6, 1.0, False, False),
    'rest_radius': (0.0, 1e3, False, False), 'rest_k_rho': (0.0, 1e3, True, False),
    'rest_k_alpha': (0.0, 1e3, True, False), 'rest_k_phi': (0.0, 1e3, True, False),
    'rest_kv': (0.0, 1e4, True, False), 'rest_kw': (0.0, 1e4, True, False),
    'rest_boundary': (0.0, 1e3, False, False), 'rest_switch': (0.0, 1e3, False, False),
    'hold_k_x': (0.0, 1e4, True, False), 'hold_k_theta': (0.0, 1e4, True, False),
    'hold_radius': (0.0, 10.0, True, False), 'hold_heading': (0.0, 3.2, True, False),
}
# LimitParams (0 disables a limit)
LIMIT_RANGES: dict[str, Range] = {
    name: (0.0, 1e6, False, False) for name in ('v_max', 'w_max', 'vdot_max', 'wdot_max',
                                                'tau_max', 'a_lat_max')
}
# RobotParams
ROBOT_RANGES: dict[str, Range] = {
    **{name: (0.0, 1e6, True, False) for name in ('mass', 'inertia', 'wheel_radius',
                                                  'half_axle')},
    'mu': (0.0, 10.0, True, False),
    'friction_viscous': (0.0, 1e3, False, False),
    'friction_coulomb': (0.0, 1e3, False, False),
}
# DisturbanceParams (numeric fields; seed an integer)
DISTURBANCE_RANGES: dict[str, Range] = {
    'variance': (0.0, 100.0, False, False),
    'period': (0.0, 100.0, True, False),
    'clip': (0.0, 1e6, False, False),
    'bound': (0.0, 1e6, True, False),
    'seed': (0, 2 ** 63 - 1, False, False),   # a node's: the narrower [0, 2^31 - 1]
}


def in_range(val: float, rng: Range) -> bool:
    """Whether the finite number ``val`` lies in ``rng`` (NaN and infinities do not)."""
    lo, hi, lo_open, hi_open = rng
    if not math.isfinite(val):
        return False
    return (lo < val if lo_open else lo <= val) and (val < hi if hi_open else val <= hi)


def range_text(rng: Range) -> str:
    """Return the interval as text, e.g. ``(0.0, 1.0]``."""
    lo, hi, lo_open, hi_open = rng
    return f'{"(" if lo_open else "["}{lo}, {hi}{")" if hi_open else "]"}'
