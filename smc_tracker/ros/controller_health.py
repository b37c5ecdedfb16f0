"""
The controller's health on ``/diagnostics``: status, input ages, error, saturation, rate.

:class:`ControllerHealth` counts the tracking steps (the rate held, the
share of saturated steps of the last 100, the last position error) and
builds the ``DiagnosticStatus`` of the control loop from them and from what
the controller's loop, goal and progress checks say (:mod:`smc_tracker.ros.
diagnostics` gives the levels). The time is the caller's steady clock [s].
"""

from __future__ import annotations

from collections import deque
import math
from typing import Any

from smc_tracker import interface as ifc
from smc_tracker.core.controllers import Command
from smc_tracker.ros import diagnostics as dg
from smc_tracker.ros.safety import STATUS_TEXT, STATUS_TRACKING

__all__ = ['ControllerHealth']


class ControllerHealth:
    """The tracking steps' statistics and the control loop's diagnostic status."""

    def __init__(self) -> None:
        """Start with no step."""
        self.rate_meter = dg.RateMeter(1.0)
        self.saturated: deque[bool] = deque(maxlen=100)   # the last 100 steps
        self.last_error: float | None = None

    def note(self, cmd: Command, wall: float) -> None:
        """Count a tracking step at ``wall`` [s]: its saturation and its error."""
        self.rate_meter.tick(wall)
        self.saturated.append(bool(int(cmd.saturation)))
        self.last_error = math.hypot(float(cmd.xe), float(cmd.ye))

    def status(self, node: Any, wall: float) -> Any:
        """Return the DiagnosticStatus of ``node``'s (an SmcController) control loop now."""
        lp = node.loop
        status, _detail = lp.safety_status(wall)
        tracking = status == STATUS_TRACKING and node.gate.tracking_since_stop
        text = STATUS_TEXT.get(status, str(status)) if not tracking else 'tracking'
        if tracking and lp.not_following:   # cmd_vel: the robot does not follow (WARN)
            text = 'robot not following'
        if node.progress.failed:
            text = STATUS_TEXT[ifc.STATUS_NO_PROGRESS]
        ages: dict[str, float | None] = {
            'odom': None if lp.odom_fresh.last is None else wall - lp.odom_fresh.last}
        if lp.cfg.reference_input == 'points':
            ages['reference'] = (None if lp.ref_fresh.last is None
                                 else wall - lp.ref_fresh.last)
            if lp.finished:
                ages.pop('reference')
        elif not lp.trajs:
            ages['trajectory'] = None
        if lp.cfg.lockstep or lp.cfg.odom_timeout <= 0.0:
            lim = dg.DiagnosticLimits(input_warn_age=1e6, input_error_age=1e6)
        else:
            to = lp.cfg.odom_timeout
            lim = dg.DiagnosticLimits(input_warn_age=min(0.1, to), input_error_age=to)
        rate = self.rate_meter.rate(wall) if tracking and not lp.cfg.lockstep else None
        sat = (sum(self.saturated) / len(self.saturated)) if self.saturated else None
        return dg.loop_status(
            f'{node.get_fully_qualified_name()}: control loop',
            node.get_namespace().strip('/') or 'smc_tracker', text, ages,
            tracking_error=self.last_error if tracking else None, saturation=sat,
            rate=rate, nominal_rate=(1.0 / lp.cfg.dt) if rate is not None else None,
            limits=lim,
            extra={'steps': str(lp.steps), 'rejected': str(lp.rejected),
                   'commands sent': str(node.gate.sent),
                   **self.feedback_values(node.feedback if tracking else None),
                   'goal reached': 'true' if node.goal.reached else 'false',
                   'progress': 'none' if node.progress.failed else 'ok'})

    @staticmethod
    def feedback_values(fb: Any) -> dict[str, str]:
        """Return the /diagnostics values of a tracking step's feedback (none: {})."""
        if fb is None:
            return {}
        return {'cross-track error': f'{fb.cross_track:.4g} m',
                'along-track error': f'{fb.along_track:.4g} m',
                'heading error': f'{fb.heading_error:.4g} rad',
                'remaining distance': f'{fb.remaining_distance:.4g} m',
                'remaining time': f'{fb.remaining_time:.4g} s'}
