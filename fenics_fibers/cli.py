"""The ``fenics-fibers`` command line.

Every command is a thin layer over the Python API. Errors caused by the input end the
program with one line on stderr naming the file, the field and the value, and exit
status 2; a numerical failure exits with status 3. Under ``mpiexec`` only rank 0
prints and writes.
"""

from __future__ import annotations

import argparse
import logging
import json
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from fenics_fibers.errors import FibersError, InputError

__all__ = ["main", "build_parser", "register", "add_force_option", "echo", "status", "log"]

_COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = []


def register(fn: Callable[[argparse._SubParsersAction], None]) -> Callable[[argparse._SubParsersAction], None]:
    """Decorator adding a sub-command (a function that fills a sub-parser)."""
    _COMMANDS.append(fn)
    return fn


def _rank() -> int:
    if "mpi4py" not in sys.modules and "dolfinx" not in sys.modules:
        import os

        for key in ("PMI_RANK", "OMPI_COMM_WORLD_RANK", "PMIX_RANK"):
            if key in os.environ:
                return int(os.environ[key])
        return 0
    from fenics_fibers._mpi import COMM_WORLD

    return COMM_WORLD.rank


def echo(*args: Any, **kwargs: Any) -> None:
    """print() on rank 0 only: a command's data (JSON, tables) on stdout."""
    if _rank() == 0:
        print(*args, **kwargs)


#: The package's logger: status lines ("wrote ...", "done: ...") on stderr, at INFO
#: (``-q``: warnings only; ``-v``: also DEBUG).
log = logging.getLogger("fenics_fibers")


def status(message: str) -> None:
    """A status line on rank 0 (stderr, through :data:`log`; silenced by ``-q``)."""
    if _rank() == 0:
        log.info(message)


class _StderrHandler(logging.StreamHandler):
    """The handler :func:`main` installs (writes to the current ``sys.stderr``)."""

    def emit(self, record: logging.LogRecord) -> None:  # noqa: D102
        self.stream = sys.stderr  # follow redirections (pytest's capture, a caller's)
        super().emit(record)


def _configure_logging(verbose: int, quiet: bool) -> None:
    """Level of the package logger from ``-v``/``-q``; one stderr handler, installed once."""
    log.setLevel(logging.WARNING if quiet else logging.DEBUG if verbose else logging.INFO)
    if not any(isinstance(h, _StderrHandler) for h in log.handlers):
        handler = _StderrHandler()
        handler.setFormatter(logging.Formatter("%(message)s"))
        log.addHandler(handler)
        log.propagate = False


def _number_type(kind: type, ok: Callable[[Any], bool], requirement: str) -> Callable[[str], Any]:
    """argparse type: a number of ``kind`` for which ``ok`` holds (NaN never does)."""

    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if value != value or not ok(value):
            raise argparse.ArgumentTypeError(f"must be {requirement}: {text}")
        return value

    return parse


def positive(kind: type = float, allow_zero: bool = False) -> Callable[[str], Any]:
    """argparse type: a positive (or non-negative) number."""
    if allow_zero:
        return _number_type(kind, lambda v: v >= 0, ">= 0")
    return _number_type(kind, lambda v: v > 0, "> 0")


def nonzero(kind: type = float) -> Callable[[str], Any]:
    """argparse type: a finite number other than zero (either sign)."""
    return _number_type(kind, lambda v: v != 0 and abs(v) != float("inf"), "a finite number other than 0")


def radius_from_args(args: argparse.Namespace) -> float | None:
    """Fiber radius in um from ``--radius`` or ``--diameter`` (both in um), checked by the
    length rule of :mod:`fenics_fibers.units` (``--force-units`` turns it into a warning)."""
    from fenics_fibers.units import check_length

    if getattr(args, "radius", None) is not None:
        return check_length(float(args.radius), "fiber radius", field="--radius")
    if getattr(args, "diameter", None) is not None:
        return 0.5 * check_length(float(args.diameter), "fiber diameter", field="--diameter")
    return None


def add_radius_options(p: argparse.ArgumentParser, required: bool = False) -> None:
    """Add mutually exclusive ``--radius`` / ``--diameter`` options (um)."""
    g = p.add_mutually_exclusive_group(required=required)
    g.add_argument("--radius", type=positive(), metavar="R", help="fiber radius in um (e.g. 0.15)")
    g.add_argument("--diameter", type=positive(), metavar="D", help="fiber diameter in um (e.g. 0.3)")


def add_force_option(p: argparse.ArgumentParser) -> None:
    """``--force``: replace the results of an earlier run in ``--out``."""
    p.add_argument("--force", action="store_true", help="--out already holds results: delete them first "
                   "(only files fenics-fibers writes; without --force a non-empty --out is refused)")


# --------------------------------------------------------------------- network
@register
def _network_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("network", help="generate a diluted FCC fiber network (.msh)",
                       description="Generate a random fiber network: FCC lattice, bond dilution to a "
                       "target mean connectivity after pruning, node jitter (paper Methods 2.2.1).")
    p.add_argument("--preset", default="paper", help="parameter preset: paper, small, lattice19, tiny "
                   "(default: paper); options below override it")
    p.add_argument("--cells", type=int, help="FCC cells per axis (>= 2)")
    p.add_argument("--cell-size", type=float, metavar="A", help="cubic cell edge in um")
    p.add_argument("--z", type=float, default=3.7, help="target mean connectivity after pruning (default 3.7)")
    p.add_argument("--jitter", type=float, metavar="R", help="node jitter ball radius in um")
    add_radius_options(p)
    p.add_argument("--elements-per-fiber", type=int, metavar="M", help="elements per fiber (default 2)")
    p.add_argument("--min-fiber-length", type=float, metavar="L", help="re-draw fibers shorter than L um")
    p.add_argument("--seed", type=positive(int, allow_zero=True), default=0, help="random seed (>= 0, default 0)")
    p.add_argument("--picture", metavar="PNG", help="also render a picture of the network")
    p.add_argument("--export", metavar="FILE", help="also write VTU/XDMF for ParaView")
    p.add_argument("-o", "--out", "--output", dest="output", required=True, metavar="FILE.msh",
                   help="output network file")
    p.set_defaults(func=_network)


