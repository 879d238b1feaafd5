"""The ``lm`` descent: Levenberg-Marquardt / pseudo-transient continuation with Nielsen's
update of the shift from the gain ratio."""

from __future__ import annotations

import time

import numpy as np

from fenics_fibers._mpi import MPI
from fenics_fibers.problem import StaticProblem
from fenics_fibers.solver.newton import NewtonOptions, configure_direct_solver, prefixed_ksp, unique_prefix
from fenics_fibers.solver import descent_core as core
from fenics_fibers.solver.options import DescentOptions

from petsc4py import PETSc  # noqa: E402

__all__ = ["lm_descent"]


def lm_descent(problem: StaticProblem, options: DescentOptions | None = None,
                newton: NewtonOptions | None = None, tolerances=None) -> core.DescentResult:  # noqa: ANN001
    """Levenberg-Marquardt / pseudo-transient energy descent (Nielsen's mu update).

    Args:
        problem: The problem; its unknown is the starting point (constraints are applied
            first) and holds the result.
        options: Descent options.
        newton: Newton options whose tolerances define convergence.
        tolerances: Optional callable returning the (force, moment) tolerances.

    Returns:
        A :class:`DescentResult`.
    """
    o = options or DescentOptions()
    nopt = newton or NewtonOptions()
    ctx = core.Context(problem, nopt, tolerances)
    comm = problem.comm
    t0 = time.perf_counter()
    x, F, A = problem.x, problem.b, problem.A
    problem.apply_constraints(x)
    dx = x.duplicate()
    trial = x.duplicate()
    Kdx = x.duplicate()
    D = x.duplicate()
    prefix = unique_prefix("ffdescent")
    configure_direct_solver(prefix, nopt.linear_solver)
    ksp = prefixed_ksp(comm, prefix)
    B = None

    def tol() -> tuple[float, float]:
        if tolerances is not None:
            return tolerances()
        return problem.tolerances(nopt.rtol, nopt.atol)

    def evaluate(vec: PETSc.Vec) -> tuple[float, float]:
        problem.residual(vec, F)
        fn, mn = problem.residual_norms(F)
        tf, tm = tol()
        return problem.potential_energy(), max(fn / tf, mn / tm)

    energy, scaled = evaluate(x)
    problem.jacobian(x, A)
    diag = A.getDiagonal()
    darr = np.abs(diag.array_r).copy()
    darr[problem.constrained] = 0.0
    floor = 1e-12 * (comm.allreduce(float(darr.max()) if len(darr) else 0.0, op=MPI.MAX) or 1.0)
    D.array_w[:] = np.maximum(darr, floor)
    D.array_w[problem.constrained] = 0.0
    e_start = energy
    mu, nu = o.mu0, 2.0
    accepted = it = fact = 0
    neg = -1
    reason = "max_iterations"
    history = [scaled]
    perturbed = 0
    while it < o.max_iterations:
        if scaled <= 1.0:
            if not o.check_minimum:
                reason = "converged"
                break
            neg = core.negative_eigenvalue_count(problem, A)
            fact += 1
            if neg == 0:
                reason = "converged"
                break
            if not core.kick(problem, x, o, perturbed):
                reason = "saddle"
                break
            perturbed += 1
            energy, scaled = evaluate(x)
            problem.jacobian(x, A)
            mu = max(mu, 1e-2)
            continue
        it += 1
        if B is None:
            B = A.duplicate(copy=True)
        else:
            A.copy(B, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
        shifted = A.getDiagonal()
        shifted.axpy(mu, D)
        B.setDiagonal(shifted)
        ksp.setOperators(B)
        F.copy(trial)
        trial.scale(-1.0)
        try:
            ksp.solve(trial, dx)
            failed = ksp.getConvergedReason() < 0
        except PETSc.Error:
            failed = True
        fact += 1
        if failed:
            # K + mu D singular (a small mu on an indefinite tangent; measured on the
            # paper network, z 5.0, d 500 nm, 40 %): a larger shift, on a fresh KSP (a
            # failed factorisation cannot be reused)
            ksp.destroy()
            ksp = prefixed_ksp(comm, prefix)
            mu = max(mu * nu, 1e-8)
            nu *= 2.0
            if mu > 1e12:
                reason = "linear_solver"
                break
            continue
        rmax = problem.layout.largest_nodal(dx.array_r, "rotation") if o.max_rotation_step else 0.0
        if o.max_rotation_step and rmax > o.max_rotation_step:
            dx.scale(o.max_rotation_step / rmax)
        A.mult(dx, Kdx)
        # predicted decrease of the quadratic model (F rows at prescribed dofs are 0)
        pred = -F.dot(dx) - 0.5 * dx.dot(Kdx)
        x.copy(trial)
        trial.axpy(1.0, dx)
        e_trial, s_trial = evaluate(trial)
        change = energy - e_trial
        roundoff = 1e-12 * max(abs(energy), abs(e_start), 1e-300)
        if abs(change) <= roundoff:
            good = s_trial < scaled  # energy flat to round-off: judge by the residual
            rho = 1.0 if good else -1.0
        else:
            rho = change / pred if pred > 0 else -1.0
            good = change > 0 and rho > 0
        if good:
            trial.copy(x)
            energy, scaled = e_trial, s_trial
            if o.rebase and ctx.rebase(x):
                e_old = energy
                energy, scaled = evaluate(x)
                ctx.offset += e_old - energy
            problem.jacobian(x, A)
            accepted += 1
            mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            mu = max(mu, 1e-14)
            nu = 2.0
        else:
            problem.residual(x, F)  # back to the accepted point
            mu *= nu
            nu *= 2.0
        history.append(scaled)
    problem.from_vec(x)
    problem.residual(x, F)
    ksp.destroy()
    if B is not None:
        B.destroy()
    return core.DescentResult(reason == "converged", it, accepted, e_start, energy + ctx.offset, neg, reason,
                         time.perf_counter() - t0, fact, history, ctx.rebases)
