"""``python -m pso_mission``: the command line, as the ``pso-mission`` script runs it."""

import sys

from .cli import main

sys.exit(main())
