"""The ``fenics-fibers`` command line: the parser of every command, and ``main``.

Every command is a thin layer over the Python API. Errors caused by the input end the
program with one line on stderr naming the file, the field and the value, and exit
status 2; a numerical failure exits with status 3. Under ``mpiexec`` only rank 0
prints and writes.

The commands are listed here (:data:`COMMAND_MODULES`); each module's ``COMMANDS`` adds
its sub-parsers and its ``EXAMPLES`` give the example lines of their ``--help``. Nothing outside :mod:`fenics_fibers.cli` imports this package.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Sequence

from fenics_fibers.cli import cmd_microrheology, cmd_network, cmd_solve, cmd_verify
from fenics_fibers.cli.common import configure_logging, rank
from fenics_fibers.errors import FibersError

__all__ = ["main", "build_parser", "COMMAND_MODULES"]

#: The modules whose ``COMMANDS`` make up the command line, in help order.
COMMAND_MODULES = (cmd_network, cmd_solve, cmd_microrheology, cmd_verify)


class _ExamplesFormatter(argparse.HelpFormatter):
    """Wraps descriptions as usual but prints the examples block line by line."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        if text.startswith("examples:"):
            return "".join(indent + line for line in text.splitlines(keepends=True))
        return super()._fill_text(text, width, indent)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered command."""
    from fenics_fibers import __version__

    parser = argparse.ArgumentParser(
        prog="fenics-fibers",
        description="3D random fiber networks as geometrically nonlinear beams in FEniCSx. "
        "Units: um, uN, MPa.")
    parser.add_argument("--version", action="version", version=f"fenics-fibers {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in COMMAND_MODULES:
        for add in module.COMMANDS:
            add(sub)
        for name, lines in getattr(module, "EXAMPLES", {}).items():
            p = sub.choices[name]
            p.epilog = "examples:\n" + "\n".join(f"  {line}" for line in lines)
            p.formatter_class = _ExamplesFormatter
    for p in sub.choices.values():
        p.add_argument("-v", "--verbose", action="count", default=0,
                       help="more messages on stderr (solver details)")
        p.add_argument("-q", "--quiet", action="store_true",
                       help="only warnings and errors on stderr (no status lines, no progress bar)")
        p.add_argument("--force-units", action="store_true",
                       help="accept lengths outside their plausible range in um (a warning instead of an "
                       "error; e.g. --diameter 300 meant as um)")
    return parser


def _format_warning(message, category, filename, lineno, file=None, line=None):  # noqa: ANN001
    return f"fenics-fibers: warning: {message}\n"


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    warnings.formatwarning = _format_warning
    parser = build_parser()
    args = parser.parse_args(argv)
    from fenics_fibers.units import set_force_units

    set_force_units(getattr(args, "force_units", False))
    configure_logging(getattr(args, "verbose", 0), getattr(args, "quiet", False))
    try:
        return int(args.func(args) or 0)
    except FibersError as exc:
        if rank() == 0:
            print(f"fenics-fibers {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        return 130
    except Exception:
        # an unexpected error (a bug): under mpiexec the other ranks would wait forever in
        # their next collective call, so print the traceback and abort the whole job
        if "mpi4py" in sys.modules:
            from fenics_fibers._mpi import COMM_WORLD

            if COMM_WORLD.size > 1:
                import traceback

                traceback.print_exc()
                sys.stderr.flush()
                COMM_WORLD.Abort(1)
        raise
