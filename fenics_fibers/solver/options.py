"""The one definition of the solver options a user can set, and their limits.

Scene files (``[solver]``), study files (``[solver]``) and the commands that solve
(``--rtol``, ``--max-rotation-step``, ... : every key with dashes) all set the same options of
:class:`NewtonOptions`, :class:`ContinuationOptions` and :class:`DescentOptions`
(defined here, re-exported by the solver modules that use them). :data:`SOLVER_OPTIONS` lists each
one once: which options object it sets, its type, its range or choices, its unit and help;
:func:`solver_options` builds the options objects from ``{key: value}`` for every entry point.
:func:`check_solver_options` checks the three objects as a whole - every value against its
range, and the relations between them (``min_step <= initial_step <= max_step``) - before
any work starts, raising :class:`~fenics_fibers.errors.InputError` naming the key.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from fenics_fibers.errors import InputError

__all__ = ["NewtonOptions", "ContinuationOptions", "DescentOptions", "DESCENT_METHODS", "HANDOVERS",
           "OptionSpec", "SOLVER_OPTIONS", "option_types", "option_owners", "option_default", "solver_options",
           "options_reference",
           "check_solver_options"]


@dataclass
class NewtonOptions:
    """Options of Newton's method.

    Args:
        max_iterations: Newton iterations before giving up.
        rtol: Residual tolerance relative to the load scale (largest reaction or load).
        atol: Absolute floor as a fraction of the largest EA (the force floor is atol * EA in
            uN); moments use atol * EA * l (uN um).
        line_search: SNES line search: ``basic``, ``l2`` or ``bt`` (``cp`` is refused: see
            :data:`fenics_fibers.solver.options.SOLVER_OPTIONS`).
        max_rotation_step: Largest nodal rotation change per iteration (rad), or None.
        max_displacement_step: Largest nodal displacement change per iteration (um), or None.
        lag_jacobian: Refactorise every this many iterations (1: every iteration).
        linear_solver: ``mumps``, ``superlu_dist`` (direct) or ``gamg`` (GMRES with algebraic
            multigrid and the rigid-body near-null space, for networks too large to factorise).
        detect_cycles: Stop early on stagnation or 2-cycles.
        divergence_factor: Stop when the residual grows by this factor.
    """

    max_iterations: int = 30
    rtol: float = 1e-10
    atol: float = 1e-13
    line_search: str = "basic"
    max_rotation_step: float | None = 0.5
    max_displacement_step: float | None = None
    lag_jacobian: int = 1
    linear_solver: str = "mumps"
    detect_cycles: bool = True
    divergence_factor: float = 1e8


@dataclass
class ContinuationOptions:
    """Options of the continuation engine.

    Args:
        initial_step: First step of the load parameter.
        min_step: Smallest step before the fallback is used.
        max_step: Largest step (default: no limit but the record spacing).
        grow: Step growth factor after an easy step.
        easy_iterations: A step is easy if Newton took at most this many iterations.
        cut: Step reduction factor after a failure.
        cycle_cuts: Cuts tried after a 2-cycle/stagnation before the fallback.
        slow_cuts: Cuts tried after Newton failures of kind ``slow`` (no progress while
            the rotation cap shortens its steps) in a row, at steps no longer than
            ``max_snap_step``, before the fallback. Such a failure usually means the step
            is too large, but at a fold it recurs at every step size: on the paper network
            (z = 5.0, d = 500 nm, 12-24 % strain) chains of 10-11 ``slow`` failures from
            0.01 down to min_step took more time than all the descents after them.
        max_snap_step: In a cascade of snaps (right after a fallback) the next failed step
            goes to the fallback at once if it is at most this long; the steps of a cascade
            double up to it. It bounds the load interval one descent jumps over (the path
            inside it is not followed); None: no bound.
        predictor: ``secant``, ``tangent`` or ``none``. ``secant`` extrapolates the
            increment of the last smooth step (Newton converged without a fallback).
            ``tangent`` does the same after a smooth step, but after a fallback or a
            rotation rebase, where that increment is stale or gone, it starts the next
            step from the tangent rate dx/dlam at the current state (one factorisation
            and one solve). In both, a rate given by :meth:`Continuation.set_rate` is used
            first.
        fallback: ``descent`` (energy descent) or ``none``.
        polish: Re-solve record points with tolerances tightened by this factor (1: off).
        max_fallbacks: Fallbacks allowed per record interval before giving up.
        local_hops: Before the global fallback, relax only the region where the failed
            Newton iterate is out of equilibrium (the nodes with the largest residual and
            everything within this many elements of them), the rest of the network held
            at the predicted state; then Newton on the whole network. 0 (default)
            disables it: on the paper network (z 3.7, d 300 nm, 32-40 % strain) the local
            relaxation converged every time but the following global Newton failed every
            time, so it only added cost (docs/solver.md).
        local_fraction: The local region may hold at most this fraction of the nodes.
        rescue: A descent that stops unconverged with its residual within this factor of
            Newton's tolerance (LM's energy test at round-off: 7 such stops in the study
            runs, at 1e-12 to 3e-10 uN, each discarding a descent of up to 54 min) hands
            its state to Newton; the state is kept if Newton converges and the tangent
            there is positive definite (one more LDL^T). Measured on the z 5.0, D 100 nm
            study network at 41.5 -> 42.5 %: Newton converged in 2 iterations from LM's
            stop at 3e-10 uN, where the run without it had discarded 3,296 s of descent
            (docs/solver.md). 0: off.
        check_stability: At every record point count the negative eigenvalues of the
            tangent (inertia of an LDL^T factorisation); at a saddle (Newton followed an
            unstable branch, e.g. a straight column past buckling) perturb and descend to a
            stable state before the point is reported.
    """

    initial_step: float = 0.01
    min_step: float = 1e-5
    max_step: float | None = None
    grow: float = 1.5
    easy_iterations: int = 6
    cut: float = 0.5
    cycle_cuts: int = 2
    slow_cuts: int = 2
    max_snap_step: float | None = 0.01
    predictor: str = "tangent"
    fallback: str = "descent"
    polish: float = 1e-2
    max_fallbacks: int = 20
    check_stability: bool = True
    local_hops: int = 0
    local_fraction: float = 0.25
    rescue: float = 1e4

    def __post_init__(self) -> None:
        if self.predictor not in ("secant", "tangent", "none"):
            raise InputError("predictor must be secant, tangent or none", field="predictor", value=self.predictor)
        if self.fallback not in ("descent", "none"):
            raise InputError("fallback must be descent or none", field="fallback", value=self.fallback)
        if isinstance(self.rescue, bool) or not (isinstance(self.rescue, (int, float)) and self.rescue >= 0):
            raise InputError("rescue must be a factor >= 0 (0: off)", field="rescue", value=self.rescue)


@dataclass
class DescentOptions:
    """Options of the energy-descent fallback.

    Args:
        method: ``inertia`` (default): Newton on the energy with the shift mu chosen from
            the inertia of an LDL^T factorisation (the smallest of 0, mu_0, 10 mu_0, ...
            that makes K + mu D positive definite) and an Armijo line search on the
            energy; ``lm``: Levenberg-Marquardt / pseudo-transient with Nielsen's update
            of mu from the gain ratio; ``qn``: L-BFGS preconditioned by a lagged LDL^T
            factorisation (docs/solver.md compares them).
        max_iterations: Accepted plus rejected steps before giving up.
        mu0: Initial shift relative to the metric D (``lm``, ``qn``, and after a kick off a
            saddle).
        shift0: ``inertia``: the first nonzero shift of its ladder 0, shift0, 10 shift0, ...
            (relative to D). Small, so that a slightly indefinite tangent (after a
            rotation rebase, on a creeping floppy chain) is not damped by 1e-3 of its
            diagonal in every soft direction (measured in docs/solver.md).
        shift_memory: ``inertia``: give the shift ladder a memory. After an iteration whose
            lowered shift was refused (K + mu/10 D indefinite), the next one starts at the
            shift that worked instead of trying the lower one again; when K turns
            indefinite again, the climb starts at a tenth of the largest shift of the last
            ``SHIFT_MEMORY`` iterations instead of at ``shift0``. Measured (docs/solver.md):
            10-28 % fewer factorisations on cascades of snaps, none on a buckled column.
        max_rotation_step: Largest nodal rotation change per step (rad).
        check_minimum: Check the inertia of K at the end (one LDL^T factorisation).
        perturbations: How many times to perturb off a saddle.
        perturbation: Size of the first perturbation, relative to the median element length
            (each further one is 10 times larger).
        negative_curvature: When K is indefinite, also try a step along its direction of
            most negative curvature (inverse iteration with the shifted factorisation) and
            keep whichever trial has the lower energy.
        rebase: Move the rotation base with the state once a rotation exceeds
            ``AUTO_REBASE_ANGLE`` (``inertia``, ``qn`` and ``lm``; not with
            ``rotation_update = "total"``).
        handover: The method an ``inertia`` descent hands over to when it stagnates or
            runs out of iterations (``lm``, ``qn`` or ``none``), from the state it reached.
        handover_iterations: ``max_iterations`` of the method handed over to (``None``:
            the same as the ``inertia`` stage's).
        qn_iterations: Accepted plus rejected steps of the ``qn`` method (each costs a
            residual and a solve, not a factorisation).
        qn_memory: Correction pairs kept by ``qn`` (L-BFGS memory).
        qn_refresh: ``qn`` re-factorises its preconditioner after at most this many steps
            (earlier after a poor line search).
    """

    method: str = "inertia"
    max_iterations: int = 400
    mu0: float = 1e-3
    shift0: float = 1e-6
    shift_memory: bool = False
    max_rotation_step: float | None = 0.5
    check_minimum: bool = True
    perturbations: int = 3
    perturbation: float = 1e-3
    negative_curvature: bool = True
    handover: str = "lm"
    handover_iterations: int | None = None
    rebase: bool = True
    qn_iterations: int = 4000
    qn_memory: int = 10
    qn_refresh: int = 20

    def __post_init__(self) -> None:
        from fenics_fibers.errors import InputError

        if self.method not in DESCENT_METHODS:
            raise InputError(f"unknown descent method (use {', '.join(DESCENT_METHODS)})", field="descent",
                             value=self.method)
        if self.handover not in HANDOVERS:
            raise InputError(f"unknown hand-over method (use {', '.join(HANDOVERS)})", field="handover",
                             value=self.handover)
        for name in ("max_iterations", "handover_iterations"):
            v = getattr(self, name)
            if v is None and name == "handover_iterations":
                continue
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InputError("expected a positive integer", field=name, value=v)
        if not isinstance(self.shift_memory, bool):
            raise InputError("expected true or false", field="shift_memory", value=self.shift_memory)


#: Methods of :func:`energy_descent`, and those an ``inertia`` descent can hand over to.
DESCENT_METHODS = ("inertia", "lm", "qn")
HANDOVERS = ("lm", "qn", "none")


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
        help: What the option does (command-line help and docs).
        unit: Unit of a number (``rad``, ``um``, ``load parameter``; empty: none).
        also: Further options objects the same value is set on (one rotation cap for
            Newton and the descents).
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
    help: str = ""
    unit: str = ""
    also: tuple[str, ...] = ()


#: Every solver option a scene, a study or the command line can set, by its key. Scene and
#: study ``[solver]`` tables take these keys; the commands that solve take ``--key-with-dashes``.
SOLVER_OPTIONS: dict[str, OptionSpec] = {
    # Newton
    "rtol": OptionSpec("newton", "rtol", float, 1e-14, 1e-3,
                       help="equilibrium tolerance relative to the largest reaction or load",
                       why="a residual tolerance looser than 1e-3 of the largest reaction changes the "
                       "results (--rtol 10 moved the stress by 9 %); tighter than 1e-14 is below round-off"),
    "atol": OptionSpec("newton", "atol", float, 0.0, 1e-6, help="absolute residual floor, as a fraction of the "
                       "largest EA (moments: times the median element length)",
                       why="an absolute floor, as a fraction of EA"),
    "max_iterations": OptionSpec("newton", "max_iterations", int, 4, 1000, help="Newton iterations per load step "
                                 "before the step is cut",
                                 why="Newton iterations per step; a smooth step takes 3 from the predictor, and "
                                 "with fewer every step fails over to an energy descent at the smallest step: "
                                 "a 4-element beam then crawls to t = 1 in 1e5 steps"),
    "line_search": OptionSpec("newton", "line_search", str, choices=("basic", "l2", "bt"),
                              help="PETSc SNES line search of Newton (basic: full steps)",
                              why="cp, PETSc's critical-point line search, is not offered: with this package's "
                              "convergence test it ends Newton at iteration 0, so every step falls back to an "
                              "energy descent at the smallest step"),
    "max_rotation_step": OptionSpec("newton", "max_rotation_step", float, 1e-3, math.pi, optional=True,
                                    also=("descent",), unit="rad",
                                    help="largest nodal rotation change per Newton or descent iteration",
                                    why="rad per Newton iteration; below 1e-3 Newton cannot cover a rotation of "
                                    "order 1 within its iterations and the continuation cuts and descends without end"),
    "max_displacement_step": OptionSpec("newton", "max_displacement_step", float, 1e-6, None, optional=True,
                                        unit="um", help="largest nodal displacement change per Newton iteration "
                                        "(none: no cap)",
                                        why="um per Newton iteration; a smaller cap cannot move a node measurably"),
    "lag_jacobian": OptionSpec("newton", "lag_jacobian", int, 1, 100,
                               help="refactorise the Jacobian every this many Newton iterations"),
    "linear_solver": OptionSpec("newton", "linear_solver", str, choices=("mumps", "superlu_dist", "gamg"),
                                help="linear solver of Newton: MUMPS or SuperLU_dist (direct), or GMRES with "
                                "algebraic multigrid"),
    # continuation
    "initial_step": OptionSpec("continuation", "initial_step", float, 0.0, None, low_open=True,
                               unit="load parameter (strain in a stretch)", help="first continuation step",
                               why="the first step of the load parameter (a negative one walks away "
                               "from the targets for ever)"),
    "min_step": OptionSpec("continuation", "min_step", float, 1e-14, None, unit="load parameter",
                           help="smallest continuation step before the energy-descent fallback"),
    "max_step": OptionSpec("continuation", "max_step", float, 0.0, None, low_open=True, optional=True,
                           unit="load parameter", help="largest continuation step (none: the record spacing)"),
    "grow": OptionSpec("continuation", "grow", float, 1.0, 10.0, help="step growth factor after an easy step"),
    "cut": OptionSpec("continuation", "cut", float, 0.0, 0.99, low_open=True,
                      help="step reduction factor after a failed step"),
    "easy_iterations": OptionSpec("continuation", "easy_iterations", int, 1, 1000,
                                  help="a step is easy (the next one grows) if Newton took at most this many "
                                  "iterations"),
    "cycle_cuts": OptionSpec("continuation", "cycle_cuts", int, 0, 100,
                             help="cuts tried after a Newton 2-cycle or stagnation before the fallback"),
    "slow_cuts": OptionSpec("continuation", "slow_cuts", int, 0, 100,
                            help="cuts tried after Newton failures of kind slow (capped steps without progress) "
                            "before the fallback"),
    "max_snap_step": OptionSpec("continuation", "max_snap_step", float, 0.0, None, low_open=True,
                                optional=True, unit="load parameter",
                                help="in a cascade of snaps, a failed step at most this long goes to the "
                                "fallback at once (the interval one descent may jump over)"),
    "predictor": OptionSpec("continuation", "predictor", str, choices=("secant", "tangent", "none"),
                            help="start of each step: the last smooth increment (secant), the same but the "
                            "tangent rate after a fallback or rebase (tangent), or the last state (none)"),
    "fallback": OptionSpec("continuation", "fallback", str, choices=("descent", "none"),
                           help="what a step that Newton cannot take at min_step does: an energy descent, or "
                           "stop"),
    "polish": OptionSpec("continuation", "polish", float, 0.0, 1.0, low_open=True,
                         help="record points are re-solved with the tolerances times this factor (1: off)"),
    "max_fallbacks": OptionSpec("continuation", "max_fallbacks", int, 0, 100000,
                                help="fallbacks allowed per record interval before the run stops"),
    "check_stability": OptionSpec("continuation", "check_stability", bool,
                                  help="count the negative eigenvalues of the tangent at every record and leave "
                                  "a saddle before the record is written"),
    "local_hops": OptionSpec("continuation", "local_hops", int, 0, 1000,
                             help="before the fallback, relax the out-of-equilibrium region and this many element "
                             "layers around it (0: off, the default; it did not pay on networks)"),
    "local_fraction": OptionSpec("continuation", "local_fraction", float, 0.0, 1.0, low_open=True,
                                 help="largest fraction of the nodes the local region of local_hops may hold"),
    "rescue": OptionSpec("continuation", "rescue", float, 0.0, 1e12,
                         help="a descent that stops within this factor of Newton's tolerance hands its state to "
                         "Newton (0: off)"),
    # energy descent
    "descent": OptionSpec("descent", "method", str, choices="DESCENT_METHODS",
                          help="energy descent where Newton cannot follow a snap (docs/solver.md)"),
    "descent_iterations": OptionSpec("descent", "max_iterations", int, 1, 10**6,
                                     help="iteration limit of one descent stage"),
    "handover": OptionSpec("descent", "handover", str, choices="HANDOVERS",
                           help="method an inertia descent hands over to when it stagnates or runs out of "
                           "iterations"),
    "handover_iterations": OptionSpec("descent", "handover_iterations", int, 1, 10**6, optional=True,
                                      help="iteration limit of the hand-over method (none: descent_iterations)"),
    "shift_memory": OptionSpec("descent", "shift_memory", bool,
                               help="give the inertia shift ladder a memory (fewer factorisations on cascades)"),
}


def option_owners(key: str) -> tuple[str, ...]:
    """The options objects (``newton``, ``continuation``, ``descent``) an option sets."""
    spec = SOLVER_OPTIONS[key]
    return (spec.owner, *spec.also)


def option_default(key: str) -> Any:
    """The default value of an option (that of its first options object)."""
    cls = {"newton": NewtonOptions, "continuation": ContinuationOptions, "descent": DescentOptions}
    spec = SOLVER_OPTIONS[key]
    return cls[spec.owner].__dataclass_fields__[spec.attr].default


def solver_options(values: Mapping[str, Any], newton: Any = None, continuation: Any = None,
                   descent: Any = None) -> tuple[Any, Any, Any]:
    """Options objects with the given option values set on top of a base, checked.

    Args:
        values: ``{key: value}`` with keys of :data:`SOLVER_OPTIONS` (unknown keys are an
            error).
        newton, continuation, descent: The base objects (None: the defaults).

    Returns:
        ``(NewtonOptions, ContinuationOptions, DescentOptions)``.

    Raises:
        InputError: An unknown key or a bad value, naming the option's key.
    """
    from dataclasses import replace

    base = {"newton": newton or NewtonOptions(), "continuation": continuation or ContinuationOptions(),
            "descent": descent or DescentOptions()}
    changes: dict[str, dict[str, Any]] = {k: {} for k in base}
    for key, value in values.items():
        if key not in SOLVER_OPTIONS:
            raise InputError(f"unknown solver option (use {', '.join(SOLVER_OPTIONS)})", field=key, value=value)
        for owner in option_owners(key):
            changes[owner][SOLVER_OPTIONS[key].attr] = value
    out = {}
    for owner, obj in base.items():
        try:
            out[owner] = replace(obj, **changes[owner])
        except InputError as exc:  # an options object names its own field: map it to the key
            key = next((k for k in values if owner in option_owners(k)
                        and exc.field in (k, SOLVER_OPTIONS[k].attr)), exc.field)
            raise InputError(exc.message, field=key, value=exc.value) from None
        except TypeError as exc:  # a value of the wrong type reached a comparison
            raise InputError(f"bad value ({exc})", field=next(iter(changes[owner]), owner)) from None
    check_solver_options(out["newton"], out["continuation"], out["descent"])
    return out["newton"], out["continuation"], out["descent"]


def options_reference() -> str:
    """The table of every solver option as Markdown (the page ``docs/options.md``)."""
    lines = ["| key (scene, study) | flag | type | default | range or choices | what it does |",
             "|---|---|---|---|---|---|"]
    for key, spec in SOLVER_OPTIONS.items():
        choices = _choices(spec)
        if choices:
            rng = ", ".join(choices)
        elif spec.kind in (int, float):
            lo = "" if spec.low is None else f"{'>' if spec.low_open else '>='} {spec.low:g}"
            hi = "" if spec.high is None else f"<= {spec.high:g}"
            rng = " and ".join(p for p in (lo, hi) if p) or "any"
            if spec.optional:
                rng += ", or none"
        else:
            rng = "true, false"
        default = option_default(key)
        shown = "none" if default is None else str(default).lower() if isinstance(default, bool) else f"{default:g}" \
            if isinstance(default, float) else str(default)
        unit = f" {spec.unit}" if spec.unit and default is not None else ""
        sets = " and ".join(f"`{cls.__name__}.{spec.attr}`" for cls in (
            {"newton": NewtonOptions, "continuation": ContinuationOptions, "descent": DescentOptions}[o]
            for o in option_owners(key)))
        lines.append(f"| `{key}` | `--{key.replace('_', '-')}` | {spec.kind.__name__} | {shown}{unit} | {rng} "
                     f"| {spec.help} (sets {sets}) |")
    return "\n".join(lines) + "\n"


def option_types(keys: Any = None) -> dict[str, type]:
    """``{key: TOML type}`` of the given option keys (default: all), for
    :meth:`~fenics_fibers.scenes.schema.Checker.table`."""
    return {k: SOLVER_OPTIONS[k].kind for k in (SOLVER_OPTIONS if keys is None else keys)}


def _choices(spec: OptionSpec) -> tuple[str, ...] | None:
    if isinstance(spec.choices, str):
        return tuple(globals()[spec.choices])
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
        for owner in option_owners(key):
            obj = owners[owner]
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
