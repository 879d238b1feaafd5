"""Verification of the beam solver against classical solutions (issue 3).

Every case builds a straight fiber with :func:`fenics_fibers.network.shapes.straight_beam`
(on an *oblique* axis where the boundary conditions allow it), solves it with the
library's own problem/solver stack and compares with an exact or independently computed
reference (``/work/shared/reference/beam-benchmarks.md``):

1. ``cantilever``: linear Timoshenko cantilever, tip force / torque / axial force.
2. ``rollup``: end moment 2 pi EI/L (one turn, total and incremental rotations) and
   4 pi EI/L (two turns, incremental); tip position at intermediate fractions.
3. ``elastica``: cantilever under a dead transverse tip load, k = P L^2/(EI) = 1 ... 10,
   against the table and against a shooting solution of the same (extensible,
   shearable) planar Reissner model.
4. ``buckling``: critical loads from the tangent stiffness (SLEPc generalised
   eigenproblem) and the post-buckled branch of a clamped-free column.
5. ``offaxis``: a single fiber pulled off-axis (Us/Ub crosses 1 near alignment).
6. ``balance``: reactions against applied loads, energy against the work of the loads
   along the path, energy parts against the energy form.

Run ``python benchmarks/verify.py`` (or under ``mpiexec -n 2``). Each run writes
``benchmarks/results/verify-np<ranks>.csv`` and then merges every such file into
``benchmarks/results/verify.csv`` and ``verify.md`` (with the 1-vs-2-rank comparison).
Times are medians of ``--repeats`` runs (build + solve; forms are JIT-compiled once
before timing). Units: um, uN, MPa.

The helpers (``cantilever``, ``rollup``, ...) are imported by ``tests/test_verification.py``.
"""

from __future__ import annotations

import argparse
import csv
import glob
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import fenics_fibers._mpi  # noqa: F401  (MPI first)
from fenics_fibers._mpi import MPI
from fenics_fibers.mesh import create_network_mesh
from fenics_fibers.network.shapes import straight_beam
from fenics_fibers.physics.beam import BeamSystem, Discretisation
from fenics_fibers.physics.material import Material
from fenics_fibers.problem import Constraint, NodalLoad, StaticProblem
from fenics_fibers.solver.continuation import Continuation, ContinuationOptions
from fenics_fibers.solver.newton import NewtonOptions, NewtonSolver

__all__ = [
    "AXIS", "NORMAL", "BINORMAL", "Section", "ELASTICA_TABLE", "build", "converged_continuation", "polish", "release",
    "cantilever", "cantilever_exact", "rollup", "rollup_exact", "elastica", "elastica_reference",
    "critical_load", "postbuckling", "postbuckling_angle", "postbuckling_load", "offaxis_pull", "observed_orders",
]

#: Oblique beam axis (not aligned with any coordinate axis or plane), its unit normal
#: (the load / bending direction) and the binormal (moment axis).
AXIS = np.array([1.0, 2.0, 2.0]) / 3.0
NORMAL = np.cross(AXIS, [0.0, 0.0, 1.0]) / np.linalg.norm(np.cross(AXIS, [0.0, 0.0, 1.0]))
BINORMAL = np.cross(AXIS, NORMAL)
LENGTH = 10.0  # um

#: Table 3 of beam-benchmarks.md: k -> (w/L, u/L, tip rotation).
ELASTICA_TABLE = {
    1: (0.30172, 0.05643, 0.46135),
    2: (0.49346, 0.16064, 0.78175),
    3: (0.60325, 0.25442, 0.98602),
    4: (0.66996, 0.32894, 1.12124),
    5: (0.71379, 0.38763, 1.21537),
    10: (0.81061, 0.55500, 1.43029),
}


@dataclass(frozen=True)
class Section:
    """Stiffnesses of a solid circular section (independent of the library's code)."""

    r: float
    E: float = 10.0
    nu: float = 0.3

    @property
    def A(self) -> float:  # noqa: N802
        return math.pi * self.r**2

    @property
    def I(self) -> float:  # noqa: N802,E743
        return math.pi * self.r**4 / 4

    @property
    def J(self) -> float:  # noqa: N802
        return math.pi * self.r**4 / 2

    @property
    def G(self) -> float:  # noqa: N802
        return self.E / (2 * (1 + self.nu))

    @property
    def ks(self) -> float:
        return 6 * (1 + self.nu) / (7 + 6 * self.nu)

    @property
    def EA(self) -> float:  # noqa: N802
        return self.E * self.A

    @property
    def EI(self) -> float:  # noqa: N802
        return self.E * self.I

    @property
    def GJ(self) -> float:  # noqa: N802
        return self.G * self.J

    @property
    def GAs(self) -> float:  # noqa: N802
        return self.ks * self.G * self.A


# ---------------------------------------------------------------------------- plumbing
def build(N: int, r: float, disc: Discretisation, model: str = "reissner", comm=MPI.COMM_WORLD,  # noqa: ANN001
          direction=AXIS, rotation_update: str = "total", length: float = LENGTH,  # noqa: ANN001
          rotation_interpolation: str | None = None):
    """A straight beam of N elements and its :class:`BeamSystem` (E = 10 MPa, nu = 0.3)."""
    net = straight_beam(length, N, r, direction)
    nm = create_network_mesh(net, comm)
    system = BeamSystem(nm, model=model, material=Material(E=10.0, nu=0.3), discretisation=disc,
                        rotation_update=rotation_update, rotation_interpolation=rotation_interpolation)
    return net, system


#: Newton options for continuation. The absolute tolerance is looser than the default
#: (1e-13 EA): the round-off floor of the force residual grows like eps EA |u| / h and
#: reaches 1e-13 EA for large displacements on fine meshes (see docs/verification.md);
#: every recorded state is then polished by :func:`polish` down to round-off.
CONT_NEWTON = dict(atol=1e-11, rtol=1e-10)


