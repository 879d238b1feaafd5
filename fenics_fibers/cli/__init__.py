"""The ``fenics-fibers`` command line (the top layer: nothing else in the package imports it).

``main`` runs it; :mod:`fenics_fibers.cli.main` lists the commands.
"""

from fenics_fibers.cli.main import build_parser, main

__all__ = ["main", "build_parser"]
