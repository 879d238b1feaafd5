"""The one definition of the solver options a user can set, and their limits.

Scene files (``[solver]``), study files (``[solver]``) and the command line (``--rtol``,
``--max-rotation-step``, ``--descent``, ``--descent-iterations``) all set the same options of
:class:`~fenics_fibers.solver.newton.NewtonOptions`,
:class:`~fenics_fibers.solver.continuation.ContinuationOptions` and
:class:`~fenics_fibers.solver.minimize.DescentOptions`. :data:`SOLVER_OPTIONS` lists each
one once: which options object it sets, its type, its range or choices.
:func:`check_solver_options` checks the three objects as a whole - every value against its
range, and the relations between them (``min_step <= initial_step <= max_step``) - before
any work starts, raising :class:`~fenics_fibers.errors.InputError` naming the key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from fenics_fibers.errors import InputError

__all__ = ["OptionSpec", "SOLVER_OPTIONS", "option_types", "check_solver_options"]


@dataclass(frozen=True)
class OptionSpec:
    """One user-settable solver option.

    Attributes:
        owner: ``newton``, ``continuation`` or ``descent``: the options object it sets.
        attr: The attribute of that object.
        kind: ``float``, ``int``, ``str`` or ``bool`` (the TOML type).
        low, high: Inclusive range of a number (None: unbounded).
        low_open: The lower bound is excluded (``> low``).
        choices: Allowed strings (None: any), or the name of a choices tuple resolved at
            check time (``"DESCENT_METHODS"``, ``"HANDOVERS"``).
        optional: None is allowed (the option is off).
        why: What the limit protects against, for the message.
    """

    owner: str
    attr: str
    kind: type
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    choices: tuple[str, ...] | str | None = None
    optional: bool = False
    why: str = ""


#: Every solver option a scene, a study or the command line can set, by its key.
SOLVER_OPTIONS: dict[str, OptionSpec] = {
    # Newton
    "rtol": OptionSpec("newton", "rtol", float, 1e-14, 1e-3,
                       why="a residual tolerance looser than 1e-3 of the largest reaction changes the "
                       "results (--rtol 10 moved the stress by 9 %); tighter than 1e-14 is below round-off"),
    "atol": OptionSpec("newton", "atol", float, 0.0, 1e-6, why="an absolute floor, as a fraction of EA"),
    "max_iterations": OptionSpec("newton", "max_iterations", int, 4, 1000,
                                 why="Newton iterations per step; a smooth step takes 3 from the predictor, and "
                                 "with fewer every step fails over to an energy descent at the smallest step: "
                                 "a 4-element beam then crawls to t = 1 in 1e5 steps"),
    "line_search": OptionSpec("newton", "line_search", str, choices=("basic", "l2", "bt"),
                              why="cp, PETSc's critical-point line search, is not offered: with this package's "
                              "convergence test it ends Newton at iteration 0, so every step falls back to an "
                              "energy descent at the smallest step"),
    "max_rotation_step": OptionSpec("newton", "max_rotation_step", float, 1e-3, math.pi, optional=True,
                                    why="rad per Newton iteration; below 1e-3 Newton cannot cover a rotation of "
                                    "order 1 within its iterations and the continuation cuts and descends without end"),
    "max_displacement_step": OptionSpec("newton", "max_displacement_step", float, 1e-6, None, optional=True,
                                        why="um per Newton iteration; a smaller cap cannot move a node measurably"),
    "lag_jacobian": OptionSpec("newton", "lag_jacobian", int, 1, 100),
    "linear_solver": OptionSpec("newton", "linear_solver", str, choices=("mumps", "superlu_dist", "gamg")),
    # continuation
    "initial_step": OptionSpec("continuation", "initial_step", float, 0.0, None, low_open=True,
                               why="the first step of the load parameter (a negative one walks away "
                               "from the targets for ever)"),
    "min_step": OptionSpec("continuation", "min_step", float, 1e-14, None),
    "max_step": OptionSpec("continuation", "max_step", float, 0.0, None, low_open=True, optional=True),
    "grow": OptionSpec("continuation", "grow", float, 1.0, 10.0),
    "cut": OptionSpec("continuation", "cut", float, 0.0, 0.99, low_open=True),
    "easy_iterations": OptionSpec("continuation", "easy_iterations", int, 1, 1000),
    "cycle_cuts": OptionSpec("continuation", "cycle_cuts", int, 0, 100),
    "slow_cuts": OptionSpec("continuation", "slow_cuts", int, 0, 100),
    "max_snap_step": OptionSpec("continuation", "max_snap_step", float, 0.0, None, low_open=True,
                                optional=True),
    "predictor": OptionSpec("continuation", "predictor", str, choices=("secant", "tangent", "none")),
    "fallback": OptionSpec("continuation", "fallback", str, choices=("descent", "none")),
    "polish": OptionSpec("continuation", "polish", float, 0.0, 1.0, low_open=True),
    "max_fallbacks": OptionSpec("continuation", "max_fallbacks", int, 0, 100000),
    "check_stability": OptionSpec("continuation", "check_stability", bool),
    "local_hops": OptionSpec("continuation", "local_hops", int, 0, 1000),
    "local_fraction": OptionSpec("continuation", "local_fraction", float, 0.0, 1.0, low_open=True),
    "rescue": OptionSpec("continuation", "rescue", float, 0.0, 1e12),
    # energy descent (keys of fenics_fibers.scenes.schema.DESCENT_KEYS)
    "descent": OptionSpec("descent", "method", str, choices="DESCENT_METHODS"),
    "descent_iterations": OptionSpec("descent", "max_iterations", int, 1, 10**6),
    "handover": OptionSpec("descent", "handover", str, choices="HANDOVERS"),
    "handover_iterations": OptionSpec("descent", "handover_iterations", int, 1, 10**6, optional=True),
    "shift_memory": OptionSpec("descent", "shift_memory", bool),
}


def option_types(keys: Any = None) -> dict[str, type]:
    """``{key: TOML type}`` of the given option keys (default: all), for
    :meth:`~fenics_fibers.scenes.schema.Checker.table`."""
    return {k: SOLVER_OPTIONS[k].kind for k in (SOLVER_OPTIONS if keys is None else keys)}


def _choices(spec: OptionSpec) -> tuple[str, ...] | None:
    if isinstance(spec.choices, str):
        from fenics_fibers.solver import minimize

        return tuple(getattr(minimize, spec.choices))
    return spec.choices


def _check_value(key: str, spec: OptionSpec, v: Any) -> None:
    if v is None:
        if spec.optional:
            return
        raise InputError("must be set", field=key, value=v)
    if spec.kind is bool:
        if not isinstance(v, bool):
            raise InputError("expected true or false", field=key, value=v)
        return
    if spec.kind is str:
        choices = _choices(spec)
        if not isinstance(v, str) or (choices is not None and v not in choices):
            raise InputError(f"expected one of {', '.join(choices or ())}" + (f" ({spec.why})" if spec.why else ""),
                             field=key, value=v)
        return
    wrong_int = spec.kind is int and not isinstance(v, int)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or wrong_int:
        raise InputError("expected an integer" if spec.kind is int else "expected a number", field=key,
                         value=v)
    if not math.isfinite(v):
        raise InputError("expected a finite number", field=key, value=v)
    too_low = spec.low is not None and (v <= spec.low if spec.low_open else v < spec.low)
    too_high = spec.high is not None and v > spec.high
    if too_low or too_high:
        lo = "" if spec.low is None else f"{'>' if spec.low_open else '>='} {spec.low:g}"
        hi = "" if spec.high is None else f"<= {spec.high:g}"
        rng = " and ".join(p for p in (lo, hi) if p)
        raise InputError(f"must be {rng}" + (f" ({spec.why})" if spec.why else ""), field=key, value=v)


def check_solver_options(newton: Any, continuation: Any, descent: Any) -> None:
    """Check the options objects as a whole, before any work starts.

    Args:
        newton: :class:`~fenics_fibers.solver.newton.NewtonOptions`.
        continuation: :class:`~fenics_fibers.solver.continuation.ContinuationOptions`.
        descent: :class:`~fenics_fibers.solver.minimize.DescentOptions` (or None).

    Raises:
        InputError: Naming the option's key (as in a scene file) and its value.
    """
    owners = {"newton": newton, "continuation": continuation, "descent": descent}
    for key, spec in SOLVER_OPTIONS.items():
        obj = owners[spec.owner]
        if obj is not None:
            _check_value(key, spec, getattr(obj, spec.attr))
    c = continuation
    if c is not None:
        if c.min_step > c.initial_step:
            raise InputError(f"min_step = {c.min_step:g} is larger than initial_step = {c.initial_step:g}",
                             field="min_step", value=c.min_step)
        if c.max_step is not None and c.min_step > c.max_step:
            raise InputError(f"min_step = {c.min_step:g} is larger than max_step = {c.max_step:g}",
                             field="min_step", value=c.min_step)
        if c.max_step is not None and c.initial_step > c.max_step:
            raise InputError(f"initial_step = {c.initial_step:g} is larger than max_step = {c.max_step:g}",
                             field="initial_step", value=c.initial_step)
