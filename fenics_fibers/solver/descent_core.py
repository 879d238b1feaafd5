"""The shared core of the energy descents: result, context, shifted factorisation, saddle exits.

The methods (:mod:`~fenics_fibers.solver.descent_inertia`, ``descent_lm``, ``descent_qn``)
build on the pieces here; :func:`fenics_fibers.solver.minimize.energy_descent` chooses one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fenics_fibers._mpi import MPI
from fenics_fibers.problem import StaticProblem
from fenics_fibers.solver.newton import NewtonOptions, configure_direct_solver, prefixed_ksp, unique_prefix
from fenics_fibers.solver.options import DescentOptions

from petsc4py import PETSc  # noqa: E402

__all__ = ["DescentResult", "Context", "INERTIA_TOLERANCE", "MONITOR", "STAGNATION_WINDOW", "STAGNATION_DROP",
           "SHIFT_MEMORY", "negative_eigenvalue_count", "negative_curvature_step", "kick", "perturb", "perturbation",
           "shifted_factorization"]


@dataclass
class DescentResult:
    """Outcome of :func:`energy_descent`.

    Attributes:
        converged: Residual below Newton's tolerance and (if checked) a local minimum.
        iterations: Steps tried (accepted and rejected).
        accepted: Accepted steps.
        energy_start: Potential at the start (uN um).
        energy_end: Potential at the end (uN um), in the terms of the starting rotation
            base: a rebase on the way changes the discrete potential (the rotation
            interpolation, and the work of applied moments, which is measured from the
            base), and that jump is added back, so ``energy_start - energy_end`` is the sum
            of the drops within each base.
        negative_eigenvalues: Negative pivots of K at the end (-1 if not checked).
        reason: ``converged``, ``max_iterations``, ``saddle``, ``stagnation`` (inertia
            descent: no energy decrease beyond round-off), ``line_search`` or
            ``linear_solver``.
        time: Wall time (s).
        factorizations: Factorisations done.
        history: Scaled residual after each accepted step.
        rebases: Rotation rebases done on the way (see ``DescentOptions.rebase``).
    """

    converged: bool
    iterations: int
    accepted: int
    energy_start: float
    energy_end: float
    negative_eigenvalues: int
    reason: str
    time: float
    factorizations: int = 0
    history: list[float] = field(default_factory=list)
    rebases: int = 0


#: Print one line per accepted ``inertia`` iteration (development aid).
DEBUG = False


#: Optional per-iteration monitor of the ``inertia`` descent (diagnostics, benchmarks):
#: called after every accepted step as ``MONITOR(problem, info)`` with ``info`` a dict of
#: the iteration number, energy (uN um), scaled residual, shift, step length, rotation-cap
#: factor, directional derivative (uN um), largest nodal displacement and rotation steps
#: (um, rad) and whether the rotation base was moved. ``problem.x`` holds the new state.
MONITOR = None


#: The inertia descent stops (``stagnation``) when ``STAGNATION_WINDOW`` accepted steps
#: together lower the energy by less than ``STAGNATION_DROP`` of its magnitude.
STAGNATION_WINDOW = 10


STAGNATION_DROP = 1e-9


#: Iterations over which ``DescentOptions.shift_memory`` remembers the largest shift.
SHIFT_MEMORY = 10


#: Eigenvalues of the tangent above -INERTIA_TOLERANCE (relative to |diag K|) count as
#: non-negative: a floppy network has (near-)zero modes whose pivots round to either sign.
INERTIA_TOLERANCE = 1e-9


def negative_eigenvalue_count(problem: StaticProblem, A: PETSc.Mat | None = None,
                              tolerance: float = INERTIA_TOLERANCE) -> int:
    """Number of clearly negative eigenvalues of the constrained tangent at the current state.

    The inertia (Sylvester's law) of a MUMPS LDL^T factorisation of K + tol |diag K|: an
    eigenvalue is counted if it is below -tol in the metric |diag K|, so round-off around
    the zero modes of a floppy network does not count as instability. Prescribed rows are
    identity rows and do not count.

    Args:
        problem: The static problem; its current unknowns are the state examined.
        A: The constrained tangent (prescribed rows as identity rows), already assembled
            at that state; assembled here if None.
        tolerance: Threshold relative to |diag K| (dimensionless) below which an
            eigenvalue counts as negative.

    Returns:
        The number of negative eigenvalues (the same on every rank).
    """
    if A is None:
        problem.to_vec(problem.x)  # x from the current unknown (it may be stale)
        problem.residual(problem.x, problem.b)
        A = problem.A
        problem.jacobian(problem.x, A)
    B = A.duplicate(copy=True)
    if tolerance > 0:
        d = A.getDiagonal()
        shift = d.duplicate()
        shift.array_w[:] = tolerance * np.abs(d.array_r)
        shift.array_w[problem.constrained] = 0.0
        d.axpy(1.0, shift)
        B.setDiagonal(d)
    B.setOption(PETSc.Mat.Option.SYMMETRIC, True)
    prefix = unique_prefix("ffinertia")
    configure_direct_solver(prefix, "mumps", symmetric=True)
    ksp = prefixed_ksp(problem.comm, prefix, B)
    ksp.setUp()
    neg = int(ksp.getPC().getFactorMatrix().getMumpsInfog(12))
    ksp.destroy()
    B.destroy()
    return neg


def negative_curvature_step(ksp: PETSc.KSP, A: PETSc.Mat, D: PETSc.Vec, F: PETSc.Vec, problem: StaticProblem,
                        ctx, o):  # noqa: ANN001, ANN202
    """Try a step along the direction of most negative curvature of K (metric D).

    Inverse iteration with the factorised K + mu D (positive definite) converges to the
    eigenvector of K's most negative eigenvalue. If its curvature is negative, the step
    along it (sign: downhill, size: ``max_rotation_step`` on the largest nodal rotation, or
    a tenth of the median element length in displacement) is backtracked on the energy.

    Returns:
        ``(energy, scaled residual, state)`` of the best trial, or None if the curvature
        is not negative or no trial lowers the energy.
    """
    x = problem.x
    v = x.duplicate()
    v.array_w[:] = perturbation(problem, 1.0, 7)
    v.array_w[problem.constrained] = 0.0
    Dv = v.duplicate()
    for _ in range(4):
        Dv.pointwiseMult(D, v)
        ksp.solve(Dv, v)
        v.array_w[problem.constrained] = 0.0
        nrm = v.norm()
        if not nrm > 0:
            return None
        v.scale(1.0 / nrm)
    Av = v.duplicate()
    A.mult(v, Av)
    curvature = v.dot(Av)
    Dv.destroy()
    Av.destroy()
    if not curvature < 0:
        v.destroy()
        return None
    if F.dot(v) > 0:
        v.scale(-1.0)
    rmax = problem.layout.largest_nodal(v.array_r, "rotation")
    umax = problem.layout.largest_nodal(v.array_r, "displacement")
    scale = min((o.max_rotation_step or 0.5) / rmax if rmax > 0 else np.inf,
                0.1 * problem.length_scale / umax if umax > 0 else np.inf)
    if not np.isfinite(scale):
        v.destroy()
        return None
    v.scale(scale)
    best = None
    trial = x.duplicate()
    for _ in range(12):
        x.copy(trial)
        trial.axpy(1.0, v)
        e, sc = ctx.evaluate(trial)
        if best is None or e < best[0]:
            if best is not None:
                best[2].destroy()
            best = (e, sc, trial.copy())
        elif best is not None and e > best[0]:
            break
        v.scale(0.5)
    trial.destroy()
    v.destroy()
    ctx.evaluate(x)  # the residual of x back in problem.b
    return best


def kick(problem: StaticProblem, x: PETSc.Vec, o: DescentOptions, done: int) -> bool:
    """The next deterministic kick off a saddle: ``o.perturbation`` times the median element
    length, 10 times larger for each kick already ``done``; False once ``o.perturbations``
    are used up (x untouched)."""
    if done >= o.perturbations:
        return False
    perturb(problem, x, o.perturbation * 10 ** done * problem.length_scale, done + 1)
    return True


def perturb(problem: StaticProblem, x: PETSc.Vec, size: float, seed: int) -> None:
    """Add :func:`perturbation` to x and to the unknown (prescribed rows untouched)."""
    x.array_w[:] += perturbation(problem, size, seed)
    problem.from_vec(x)
    problem.apply_constraints(x)


def perturbation(problem: StaticProblem, size: float, seed: int) -> np.ndarray:
    """A deterministic, rank-independent displacement perturbation of the free nodes."""
    out = problem.layout.perturbation(size, seed, problem.system.num_owned_dofs)
    out[problem.constrained] = 0.0
    return out


class Context:
    """Shared pieces of the descent algorithms: energy, scaled residual, metric."""

    def __init__(self, problem: StaticProblem, nopt: NewtonOptions, tolerances) -> None:  # noqa: ANN001
        self.p = problem
        self.nopt = nopt
        self.tolerances = tolerances
        self.allow_rebase = True
        self.rebases = 0
        self.offset = 0.0  # potential lost or gained by rebases (see DescentResult.energy_end)

    def tol(self) -> tuple[float, float]:
        """Equilibrium tolerances (force uN, moment uN um) of the current loading."""
        if self.tolerances is not None:
            return self.tolerances()
        return self.p.tolerances(self.nopt.rtol, self.nopt.atol)

    def evaluate(self, vec: PETSc.Vec) -> tuple[float, float]:
        """(potential, scaled residual) at vec; leaves the residual in problem.b."""
        p = self.p
        p.residual(vec, p.b)
        fn, mn = p.residual_norms(p.b)
        tf, tm = self.tol()
        return p.potential_energy(), max(fn / tf, mn / tm)

    def start(self, name: str) -> tuple[str, float, float, PETSc.Vec, PETSc.Mat]:
        """Set up a Newton-type descent at the current unknown (constraints applied to x).

        Returns:
            ``(options prefix of a symmetric direct solver, energy, scaled residual, metric D,
            work matrix B)``; the tangent at x is in ``problem.A``, the residual in ``problem.b``.
        """
        p = self.p
        x, A = p.x, p.A
        p.apply_constraints(x)
        prefix = unique_prefix(name)
        configure_direct_solver(prefix, self.nopt.linear_solver, symmetric=True)
        energy, scaled = self.evaluate(x)
        p.jacobian(x, A)
        D = x.duplicate()
        self.metric(A, D)
        B = A.duplicate(copy=True)
        B.setOption(PETSc.Mat.Option.SYMMETRIC, True)
        return prefix, energy, scaled, D, B

    def line_search(self, x: PETSc.Vec, dx: PETSc.Vec, trial: PETSc.Vec, energy: float, scaled: float,
                    slope: float, e_start: float) -> tuple[bool, float, float, float, int]:
        """Armijo backtracking on the energy along dx from x (halving, at most 30 trials).

        A trial whose energy differs from the current one only at round-off is judged by
        its residual; a direction that is not downhill (``slope >= 0``) is accepted only so.

        Returns:
            ``(accepted, alpha, energy, scaled residual, cuts)`` of the last trial, which
            stays in ``trial`` (its residual in ``problem.b``).
        """
        alpha = 1.0
        roundoff = 1e-12 * max(abs(energy), abs(e_start), 1e-300)
        for cuts in range(30):
            x.copy(trial)
            trial.axpy(alpha, dx)
            e_trial, s_trial = self.evaluate(trial)
            if abs(e_trial - energy) <= roundoff:
                ok = s_trial < scaled
            else:
                ok = slope < 0 and e_trial <= energy + 1e-4 * alpha * slope
            if ok:
                return True, alpha, e_trial, s_trial, cuts
            alpha *= 0.5
        return False, alpha, e_trial, s_trial, cuts

    def rebase(self, x: PETSc.Vec) -> bool:
        """Rebase the rotations at x once the largest exceeds ``AUTO_REBASE_ANGLE``.

        A slide can rotate fibers by several radians; the rotation-vector parametrisation
        around a base that far away is strongly nonlinear (the Newton model then
        overshoots every other step), so the descent moves the base with the state.
        The discrete energy changes slightly with the base: the caller re-evaluates it.

        Returns:
            Whether the base was moved (x then holds the new unknown).
        """
        p = self.p
        s = p.system
        if not self.allow_rebase or not s.has_rotations or s.rotation_update == "total":
            return False
        p.from_vec(x)
        if not s.rotation_too_large():
            return False
        s.rebase()
        p.to_vec(x)
        self.rebases += 1
        return True

    def metric(self, A: PETSc.Mat, D: PETSc.Vec) -> None:
        """D = |diag A| on free rows (floored), 0 on prescribed rows."""
        p = self.p
        darr = np.abs(A.getDiagonal().array_r).copy()
        darr[p.constrained] = 0.0
        floor = 1e-12 * (p.comm.allreduce(float(darr.max()) if len(darr) else 0.0, op=MPI.MAX) or 1.0)
        D.array_w[:] = np.maximum(darr, floor)
        D.array_w[p.constrained] = 0.0

    def largest_nodal(self, v: PETSc.Vec, first: int) -> float:
        """Largest nodal norm of the translation (``first = 0``) or rotation (3) part of v."""
        return self.p.layout.largest_nodal(v.array_r, "displacement" if first == 0 else "rotation")

    def cap(self, dx: PETSc.Vec, limit: float | None) -> float:
        """Scale dx so that no node rotates by more than ``limit``; returns the factor."""
        rmax = self.p.layout.largest_nodal(dx.array_r, "rotation") if limit else 0.0
        if limit and rmax > limit:
            dx.scale(limit / rmax)
            return limit / rmax
        return 1.0


def shifted_factorization(A: PETSc.Mat, B: PETSc.Mat, D: PETSc.Vec, mu: float, mu0: float, prefix: str,
                           comm, ksp: PETSc.KSP | None = None) -> tuple[PETSc.KSP | None, float, int, int]:  # noqa: ANN001
    """Factorise B = A + mu D (LDL^T) for the smallest mu of mu, mu0, 10 mu0, ... that is positive definite.

    A first try at ``mu = INERTIA_TOLERANCE`` (K itself, up to round-off) also gives the
    inertia of K. A ``ksp`` from an earlier call (same B) is reused: B's sparsity does not
    change, so only the numerical factorisation is redone, not MUMPS's analysis (ordering
    and symbolic factorisation, 20 % of a fresh factorisation on the paper network). A
    failed factorisation drops the KSP and the next try starts a fresh one.

    Returns:
        ``(ksp, mu, negative eigenvalues of K, factorisations)``; ksp is None if no shift up
        to 1e12 gives a positive definite matrix (any given ksp is then destroyed); the
        count is -1 if K itself was not tried.
    """
    neg, fact = -1, 0
    while True:
        A.copy(B, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
        if mu > 0:
            shifted = A.getDiagonal()
            shifted.axpy(mu, D)
            B.setDiagonal(shifted)
        if ksp is None:
            ksp = prefixed_ksp(comm, prefix, B)
        else:
            ksp.setOperators(B)
        try:
            ksp.setUp()
            failed = ksp.getPC().getFailedReason() != 0
            n_neg = int(ksp.getPC().getFactorMatrix().getMumpsInfog(12)) if not failed else 1
        except PETSc.Error:
            failed, n_neg = True, 1
        fact += 1
        if not failed and n_neg == 0:
            return ksp, mu, 0 if mu == INERTIA_TOLERANCE else neg, fact
        if failed:  # keep a KSP only after a successful (if indefinite) factorisation
            ksp.destroy()
            ksp = None
        if mu == INERTIA_TOLERANCE and not failed:
            neg = n_neg
        mu = mu0 if mu == INERTIA_TOLERANCE else 10.0 * mu
        if mu > 1e12:
            if ksp is not None:
                ksp.destroy()
            return None, mu, neg, fact
