"""Exception types of fenics-fibers and the exit codes the CLI maps them to.

Every error a user can cause by bad input is an :class:`InputError`: it names the
file, the field and the offending value, and the command line turns it into one
line on stderr and exit status 2. Numerical failures (a load step that no method
could converge) are :class:`ConvergenceError` (exit status 3).
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "LockingWarning",
    "FibersError",
    "InputError",
    "NetworkError",
    "MeshFileError",
    "SceneError",
    "ConvergenceError",
    "MechanismError",
    "format_value",
]


def format_value(value: Any) -> str:
    """Short printable form of a value for an error message."""
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


class LockingWarning(UserWarning):
    """A discretisation that is known to lock (over-stiff results for slender fibers)."""


class FibersError(Exception):
    """Base class of all errors raised on purpose by fenics-fibers."""

    exit_code = 1


class InputError(FibersError, ValueError):
    """Bad user input: a parameter, a file or a field in a file.

    Args:
        message: What is wrong, in words.
        file: The file the problem is in, if any.
        field: The parameter, key or field name, if any.
        value: The offending value, if any (pass ``...`` for none).
    """

    exit_code = 2

    def __init__(self, message: str, *, file: Any = None, field: str | None = None, value: Any = ...):
        self.message = message
        self.file = None if file is None else str(file)
        self.field = field
        self.value = value
        super().__init__(self.__str__())

    def __str__(self) -> str:
        parts = []
        if self.file is not None:
            parts.append(self.file)
        if self.field is not None:
            if self.value is not ...:
                parts.append(f"{self.field} = {format_value(self.value)}")
            else:
                parts.append(self.field)
        elif self.value is not ...:
            parts.append(f"value {format_value(self.value)}")
        prefix = ": ".join(parts)
        return f"{prefix}: {self.message}" if prefix else self.message


class NetworkError(InputError):
    """A network (graph, coordinates, radii, faces) is invalid."""


class MeshFileError(InputError):
    """A mesh file is missing, unreadable, truncated or lacks required tags."""


class SceneError(InputError):
    """A scene or study file (TOML) has an unknown key, a wrong type or a bad value."""


class MechanismError(FibersError):
    """The structure is a mechanism: its stiffness matrix is singular under the given supports.

    Args:
        message: What is singular.
        step: Index of the load step, if any.
        load: Load parameter where it was found, if any.
    """

    exit_code = 3

    def __init__(self, message: str, *, step: int | None = None, load: float | None = None):
        self.step = step
        self.load = load
        super().__init__(message)


class ConvergenceError(FibersError):
    """No solver strategy reached equilibrium for a load step.

    Args:
        message: What failed.
        step: Index of the load step that failed.
        load: Load parameter (target value) of the failed step.
    """

    exit_code = 3

    def __init__(self, message: str, *, step: int | None = None, load: float | None = None):
        self.step = step
        self.load = load
        super().__init__(message)
