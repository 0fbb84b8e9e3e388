"""``python -m cranegym``: the command line (see :mod:`cranegym.cli`)."""

import sys

from cranegym.cli import main

sys.exit(main())
