"""Safe arithmetic expressions of the load parameter ``t`` (for scene files).

``"0.5 * t"``, ``"2*pi*t"``, ``"1e-3 * sin(pi * t)"``: numbers, ``t``, ``pi``, ``e``,
``+ - * / **``, parentheses and the functions ``sin cos tan exp log sqrt abs min max``.
Nothing else is evaluated (no names, attributes or calls beyond these).

A compiled expression checks every value it returns: a failure (``1/t`` at t = 0), a
complex value (``(t - 0.6)**0.5`` past 0.6) or a non-finite one is a
:class:`~fenics_fibers.errors.SceneError` naming the key, the expression and t. Scene files
evaluate each expression at every load value the run will visit before it starts
(:func:`check_expressions`); a failure that can only appear mid-run ends the run like any
other failure.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Callable, Iterable, Sequence

from fenics_fibers.errors import SceneError

__all__ = ["Expression", "compile_expression", "check_expressions", "visited_loads"]

_FUNCS = {"sin": math.sin, "cos": math.cos, "tan": math.tan, "exp": math.exp, "log": math.log,
          "sqrt": math.sqrt, "abs": abs, "min": min, "max": max}
#: how many arguments each function takes: (fewest, most)
_ARITY = {"sin": (1, 1), "cos": (1, 1), "tan": (1, 1), "exp": (1, 1), "log": (1, 1), "sqrt": (1, 1),
          "abs": (1, 1), "min": (2, 64), "max": (2, 64)}
_MAX_LENGTH = 2000
_CONSTS = {"pi": math.pi, "e": math.e}
_BIN = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b, ast.Mult: lambda a, b: a * b,
        ast.Div: lambda a, b: a / b, ast.Pow: lambda a, b: a**b}
_UN = {ast.USub: lambda a: -a, ast.UAdd: lambda a: a}


class Expression:
    """A checked function ``f(t)`` of the load parameter (see :func:`compile_expression`).

    Calling it returns a finite float, or raises :class:`~fenics_fibers.errors.SceneError`
    naming the file, the key, the expression and t.

    Attributes:
        text: The expression as written (a number for a constant).
        field: The key it was read from, e.g. ``load[0].force[1]``.
        file: The file it was read from, or None.
    """

    def __init__(self, text: str | float, field: str, file: object, evaluate: Callable[[float], object]):
        self.text, self.field, self.file = text, field, file
        self._evaluate = evaluate

    def __call__(self, t: float) -> float:
        """The value at load parameter ``t`` (a finite float: um, rad, uN or uN um by key)."""
        t = float(t)
        try:
            v = self._evaluate(t)
        except (ArithmeticError, ValueError, TypeError) as exc:
            raise self._error(f"fails at t = {t:.12g} ({exc})") from None
        if isinstance(v, complex):
            raise self._error(f"is complex at t = {t:.12g} ({v:.6g})")
        v = float(v)
        if not math.isfinite(v):
            raise self._error(f"is {v} at t = {t:.12g}")
        return v

    def _error(self, what: str) -> SceneError:
        return SceneError(f"expression {what}", file=self.file, field=self.field, value=self.text)

    def __repr__(self) -> str:
        return f"Expression({self.text!r})"


def compile_expression(text: str | float | int, field: str = "value", file: object = None) -> Expression:
    """A function ``f(t)`` from a number or an expression string.

    Args:
        text: A finite number, or an expression in ``t`` (module docstring).
        field: The key named in messages.
        file: The file named in messages.

    Returns:
        The :class:`Expression` (it checks every value it returns).

    Raises:
        SceneError: Syntax errors, anything outside the allowed subset, a function called
            with the wrong number of arguments, a non-finite number.
    """
    if isinstance(text, bool):
        raise SceneError("expected a number or an expression in t", file=file, field=field, value=text)
    if isinstance(text, (int, float)):
        v = float(text)
        if not math.isfinite(v):
            raise SceneError("expected a finite number", file=file, field=field, value=text)
        return Expression(text, field, file, lambda t: v)
    if not isinstance(text, str):
        raise SceneError("expected a number or an expression in t", file=file, field=field, value=text)
    if len(text) > _MAX_LENGTH:
        raise SceneError(f"expression longer than {_MAX_LENGTH} characters", file=file, field=field,
                         value=text)
    try:
        tree = ast.parse(text, mode="eval")
    except (SyntaxError, RecursionError, MemoryError, ValueError):
        raise SceneError("not a valid expression", file=file, field=field, value=text) from None

    def check(node: ast.AST) -> None:
        if isinstance(node, ast.Expression):
            check(node.body)
        elif isinstance(node, ast.Constant):
            if not isinstance(node.value, (int, float)) or isinstance(node.value, bool):
                raise SceneError("only numbers are allowed as constants", file=file, field=field, value=text)
        elif isinstance(node, ast.Name):
            if node.id != "t" and node.id not in _CONSTS:
                raise SceneError(f"unknown name {node.id!r} (use t, pi, e)", file=file, field=field, value=text)
        elif isinstance(node, ast.BinOp) and type(node.op) in _BIN:
            check(node.left)
            check(node.right)
        elif isinstance(node, ast.UnaryOp) and type(node.op) in _UN:
            check(node.operand)
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in _FUNCS \
                and not node.keywords:
            lo, hi = _ARITY[node.func.id]
            n = len(node.args)
            if not lo <= n <= hi or any(isinstance(a, ast.Starred) for a in node.args):
                need = f"{lo}" if lo == hi else f"at least {lo}"
                raise SceneError(f"{node.func.id}() takes {need} argument{'s' if hi > 1 else ''}, got {n}",
                                 file=file, field=field, value=text)
            for a in node.args:
                check(a)
        else:
            raise SceneError("unsupported expression (numbers, t, + - * / **, sin, cos, exp, ...)", file=file,
                             field=field, value=text)

    def ev(node: ast.AST, t: float) -> object:
        if isinstance(node, ast.Expression):
            return ev(node.body, t)
        if isinstance(node, ast.Constant):
            return float(node.value)
        if isinstance(node, ast.Name):
            return t if node.id == "t" else _CONSTS[node.id]
        if isinstance(node, ast.BinOp):
            a, b = ev(node.left, t), ev(node.right, t)
            if isinstance(a, complex) or isinstance(b, complex):
                raise ValueError("complex intermediate value")
            return _BIN[type(node.op)](a, b)
        if isinstance(node, ast.UnaryOp):
            return _UN[type(node.op)](ev(node.operand, t))
        args = [ev(a, t) for a in node.args]  # type: ignore[union-attr]
        if any(isinstance(a, complex) for a in args):
            raise ValueError("complex intermediate value")
        return _FUNCS[node.func.id](*args)  # type: ignore[union-attr]

    try:
        check(tree)
    except RecursionError:
        raise SceneError("expression nested too deeply", file=file, field=field, value=text) from None

    def evaluate(t: float) -> object:
        try:
            return ev(tree, t)
        except RecursionError:
            raise ValueError("nested too deeply") from None

    return Expression(text, field, file, evaluate)


def visited_loads(steps: Sequence[float], per_interval: int = 32) -> list[float]:
    """Load values a run through ``steps`` visits, to check expressions at before it starts.

    The solver chooses its own steps between the recorded ones, so besides 0 and each
    recorded value every interval is sampled at ``per_interval`` evenly spaced points.

    Args:
        steps: Recorded load values (increasing from 0).
        per_interval: Samples inside each interval.

    Returns:
        The load values, increasing, starting at 0.
    """
    out = [0.0]
    prev = 0.0
    for v in steps:
        out += [prev + (v - prev) * k / per_interval for k in range(1, per_interval)] + [float(v)]
        prev = float(v)
    return out


def check_expressions(expressions: Iterable[Callable[[float], float]], loads: Sequence[float]) -> None:
    """Evaluate every expression at every load value, in the order given.

    Args:
        expressions: Compiled expressions (:class:`Expression`; plain callables are skipped).
        loads: Load values, e.g. from :func:`visited_loads`.

    Raises:
        SceneError: The first failing, complex or non-finite value, naming key, expression and t.
    """
    for f in expressions:
        if isinstance(f, Expression):
            for t in loads:
                f(t)
