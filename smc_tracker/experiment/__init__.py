"""
``smc-tracker experiment``: the paper's section 4 as a report, offline or from ROS runs.

Modules, one idea each: :mod:`.cases` (the controller cases and
disturbances), :mod:`.measure` (the metrics of a run the claims need, and
their statistics over seeds), :mod:`.offline` (the batched simulations),
:mod:`.ros` (lockstep ROS runs and their offline twins), :mod:`.report` and
:mod:`.ros_report` (the generated Markdown), :mod:`.figures` and
:mod:`.provenance` (the commit or version a report names). The command (its
options and its two modes) is :mod:`smc_tracker.cli.experiment`.
"""
