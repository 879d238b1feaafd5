"""Hard cases for the nonlinear solvers (issue 8): big load steps, buckling, snap-through.

Each case runs one solution method of the library on a structure with a known (exact or
independently computed) answer and reports how it got there:

1. ``rollup``: clamped beam, end moment 2 pi EI/L (one turn; total/auto rotations) and
   4 pi EI/L (two turns; incremental rotations), asked for in *one* load step of the
   :class:`~fenics_fibers.solver.continuation.Continuation` engine (it cuts as needed).
   Exact: the tip returns to the root.
2. ``elastica``: cantilever under a dead transverse tip load, k = P L^2/(EI) = 10 in one
   step (Newton + cuts) and by arc length landing on k = 10; against the table of
   ``/work/shared/reference/beam-benchmarks.md`` (Mattiasson), with the discretisation
   error measured by refinement (N and 2N).
3. ``postbuckling``: clamped-free column under an axial dead load up to 2.5 P_cr with a
   transverse load imperfection (eps P): arc length follows the post-buckled branch;
   tip rotation against the elliptic-integral solution sqrt(P/P_cr) = (2/pi) K(sin(a/2)).
   Load control with big steps is run too: it converges, but to the *unstable* nearly
   straight branch (shown by the inertia of the tangent).
4. ``snap-through``: a two-bar (von Mises) structure under an apex load. (a) bars as
   trusses (model ``truss``, one element per bar): the discrete problem is the analytic
   von Mises truss, so the arc-length path and limit load must match it to round-off;
   (b) bars as geometrically exact beams (welded apex, pinned supports), arc length
   through the limit point and on to re-stiffening, limit load against an independent
   shooting solution of the planar Reissner beam (scipy), and the same curve by
   displacement control of the apex (Continuation + Constraint): the apex reaction must
   equal the arc-length load at the same apex displacement; (c) the frame under load
   control asked for a load just past its limit in one step: Newton stagnates, the
   Continuation engine cuts, falls back to energy descent and snaps to the inverted
   branch, which must be the state arc length lands on at that load.

``python benchmarks/hard_cases.py`` writes ``benchmarks/results/hard_cases.md`` and
``hard_cases.csv`` (times: median of ``--repeats`` runs of the solve, after one untimed
run that JIT-compiles the forms). The case functions are imported by
``tests/test_hard_cases.py``. Units: um, uN, MPa; loads are given as load factors.
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import fenics_fibers._mpi  # noqa: F401  (MPI first)
from fenics_fibers._mpi import MPI
from fenics_fibers.errors import ConvergenceError
from fenics_fibers.mesh import create_network_mesh
from fenics_fibers.network.shapes import polyline_structure, straight_beam
from fenics_fibers.physics.beam import BeamSystem, Discretisation
from fenics_fibers.physics.material import Material
from fenics_fibers.problem import Constraint, NodalLoad, StaticProblem
from fenics_fibers.solver.arclength import ArcLength, ArcLengthOptions, limit_points
from fenics_fibers.solver.continuation import Continuation, ContinuationOptions
from fenics_fibers.solver.minimize import negative_eigenvalue_count
from fenics_fibers.solver.newton import NewtonOptions
from fenics_fibers.verification.cases import postbuckling_angle, postbuckling_load  # the elastica references

__all__ = [
    "AXIS", "NORMAL", "BINORMAL", "LENGTH", "E", "NU", "P1P1", "P2P1", "ELASTICA_K10", "FRAME", "Section",
    "CaseResult", "rollup", "elastica", "postbuckling_angle", "postbuckling_load", "postbuckling",
    "truss_limit",
    "vonmises_truss", "frame_reference", "frame_arclength", "frame_displacement_control",
    "frame_load_control", "run_all",
]

#: Oblique beam axis, its normal (load / bending direction) and binormal (moment axis).
AXIS = np.array([1.0, 2.0, 2.0]) / 3.0
NORMAL = np.cross(AXIS, [0.0, 0.0, 1.0]) / np.linalg.norm(np.cross(AXIS, [0.0, 0.0, 1.0]))
BINORMAL = np.cross(AXIS, NORMAL)
LENGTH = 10.0  # um
E, NU = 10.0, 0.3  # MPa
P1P1 = Discretisation(1, 1, 1)
P2P1 = Discretisation(2, 1, 2)
#: beam-benchmarks.md, table 3, k = 10: tip deflection w/L, shortening u/L, rotation (rad).
ELASTICA_K10 = (0.81061, 0.55500, 1.43029)

#: Newton tolerances for the Continuation engine: the force floor atol * EA must stay
#: above the round-off of the residual for large displacements (as in benchmarks/verify.py).
NEWTON = dict(rtol=1e-10, atol=1e-11)


@dataclass(frozen=True)
class Section:
    """Stiffnesses of a solid circular section (independent of the library)."""

    r: float
    E: float = E
    nu: float = NU

    @property
    def EA(self) -> float:  # noqa: N802
        return self.E * math.pi * self.r**2

    @property
    def EI(self) -> float:  # noqa: N802
        return self.E * math.pi * self.r**4 / 4

    @property
    def GAs(self) -> float:  # noqa: N802
        return 6 * (1 + self.nu) / (7 + 6 * self.nu) * self.E / (2 * (1 + self.nu)) * math.pi * self.r**2


@dataclass
class CaseResult:
    """Outcome of one case run.

    Attributes:
        case: Case name.
        method: ``newton+cuts``, ``arc length`` or ``displacement control``.
        steps: Converged steps.
        iterations: Newton iterations (corrections), all attempts.
        cuts: Failed attempts (step cuts).
        fallbacks: Energy-descent fallbacks used.
        factorizations: LU factorisations.
        time: Wall time of the solve (s).
        value: The computed quantity.
        reference: Its reference value.
        error: Relative error (see ``note``).
        note: What the error measures.
        extra: Anything else (records, paths).
    """

    case: str
    method: str
    steps: int
    iterations: int
    cuts: int
    fallbacks: int
    factorizations: int
    time: float
    value: float
    reference: float
    error: float
    note: str = ""
    extra: dict = field(default_factory=dict)


# ----------------------------------------------------------------------- plumbing
def _beam(N: int, r: float, disc: Discretisation, comm, rotation_update: str = "auto",  # noqa: ANN001
          direction=AXIS):  # noqa: ANN001
    net = straight_beam(LENGTH, N, r, direction)
    system = BeamSystem(create_network_mesh(net, comm), material=Material(E, NU), discretisation=disc,
                        rotation_update=rotation_update)
    return net, system


def _inertia(problem: StaticProblem) -> int:
    """Negative eigenvalues of the tangent at the current state of the unknown.

    Workaround: :func:`~fenics_fibers.solver.minimize.negative_eigenvalue_count` takes
    ``problem.x`` as the state and writes it into the unknown, so a stale ``problem.x``
    (after a rotation rebase or a state restore) would silently replace the state.
    """
    problem.to_vec(problem.x)
    return negative_eigenvalue_count(problem)


def _continuation_counts(cont: Continuation) -> dict:
    cuts = sum(1 for r in cont.log if r.method == "newton" and not r.converged)
    return {"steps": cont.counters["steps"], "iterations": cont.counters["newton_iterations"], "cuts": cuts,
            "fallbacks": cont.counters["fallbacks"], "factorizations": cont.counters["factorizations"]}


def _arc_counts(al: ArcLength) -> dict:
    c = al.counters
    return {"steps": c["steps"], "iterations": c["iterations"], "cuts": c["cuts"], "fallbacks": 0,
            "factorizations": c["factorizations"]}


def _one_step(problem: StaticProblem, target: float, newton: dict | None = None) -> tuple[Continuation, float]:
    """Ask the Continuation engine for ``target`` in one load step; returns it and the solve time."""
    cont = Continuation(problem, newton=NewtonOptions(**(newton or NEWTON)),
                        options=ContinuationOptions(initial_step=abs(target - problem.lam), polish=1.0))
    t = time.perf_counter()
    try:
        cont.advance_to(target)
    finally:
        dt = time.perf_counter() - t
        cont.close()  # the SNES holds references to the solver (a cycle the GC cannot break)
    return cont, dt


# ------------------------------------------------------------------------- 1. roll-up
def rollup(turns: int = 1, N: int = 20, rotation_update: str = "auto", r: float = 0.1,
           comm=MPI.COMM_WORLD, method: str = "newton") -> CaseResult:  # noqa: ANN001
    """Clamped beam along x, end moment turns * 2 pi EI/L about z, in one requested step.

    Returns:
        ``value``: |tip - root| / L at the end (exact 0); ``extra``: the tip's total
        rotation angle (rad, unwrapped from the nodal rotations along the beam).
    """
    sec = Section(r)
    M0 = 2 * math.pi * sec.EI / LENGTH
    net, system = _beam(N, r, P1P1, comm, rotation_update, direction=(1.0, 0.0, 0.0))
    # the classical roll-up is planar: out of the x-y plane the circle under an "axial"
    # end moment is not stable (the stability check finds it), so the plane is imposed
    problem = StaticProblem(system, [Constraint("root", range(6)), Constraint("all", ["uz", "rx", "ry"])],
                            [NodalLoad("tip", moment=lambda lam: (0.0, 0.0, lam * M0))])
    if method == "newton":
        # the roll-up's forces are of order EI / L^2, 1e-5 of EA: the absolute floor
        # atol * max EA of NEWTON would dominate rtol and allow a moment residual of 3e-9 of
        # M0, i.e. a closure error of that order; the case asks for its own rtol instead
        cont, dt = _one_step(problem, float(turns), newton={**NEWTON, "atol": 1e-14})
        counts = _continuation_counts(cont)
        label = "newton+cuts"
    else:
        al = ArcLength(problem, ArcLengthOptions(initial_dlam=0.1, target_load=float(turns)))
        t = time.perf_counter()
        try:
            al.run()
        finally:
            dt = time.perf_counter() - t
            al.close()
        counts = _arc_counts(al)
        label = "arc length"
        if al.stop_reason != "target_load":
            raise RuntimeError(f"roll-up arc length stopped: {al.stop_reason}")
    tip = system.nodal_values(net.groups["tip"])[0]
    closure = float(np.linalg.norm(np.array([LENGTH, 0.0, 0.0]) + tip[:3]) / LENGTH)
    # total tip angle: sum of the relative rotations between consecutive nodes (each < pi)
    th = system.total_rotation()[:, 2]
    rel = np.diff(th)
    rel = (rel + math.pi) % (2 * math.pi) - math.pi
    angle = float(th[0] + np.sum(rel))
    return CaseResult(f"1 roll-up {2 * turns}pi ({rotation_update})", label, time=dt, value=closure,
                      reference=0.0, error=closure, note="|tip - root| / L",
                      extra={"angle": angle, "angle_exact": 2 * math.pi * turns}, **counts)


# ------------------------------------------------------------------------ 2. elastica
def elastica(N: int = 32, disc: Discretisation = P2P1, r: float = LENGTH / 300,
             comm=MPI.COMM_WORLD, method: str = "newton", k: float = 10.0) -> CaseResult:  # noqa: ANN001
    """Clamped cantilever on the oblique axis, dead tip load k EI/L^2 along NORMAL.

    Returns:
        ``extra["fe"]``: (w/L, u/L, tip rotation); ``error``: the largest relative
        difference from :data:`ELASTICA_K10`.
    """
    sec = Section(r)
    P1 = sec.EI / LENGTH**2
    net, system = _beam(N, r, disc, comm)
    problem = StaticProblem(system, [Constraint("root", range(6))],
                            [NodalLoad("tip", force=lambda lam: lam * P1 * NORMAL)])
    if method == "newton":
        cont, dt = _one_step(problem, k)
        counts, label = _continuation_counts(cont), "newton+cuts"
    else:
        al = ArcLength(problem, ArcLengthOptions(initial_dlam=1.0, target_load=k))
        t = time.perf_counter()
        try:
            al.run()
        finally:
            dt = time.perf_counter() - t
            al.close()
        if al.stop_reason != "target_load":
            raise RuntimeError(f"elastica arc length stopped: {al.stop_reason}")
        counts, label = _arc_counts(al), "arc length"
    tip = system.nodal_values(net.groups["tip"])[0]
    rot = system.total_rotation(net.groups["tip"])[0]
    fe = np.array([tip[:3] @ NORMAL / LENGTH, -tip[:3] @ AXIS / LENGTH, rot @ BINORMAL])
    ref = np.array(ELASTICA_K10)
    err = float(np.max(np.abs(fe - ref) / ref))
    return CaseResult(f"2 elastica k=10 ({disc.name}, N={N})", label, time=dt, value=float(fe[0]),
                      reference=ref[0], error=err, note="max rel. error of (w, u, rotation) vs table",
                      extra={"fe": fe, "state": system.w.x.array.copy()}, **counts)


# -------------------------------------------------------------------- 3. post-buckling
def postbuckling(N: int = 32, disc: Discretisation = P1P1, r: float = LENGTH / 300, eps: float = 1e-4,
                 targets=(2.0, 2.5), comm=MPI.COMM_WORLD, method: str = "arc") -> CaseResult:  # noqa: ANN001
    """Clamped-free column on the oblique axis, tip load lam P_cr (-AXIS + eps NORMAL).

    ``arc``: arc length, landing on every target load; ``newton``: the Continuation
    engine asked for each target in one step. Returns the tip rotation at every target
    (``extra["alpha"]``), the negative eigenvalues of the tangent there
    (``extra["negative"]``: 0 on the stable post-buckled branch) and, for arc length,
    the load error |lam - P(alpha)/P_cr| / lam of every record with lam >= 1.3.
    """
    sec = Section(r)
    pcr = math.pi**2 * sec.EI / (4 * LENGTH**2)
    net, system = _beam(N, r, disc, comm)
    tipn = net.groups["tip"]
    problem = StaticProblem(system, [Constraint("root", range(6))],
                            [NodalLoad("tip", force=lambda lam: lam * pcr * (-AXIS + eps * NORMAL))])

    def alpha_now() -> float:
        return float(np.linalg.norm(system.total_rotation(tipn)[0]))

    alphas, negative, load_err = {}, {}, 0.0
    t = time.perf_counter()
    dt_check = 0.0
    if method == "arc":
        al = ArcLength(problem, ArcLengthOptions(initial_dlam=0.2), observe=lambda pr: {"alpha": alpha_now()})
        try:
            for tg in targets:
                al.run(target_load=tg)
                if al.stop_reason != "target_load":
                    raise RuntimeError(f"post-buckling arc length stopped: {al.stop_reason}")
                alphas[tg] = alpha_now()
                t1 = time.perf_counter()
                negative[tg] = _inertia(problem)
                dt_check += time.perf_counter() - t1
        finally:
            al.close()
        counts, label = _arc_counts(al), "arc length"
        load_err = max(abs(rc.lam - postbuckling_load(rc.values["alpha"])) / rc.lam for rc in al.records
                       if rc.lam >= 1.3)
    else:
        tot = {"steps": 0, "iterations": 0, "cuts": 0, "fallbacks": 0, "factorizations": 0}
        for tg in targets:
            cont, _ = _one_step(problem, tg)
            for k, v in _continuation_counts(cont).items():
                tot[k] += v
            alphas[tg] = alpha_now()
            t1 = time.perf_counter()
            negative[tg] = _inertia(problem)
            dt_check += time.perf_counter() - t1
        counts, label = tot, "newton+cuts"
    dt = time.perf_counter() - t - dt_check
    errs = {tg: abs(alphas[tg] - postbuckling_angle(tg)) / postbuckling_angle(tg) for tg in targets}
    tmax = max(targets)
    return CaseResult(f"3 post-buckling to {tmax:g} P_cr ({disc.name}, N={N}, eps={eps:g})", label, time=dt,
                      value=alphas[tmax], reference=postbuckling_angle(tmax), error=max(errs.values()),
                      note="max rel. error of the tip rotation at " + ", ".join(f"{x:g}" for x in targets)
                      + " P_cr", extra={"alpha": alphas, "errors": errs, "negative": negative,
                                        "load_error": load_err}, **counts)


# ------------------------------------------------------------------- 4. snap-through
FRAME = dict(a=10.0, h=1.0, r=0.5)  # half span, rise, bar radius (um)


def truss_limit(a: float, h: float, EA: float) -> tuple[float, float, callable]:  # noqa: N803
    """Analytic von Mises truss (Biot strain, N = EA (l/l0 - 1)): limit load and apex drop.

    P(v) = 2 EA (1 - l/l0) (h - v) / l, l = sqrt(a^2 + (h - v)^2). Returns
    (P_limit, v_limit, P(v)).
    """
    from scipy.optimize import minimize_scalar

    l0 = math.hypot(a, h)

    def P(v: float) -> float:  # noqa: N802
        l = math.hypot(a, h - v)  # noqa: E741
        return 2 * EA * (1 - l / l0) * (h - v) / l

    res = minimize_scalar(lambda v: -P(v), bounds=(0.0, h), method="bounded", options={"xatol": 1e-13})
    return P(res.x), float(res.x), P


def _two_bar(elements: int, r: float, comm, model: str = "reissner", a: float = FRAME["a"],  # noqa: ANN001
             h: float = FRAME["h"]):  # noqa: ANN001
    net = polyline_structure([[-a, 0, 0], [0, h, 0], [a, 0, 0]], [[0, 1], [1, 2]], elements, r,
                             {"supports": [0, 2], "apex": [1]})
    system = BeamSystem(create_network_mesh(net, comm), model=model, material=Material(E, NU),
                        discretisation=P1P1)
    return net, system


def vonmises_truss(comm=MPI.COMM_WORLD, a: float = 10.0, h: float = 1.0, r: float = 0.2,  # noqa: ANN001
                   max_ds: float | None = 0.02) -> CaseResult:
    """Two truss bars (one element each), apex load lam P_lim down; arc length to v = 2.2 h.

    Returns:
        ``error``: the largest |lam P_lim - P(v)| / P_lim over the records (the
        discrete problem *is* the analytic truss); ``value``: the limit load factor from
        the records (parabola fit), whose reference is 1.
    """
    sec = Section(r)
    plim, vlim, P = truss_limit(a, h, sec.EA)
    net, system = _two_bar(1, r, comm, model="truss", a=a, h=h)
    problem = StaticProblem(system, [Constraint("supports", ["ux", "uy", "uz"]), Constraint("apex", ["uz"])],
                            [NodalLoad("apex", force=lambda lam: (0.0, -lam * plim, 0.0))])
    al = ArcLength(problem, ArcLengthOptions(initial_dlam=0.05, max_ds=max_ds), probes={"v": (1, "uy")})
    t = time.perf_counter()
    try:
        al.run(stop=lambda rc: -rc.values["v"] > 2.2 * h)
    finally:
        dt = time.perf_counter() - t
        al.close()
    err = max(abs(rc.lam * plim - P(-rc.values["v"])) / plim for rc in al.records)
    lims = limit_points(al.records)
    lam_max = lims[0]["lam"] if lims else float("nan")
    return CaseResult("4a von Mises truss (exact)", "arc length", time=dt, value=lam_max, reference=1.0,
                      error=err, note=f"max |P - P_truss(v)| / P_lim on the path; fitted limit "
                      f"{lam_max:.6f} P_lim", extra={"records": al.records, "limits": lims, "P_lim": plim,
                                                      "v_lim": vlim}, **_arc_counts(al))


def frame_reference(a: float = FRAME["a"], h: float = FRAME["h"], r: float = FRAME["r"]) -> dict:
    """Limit load of the two-bar beam frame by shooting on the planar Reissner beam ODEs.

    One bar from the pinned support (-a, 0) (moment 0, rotation theta0 unknown) to the
    apex; the apex of the symmetric frame does not rotate (the bar keeps its initial
    angle beta there) and sits at (0, h - v). The end force n = (n_x, n_y) is constant
    along the bar; with N = n . t, Q = n . t_perp: x' = (1 + N/EA) cos - (Q/GAs) sin,
    y' = (1 + N/EA) sin + (Q/GAs) cos, theta' = m/EI, m' = -(x' n_y - y' n_x). Unknowns
    (theta0, n_x, n_y) from x(L) = 0, y(L) = h - v, theta(L) = beta; the apex load is
    P = -2 n_y, maximised over v. Independent of the finite element code.

    Returns:
        ``{"P_lim", "v_lim", "P_truss"}`` (uN, um).
    """
    from scipy.integrate import solve_ivp
    from scipy.optimize import minimize_scalar, root

    sec = Section(r)
    EA, EI, GAs = sec.EA, sec.EI, sec.GAs  # noqa: N806
    L0, beta = math.hypot(a, h), math.atan2(h, a)  # noqa: N806

    def rhs(s, y, nx, ny):  # noqa: ANN001, ANN202
        _, _, th, m = y
        c, sn = math.cos(th), math.sin(th)
        ax, sh = 1 + (nx * c + ny * sn) / EA, (-nx * sn + ny * c) / GAs
        xp, yp = ax * c - sh * sn, ax * sn + sh * c
        return [xp, yp, m / EI, -(xp * ny - yp * nx)]

    def residual(u, v):  # noqa: ANN001, ANN202
        th0, nx, ny = u
        sol = solve_ivp(rhs, (0, L0), [-a, 0.0, th0, 0.0], args=(nx, ny), rtol=1e-12, atol=1e-14,
                        method="DOP853")
        x, y, th, _ = sol.y[:, -1]
        return [x / L0, (y - (h - v)) / L0, th - beta]

    guess = [np.array([beta, 0.0, 0.0])]

    def P(v: float) -> float:  # noqa: N802
        sol = root(residual, guess[0], args=(v,), method="hybr", tol=1e-14)
        if not (sol.success or np.max(np.abs(sol.fun)) < 1e-11):  # hybr may stop at round-off
            raise RuntimeError(f"frame shooting failed at v={v}: {sol.message}")
        guess[0] = sol.x
        return -2.0 * sol.x[2]

    # march to the neighbourhood of the maximum (warm starts), then maximise
    vs = np.linspace(0.05 * h, 0.45 * h, 9)
    Ps = [P(v) for v in vs]
    i = int(np.argmax(Ps))
    P(vs[i])
    res = minimize_scalar(lambda v: -P(v), bounds=(vs[max(i - 1, 0)], vs[min(i + 1, len(vs) - 1)]),
                          method="bounded", options={"xatol": 1e-9 * h})
    return {"P_lim": -float(res.fun), "v_lim": float(res.x), "P_truss": truss_limit(a, h, EA)[0]}


def _frame_problem(N: int, comm, load: bool = True):  # noqa: ANN001, ANN202
    """The two-bar beam frame: apex load lam P_truss down (or no load), pinned supports."""
    a, h, r = FRAME["a"], FRAME["h"], FRAME["r"]
    p0, _, _ = truss_limit(a, h, Section(r).EA)
    net, system = _two_bar(N, r, comm)
    loads = [NodalLoad("apex", force=lambda lam: (0.0, -lam * p0, 0.0))] if load else []
    return StaticProblem(system, [Constraint("supports", ["ux", "uy", "uz", "rx", "ry"])], loads), p0


def frame_arclength(N: int = 16, comm=MPI.COMM_WORLD, max_ds: float = 0.01,  # noqa: ANN001
                    v_stop: float = 2.2, stability: bool = False, options: ArcLengthOptions | None = None,
                    target_load: float | None = None) -> CaseResult:
    """Two-bar beam frame (N elements per bar), apex load lam P_truss down, arc length.

    Supports pinned in the plane (u = 0, rotations about x and y fixed, about z free);
    the apex is a welded joint. The path is followed from rest through the limit point
    and the load minimum to v = ``v_stop`` h. ``max_ds`` (um, RMS nodal displacement)
    bounds the arc length so the limit point is resolved.

    Returns:
        ``value``: the limit load (uN, parabola fit of the records), ``reference`` the
        shooting solution (:func:`frame_reference` is computed by the caller and not
        here: ``reference`` is NaN); ``extra``: records, limit points, apex path,
        (with ``stability``) the negative eigenvalue count per record.
    """
    h = FRAME["h"]
    problem, p0 = _frame_problem(N, comm)
    observe = (lambda pr: {"negative": _inertia(pr)}) if stability else None
    opts = options or ArcLengthOptions(initial_dlam=0.05, max_ds=max_ds * h)
    al = ArcLength(problem, opts, probes={"v": (1, "uy"), "ux": (1, "ux"), "rz": (1, "rz")}, observe=observe)
    t = time.perf_counter()
    try:
        al.run(stop=lambda rc: -rc.values["v"] > v_stop * h, target_load=target_load)
    finally:
        dt = time.perf_counter() - t
        al.close()
    lims = limit_points(al.records)
    if target_load is not None and al.stop_reason != "target_load":
        raise RuntimeError(f"frame: arc length did not land on the target ({al.stop_reason})")
    if not lims or lims[0]["kind"] != "max":
        raise RuntimeError("frame: no limit point on the path")
    plim = lims[0]["lam"] * p0
    return CaseResult(f"4b two-bar beam frame (N={N}/bar)", "arc length", time=dt, value=plim,
                      reference=float("nan"), error=float("nan"), note="limit load vs shooting",
                      extra={"records": al.records, "limits": lims, "p0": p0,
                             "v": np.array([-rc.values["v"] for rc in al.records]),
                             "P": np.array([rc.lam * p0 for rc in al.records])}, **_arc_counts(al))


def frame_displacement_control(v_targets, N: int = 16, comm=MPI.COMM_WORLD) -> CaseResult:  # noqa: ANN001
    """The same frame under a prescribed apex drop v (Continuation through ``v_targets``).

    Returns:
        ``extra["v"]``, ``extra["P"]``: apex drop and apex load (minus the vertical
        reaction, uN) at every target; ``value``: the first maximum of the reaction (the
        limit load; parabola fit in v).
    """
    h = FRAME["h"]
    problem, _ = _frame_problem(N, comm, load=False)
    problem = StaticProblem(problem.system,
                            [*problem.constraints, Constraint("apex", ["uy"], value=lambda lam: -lam)])
    # tighter force floor than NEWTON (1e-13 EA = 2e-10 of the limit load here): the
    # reactions are compared with the arc-length loads
    cont = Continuation(problem, newton=NewtonOptions(rtol=1e-10, atol=1e-13),
                        options=ContinuationOptions(initial_step=0.05 * h, polish=1.0))
    vs, Ps = [], []

    def rec(lam: float) -> None:
        vs.append(lam)
        Ps.append(-problem.reactions("apex")[1])

    t = time.perf_counter()
    try:
        cont.run([float(v) for v in v_targets], on_record=rec)
    finally:
        dt = time.perf_counter() - t
        cont.close()
    vs_a, Ps_a = np.array(vs), np.array(Ps)
    drop = np.nonzero(np.diff(Ps_a) < 0)[0]  # the first local maximum (the limit point)
    if not len(drop):
        raise RuntimeError("frame (displacement control): the load has no maximum on the path")
    i = min(max(int(drop[0]), 1), len(vs_a) - 2)
    c = np.polyfit(vs_a[i - 1:i + 2] - vs_a[i], Ps_a[i - 1:i + 2], 2)
    pmax = float(np.polyval(c, -c[1] / (2 * c[0])))
    return CaseResult(f"4b two-bar beam frame (N={N}/bar)", "displacement control", time=dt, value=pmax,
                      reference=float("nan"), error=float("nan"), note="limit load vs shooting",
                      extra={"v": vs_a, "P": Ps_a}, **_continuation_counts(cont))


def frame_load_control(target: float = 1.2, N: int = 16, comm=MPI.COMM_WORLD) -> CaseResult:  # noqa: ANN001
    """The frame under load control, asked for ``target`` P_truss (past its limit load) in one step.

    There is no equilibrium near the ascending branch beyond the limit point: Newton
    stagnates, the engine cuts and then falls back to energy descent, which snaps the
    frame through to the stable inverted branch. Returns the apex drop there
    (``value``, um) and the snap events.
    """
    problem, _ = _frame_problem(N, comm)
    cont, dt = _one_step(problem, target)
    v = -float(problem.system.nodal_values([1])[0, 1])
    return CaseResult(f"4c frame, load control to {target:g} P_truss (N={N}/bar)", "newton+cuts", time=dt,
                      value=v, reference=float("nan"), error=float("nan"),
                      note="apex drop vs arc length landing on the load",
                      extra={"snaps": cont.snaps, "negative": _inertia(problem)},
                      **_continuation_counts(cont))


# ====================================================================== the table
def _timed(fn, repeats: int, comm):  # noqa: ANN001, ANN202
    """Run ``fn`` once untimed (JIT), then ``repeats`` times; median of the solve times."""
    out = fn()
    times = []
    for _ in range(repeats):
        comm.Barrier()
        out = fn()
        times.append(comm.allreduce(out.time, op=MPI.MAX))
    out.time = float(np.median(times))
    return out


def run_all(comm=MPI.COMM_WORLD, repeats: int = 3, log=print) -> list[CaseResult]:  # noqa: ANN001
    """Every case; returns the rows of the table."""
    rows: list[CaseResult] = []

    def add(res: CaseResult) -> CaseResult:
        rows.append(res)
        log(f"  {res.case:48s} {res.method:20s} steps={res.steps:4d} it={res.iterations:4d} "
            f"cuts={res.cuts:3d} fact={res.factorizations:4d} t={res.time:.3f}s error={res.error:.2e}")
        return res

    # 1. roll-up
    for turns, upd in ((1, "total"), (1, "auto"), (2, "incremental")):
        add(_timed(lambda turns=turns, upd=upd: rollup(turns, rotation_update=upd, comm=comm), repeats, comm))
    add(_timed(lambda: rollup(1, rotation_update="auto", comm=comm, method="arc"), repeats, comm))
    # 2. elastica: N and 2N measure the discretisation error
    for disc in (P2P1, P1P1):
        fine = elastica(64, disc, comm=comm)
        for method in ("newton", "arc"):
            res = _timed(lambda method=method, disc=disc: elastica(32, disc, comm=comm, method=method),
                         repeats, comm)
            est = float(np.max(np.abs(res.extra["fe"] - fine.extra["fe"]) / np.array(ELASTICA_K10))) * 4 / 3
            res.note += f"; discretisation error (N=32 vs 64, order 2) {est:.1e}"
            add(res)
    # 3. post-buckling
    for N, method in ((32, "arc"), (16, "newton"), (32, "newton")):
        try:
            res = _timed(lambda N=N, method=method: postbuckling(N, comm=comm, method=method), repeats, comm)
        except ConvergenceError as exc:
            # a row, not a crash: the stability descent of the N = 32 column does not
            # finish (a near-neutral, curved azimuthal mode: docs/solver.md)
            add(CaseResult(f"3 post-buckling to 2.5 P_cr ({P1P1.name}, N={N}, eps=0.0001)", "newton+cuts",
                           0, 0, 0, 0, 0, float("nan"), float("nan"), postbuckling_angle(2.5), float("nan"),
                           note=f"FAILED: {exc}"))
            continue
        neg = res.extra["negative"]
        res.note += "; negative eigenvalues at " + ", ".join(f"{k:g}: {v}" for k, v in neg.items())
        if method == "arc":
            res.note += f"; load error on the branch {res.extra['load_error']:.1e}"
        add(res)
    # 4. snap-through
    add(_timed(lambda: vonmises_truss(comm=comm), repeats, comm))
    ref = frame_reference()
    for N in (8, 16, 32):
        res = _timed(lambda N=N: frame_arclength(N, comm=comm), repeats, comm)
        res.reference = ref["P_lim"]
        res.error = abs(res.value - ref["P_lim"]) / ref["P_lim"]
        pmin = res.extra["limits"][1]["lam"] * res.extra["p0"]
        res.note = (f"limit load {res.value:.6e} uN vs shooting {ref['P_lim']:.6e} uN (truss formula "
                    f"{ref['P_truss']:.4e}); min load {pmin:.4e} uN")
        add(res)
        arc = res
        v_t = arc.extra["v"][1:]
        dc = _timed(lambda v_t=v_t, N=N: frame_displacement_control(v_t, N, comm=comm), repeats, comm)
        dc.reference = ref["P_lim"]
        dc.error = abs(dc.value - ref["P_lim"]) / ref["P_lim"]
        diff = float(np.max(np.abs(dc.extra["P"] - arc.extra["P"][1:])) / ref["P_lim"])
        dc.note = f"limit load vs shooting; |reaction - arc-length load| at the same v: {diff:.1e} P_lim"
        dc.extra["diff"] = diff
        add(dc)
    res = _timed(lambda: frame_arclength(32, comm=comm, options=ArcLengthOptions(
        initial_dlam=0.05, max_ds=0.01 * FRAME["h"], reuse_tangent=True)), repeats, comm)
    res.method = "arc length (reuse_tangent)"
    res.reference = ref["P_lim"]
    res.error = abs(res.value - ref["P_lim"]) / ref["P_lim"]
    res.note = "limit load vs shooting; first correction with the tangent's factorisation"
    add(res)
    # load control past the limit point: the fallback snaps to the far branch
    target = 1.2
    arc = _timed(lambda: frame_arclength(16, comm=comm, target_load=target), repeats, comm)
    v_arc = -arc.extra["records"][-1].values["v"]
    arc.case = f"4c frame, load control to {target:g} P_truss (N=16/bar)"
    arc.value, arc.reference, arc.error = v_arc, v_arc, 0.0
    arc.note = (f"arc length landing on {target:g} P_truss (reference for the row above): apex drop "
                f"{v_arc:.6f} um")
    lc = _timed(lambda: frame_load_control(target, 16, comm=comm), repeats, comm)
    lc.reference = v_arc
    lc.error = abs(lc.value - v_arc) / v_arc
    released = sum(e.energy_released for e in lc.extra["snaps"])
    lc.note = (f"|apex drop - arc length| / drop; fallback released {released:.2e} uN um; negative "
               f"eigenvalues at the end: {lc.extra['negative']}")
    add(lc)
    add(arc)
    return rows


# ------------------------------------------------------------------------- output
def summary(rows: list[CaseResult]) -> list[str]:
    """Markdown notes on the table: what each method did, and the frame's convergence."""
    out = ["## Notes", "",
           "- *newton+cuts*: the `Continuation` engine asked for the whole load in one step",
           "  (`ContinuationOptions(initial_step=<whole load>)`); cuts are the failed attempts it halved;",
           "  fallbacks are energy-descent snaps. *arc length*: `fenics_fibers.solver.arclength.ArcLength`",
           "  (Crisfield, cylindrical, defaults; frame: `max_ds = 0.01 h`). *displacement control*: the",
           "  `Continuation` engine with the apex drop prescribed (a `Constraint`), through the apex drops",
           "  of the arc-length records.",
           "- Factorisations of the arc length include the tangent at the start; a step costs one per",
           "  correction (the predictor uses the tangent of the last corrector iterate).",
           "- Post-buckling by load control: Newton converges to the *unstable* straight branch (the",
           "  tangent has two negative eigenvalues, one per bending plane of the round section); the",
           "  stability check at the target then descends to the buckled state (N = 16: 0 negative",
           "  eigenvalues after it, N = 32 too). The N = 32 descent crosses a near-neutral azimuthal",
           "  mode (rotation of the buckled plane about the load axis, held only by the eps",
           "  imperfection: smallest eigenvalue 1e-10 of the largest); it finishes since the descents",
           "  rebase the rotations past 1 rad (before that it stalled above the tolerance and this",
           "  row said FAILED). docs/solver.md has the measurements.",
           "  Arc length follows the stable post-buckled branch (no negative eigenvalue)."]
    arcs = {r.case: r for r in rows if r.case.startswith("4b") and r.method == "arc length"}
    r16 = next((r for c, r in arcs.items() if "N=16/" in c), None)
    r32 = next((r for c, r in arcs.items() if "N=32/" in c), None)
    if r16 is not None and r32 is not None:
        rich = r32.value + (r32.value - r16.value) / 3
        geo = f"a = {FRAME['a']:g}, h = {FRAME['h']:g}, r = {FRAME['r']:g} um, E = {E:g} MPa"
        out += [f"- Two-bar frame ({geo}): limit load by shooting {r32.reference:.6e} uN;",
                f"  arc length N = 16, 32 Richardson-extrapolated (order 2) {rich:.6e} uN "
                f"({(rich - r32.reference) / r32.reference:+.1e}). The analytic",
                "  von Mises truss formula does not apply to these welded, bending bars (see the note).",
                "  With slender bars (r = 0.2-0.3 um) the tangent loses definiteness before the limit point",
                "  (out-of-plane/asymmetric bifurcations), so r = 0.5 um was chosen: stable up to the",
                "  limit point, one negative eigenvalue between the maximum and the minimum, none after."]
    return out