def polish(problem: StaticProblem, iterations: int = 2) -> None:
    """A fixed number of extra Newton iterations (no convergence test): round-off level.

    Workaround for the Continuation's own polish, whose tolerance (1e-2 x atol) lies
    below the round-off floor of the residual and raises ConvergenceError on
    converged states (see docs/verification.md).
    """
    solver = getattr(problem, "_verify_polisher", None)
    if solver is None:
        solver = NewtonSolver(problem, NewtonOptions(rtol=1e-300, atol=1e-300, max_iterations=iterations,
                                                     detect_cycles=False, divergence_factor=1e300))
        problem._verify_polisher = solver  # type: ignore[attr-defined]
    solver.solve()
    problem.to_vec(problem.x)
    problem.residual(problem.x, problem.b)  # reactions at the polished state


def release(problem: StaticProblem, *solvers) -> None:  # noqa: ANN002
    """Destroy the SNES of every solver used on ``problem`` (and the polisher).

    Workaround: a NewtonSolver's SNES keeps references to the solver's bound methods, a
    cycle through a PETSc object that Python's garbage collector cannot break, so the
    problem, its mesh and their MPI communicators are never freed; after a few hundred
    problems in one process MPICH runs out of communicators (MPI_COMM_NULL abort).
    """
    pol = getattr(problem, "_verify_polisher", None)
    for s in (*solvers, pol):
        if s is not None:
            s.destroy()
    problem._verify_polisher = None  # type: ignore[attr-defined]


def converged_continuation(problem: StaticProblem, targets, on_record=None, initial_step: float = 0.05,  # noqa: ANN001
                           max_step: float | None = None, check_stability: bool = True) -> Continuation:
    """Run the Continuation engine through ``targets``; polish and call ``on_record`` at each.

    ``check_stability=False`` for benchmarks that follow a branch known to be unstable in
    3D (the roll-up circle under an axial end moment is stable only in its plane).
    """
    cont = Continuation(problem, newton=NewtonOptions(**CONT_NEWTON),
                        options=ContinuationOptions(initial_step=initial_step, max_step=max_step, polish=1.0,
                                                    check_stability=check_stability))

    def rec(lam: float) -> None:
        polish(problem)
        if on_record:
            on_record(lam)

    try:
        cont.run(list(targets), on_record=rec)
    finally:
        release(problem, cont.solver)
    return cont


def observed_orders(hs, errors) -> list[float | None]:  # noqa: ANN001
    """Observed orders log(e_i-1 / e_i) / log(h_i-1 / h_i) (None for the first and at round-off)."""
    out: list[float | None] = [None]
    for i in range(1, len(hs)):
        e0, e1 = errors[i - 1], errors[i]
        # errors at round-off level (exact discrete solutions) have no order
        ok = e0 > 1e-11 and e1 > 1e-11 and math.isfinite(e0) and math.isfinite(e1)
        out.append(math.log(e0 / e1) / math.log(hs[i - 1] / hs[i]) if ok else None)
    return out


def _energy_check(system: BeamSystem) -> float:
    """|sum of energy parts - energy form| / energy form."""
    parts = system.energies()
    total = system.total_energy()
    return abs(sum(parts[k] for k in ("stretch", "bending", "torsion", "shear")) - total) / max(abs(total), 1e-300)


# ---------------------------------------------------------------- 1. linear cantilever
def cantilever_exact(sec: Section, P: float, T: float, Nax: float, N: int, length: float = LENGTH) -> dict:
    """Exact Timoshenko tip deflection, twist, elongation; and the exact P1P1-q1 deflection."""
    w = P * length**3 / (3 * sec.EI) + P * length / (sec.GAs)
    return {"deflection": w, "deflection_p1": w - P * length**3 / (12 * sec.EI * N**2),
            "twist": T * length / sec.GJ, "elongation": Nax * length / sec.EA}


def cantilever(N: int, disc: Discretisation, r: float = 0.1, comm=MPI.COMM_WORLD, model: str = "linear",  # noqa: ANN001
               load_scale: float = 1.0) -> dict:
    """Clamped cantilever on the oblique axis with a tip force (normal + axial) and torque.

    Returns:
        Tip deflection (um), twist (rad), elongation (um), errors against the exact
        values (relative), the root reaction and the check quantities.
    """
    sec = Section(r)
    P, T, Nax = 1e-2 * sec.EI / LENGTH**2 * load_scale, 1e-2 * sec.GJ / LENGTH * load_scale, \
        1e-4 * sec.EA * load_scale
    net, system = build(N, r, disc, model=model, comm=comm)
    problem = StaticProblem(system, [Constraint("root", range(6))],
                            [NodalLoad("tip", force=lambda lam: lam * (P * NORMAL + Nax * AXIS),
                                       moment=lambda lam: lam * T * AXIS)])
    problem.set_load(1.0)
    newton = NewtonSolver(problem, NewtonOptions())
    res = newton.solve()
    if not res.converged:
        raise RuntimeError(f"cantilever N={N} {disc.name}: {res.reason}")
    polish(problem, 1)
    release(problem, newton)
    tip = system.nodal_values(net.groups["tip"])[0]
    ex = cantilever_exact(sec, P, T, Nax, N)
    out = {"deflection": float(tip[:3] @ NORMAL), "twist": float(tip[3:] @ AXIS),
           "elongation": float(tip[:3] @ AXIS),
           "exact": ex, "reaction": problem.reactions("root"), "energy_parts_error": _energy_check(system),
           "iterations": res.iterations}
    out["err_deflection"] = abs(out["deflection"] - ex["deflection"]) / ex["deflection"]
    out["err_deflection_p1"] = abs(out["deflection"] - ex["deflection_p1"]) / ex["deflection"]
    out["err_twist"] = abs(out["twist"] - ex["twist"]) / ex["twist"]
    out["err_elongation"] = abs(out["elongation"] - ex["elongation"]) / ex["elongation"]
    # equilibrium of the whole beam: reaction + applied = 0 (forces; moments about the root)
    applied_f = P * NORMAL + Nax * AXIS
    x_tip = LENGTH * AXIS + tip[:3] * (model != "linear")
    applied_m = T * AXIS + np.cross(x_tip, applied_f)
    out["balance"] = float(max(np.linalg.norm(out["reaction"][:3] + applied_f) / np.linalg.norm(applied_f),
                               np.linalg.norm(out["reaction"][3:] + applied_m) / np.linalg.norm(applied_m)))
    # energy = work of the loads (linear: U = W / 2, W = f . u at the final state)
    work = float(applied_f @ tip[:3] + T * AXIS @ tip[3:])
    out["energy_work_error"] = abs(system.total_energy() - 0.5 * work) / (0.5 * work)
    return out


