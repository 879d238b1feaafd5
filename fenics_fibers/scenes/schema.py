"""Checked TOML input: reading files and validating tables key by key.

Every problem is a :class:`~fenics_fibers.errors.SceneError` that names the file and the
key (``section[2].radius``), so a typo in a scene or study file is one clear line.
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from fenics_fibers.errors import SceneError

__all__ = ["Checker", "read_toml", "solver_from_table"]


def read_toml(path: str | os.PathLike) -> dict[str, Any]:
    """Parse a TOML file.

    Raises:
        SceneError: Missing file, not text, TOML syntax error.
    """
    path = Path(path)
    if not path.exists():
        raise SceneError("no such file", file=path)
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"TOML syntax error: {exc}", file=path) from None
    except UnicodeDecodeError:
        raise SceneError("not a text file", file=path) from None


class Checker:
    """Validates parsed TOML tables against ``{key: type}`` schemas.

    Args:
        file: The file named in the messages.
    """

    def __init__(self, file: object):
        self.file = file

    def table(self, data: Any, where: str, allowed: dict[str, Any], required: tuple[str, ...] = ()) -> dict:
        """Check that ``data`` is a table with only ``allowed`` keys of the given types.

        Types: ``float`` (int or float), ``int``, ``str``, ``bool``, ``list``, ``dict`` or
        ``object`` (anything). Returns ``data``.
        """
        if not isinstance(data, dict):
            raise SceneError("expected a table", file=self.file, field=where, value=type(data).__name__)
        for k in data:
            if k not in allowed:
                raise SceneError(f"unknown key (allowed: {', '.join(allowed)})", file=self.file,
                                 field=f"{where}.{k}" if where else k)
        for k in required:
            if k not in data:
                raise SceneError("missing required key", file=self.file, field=f"{where}.{k}" if where else k)
        for k, v in data.items():
            kind = allowed[k]
            name = f"{where}.{k}" if where else k
            if kind is float and (isinstance(v, bool) or not isinstance(v, (int, float))):
                raise SceneError("expected a number", file=self.file, field=name, value=v)
            if kind is int and (isinstance(v, bool) or not isinstance(v, int)):
                raise SceneError("expected an integer", file=self.file, field=name, value=v)
            if kind is str and not isinstance(v, str):
                raise SceneError("expected a string", file=self.file, field=name, value=v)
            if kind is bool and not isinstance(v, bool):
                raise SceneError("expected true or false", file=self.file, field=name, value=v)
            if kind is list and not isinstance(v, list):
                raise SceneError("expected a list", file=self.file, field=name, value=v)
        return data

    def positive(self, v: float, name: str) -> float:
        """``v`` as a float, if positive and finite."""
        if not (np.isfinite(v) and v > 0):
            raise SceneError("must be positive", file=self.file, field=name, value=v)
        return float(v)


def solver_from_table(solver: dict[str, Any], file: object = None, where: str = "solver",  # noqa: ANN201
                      span: float | None = None):
    """The Newton, continuation and descent options set by a ``[solver]`` table.

    The keys are those of :data:`fenics_fibers.solver.options.SOLVER_OPTIONS`, the one
    definition every entry point shares.

    Args:
        solver: The parsed table (types already checked).
        file: The file named in the messages.
        where: The table's name in the messages.
        span: The load range of the run (largest absolute load value), if known: a
            ``max_step`` that needs more continuation steps than
            :data:`fenics_fibers.budget.LIMITS` allows is refused.

    Returns:
        ``(NewtonOptions, ContinuationOptions, DescentOptions)``.

    Raises:
        SceneError: A bad value (an unknown method, a non-positive count...), naming the key.
    """
    from fenics_fibers.budget import check_step_count
    from fenics_fibers.errors import InputError
    from fenics_fibers.solver.options import solver_options

    try:
        newton, cont, descent = solver_options(solver)
        if span is not None:
            check_step_count(span, cont.max_step)
    except InputError as exc:  # named by the option keys (fenics_fibers.solver.options)
        raise SceneError(exc.message, file=file, field=f"{where}.{exc.field}", value=exc.value) from None
    return newton, cont, descent