FIELDS = ["case", "method", "steps", "newton_iterations", "cuts", "fallbacks", "factorizations", "time_s",
          "value", "reference", "error", "ranks", "note"]


def write_results(rows: list[CaseResult], outdir: Path, comm, repeats: int) -> None:  # noqa: ANN001
    """``hard_cases.csv`` and ``hard_cases.md`` (rank 0, atomic)."""
    if comm.rank != 0:
        return
    from fenics_fibers.io.atomic import write_text

    outdir.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(FIELDS)
    for r in rows:
        w.writerow([r.case, r.method, r.steps, r.iterations, r.cuts, r.fallbacks, r.factorizations,
                    f"{r.time:.4f}", repr(float(r.value)), repr(float(r.reference)), repr(float(r.error)),
                    comm.size, r.note])
    write_text(outdir / "hard_cases.csv", buf.getvalue())
    lines = ["# Hard cases for the nonlinear solvers", "",
             f"Generated by `benchmarks/hard_cases.py` on {comm.size} rank(s). Steps: converged steps;",
             "iterations: Newton iterations (arc length: corrections) of all attempts, failed ones included;",
             "cuts: failed attempts; fallbacks: energy-descent fallbacks; factorizations: LU factorisations;",
             f"time: median wall time of {repeats} runs of the solve (after one untimed run that",
             "JIT-compiles the forms). Error: relative, against the reference named in the note.", "",
             "Times are indicative only: the machine has 2 cores shared with other work.", "",
             "| case | method | steps | iterations | cuts | fallbacks | factorizations | time (s) | error "
             "| note |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        note = r.note.replace("|", "\\|")  # a bar would end the table cell
        lines.append(f"| {r.case} | {r.method} | {r.steps} | {r.iterations} | {r.cuts} | {r.fallbacks} | "
                     f"{r.factorizations} | {r.time:.3f} | {r.error:.2e} | {note} |")
    lines += ["", *summary(rows), ""]
    write_text(outdir / "hard_cases.md", "\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per row (median)")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results"))
    args = ap.parse_args(argv)
    comm = MPI.COMM_WORLD

    def log(msg: str) -> None:
        if comm.rank == 0:
            print(msg, flush=True)

    log(f"hard cases: {comm.size} rank(s)")
    t = time.perf_counter()
    rows = run_all(comm, repeats=args.repeats, log=log)
    write_results(rows, Path(args.out), comm, args.repeats)
    log(f"done in {time.perf_counter() - t:.0f} s; wrote {args.out}/hard_cases.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