# ----------------------------------------------------------------------- 2. roll-up
def rollup_exact(f: float, length: float = LENGTH) -> np.ndarray:
    """Tip position at fraction f of the one-turn moment (beam along AXIS, bent to NORMAL)."""
    if abs(f - round(f)) < 1e-12:
        return np.zeros(3)
    a = 2 * math.pi * f
    return length * math.sin(a) / a * AXIS + length * (1 - math.cos(a)) / a * NORMAL


def rollup(N: int, disc: Discretisation, turns: int = 1, rotation_update: str = "total", r: float = 0.1,
           comm=MPI.COMM_WORLD, steps_per_turn: int = 20, fractions=(0.25, 0.5, 0.75),  # noqa: ANN001
           rotation_interpolation: str | None = None) -> dict:
    """Clamped beam under an end moment f * 2 pi EI / L about the binormal, f up to ``turns``.

    Returns:
        ``closure``: |tip - root| / L at every full turn; ``position``: max |tip - exact| / L
        over the fractions (and half turns beyond the first); path data for the work check.
    """
    sec = Section(r)
    M0 = 2 * math.pi * sec.EI / LENGTH
    net, system = build(N, r, disc, comm=comm, rotation_update=rotation_update,
                        rotation_interpolation=rotation_interpolation)
    problem = StaticProblem(system, [Constraint("root", range(6))],
                            [NodalLoad("tip", moment=lambda lam: lam * M0 * BINORMAL)])
    targets = sorted(set([*fractions] + [t + 0.5 for t in range(1, turns)] + list(range(1, turns + 1))))
    path_f = np.linspace(0, turns, turns * steps_per_turn + 1)[1:]
    rec: dict[float, np.ndarray] = {}
    angle = {0.0: 0.0}
    energy = {0.0: 0.0}
    parts_err = [0.0]

    def on_record(lam: float) -> None:
        rec[lam] = system.nodal_values(net.groups["tip"])[0, :3].copy()
        # rotation about the fixed axis: unwrap the total rotation (angle in [0, pi])
        th = system.total_rotation(net.groups["tip"])[0]
        a = float(th @ BINORMAL)
        prev = angle[max(angle)]
        a += 2 * math.pi * round((prev - a) / (2 * math.pi))
        angle[lam] = a
        energy[lam] = system.total_energy()
        parts_err[0] = max(parts_err[0], _energy_check(system))

    allt = sorted(set(np.round(np.concatenate([path_f, targets]), 12)))
    cont = converged_continuation(problem, allt, on_record, initial_step=1.0 / steps_per_turn,
                                  max_step=1.0 / steps_per_turn, check_stability=False)
    pos_err = max(np.linalg.norm(LENGTH * AXIS + rec[f] - rollup_exact(f)) / LENGTH for f in targets
                  if abs(f - round(f)) > 1e-12)
    closure = {t: float(np.linalg.norm(LENGTH * AXIS + rec[float(t)]) / LENGTH) for t in range(1, turns + 1)}
    lams = np.array(sorted(angle))
    ang = np.array([angle[x] for x in lams])
    work = float(np.sum(0.5 * (lams[1:] + lams[:-1]) * M0 * np.diff(ang)))
    U = energy[float(turns)]
    exact_U = (turns * M0) ** 2 * LENGTH / (2 * sec.EI)
    return {"closure": closure, "position": float(pos_err), "tip": {k: v for k, v in rec.items()},
            "tip_angle_end": angle[float(turns)], "energy": U, "energy_exact": exact_U, "work": work,
            "energy_work_error": abs(U - work) / U, "energy_parts_error": parts_err[0],
            "newton_iterations": cont.counters["newton_iterations"], "steps": cont.counters["steps"]}


# ---------------------------------------------------------------------- 3. elastica
def elastica_reference(k: float, sec: Section | None = None, length: float = LENGTH) -> tuple[float, float, float]:
    """Planar cantilever, dead transverse tip load P = k EI / L^2, by shooting.

    With ``sec`` the beam is the extensible, shearable Reissner beam of the library's
    model (N = EA Gamma_t, V = GAs Gamma_perp, m = EI theta'); without, the inextensible
    elastica of the table. Returns (w/L, u/L, tip rotation).
    """
    from scipy.integrate import solve_ivp
    from scipy.optimize import brentq

    EI = sec.EI if sec else 1.0
    P = k * EI / length**2
    EA = sec.EA if sec else math.inf
    GAs = sec.GAs if sec else math.inf

    def rhs(s, y):  # noqa: ANN001, ANN202
        x, yy, th, m = y
        c, sn = math.cos(th), math.sin(th)
        ax, sh = 1 + P * sn / EA, P * c / GAs  # n = (0, P) in the global frame
        return [ax * c - sh * sn, ax * sn + sh * c, m / EI, -P * (ax * c - sh * sn)]

    def shoot(m0: float) -> np.ndarray:
        sol = solve_ivp(rhs, (0, length), [0, 0, 0, m0], rtol=1e-12, atol=1e-14, method="DOP853")
        return sol.y[:, -1]

    m0 = brentq(lambda m: shoot(m)[3], 1e-9 * P * length, 1.2 * P * length, xtol=1e-16 * P * length, rtol=1e-15)
    x, y, th, _ = shoot(m0)
    return y / length, (length - x) / length, th


