"""``python -m fenics_fibers.cli`` runs the command line."""

import sys

from fenics_fibers.cli.main import main

sys.exit(main())
