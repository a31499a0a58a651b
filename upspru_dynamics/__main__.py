"""``python -m upspru_dynamics SUBCOMMAND``: see ``upspru_dynamics.cli``."""

import sys

from .cli import main

sys.exit(main())