def elastica(N: int, disc: Discretisation, r: float = LENGTH / 300, comm=MPI.COMM_WORLD,  # noqa: ANN001
             ks=(1, 2, 3, 4, 5, 10), path_step: float = 0.25) -> dict:
    """Clamped cantilever on the oblique axis under a dead tip load along NORMAL.

    The load parameter is k = P L^2 / (EI); the path is recorded every ``path_step``
    for the work check. Returns per k the FE (w/L, u/L, rotation), the errors against
    the table (max over the three) and against the shooting solution of the same model.
    """
    sec = Section(r)
    P1 = sec.EI / LENGTH**2
    net, system = build(N, r, disc, comm=comm)
    problem = StaticProblem(system, [Constraint("root", range(6))],
                            [NodalLoad("tip", force=lambda lam: lam * P1 * NORMAL)])
    kmax = max(ks)
    path = np.round(np.arange(path_step, kmax + 1e-12, path_step), 12)
    allt = sorted(set(path) | {float(k) for k in ks})
    vals: dict[float, np.ndarray] = {}
    disp = {0.0: np.zeros(3)}
    energy = {0.0: 0.0}
    balance = [0.0]
    parts_err = [0.0]

    def on_record(lam: float) -> None:
        tip = system.nodal_values(net.groups["tip"])[0]
        th = system.total_rotation(net.groups["tip"])[0]
        disp[lam] = tip[:3].copy()
        energy[lam] = system.total_energy()
        vals[lam] = np.array([tip[:3] @ NORMAL / LENGTH, -tip[:3] @ AXIS / LENGTH, th @ BINORMAL])
        R = problem.reactions("root")
        f = lam * P1 * NORMAL
        m = np.cross(LENGTH * AXIS + tip[:3], f)
        balance[0] = max(balance[0], np.linalg.norm(R[:3] + f) / np.linalg.norm(f),
                         np.linalg.norm(R[3:] + m) / np.linalg.norm(m))
        parts_err[0] = max(parts_err[0], _energy_check(system))

    cont = converged_continuation(problem, allt, on_record, initial_step=0.25)
    lams = np.array(sorted(disp))
    u = np.array([disp[x] for x in lams])
    # work of the dead load along the recorded path (trapezoid)
    fl = lams[:, None] * P1 * NORMAL[None, :]
    work = float(np.sum(0.5 * (fl[1:] + fl[:-1]) * np.diff(u, axis=0)))
    out = {"k": {}, "newton_iterations": cont.counters["newton_iterations"], "steps": cont.counters["steps"],
           "balance": balance[0], "energy_parts_error": parts_err[0], "work": work, "energy": energy[float(kmax)]}
    out["energy_work_error"] = abs(out["energy"] - work) / out["energy"]
    for k in ks:
        fe = vals[float(k)]
        table = np.array(ELASTICA_TABLE[k])
        model = np.array(elastica_reference(k, sec))
        out["k"][k] = {"fe": fe, "err_table": float(np.max(np.abs(fe - table) / table)),
                       "err_model": float(np.max(np.abs(fe - model) / np.abs(model)))}
    out["err_table"] = max(v["err_table"] for v in out["k"].values())
    out["err_model"] = max(v["err_model"] for v in out["k"].values())
    return out


# ---------------------------------------------------------------------- 4. buckling
def critical_load(N: int, disc: Discretisation, support: str = "clamped-free", r: float = LENGTH / 100,
                  comm=MPI.COMM_WORLD, nev: int = 1) -> dict:  # noqa: ANN001
    """Critical load from the tangent stiffness: K(0) phi = lam (K(0) - K(P_ref)) phi.

    The pre-buckled straight state under P_ref = P_euler / 2 is solved (Reissner); the
    geometric stiffness is B = K(0) - K(P_ref), and the largest mu of B phi = mu K(0) phi
    (SLEPc, generalised Hermitian, K(0) positive definite with the supports) gives
    P_cr = P_ref / mu. ``clamped-free`` runs on the oblique axis; ``pinned-pinned`` (its
    roller needs a coordinate direction) along x.

    Returns:
        ``P_cr``, exact Euler load, relative error.
    """
    import fenics_fibers._mpi  # noqa: F401,F811
    from petsc4py import PETSc
    from slepc4py import SLEPc

    sec = Section(r)
    if support == "clamped-free":
        axis, K = AXIS, 2.0
        cons = [Constraint("root", range(6))]
    elif support == "pinned-pinned":
        axis, K = np.array([1.0, 0.0, 0.0]), 1.0
        cons = [Constraint("root", ["ux", "uy", "uz", "rx"]), Constraint("tip", ["uy", "uz"])]
    else:
        raise ValueError(support)
    p_euler = math.pi**2 * sec.EI / (K * LENGTH) ** 2
    p_ref = 0.5 * p_euler
    net, system = build(N, r, disc, comm=comm, direction=axis)
    problem = StaticProblem(system, cons, [NodalLoad("tip", force=lambda lam: -lam * p_ref * axis)])
    problem.to_vec(problem.x)
    K0 = problem.A.duplicate()
    problem.jacobian(problem.x, K0)
    problem.set_load(1.0)
    newton = NewtonSolver(problem, NewtonOptions())
    res = newton.solve()
    if not res.converged:
        raise RuntimeError(f"pre-buckled state: {res.reason}")
    polish(problem, 3)
    release(problem, newton)
    problem.to_vec(problem.x)
    Kp = problem.A.duplicate()
    problem.jacobian(problem.x, Kp)
    B = K0.duplicate(copy=True)
    B.axpy(-1.0, Kp)  # geometric stiffness at P_ref (identity rows cancel: 0 on supports)
    eps = SLEPc.EPS().create(comm)
    eps.setOperators(B, K0)
    eps.setProblemType(SLEPc.EPS.ProblemType.GHEP)
    eps.setWhichEigenpairs(SLEPc.EPS.Which.LARGEST_REAL)
    eps.setDimensions(nev=nev)
    eps.setTolerances(tol=1e-12, max_it=1000)
    st = eps.getST()
    st.setType(SLEPc.ST.Type.SHIFT)
    ksp = st.getKSP()
    ksp.setType("preonly")
    ksp.getPC().setType("lu")
    ksp.getPC().setFactorSolverType("mumps")
    eps.solve()
    if eps.getConverged() < 1:
        raise RuntimeError("SLEPc did not converge")
    mu = eps.getEigenvalue(0).real
    for mat in (K0, Kp, B):
        mat.destroy()
    eps.destroy()
    _ = PETSc
    p_cr = p_ref / mu
    return {"P_cr": p_cr, "P_euler": p_euler, "error": abs(p_cr - p_euler) / p_euler}


