"""
The configurations of ``smc-tracker experiment``: its controller cases and disturbances.

Each :class:`Case` is one controller configuration (controller, reaching law,
surface gain) of the paper's section 4 or a baseline; :data:`CASES` lists
them in report order, :data:`DISTURBANCES` the two disturbance models every
condition runs under.
"""

from __future__ import annotations

from dataclasses import dataclass

from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.limits import LimitParams
from smc_tracker.params import controller_defaults

__all__ = ['PAPER_LAMBDA', 'DISTURBANCES', 'Case', 'CASES', 'ROS_DEFAULT_CASES']

PAPER_LAMBDA = controller_defaults('smc-paper')['lambda1']   # [1/s] (15)/(16): 1
DISTURBANCES = {
    'gaussian': 'Gaussian N(0, 0.5), unbounded (the paper)',
    'truncated': 'Gaussian N(0, 0.5) truncated to |f_i| <= 0.5 (Assumption 1 holds)',
}


@dataclass(frozen=True)
class Case:
    """One controller configuration of the experiment."""

    key: str
    label: str
    controller: str
    law: str
    lam: float | None = None   # [1/s] lambda1 = lambda2; None = the controller's default

    def params(self, limits: LimitParams, dt: float) -> ControllerParams:
        """Return the controller parameters of this case (controller defaults, then lam)."""
        p = ControllerParams(controller=self.controller, law=self.law, limits=limits, dt=dt)
        over: dict[str, float] = dict(controller_defaults(self.controller))
        if self.lam is not None:
            over.update(lambda1=self.lam, lambda2=self.lam)
        return p.with_(**over)


_DEF_LAM = ControllerParams().lambda1
CASES: tuple[Case, ...] = (
    Case('smc-sign', f'smc, (18) sign, lambda={_DEF_LAM:g}', 'smc', 'sign'),
    Case('smc-power', f'smc, (20) power, lambda={_DEF_LAM:g}', 'smc', 'power'),
    Case('smc-proposed', f'smc, (21) proposed, lambda={_DEF_LAM:g}', 'smc', 'proposed'),
    Case('smc-proposed-lam1', f'smc, (21) proposed, lambda={PAPER_LAMBDA:g} (paper)', 'smc',
         'proposed', PAPER_LAMBDA),
    Case('paper-sign', f'smc-paper (literal), (18) sign, lambda={PAPER_LAMBDA:g}', 'smc-paper',
         'sign'),
    Case('paper-power', f'smc-paper (literal), (20) power, lambda={PAPER_LAMBDA:g}',
         'smc-paper', 'power'),
    Case('paper-proposed', f'smc-paper (literal), (21) proposed, lambda={PAPER_LAMBDA:g}',
         'smc-paper', 'proposed'),
    Case('kanayama', 'kanayama (1990)', 'kanayama', 'proposed'),
    Case('smc-atan', f'smc-atan, surface (12), (21) proposed, lambda={_DEF_LAM:g}',
         'smc-atan', 'proposed'),
)

# the cases of ``--ros`` unless --cases says otherwise
ROS_DEFAULT_CASES = ('smc-sign', 'smc-power', 'smc-proposed')
