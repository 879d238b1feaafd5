"""The ``inertia`` descent: Newton on the energy, shifted to positive definiteness by the
inertia of an LDL^T factorisation, with an Armijo line search (the default method)."""

from __future__ import annotations

import time
from collections import deque


from fenics_fibers.problem import StaticProblem
from fenics_fibers.solver.newton import NewtonOptions
from fenics_fibers.solver import descent_core as core
from fenics_fibers.solver.options import DescentOptions


__all__ = ["inertia_descent"]


def inertia_descent(problem: StaticProblem, o: DescentOptions, nopt: NewtonOptions,
                     tolerances) -> core.DescentResult:  # noqa: ANN001
    """Newton on the energy, shifted to positive definiteness by inertia, Armijo line search."""
    ctx = core.Context(problem, nopt, tolerances)
    comm = problem.comm
    t0 = time.perf_counter()
    x, F, A = problem.x, problem.b, problem.A
    prefix, energy, scaled, D, B = ctx.start("ffinertia")
    dx, trial = x.duplicate(), x.duplicate()
    e_start = energy
    mu_last = core.INERTIA_TOLERANCE
    it = accepted = fact = 0
    neg = -1
    reason = "max_iterations"
    history = [scaled]
    energies = [energy]
    perturbed = 0
    refused, recent = False, deque(maxlen=core.SHIFT_MEMORY)  # the ladder's memory (o.shift_memory)
    ksp = None  # one KSP for the whole descent: MUMPS's analysis is done once
    while it < o.max_iterations:
        it += 1
        # the smallest shift of 0, mu, 10 mu, ... that makes K + mu D positive definite
        # mu = core.INERTIA_TOLERANCE counts as "positive definite up to round-off"
        mu = core.INERTIA_TOLERANCE if mu_last <= core.INERTIA_TOLERANCE else mu_last / 10.0
        if mu < o.shift0 * 1e-3:
            mu = core.INERTIA_TOLERANCE
        climb_from = o.shift0
        if o.shift_memory:
            if refused:
                mu = mu_last  # the lower shift was refused last time: keep the one that worked
            climb_from = max(o.shift0, max(recent, default=0.0) / 10.0)
        mu_try = mu
        ksp, mu, neg_k, f = core.shifted_factorization(A, B, D, mu, climb_from, prefix, comm, ksp)
        fact += f
        refused = f > 1 and mu_try > core.INERTIA_TOLERANCE
        recent.append(mu)
        if neg_k >= 0:
            neg = neg_k  # inertia of K (up to round-off)
        if ksp is None:
            reason = "linear_solver"
            break
        if mu == core.INERTIA_TOLERANCE:
            neg = 0
            if scaled <= 1.0:  # converged, and K positive definite: a local minimum
                reason = "converged"
                break
        elif scaled <= 1.0:
            # equilibrium but not a minimum: a saddle; leave it along a deterministic kick
            if not core.kick(problem, x, o, perturbed):
                reason = "saddle"
                break
            perturbed += 1
            energy, scaled = ctx.evaluate(x)
            problem.jacobian(x, A)
            mu_last = max(mu, o.mu0)
            continue
        mu_last = mu
        F.copy(trial)
        trial.scale(-1.0)
        ksp.solve(trial, dx)
        nc = None
        if mu > core.INERTIA_TOLERANCE and o.negative_curvature:
            nc = core.negative_curvature_step(ksp, A, D, F, problem, ctx, o)
        capf = ctx.cap(dx, o.max_rotation_step)
        slope = F.dot(dx)  # directional derivative of the energy (< 0: descent)
        ok, alpha, e_trial, s_trial, _ = ctx.line_search(x, dx, trial, energy, scaled, slope, e_start)
        if nc is not None:
            # a step along the direction of negative curvature: from near a saddle the
            # shifted Newton step only grows the unstable component geometrically
            e_nc, s_nc, vec = nc
            if e_nc < energy - 1e-12 * abs(energy) and (not ok or e_nc < e_trial):
                vec.copy(trial)
                e_trial, s_trial, ok, alpha = e_nc, s_nc, True, -1.0
            vec.destroy()
        if not ok:
            problem.residual(x, F)
            reason = "line_search"
            break
        if core.MONITOR is not None:
            step = trial - x
            info = {"it": it, "mu": mu, "cap": capf, "alpha": alpha, "slope": slope, "dE": e_trial - energy,
                    "step_u": ctx.largest_nodal(step, 0), "step_r": ctx.largest_nodal(step, 3)}
            step.destroy()
        trial.copy(x)
        if core.DEBUG:
            print(f"  it {it} rot {problem.system.max_rotation():.2f} mu {mu:.1e} cap {capf:.3g} alpha {alpha:.3g} dE {e_trial - energy:.3e} scaled {s_trial:.3e}", flush=True)
        energy, scaled = e_trial, s_trial
        if o.rebase and ctx.rebase(x):
            e_old = energy
            energy, scaled = ctx.evaluate(x)
            ctx.offset += e_old - energy
            energies = []  # the discrete energy changes with the base
        if core.MONITOR is not None:
            info.update(energy=energy, scaled=scaled, rebased=bool(ctx.rebases and energies == []))
            core.MONITOR(problem, info)
        problem.jacobian(x, A)
        accepted += 1
        history.append(scaled)
        energies.append(energy)
        if scaled > 1.0 and len(energies) > core.STAGNATION_WINDOW and \
                energies[-core.STAGNATION_WINDOW - 1] - energy <= core.STAGNATION_DROP * max(abs(energy), abs(e_start)):
            # the line search only finds round-off decreases: the shifted Newton direction
            # of a nearly singular (floppy) mode is useless here; give up early
            reason = "stagnation"
            break
    if ksp is not None:
        ksp.destroy()
    problem.from_vec(x)
    problem.residual(x, F)
    B.destroy()
    return core.DescentResult(reason == "converged", it, accepted, e_start, energy + ctx.offset, neg if reason != "converged" else 0,
                         reason, time.perf_counter() - t0, fact, history, ctx.rebases)