def postbuckling_angle(load_ratio: float) -> float:
    """Tip rotation alpha of the clamped-free elastica: sqrt(P/Pcr) = (2/pi) K(sin(alpha/2))."""
    from scipy.optimize import brentq
    from scipy.special import ellipk

    if load_ratio <= 1.0:
        return 0.0
    target = math.sqrt(load_ratio) * math.pi / 2
    m = brentq(lambda m: ellipk(m) - target, 0.0, 1 - 1e-15, xtol=1e-16)
    return 2 * math.asin(math.sqrt(m))


def postbuckling_load(alpha: float) -> float:
    """P / P_cr of the clamped-free elastica with tip rotation alpha: ((2/pi) K(sin^2(alpha/2)))^2."""
    from scipy.special import ellipk

    return float((2 / math.pi * ellipk(math.sin(alpha / 2) ** 2)) ** 2)


def postbuckling(N: int, disc: Discretisation, r: float = LENGTH / 300, comm=MPI.COMM_WORLD,  # noqa: ANN001
                 ratios=(1.1, 1.5, 2.0, 3.0), imperfection: float = 1e-3) -> dict:
    """Clamped-free column on the oblique axis, axial dead load P = lam P_euler.

    A transverse tip force ``imperfection * P`` (along NORMAL) pushes the column off the
    straight branch; it is ramped to zero between lam = 1.05 and 1.1, so the recorded
    states (lam >= 1.1) are on the perfect post-buckled branch. Returns the tip
    rotation per load ratio and the load error |P/P_cr - ((2/pi) K(sin^2(alpha/2)))^2| / (P/P_cr)
    at the computed alpha (the angle itself is ill-conditioned near P_cr, where
    d alpha / dP is unbounded; ``error_alpha`` is the angle error for P/P_cr >= 1.5).
    """
    sec = Section(r)
    pe = math.pi**2 * sec.EI / (4 * LENGTH**2)

    def force(lam: float) -> np.ndarray:
        ramp = 1.0 if lam <= 1.05 else max(0.0, (1.1 - lam) / 0.05)
        return -lam * pe * AXIS + imperfection * ramp * lam * pe * NORMAL

    net, system = build(N, r, disc, comm=comm)
    problem = StaticProblem(system, [Constraint("root", range(6))], [NodalLoad("tip", force=force)])
    out = {"ratio": {}}

    def on_record(lam: float) -> None:
        if lam < 1.1 - 1e-12:
            return
        th = system.total_rotation(net.groups["tip"])[0]
        alpha = float(np.linalg.norm(th))
        ex = postbuckling_angle(lam)
        load = postbuckling_load(alpha)
        out["ratio"][lam] = {"alpha": alpha, "exact": ex, "error_alpha": abs(alpha - ex) / ex,
                             "error": abs(lam - load) / lam}

    # small steps where the imperfection is removed: a long step from the imperfect
    # state can land on the (unstable, still admissible) straight branch
    targets = [0.5, 0.9, 0.98, 1.0, 1.02, 1.05, 1.07, 1.1] + [x for x in ratios if x > 1.1]
    cont = converged_continuation(problem, targets, on_record, initial_step=0.02, max_step=0.05)
    out["error"] = max(v["error"] for v in out["ratio"].values())
    out["error_alpha"] = max(v["error_alpha"] for k, v in out["ratio"].items() if k >= 1.5)
    out["newton_iterations"] = cont.counters["newton_iterations"]
    out["fallbacks"] = cont.counters["fallbacks"]
    return out


