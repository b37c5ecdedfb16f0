"""
Analysis of recorded runs (:class:`~smc_tracker.bag.run_data.RunData`): steps, commands, metrics.

Modules, one idea each: :mod:`.steps` (each odometry sample with its
reference), :mod:`.recompute` (the controller fed the recorded inputs),
:mod:`.align` (the series per control step), :mod:`.metrics` (a run's
metrics), :mod:`.bags` (bags read and measured), :mod:`.report` (their text:
metrics side by side, the paper-claims report), :mod:`.feedback` (the
tracking feedback of controller_state) and :mod:`.reevaluate` (recomputed
commands against the recorded ones); besides, :mod:`.metrics_text` (a run's
metrics as the ``--json`` object and the printed table), :mod:`.plotting`
(PNG figures of runs), :mod:`.identify` (the robot's dynamics from
torque-mode bags) and :mod:`.park_hold` (the park-and-hold tracks, their
bounds and the offline hold check).
"""
