"""The verification cases: a straight beam against classical solutions.

1. :func:`cantilever`: linear Timoshenko cantilever, tip force / torque / axial force.
2. :func:`rollup`: end moment 2 pi EI/L (one turn, total and incremental rotations) and
   4 pi EI/L (two turns, incremental); tip position at intermediate fractions.
3. :func:`elastica`: cantilever under a dead transverse tip load, k = P L^2/(EI) = 1 ... 10,
   against the table and against a shooting solution of the same (extensible,
   shearable) planar Reissner model.
4. :func:`critical_load`, :func:`postbuckling`: critical loads from the tangent stiffness
   (SLEPc generalised eigenproblem) and the post-buckled branch of a clamped-free column.
5. :func:`offaxis_pull`: a single fiber pulled off-axis (Us/Ub crosses 1 near alignment).

Each case also returns its balance checks (reactions against applied loads, energy
against the work of the loads along the path, energy parts against the energy form).
The references are exact or computed independently of the library (closed forms, the
elastica table, elliptic integrals, a scipy shooting solution); docs/verification.md
lists them. Units: um, uN, MPa.
"""

from __future__ import annotations

import math

import numpy as np

from fenics_fibers._mpi import MPI
from fenics_fibers.physics.beam import Discretisation
from fenics_fibers.problem import Constraint, NodalLoad, StaticProblem
from fenics_fibers.verification.beams import (AXIS, BINORMAL, LENGTH, NORMAL, Section, build,
                                              converged_continuation, energy_parts_error,
                                              solve_at_full_load)

__all__ = [
    "ELASTICA_TABLE", "cantilever", "cantilever_exact", "rollup", "rollup_exact", "elastica", "elastica_reference",
    "critical_load", "postbuckling", "postbuckling_angle", "postbuckling_load", "offaxis_pull",
]

#: Table 3 of beam-benchmarks.md: k -> (w/L, u/L, tip rotation).
ELASTICA_TABLE = {
    1: (0.30172, 0.05643, 0.46135),
    2: (0.49346, 0.16064, 0.78175),
    3: (0.60325, 0.25442, 0.98602),
    4: (0.66996, 0.32894, 1.12124),
    5: (0.71379, 0.38763, 1.21537),
    10: (0.81061, 0.55500, 1.43029),
}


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
    res = solve_at_full_load(problem, f"cantilever N={N} {disc.name}")
    tip = system.nodal_values(net.groups["tip"])[0]
    ex = cantilever_exact(sec, P, T, Nax, N)
    out = {"deflection": float(tip[:3] @ NORMAL), "twist": float(tip[3:] @ AXIS),
           "elongation": float(tip[:3] @ AXIS),
           "exact": ex, "reaction": problem.reactions("root"), "energy_parts_error": energy_parts_error(system),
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
    out["energy"], out["half_work"] = system.total_energy(), 0.5 * work
    out["energy_work_error"] = abs(out["energy"] - 0.5 * work) / (0.5 * work)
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
        parts_err[0] = max(parts_err[0], energy_parts_error(system))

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
        parts_err[0] = max(parts_err[0], energy_parts_error(system))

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
        out["k"][k] = {"fe": fe, "table": table, "model": model, "err_table": float(np.max(np.abs(fe - table) / table)),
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
    solve_at_full_load(problem, "pre-buckled state", polish_iterations=3)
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
        parts_err[0] = max(parts_err[0], energy_parts_error(system))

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

