"""``python -m smc_tracker.cli``: the ``smc-tracker`` command."""

import sys

from smc_tracker.cli.main import main

sys.exit(main())
