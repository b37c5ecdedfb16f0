"""The control steps of a recorded run: each odometry sample with the reference of its stamp."""

from __future__ import annotations

import numpy as np

from smc_tracker.bag.run_data import RunData

__all__ = ['latest_at_or_before', 'reference_at_odom']


def latest_at_or_before(times: np.ndarray, query: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Index of the last ``times`` <= each query (+tol); -1 when none."""
    return np.searchsorted(times, query + tol, side='right') - 1


def reference_at_odom(run: RunData) -> tuple[np.ndarray, np.ndarray]:
    """(odom indices that have a reference, the reference index of each)."""
    ri = latest_at_or_before(run.ref_t, run.odom_t)
    keep = np.flatnonzero(ri >= 0)
    return keep, ri[keep]