def _network(args: argparse.Namespace) -> int:
    from fenics_fibers.io.meshio_io import export_network
    from fenics_fibers.io.msh import write_msh
    from fenics_fibers.network import LatticeParameters, generate_network, network_statistics, preset

    params = preset(args.preset)
    for key, value in (("cells", args.cells), ("cell_size", args.cell_size), ("jitter", args.jitter),
                       ("elements_per_fiber", args.elements_per_fiber),
                       ("min_fiber_length", args.min_fiber_length), ("radius", radius_from_args(args))):
        if value is not None:
            params[key] = value
    out = Path(args.output)
    if out.suffix.lower() != ".msh":
        raise InputError("the network file must end in .msh", file=out, field="--out")
    net = generate_network(LatticeParameters(z=args.z, seed=args.seed, **params))
    stats = network_statistics(net)
    if _rank() == 0:
        write_msh(net, out)
        if args.export:
            export_network(net, args.export)
        if args.picture:
            from fenics_fibers.plotting.render import render_network

            render_network(net, args.picture, field=net.fiber_length[net.element_fiber],
                           title="fiber length (um)")
    keys = ("nodes", "crosslinks", "fibers", "elements", "mean_z", "nop")
    status(f"wrote {out}: " + ", ".join(f"{k} {stats[k]:.4g}" if isinstance(stats[k], float) else f"{k} {stats[k]}"
                                      for k in keys)
         + f", fiber length {stats['fiber_length']['min']:.2f}-{stats['fiber_length']['max']:.2f} um "
         f"(mean {stats['fiber_length']['mean']:.2f})")
    return 0


# ------------------------------------------------------------------------ info
@register
def _info_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("info", help="print network statistics as JSON",
                       description="Read a network file (.msh, .inp, .vtu, ...) and print its statistics.")
    p.add_argument("file", help="network file")
    add_radius_options(p)
    p.set_defaults(func=_info)


def _info(args: argparse.Namespace) -> int:
    from fenics_fibers.io.meshio_io import read_network
    from fenics_fibers.network import network_statistics

    net = read_network(args.file, radius=radius_from_args(args))
    echo(json.dumps(network_statistics(net), indent=2))
    return 0


# ---------------------------------------------------------------------- render
@register
def _render_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("render", help="draw a network to a PNG (pyvista, off-screen)")
    p.add_argument("file", help="network file")
    p.add_argument("-o", "--out", "--output", dest="output", required=True, metavar="PNG", help="output picture")
    p.add_argument("--field", default="radius", choices=["radius", "fiber_id", "length"],
                   help="colour by this per-element field (default radius)")
    add_radius_options(p)
    p.set_defaults(func=_render)


def _render(args: argparse.Namespace) -> int:
    from fenics_fibers.io.meshio_io import read_network
    from fenics_fibers.plotting.render import render_network

    net = read_network(args.file, radius=radius_from_args(args))
    if _rank() == 0:
        if args.field == "length":
            render_network(net, args.output, field=net.fiber_length[net.element_fiber], title="fiber length (um)")
        else:
            render_network(net, args.output, field=args.field)
    status(f"wrote {args.output}")
    return 0


# ------------------------------------------------------------------------ main
def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered command."""
    from fenics_fibers import __version__

    parser = argparse.ArgumentParser(
        prog="fenics-fibers",
        description="3D random fiber networks as geometrically nonlinear beams in FEniCSx. "
        "Units: um, uN, MPa.")
    parser.add_argument("--version", action="version", version=f"fenics-fibers {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    _load_commands()
    for add in _COMMANDS:
        add(sub)
    for p in sub.choices.values():
        p.add_argument("-v", "--verbose", action="count", default=0,
                       help="more messages on stderr (solver details)")
        p.add_argument("-q", "--quiet", action="store_true",
                       help="only warnings and errors on stderr (no status lines, no progress bar)")
        p.add_argument("--force-units", action="store_true",
                       help="accept lengths outside their plausible range in um (a warning instead of an "
                       "error; e.g. --diameter 300 meant as um)")
    return parser


def _load_commands() -> None:
    """Import modules that register further commands."""
    import importlib

    for mod in ("fenics_fibers.scenes.cli", "fenics_fibers.analysis.cli", "fenics_fibers.verification.cli"):
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as exc:  # an optional command module that is absent
            if exc.name is None or not mod.startswith(exc.name):
                raise


def _format_warning(message, category, filename, lineno, file=None, line=None):  # noqa: ANN001
    return f"fenics-fibers: warning: {message}\n"


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    warnings.formatwarning = _format_warning
    parser = build_parser()
    args = parser.parse_args(argv)
    from fenics_fibers.units import set_force_units

    set_force_units(getattr(args, "force_units", False))
    _configure_logging(getattr(args, "verbose", 0), getattr(args, "quiet", False))
    try:
        return int(args.func(args) or 0)
    except FibersError as exc:
        if _rank() == 0:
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


if __name__ == "__main__":  # pragma: no cover
    # run the imported module, not this __main__ copy, so that commands registered by
    # other modules (which import fenics_fibers.cli) are found
    from fenics_fibers.cli import main as _main

    sys.exit(_main())
