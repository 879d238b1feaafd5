"""Command-line flags of the solver options, generated from their one definition.

Every key of :data:`fenics_fibers.solver.options.SOLVER_OPTIONS` becomes a flag
``--key-with-dashes`` of the commands that solve (a boolean one also ``--no-key``). A flag
that is not given leaves the library default; the values are checked by the same function
as a scene's ``[solver]`` table, and an error names the flag.
"""

from __future__ import annotations

import argparse
from typing import Any

from fenics_fibers.errors import InputError
from fenics_fibers.solver.options import SOLVER_OPTIONS, OptionSpec, option_default, solver_options

__all__ = ["flag", "add_solver_flags", "solver_from_args"]


def flag(key: str) -> str:
    """The command-line flag of a solver option key (``max_rotation_step`` -> ``--max-rotation-step``)."""
    return "--" + key.replace("_", "-")


def _parse(spec: OptionSpec, key: str):  # noqa: ANN202
    """argparse type of an option: a number, or ``none`` for an optional one (range checks come later)."""

    def parse(text: str) -> Any:
        if spec.optional and text.strip().lower() == "none":
            return None
        if spec.kind is str:
            return text
        try:
            return spec.kind(text)
        except ValueError:
            kind = "an integer" if spec.kind is int else "a number"
            raise argparse.ArgumentTypeError(f"not {kind}" + (" (or none)" if spec.optional else "")
                                             + f": {text!r}") from None

    parse.__name__ = key  # argparse names the type in its messages
    return parse


def _help(key: str, spec: OptionSpec) -> str:
    from fenics_fibers.solver.options import _choices

    choices = _choices(spec)
    parts = [spec.help or key]
    if choices:
        parts.append(f"({', '.join(choices)})")
    default = option_default(key)
    unit = f" {spec.unit}" if spec.unit and default is not None and spec.unit != "load parameter" else ""
    parts.append(f"[default {'none' if default is None else default}{unit}]")
    return " ".join(parts).replace("%", "%%")


def add_solver_flags(p: argparse.ArgumentParser) -> None:
    """Add a flag for every solver option (group ``solver options``) to a command's parser."""
    g = p.add_argument_group("solver options", "the keys of a scene's [solver] table (docs/solver.md)")
    for key, spec in SOLVER_OPTIONS.items():
        if spec.kind is bool:
            g.add_argument(flag(key), dest=key, action=argparse.BooleanOptionalAction, default=argparse.SUPPRESS,
                           help=_help(key, spec))
        else:
            metavar = "X" if spec.kind is not str else "NAME"
            g.add_argument(flag(key), dest=key, type=_parse(spec, key), default=argparse.SUPPRESS,
                           metavar=metavar, help=_help(key, spec))


def solver_from_args(args: argparse.Namespace):  # noqa: ANN201
    """``(NewtonOptions, ContinuationOptions, DescentOptions)`` from the solver flags given.

    Raises:
        InputError: A bad value, naming the flag.
    """
    given = {k: getattr(args, k) for k in SOLVER_OPTIONS if hasattr(args, k)}
    try:
        return solver_options(given)
    except InputError as exc:
        name = flag(exc.field) if exc.field in SOLVER_OPTIONS else exc.field
        raise InputError(exc.message, field=name, value=exc.value) from None
