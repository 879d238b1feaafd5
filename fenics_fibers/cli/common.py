"""Pieces every command of the command line uses: rank, output, logging, argparse types.

Nothing outside :mod:`fenics_fibers.cli` imports this module (the command line sits on
top of the package).
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Callable
from typing import Any

__all__ = ["rank", "is_root", "echo", "status", "log", "configure_logging", "positive", "nonzero",
           "radius_from_args", "add_radius_options", "add_force_option", "Progress"]

#: A command: a function that adds its sub-parser (with ``set_defaults(func=...)``).
Command = Callable[[argparse._SubParsersAction], None]


def rank() -> int:
    """MPI rank of this process (without importing MPI when no MPI module is loaded yet)."""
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
    if rank() == 0:
        print(*args, **kwargs)


def is_root() -> bool:
    """Whether this is rank 0 (the rank that prints and writes)."""
    return rank() == 0


#: The package's logger: status lines ("wrote ...", "done: ...") on stderr, at INFO
#: (``-q``: warnings only; ``-v``: also DEBUG).
log = logging.getLogger("fenics_fibers")


def status(message: str) -> None:
    """A status line on rank 0 (stderr, through :data:`log`; silenced by ``-q``)."""
    if rank() == 0:
        log.info(message)


class _StderrHandler(logging.StreamHandler):
    """The handler :func:`main` installs (writes to the current ``sys.stderr``)."""

    def emit(self, record: logging.LogRecord) -> None:  # noqa: D102
        self.stream = sys.stderr  # follow redirections (pytest's capture, a caller's)
        super().emit(record)


def configure_logging(verbose: int, quiet: bool) -> None:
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


class Progress:
    """A rich progress bar on rank 0 (a no-op elsewhere or when disabled)."""

    def __init__(self, total: float, label: str, enabled: bool = True):
        self.enabled = enabled and rank() == 0
        if self.enabled:
            from rich.console import Console
            from rich.progress import (BarColumn, Progress as RichProgress, TextColumn, TimeElapsedColumn,
                                       TimeRemainingColumn)

            # on stderr: stdout stays for data; the remaining time assumes the present rate
            # (snap cascades past ~30 % strain are slower than the smooth start)
            self._p = RichProgress(TextColumn("[bold]{task.description}"), BarColumn(),
                                   TextColumn("{task.fields[info]}"), TimeElapsedColumn(),
                                   TextColumn("eta"), TimeRemainingColumn(), transient=False,
                                   console=Console(stderr=True))
            self._task = self._p.add_task(label, total=total, info="")

    def __enter__(self) -> Progress:
        if self.enabled:
            self._p.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        if self.enabled:
            self._p.__exit__(*exc)

    def update(self, value: float, info: str) -> None:
        """Move the bar to ``value``."""
        if self.enabled:
            self._p.update(self._task, completed=value, info=info)