# ---------------------------------------------------------------- 5. off-axis pull
def offaxis_pull(N: int, disc: Discretisation, angle_deg: float = 45.0, r: float = 0.05, stretch: float = 0.4,
                 comm=MPI.COMM_WORLD, records: int = 40, grip: str = "slide") -> dict:  # noqa: ANN001
    """A fiber clamped at the root, its tip pulled along x at ``angle_deg`` to the fiber.

    The fiber lies along cos(a) e_x + sin(a) (e_y + e_z)/sqrt(2) (oblique). The grip
    moves by lam * L along x (lam up to ``stretch``). ``slide``: only u_x of the tip is
    prescribed; the tip slides freely across the pull and rotates freely (a grip on a
    frictionless rail), so the fiber can swing towards the pull by bending alone until it
    is aligned, and must stretch after that. ``fixed``: all three displacement components
    follow the grip (then the end-to-end distance grows at first order from the start
    and stretching dominates at once: Us/Ub ~ EA L^2/(3 EI) cot^2(a)).

    Records Us/Ub, the angle between the end-to-end vector and the pull, the tip reaction,
    and the energy against the work of the grip force along the path (trapezoid).
    """
    a = math.radians(angle_deg)
    e = np.array([1.0, 0.0, 0.0])
    axis = math.cos(a) * e + math.sin(a) * np.array([0.0, 1.0, 1.0]) / math.sqrt(2)
    net, system = build(N, r, disc, comm=comm, direction=axis)
    comps = ["ux"] if grip == "slide" else ["ux", "uy", "uz"]
    cons = [Constraint("root", range(6))] + [
        Constraint("tip", [c], value=lambda lam, c=c: lam * LENGTH * e[c]) for c in range(len(comps))]
    problem = StaticProblem(system, cons)
    lams = np.linspace(0, stretch, records + 1)[1:]
    hist = {"lam": [0.0], "ratio": [0.0], "misalign": [math.degrees(a)], "force": [np.zeros(3)], "U": [0.0],
            "disp": [np.zeros(3)]}
    parts_err = [0.0]

    def on_record(lam: float) -> None:
        en = system.energies()
        tipu = system.nodal_values(net.groups["tip"])[0, :3]
        chord = LENGTH * axis + tipu
        hist["lam"].append(lam)
        hist["ratio"].append(en["stretch"] / en["bending"])
        hist["misalign"].append(math.degrees(math.acos(np.clip(chord @ e / np.linalg.norm(chord), -1, 1))))
        hist["force"].append(problem.reactions("tip")[:3].copy())
        hist["U"].append(system.total_energy())
        hist["disp"].append(tipu.copy())
        parts_err[0] = max(parts_err[0], _energy_check(system))

    cont = converged_continuation(problem, lams, on_record, initial_step=0.005, max_step=stretch / records)
    ratio = np.array(hist["ratio"])
    mis = np.array(hist["misalign"])
    F = np.array(hist["force"])
    u = np.array(hist["disp"])
    work = float(np.sum(0.5 * (F[1:] + F[:-1]) * np.diff(u, axis=0)))
    i = int(np.argmax(ratio[1:] >= 1.0)) + 1 if np.any(ratio[1:] >= 1.0) else None
    cross = None
    if i is not None:  # interpolate the crossing in log(ratio)
        if ratio[i - 1] > 0:
            t = (0 - math.log(ratio[i - 1])) / (math.log(ratio[i]) - math.log(ratio[i - 1]))
        else:
            t = 1.0 / ratio[i]
        cross = {"lam": hist["lam"][i - 1] + t * (hist["lam"][i] - hist["lam"][i - 1]),
                 "misalign_deg": float(mis[i - 1] + t * (mis[i] - mis[i - 1]))}
    return {"ratio": ratio, "misalign": mis, "lam": np.array(hist["lam"]), "crossing": cross,
            "first_ratio": float(ratio[1]), "energy": hist["U"][-1], "work": work,
            "energy_work_error": abs(hist["U"][-1] - work) / hist["U"][-1], "energy_parts_error": parts_err[0],
            "newton_iterations": cont.counters["newton_iterations"], "fallbacks": cont.counters["fallbacks"]}


# ===================================================================== the table
@dataclass
class Row:
    case: str
    element: str
    N: int
    quadrature: int
    value: float
    error: float
    order: float | None = None
    time: float = 0.0
    ranks: int = 1
    note: str = ""
    extra: dict = field(default_factory=dict)


DISCS = {"P1P1-q1": Discretisation(1, 1, 1), "P1P1-q2": Discretisation(1, 1, 2),
         "P2P1-q2": Discretisation(2, 1, 2), "P2P1-q3": Discretisation(2, 1, 3)}


def _timed(fn, repeats: int, comm):  # noqa: ANN001, ANN202
    fn()  # JIT compile and warm up (not timed)
    times = []
    out = None
    for _ in range(repeats):
        comm.Barrier()
        t = time.perf_counter()
        out = fn()
        comm.Barrier()
        times.append(comm.allreduce(time.perf_counter() - t, op=MPI.MAX))
    return out, float(np.median(times))


def _series(rows: list[Row], case: str, element: str, Ns, run, value_of, error_of, repeats, comm,  # noqa: ANN001
            note_of=None, log=print, orders: bool = True) -> None:  # noqa: ANN001
    disc = DISCS[element]
    res = []
    for N in Ns:
        out, t = _timed(lambda N=N: run(N, disc), repeats, comm)
        res.append((N, out, t))
        log(f"  {case:28s} {element:8s} N={N:4d} error={error_of(out):.3e} time={t:.3f}s")
    ps = observed_orders([1.0 / N for N, _, _ in res], [error_of(o) for _, o, _ in res]) if orders else \
        [None] * len(res)
    for (N, out, t), p in zip(res, ps):
        rows.append(Row(case, element, N, disc.quadrature_points, value_of(out), error_of(out), p, t, comm.size,
                        note_of(out) if note_of else ""))


