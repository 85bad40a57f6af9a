"""``python -m ctr_casadi.cli`` runs the ``ctr-casadi`` command."""

import sys

from . import main

sys.exit(main())
