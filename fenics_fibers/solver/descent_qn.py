"""The ``qn`` descent: L-BFGS on the energy, preconditioned by a lagged LDL^T factorisation."""

from __future__ import annotations

import time


from fenics_fibers.problem import StaticProblem
from fenics_fibers.solver.newton import NewtonOptions
from fenics_fibers.solver import descent_core as core
from fenics_fibers.solver.options import DescentOptions

from petsc4py import PETSc  # noqa: E402

__all__ = ["qn_descent"]


def qn_descent(problem: StaticProblem, o: DescentOptions, nopt: NewtonOptions,
                tolerances) -> core.DescentResult:  # noqa: ANN001
    r"""Preconditioned L-BFGS on the energy, the preconditioner a factorised shifted tangent.

    With :math:`H_0 = (K(x_r) + \mu D)^{-1}` (the inertia shift of :func:`_inertia_descent`,
    factorised at the refresh point :math:`x_r`) the two-loop recursion over the last
    ``qn_memory`` pairs :math:`(s_i, y_i) = (x_{i+1} - x_i, F_{i+1} - F_i)` gives the step
    direction; an Armijo backtracking line search on :math:`\Pi` accepts it. A step costs
    one residual and one solve with the stored factorisation, not a factorisation:
    on a long slide of a floppy network (where the stiff, stretching part of :math:`K`
    barely changes and the soft part is what the pairs learn) this is 5-10 times cheaper
    per step than the Newton-type descents. The preconditioner is re-factorised after
    ``qn_refresh`` steps, after a line search that had to backtrack more than twice, and
    whenever the residual passes Newton's test (there the fresh factorisation is also the
    stability check: with no shift the tangent is positive definite, a local minimum).
    """
    ctx = core.Context(problem, nopt, tolerances)
    comm = problem.comm
    t0 = time.perf_counter()
    x, F, A = problem.x, problem.b, problem.A
    prefix, energy, scaled, D, B = ctx.start("ffqn")
    trial, q = x.duplicate(), x.duplicate()
    e_start = energy
    g = F.copy()
    pairs: list[tuple[PETSc.Vec, PETSc.Vec, float]] = []
    ksp = None
    mu = core.INERTIA_TOLERANCE
    refresh, since = True, 0
    it = accepted = fact = perturbed = 0
    neg = -1
    reason = "max_iterations"
    history, energies = [scaled], [energy]

    def forget() -> None:
        for s_, y_, _ in pairs:
            s_.destroy()
            y_.destroy()
        pairs.clear()

    while it < o.qn_iterations:
        if refresh:
            if since > 0:
                problem.jacobian(x, A)
            ksp, mu, neg_k, f = core.shifted_factorization(A, B, D, core.INERTIA_TOLERANCE, o.mu0, prefix, comm, ksp)
            fact += f
            if ksp is None:
                reason = "linear_solver"
                break
            if neg_k >= 0:
                neg = neg_k
            refresh, since = False, 0
        if scaled <= 1.0:
            if since > 0:  # the inertia at x is not known yet
                refresh = True
                continue
            if mu == core.INERTIA_TOLERANCE:
                reason = "converged"
                break
            # an equilibrium with an indefinite tangent: leave the saddle along a kick
            if not core.kick(problem, x, o, perturbed):
                reason = "saddle"
                break
            perturbed += 1
            energy, scaled = ctx.evaluate(x)
            F.copy(g)
            forget()
            refresh, since = True, 1
            continue
        it += 1
        # two-loop recursion: d = -H g
        g.copy(q)
        alphas = []
        for s_, y_, rho in reversed(pairs):
            a = rho * s_.dot(q)
            q.axpy(-a, y_)
            alphas.append(a)
        ksp.solve(q, trial)
        trial.copy(q)
        for (s_, y_, rho), a in zip(pairs, reversed(alphas)):
            b = rho * y_.dot(q)
            q.axpy(a - b, s_)
        q.scale(-1.0)
        q.array_w[problem.constrained] = 0.0
        slope = g.dot(q)
        if not slope < 0 and pairs:  # the memory spoils the direction: start it afresh
            forget()
            ksp.solve(g, q)
            q.scale(-1.0)
            slope = g.dot(q)
        ctx.cap(q, o.max_rotation_step)
        slope = g.dot(q)
        ok, alpha, e_trial, s_trial, cuts = ctx.line_search(x, q, trial, energy, scaled, slope, e_start)
        if mu > core.INERTIA_TOLERANCE and since == 0 and o.negative_curvature:
            # an indefinite tangent: also try its direction of most negative curvature
            nc = core.negative_curvature_step(ksp, A, D, g, problem, ctx, o)
            if nc is not None:
                e_nc, s_nc, vec = nc
                if e_nc < energy - 1e-12 * abs(energy) and (not ok or e_nc < e_trial):
                    vec.copy(trial)
                    e_trial, s_trial, ok = e_nc, s_nc, True
                    forget()
                vec.destroy()
            if ok:
                ctx.evaluate(trial)  # the residual of the accepted trial back in F
        if not ok:
            problem.residual(x, F)
            if since > 0 or pairs:  # a stale preconditioner or memory: refresh, then retry
                forget()
                refresh = True
                continue
            reason = "line_search"
            break
        s_new = trial.copy()
        s_new.axpy(-1.0, x)
        y_new = F.copy()
        y_new.axpy(-1.0, g)
        sy = s_new.dot(y_new)
        if sy > 1e-14 * s_new.norm() * y_new.norm():
            pairs.append((s_new, y_new, 1.0 / sy))
            if len(pairs) > o.qn_memory:
                s_old, y_old, _ = pairs.pop(0)
                s_old.destroy()
                y_old.destroy()
        else:
            s_new.destroy()
            y_new.destroy()
        trial.copy(x)
        F.copy(g)
        if o.rebase and ctx.rebase(x):
            e_old = e_trial
            e_trial, s_trial = ctx.evaluate(x)
            ctx.offset += e_old - e_trial
            F.copy(g)
            forget()
            refresh = True
            energies = []
        if core.DEBUG:
            print(f"  qn {it} mu {mu:.1e} alpha {alpha:.3g} dE {e_trial - energy:.3e} scaled {s_trial:.3e}", flush=True)
        energy, scaled = e_trial, s_trial
        accepted += 1
        since += 1
        history.append(scaled)
        energies.append(energy)
        if since >= o.qn_refresh or cuts > 2:
            refresh = True
        window = 5 * core.STAGNATION_WINDOW
        if scaled > 1.0 and len(energies) > window and \
                energies[-window - 1] - energy <= core.STAGNATION_DROP * max(abs(energy), abs(e_start)):
            reason = "stagnation"
            break
    forget()
    if ksp is not None:
        ksp.destroy()
    problem.from_vec(x)
    problem.residual(x, F)
    for v in (trial, D, q, g):
        v.destroy()
    B.destroy()
    return core.DescentResult(reason == "converged", it, accepted, e_start, energy + ctx.offset, 0 if reason == "converged" else neg,
                         reason, time.perf_counter() - t0, fact, history, ctx.rebases)
