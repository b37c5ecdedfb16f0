"""The tracking feedback of a recorded run: what its controller_state rows say of the tracking."""

from __future__ import annotations

import math

import numpy as np

from smc_tracker.bag.run_data import RunData

__all__ = ['FEEDBACK_FIELDS', 'feedback_summary', 'format_feedback']

FEEDBACK_FIELDS = ('cross_track', 'along_track', 'heading_error', 'remaining_distance',
                   'remaining_time')


def feedback_summary(run: RunData) -> dict[str, float] | None:
    """
    Tracking feedback of the controller_state rows that tracked (status 0), or None.

    Keys: ``cross_track_rms_m``, ``cross_track_max_m``, ``along_track_max_m``
    (largest magnitudes), ``heading_error_max_rad``, ``goal_reached_s`` (the
    first row with goal_reached, NaN if none), ``rows``. None when the bag's
    controller_state has no feedback fields (recorded before they existed).
    """
    if not run.has_state or not all(f in run.state_fields for f in FEEDBACK_FIELDS):
        return None
    track = run.state_field('status') == 0.0
    if not track.any():
        return None
    cross = run.state_field('cross_track')[track]
    goal = (run.state_field('goal_reached')[track] > 0.5 if 'goal_reached' in run.state_fields
            else np.zeros(int(track.sum()), dtype=bool))
    t = run.state_field('t')[track]
    return {'cross_track_rms_m': float(np.sqrt(np.mean(cross ** 2))),
            'cross_track_max_m': float(np.max(np.abs(cross))),
            'along_track_max_m': float(np.max(np.abs(run.state_field('along_track')[track]))),
            'heading_error_max_rad': float(np.max(np.abs(
                run.state_field('heading_error')[track]))),
            'goal_reached_s': float(t[np.argmax(goal)] - run.t0) if goal.any() else math.nan,
            'rows': float(track.sum())}


def format_feedback(fb: dict[str, float], label: str) -> str:
    """One line of :func:`feedback_summary` for the bag ``label``."""
    goal = ('not reached' if math.isnan(fb['goal_reached_s'])
            else f'reached at {fb["goal_reached_s"]:.3f} s')
    return (f'{label}: tracking feedback (controller_state, {int(fb["rows"])} rows): '
            f'cross-track RMS {fb["cross_track_rms_m"]:.4g} m, max {fb["cross_track_max_m"]:.4g}'
            f' m; along-track max {fb["along_track_max_m"]:.4g} m; heading error max '
            f'{fb["heading_error_max_rad"]:.4g} rad; goal {goal}')
