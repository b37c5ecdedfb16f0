"""
The ``smc-tracker`` command line: one thin module per subcommand.

:mod:`.main` builds the parser and dispatches; :mod:`.options` holds the
option groups the subcommands share. Each of :mod:`.simulate`,
:mod:`.experiment`, :mod:`.run`, :mod:`.analyze`, :mod:`.replay`,
:mod:`.tune` and :mod:`.identify` parses its options, calls the library
(``core``, ``params``, ``experiment``, ``launcher``, ``analysis``, ``bag``,
``tuning``) and prints. ``python -m smc_tracker.cli`` is ``smc-tracker``.
"""
