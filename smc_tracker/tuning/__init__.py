"""
Gain tuning from batched simulation (``smc-tracker tune``); no ROS import.

Modules, one idea each: :mod:`.space` (the searched gains and their boxes),
:mod:`.objective` (the score of a run), :mod:`.batch` (candidates simulated
in one batch), :mod:`.search` (CMA-ES over the space), :mod:`.setup` (the
options checked into a tune), :mod:`.outputs` (tuned.yaml and the summary)
and :mod:`.report` (report.md and its figures).
"""
