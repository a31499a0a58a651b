"""``python -m upspru_dynamics SUBCOMMAND``: see ``upspru_dynamics.analysis.cli``."""

import sys

from .analysis.cli import main

sys.exit(main())