def run_all(comm=MPI.COMM_WORLD, repeats: int = 3, quick: bool = False, log=print) -> list[Row]:  # noqa: ANN001
    """Every case with refinement; returns the table rows."""
    rows: list[Row] = []
    R = repeats
    Nc = (4, 8, 16, 32) if quick else (4, 8, 16, 32, 64)
    # --- 1. linear cantilever (oblique axis, L/r = 100; P1P1-q2 also at L/r = 300)
    for el in DISCS:
        _series(rows, "1 cantilever deflection", el, Nc, lambda N, d: cantilever(N, d, r=LENGTH / 100, comm=comm),
                lambda o: o["deflection"], lambda o: o["err_deflection"], R, comm, log=log)
    _series(rows, "1 cantilever vs P L^3/(12EIN^2)", "P1P1-q1", Nc,
            lambda N, d: cantilever(N, d, r=LENGTH / 100, comm=comm), lambda o: o["deflection"],
            lambda o: o["err_deflection_p1"], R, comm, log=log)
    for el in DISCS:
        _series(rows, "1 cantilever deflection L/r=300", el, Nc,
                lambda N, d: cantilever(N, d, r=LENGTH / 300, comm=comm),
                lambda o: o["deflection"], lambda o: o["err_deflection"], R, comm, log=log)
    _series(rows, "1 cantilever twist", "P1P1-q1", (4, 32), lambda N, d: cantilever(N, d, comm=comm),
            lambda o: o["twist"], lambda o: o["err_twist"], R, comm, log=log)
    _series(rows, "1 cantilever elongation", "P1P1-q1", (4, 32), lambda N, d: cantilever(N, d, comm=comm),
            lambda o: o["elongation"], lambda o: o["err_elongation"], R, comm, log=log)
    # --- 2. roll-up
    Nr = (10, 20, 40) if quick else (10, 20, 40, 80)
    for el in ("P1P1-q1", "P2P1-q2", "P2P1-q3"):
        _series(rows, "2 roll-up position f<1", el, Nr, lambda N, d: rollup(N, d, comm=comm),
                lambda o: np.linalg.norm(o["tip"][0.75]) / LENGTH, lambda o: o["position"], R, comm,
                note_of=lambda o: f"closure {o['closure'][1]:.1e} L", log=log)
    _series(rows, "2 roll-up closure 2pi (total)", "P1P1-q1", (20,), lambda N, d: rollup(N, d, comm=comm),
            lambda o: np.linalg.norm(o["tip"][1.0]) / LENGTH, lambda o: o["closure"][1], R, comm, log=log)
    _series(rows, "2 roll-up closure 2pi (incr.)", "P1P1-q1", (20,),
            lambda N, d: rollup(N, d, rotation_update="incremental", comm=comm),
            lambda o: np.linalg.norm(o["tip"][1.0]) / LENGTH, lambda o: o["closure"][1], R, comm, log=log)
    _series(rows, "2 roll-up closure 4pi (incr.)", "P1P1-q1", (20, 40),
            lambda N, d: rollup(N, d, turns=2, rotation_update="incremental", comm=comm),
            lambda o: np.linalg.norm(o["tip"][2.0]) / LENGTH, lambda o: o["closure"][2], R, comm,
            note_of=lambda o: f"position at f=1.5: {o['position']:.1e} L", log=log)
    # --- 3. elastica (L/r = 300)
    Ne = (4, 8, 16, 32)
    for el in DISCS:
        _series(rows, "3 elastica vs table", el, Ne, lambda N, d: elastica(N, d, comm=comm),
                lambda o: o["k"][10]["fe"][0], lambda o: o["err_table"], R, comm,
                note_of=lambda o: f"vs model (shooting): {o['err_model']:.1e}", log=log)
    for el in ("P1P1-q1", "P2P1-q2"):
        _series(rows, "3 elastica vs model (shooting)", el, Ne, lambda N, d: elastica(N, d, comm=comm),
                lambda o: o["k"][10]["fe"][0], lambda o: o["err_model"], R, comm, log=log)
    # --- 4. buckling
    Nb = (4, 8, 16, 32)
    for sup in ("clamped-free", "pinned-pinned"):
        for el in ("P1P1-q1", "P2P1-q2"):
            _series(rows, f"4 P_cr {sup}", el, Nb, lambda N, d, sup=sup: critical_load(N, d, sup, comm=comm),
                    lambda o: o["P_cr"], lambda o: o["error"], R, comm, log=log)
    for el in ("P1P1-q1", "P2P1-q2"):
        _series(rows, "4 post-buckling alpha", el, (8, 16, 32), lambda N, d: postbuckling(N, d, comm=comm),
                lambda o: o["ratio"][3.0]["alpha"], lambda o: o["error"], max(1, R // 3), comm,
                note_of=lambda o: "P/Pcr " + ", ".join(f"{k:g}: {v['error']:.1e}" for k, v in o["ratio"].items()),
                log=log)
    # --- 5. off-axis pull: error = |crossing stretch - (1 - cos a)| / (1 - cos a), the
    # stretch at which an inextensible fiber aligns with the pull
    align = 1 - math.cos(math.radians(45.0))
    for el in ("P1P1-q1", "P2P1-q2"):
        _series(rows, "5 off-axis pull: Us/Ub=1 stretch", el, (8, 16, 32), lambda N, d: offaxis_pull(N, d, comm=comm),
                lambda o: o["crossing"]["lam"] if o["crossing"] else float("nan"),
                lambda o: abs(o["crossing"]["lam"] - align) / align if o["crossing"] else float("nan"), 1, comm,
                note_of=lambda o: (f"Us/Ub {o['first_ratio']:.1e} at stretch 0.01 L; =1 at misalignment "
                                   f"{o['crossing']['misalign_deg']:.2f} deg; {o['ratio'][-1]:.0f} at 0.4 L"
                                   if o["crossing"] else "no crossing"), log=log, orders=False)
    _series(rows, "5 off-axis pull, fixed grip", "P1P1-q1", (16,),
            lambda N, d: offaxis_pull(N, d, comm=comm, grip="fixed", stretch=0.1, records=10),
            lambda o: o["first_ratio"], lambda o: float("nan"), 1, comm,
            note_of=lambda o: f"Us/Ub {o['first_ratio']:.0f} at stretch 0.01 L: stretch dominated at once",
            log=log)
    # --- 6. balance / energy = work / parts
    checks = [
        ("6 reactions (cantilever)", lambda N, d: cantilever(N, d, comm=comm), "balance", "deflection"),
        ("6 energy=work/2 (cantilever)", lambda N, d: cantilever(N, d, comm=comm), "energy_work_error", "deflection"),
        ("6 reactions (elastica path)", lambda N, d: elastica(N, d, comm=comm), "balance", "energy"),
        ("6 energy=work (elastica)", lambda N, d: elastica(N, d, comm=comm), "energy_work_error", "energy"),
        ("6 energy=work (roll-up)", lambda N, d: rollup(N, d, comm=comm), "energy_work_error", "energy"),
        ("6 energy=work (off-axis pull)", lambda N, d: offaxis_pull(N, d, comm=comm), "energy_work_error", "energy"),
        ("6 parts sum = energy form", lambda N, d: elastica(N, d, comm=comm), "energy_parts_error", "energy"),
    ]
    for name, fn, key, vkey in checks:
        N = 20 if "roll-up" in name else 16
        _series(rows, name, "P1P1-q1" if "roll-up" in name else "P2P1-q2", (N,), fn, lambda o, vkey=vkey: o[vkey],
                lambda o, key=key: o[key], 1, comm, log=log)
    return rows


# ------------------------------------------------------------------------- output
FIELDS = ["case", "element", "N", "quadrature", "value", "error", "order", "time", "ranks", "note"]


def _fmt(x, spec: str) -> str:  # noqa: ANN001
    try:
        v = float(x)
    except (TypeError, ValueError):
        return ""
    return "" if math.isnan(v) else format(v, spec)


def write_results(rows: list[Row], outdir: Path, comm) -> None:  # noqa: ANN001
    """Write this run's CSV, then merge all verify-np*.csv into verify.csv / verify.md (rank 0)."""
    if comm.rank != 0:
        return
    from fenics_fibers.io.atomic import write_text as atomic_write_text

    outdir.mkdir(parents=True, exist_ok=True)

    def to_csv(rs) -> str:  # noqa: ANN001
        import io

        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(FIELDS)
        for r in rs:
            w.writerow([r.case, r.element, r.N, r.quadrature, repr(float(r.value)), repr(float(r.error)),
                        "" if r.order is None else repr(float(r.order)), f"{r.time:.4f}", r.ranks, r.note])
        return buf.getvalue()

    atomic_write_text(outdir / f"verify-np{comm.size}.csv", to_csv(rows))
    merged: list[dict] = []
    for fn in sorted(glob.glob(str(outdir / "verify-np*.csv"))):
        with open(fn) as fh:
            merged.extend(csv.DictReader(fh))
    with open(outdir / "verify.csv.tmp", "w") as fh:
        w = csv.DictWriter(fh, FIELDS)
        w.writeheader()
        w.writerows(merged)
    os.replace(outdir / "verify.csv.tmp", outdir / "verify.csv")
    atomic_write_text(outdir / "verify.md", markdown(merged))


def markdown(rows: list[dict]) -> str:
    """The markdown table of merged rows, and the rank comparison."""
    lines = ["# Verification results", "",
             "Generated by `benchmarks/verify.py` (see `docs/verification.md`). Error: relative, against the",
             "reference of each case; order: observed order between consecutive N (h = L/N); time: median",
             "wall time of repeated runs (build + solve), s.", ""]
    for ranks in sorted({r["ranks"] for r in rows}, key=int):
        lines += [f"## {ranks} rank(s)", "",
                  "| case | element | N | quadrature | error | order | time (s) | note |",
                  "|---|---|---|---|---|---|---|---|"]
        for r in rows:
            if r["ranks"] != ranks:
                continue
            lines.append(f"| {r['case']} | {r['element']} | {r['N']} | {r['quadrature']} | "
                         f"{_fmt(r['error'], '.2e')} | {_fmt(r['order'] or None, '.2f')} | "
                         f"{_fmt(r['time'], '.3f')} | {r['note']} |")
        lines.append("")
    # rank comparison of the computed values
    by = {}
    for r in rows:
        by.setdefault((r["case"], r["element"], r["N"]), {})[r["ranks"]] = float(r["value"])
    pairs = [(k, v) for k, v in by.items() if len(v) > 1]
    if pairs:
        lines += ["## Ranks: same results", "",
                  "Largest relative difference of the recorded value between rank counts, per case:", "",
                  "| case | element | max relative difference | rows |", "|---|---|---|---|"]
        agg: dict = {}
        for (case, el, _), v in pairs:
            vals = np.array(list(v.values()))
            ref = np.max(np.abs(vals))
            d = float(np.max(vals) - np.min(vals)) / ref if ref > 0 else 0.0
            if math.isnan(d):
                d = 0.0
            a = agg.setdefault((case, el), [0.0, 0])
            a[0] = max(a[0], d)
            a[1] += 1
        for (case, el), (d, n) in agg.items():
            lines.append(f"| {case} | {el} | {d:.1e} | {n} |")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per row (median)")
    ap.add_argument("--quick", action="store_true", help="fewer refinements")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results"))
    args = ap.parse_args(argv)
    comm = MPI.COMM_WORLD

    def log(msg: str) -> None:
        if comm.rank == 0:
            print(msg, flush=True)

    log(f"verify: {comm.size} rank(s)")
    t = time.perf_counter()
    rows = run_all(comm, repeats=args.repeats, quick=args.quick, log=log)
    write_results(rows, Path(args.out), comm)
    log(f"done in {time.perf_counter() - t:.0f} s; wrote {args.out}/verify.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
