r"""Energy-decreasing fallback: pseudo-transient continuation with energy acceptance.

When Newton fails at the smallest step, the equilibrium branch being followed has
usually ended (a fiber snaps through: a fold of the path under displacement control),
and no step size can follow it. The state must *fall* to the next stable equilibrium.
Since the residual derives from the total potential :math:`\Pi`, this is a minimisation:

.. math::

    (K(x_k) + \mu_k D)\, \Delta x = -F(x_k), \qquad x_{k+1} = x_k + \Delta x
    \text{ if } \Pi(x_{k+1}) < \Pi(x_k),

with :math:`D = |\operatorname{diag} K(x_0)|` (a lumped, positive metric; zero on
prescribed rows). This is pseudo-transient continuation :math:`D \dot x = -F` with
pseudo time step :math:`1/\mu`, and also the Levenberg-Marquardt / trust-region method
for :math:`\Pi`: large :math:`\mu` gives short steepest-descent steps along negative
curvature, small :math:`\mu` recovers Newton. :math:`\mu` is adapted from the ratio of the
actual to the predicted energy decrease (Nielsen's rule), so every accepted step lowers
:math:`\Pi` and the march can neither blow up (as a naive ``TS pseudo`` with
:math:`D = |\operatorname{diag} K|` did) nor climb back over the fold.

The result is checked: the residual passes Newton's own test, and the inertia of
:math:`K` (negative pivots of an LDL^T factorisation) shows a local minimum; at a saddle
the state is perturbed deterministically and the descent continues.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from fenics_fibers._mpi import MPI
from fenics_fibers.solver.options import DescentOptions, DESCENT_METHODS, HANDOVERS  # noqa: F401  (defined there, re-exported)
from fenics_fibers.problem import StaticProblem
from fenics_fibers.solver.newton import NewtonOptions, configure_direct_solver, prefixed_ksp, unique_prefix

from petsc4py import PETSc  # noqa: E402

__all__ = ["DescentOptions", "DescentResult", "energy_descent", "negative_eigenvalue_count"]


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


_DEBUG = False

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


def _dot(a: PETSc.Vec, b: PETSc.Vec) -> float:
    return a.dot(b)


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


def _negative_curvature(ksp: PETSc.KSP, A: PETSc.Mat, D: PETSc.Vec, F: PETSc.Vec, problem: StaticProblem,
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
    v.array_w[:] = _perturbation(problem, 1.0, 7)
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


def _kick(problem: StaticProblem, x: PETSc.Vec, o: DescentOptions, done: int) -> bool:
    """The next deterministic kick off a saddle: ``o.perturbation`` times the median element
    length, 10 times larger for each kick already ``done``; False once ``o.perturbations``
    are used up (x untouched)."""
    if done >= o.perturbations:
        return False
    _perturb(problem, x, o.perturbation * 10 ** done * problem.length_scale, done + 1)
    return True


def _perturb(problem: StaticProblem, x: PETSc.Vec, size: float, seed: int) -> None:
    """Add :func:`_perturbation` to x and to the unknown (prescribed rows untouched)."""
    x.array_w[:] += _perturbation(problem, size, seed)
    problem.from_vec(x)
    problem.apply_constraints(x)


def _perturbation(problem: StaticProblem, size: float, seed: int) -> np.ndarray:
    """A deterministic, rank-independent displacement perturbation of the free nodes."""
    out = problem.layout.perturbation(size, seed, problem.system.num_owned_dofs)
    out[problem.constrained] = 0.0
    return out


def energy_descent(problem: StaticProblem, options: DescentOptions | None = None,
                   newton: NewtonOptions | None = None, tolerances=None) -> DescentResult:  # noqa: ANN001
    """March the current state down the total potential to a stable equilibrium.

    Args:
        problem: The problem; its unknown is the starting point (constraints are applied
            first) and holds the result.
        options: Descent options (``method`` selects the algorithm).
        newton: Newton options whose tolerances define convergence.
        tolerances: Optional callable returning the (force, moment) tolerances.

    Returns:
        A :class:`DescentResult`.
    """
    o = options or DescentOptions()
    if o.method == "inertia":
        return _inertia_descent(problem, o, newton or NewtonOptions(), tolerances)
    if o.method == "lm":
        return _lm_descent(problem, o, newton, tolerances)
    if o.method.startswith("tao"):
        return _tao_descent(problem, o, newton or NewtonOptions(), tolerances)
    if o.method == "qn":
        return _qn_descent(problem, o, newton or NewtonOptions(), tolerances)
    from fenics_fibers.errors import InputError

    raise InputError(f"unknown descent method (use {', '.join(DESCENT_METHODS)})", field="descent", value=o.method)


class _Context:
    """Shared pieces of the descent algorithms: energy, scaled residual, metric."""

    def __init__(self, problem: StaticProblem, nopt: NewtonOptions, tolerances) -> None:  # noqa: ANN001
        self.p = problem
        self.nopt = nopt
        self.tolerances = tolerances
        self.allow_rebase = True
        self.rebases = 0
        self.offset = 0.0  # potential lost or gained by rebases (see DescentResult.energy_end)

    def tol(self) -> tuple[float, float]:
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


def _inertia_descent(problem: StaticProblem, o: DescentOptions, nopt: NewtonOptions,
                     tolerances) -> DescentResult:  # noqa: ANN001
    """Newton on the energy, shifted to positive definiteness by inertia, Armijo line search."""
    ctx = _Context(problem, nopt, tolerances)
    comm = problem.comm
    t0 = time.perf_counter()
    x, F, A = problem.x, problem.b, problem.A
    prefix, energy, scaled, D, B = ctx.start("ffinertia")
    dx, trial = x.duplicate(), x.duplicate()
    e_start = energy
    mu_last = INERTIA_TOLERANCE
    it = accepted = fact = 0
    neg = -1
    reason = "max_iterations"
    history = [scaled]
    energies = [energy]
    perturbed = 0
    refused, recent = False, deque(maxlen=SHIFT_MEMORY)  # the ladder's memory (o.shift_memory)
    ksp = None  # one KSP for the whole descent: MUMPS's analysis is done once
    while it < o.max_iterations:
        it += 1
        # the smallest shift of 0, mu, 10 mu, ... that makes K + mu D positive definite
        # mu = INERTIA_TOLERANCE counts as "positive definite up to round-off"
        mu = INERTIA_TOLERANCE if mu_last <= INERTIA_TOLERANCE else mu_last / 10.0
        if mu < o.shift0 * 1e-3:
            mu = INERTIA_TOLERANCE
        climb_from = o.shift0
        if o.shift_memory:
            if refused:
                mu = mu_last  # the lower shift was refused last time: keep the one that worked
            climb_from = max(o.shift0, max(recent, default=0.0) / 10.0)
        mu_try = mu
        ksp, mu, neg_k, f = _shifted_factorization(A, B, D, mu, climb_from, prefix, comm, ksp)
        fact += f
        refused = f > 1 and mu_try > INERTIA_TOLERANCE
        recent.append(mu)
        if neg_k >= 0:
            neg = neg_k  # inertia of K (up to round-off)
        if ksp is None:
            reason = "linear_solver"
            break
        if mu == INERTIA_TOLERANCE:
            neg = 0
            if scaled <= 1.0:  # converged, and K positive definite: a local minimum
                reason = "converged"
                break
        elif scaled <= 1.0:
            # equilibrium but not a minimum: a saddle; leave it along a deterministic kick
            if not _kick(problem, x, o, perturbed):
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
        if mu > INERTIA_TOLERANCE and o.negative_curvature:
            nc = _negative_curvature(ksp, A, D, F, problem, ctx, o)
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
        if MONITOR is not None:
            step = trial - x
            info = {"it": it, "mu": mu, "cap": capf, "alpha": alpha, "slope": slope, "dE": e_trial - energy,
                    "step_u": ctx.largest_nodal(step, 0), "step_r": ctx.largest_nodal(step, 3)}
            step.destroy()
        trial.copy(x)
        if _DEBUG:
            print(f"  it {it} rot {problem.system.max_rotation():.2f} mu {mu:.1e} cap {capf:.3g} alpha {alpha:.3g} dE {e_trial - energy:.3e} scaled {s_trial:.3e}", flush=True)
        energy, scaled = e_trial, s_trial
        if o.rebase and ctx.rebase(x):
            e_old = energy
            energy, scaled = ctx.evaluate(x)
            ctx.offset += e_old - energy
            energies = []  # the discrete energy changes with the base
        if MONITOR is not None:
            info.update(energy=energy, scaled=scaled, rebased=bool(ctx.rebases and energies == []))
            MONITOR(problem, info)
        problem.jacobian(x, A)
        accepted += 1
        history.append(scaled)
        energies.append(energy)
        if scaled > 1.0 and len(energies) > STAGNATION_WINDOW and \
                energies[-STAGNATION_WINDOW - 1] - energy <= STAGNATION_DROP * max(abs(energy), abs(e_start)):
            # the line search only finds round-off decreases: the shifted Newton direction
            # of a nearly singular (floppy) mode is useless here; give up early
            reason = "stagnation"
            break
    if ksp is not None:
        ksp.destroy()
    problem.from_vec(x)
    problem.residual(x, F)
    B.destroy()
    return DescentResult(reason == "converged", it, accepted, e_start, energy + ctx.offset, neg if reason != "converged" else 0,
                         reason, time.perf_counter() - t0, fact, history, ctx.rebases)


def _shifted_factorization(A: PETSc.Mat, B: PETSc.Mat, D: PETSc.Vec, mu: float, mu0: float, prefix: str,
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


def _qn_descent(problem: StaticProblem, o: DescentOptions, nopt: NewtonOptions,
                tolerances) -> DescentResult:  # noqa: ANN001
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
    ctx = _Context(problem, nopt, tolerances)
    comm = problem.comm
    t0 = time.perf_counter()
    x, F, A = problem.x, problem.b, problem.A
    prefix, energy, scaled, D, B = ctx.start("ffqn")
    trial, q = x.duplicate(), x.duplicate()
    e_start = energy
    g = F.copy()
    pairs: list[tuple[PETSc.Vec, PETSc.Vec, float]] = []
    ksp = None
    mu = INERTIA_TOLERANCE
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
            ksp, mu, neg_k, f = _shifted_factorization(A, B, D, INERTIA_TOLERANCE, o.mu0, prefix, comm, ksp)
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
            if mu == INERTIA_TOLERANCE:
                reason = "converged"
                break
            # an equilibrium with an indefinite tangent: leave the saddle along a kick
            if not _kick(problem, x, o, perturbed):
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
        if mu > INERTIA_TOLERANCE and since == 0 and o.negative_curvature:
            # an indefinite tangent: also try its direction of most negative curvature
            nc = _negative_curvature(ksp, A, D, g, problem, ctx, o)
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
        if _DEBUG:
            print(f"  qn {it} mu {mu:.1e} alpha {alpha:.3g} dE {e_trial - energy:.3e} scaled {s_trial:.3e}", flush=True)
        energy, scaled = e_trial, s_trial
        accepted += 1
        since += 1
        history.append(scaled)
        energies.append(energy)
        if since >= o.qn_refresh or cuts > 2:
            refresh = True
        window = 5 * STAGNATION_WINDOW
        if scaled > 1.0 and len(energies) > window and \
                energies[-window - 1] - energy <= STAGNATION_DROP * max(abs(energy), abs(e_start)):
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
    return DescentResult(reason == "converged", it, accepted, e_start, energy + ctx.offset, 0 if reason == "converged" else neg,
                         reason, time.perf_counter() - t0, fact, history, ctx.rebases)


def _tao_descent(problem: StaticProblem, o: DescentOptions, nopt: NewtonOptions,
                 tolerances) -> DescentResult:  # noqa: ANN001
    """PETSc TAO on the total potential (``tao`` = Newton line search NLS, ``tao-ntr`` =
    Newton trust region), for comparison with the built-in descents; checked the same way
    (Newton's tolerance and the inertia of the tangent at the end)."""
    ctx = _Context(problem, nopt, tolerances)
    t0 = time.perf_counter()
    x, F, A = problem.x, problem.b, problem.A
    problem.apply_constraints(x)
    e_start, _ = ctx.evaluate(x)
    counts = {"f": 0, "h": 0}

    def objgrad(tao, xv, g):  # noqa: ANN001, ANN202
        counts["f"] += 1
        problem.residual(xv, g)
        g.array_w[problem.constrained] = 0.0  # prescribed rows do not move
        return problem.potential_energy()

    def hessian(tao, xv, H, P):  # noqa: ANN001, ANN202
        counts["h"] += 1
        problem.jacobian(xv, H)

    tao = PETSc.TAO().create(problem.comm)
    tao.setType("ntr" if o.method == "tao-ntr" else "nls")
    prefix = unique_prefix("fftao")
    tao.setOptionsPrefix(prefix)
    po = PETSc.Options(prefix)
    po["tao_ksp_type"] = "stcg" if o.method == "tao-ntr" else "cg"
    po["tao_pc_type"] = "cholesky" if o.method != "tao-ntr" else "jacobi"
    po["tao_pc_factor_mat_solver_type"] = "mumps"
    tao.setObjectiveGradient(objgrad, F.duplicate())
    tao.setHessian(hessian, A)
    tao.setSolution(x)
    tao.setMaximumIterations(o.max_iterations)
    tao.setTolerances(gatol=0.0, grtol=0.0, gttol=0.0)

    def converged(tao):  # noqa: ANN001, ANN202
        xv = tao.getSolution()
        _, scaled = ctx.evaluate(xv)
        if scaled <= 1.0:
            tao.setConvergedReason(PETSc.TAO.ConvergedReason.CONVERGED_USER)
        elif tao.getIterationNumber() >= o.max_iterations:
            tao.setConvergedReason(PETSc.TAO.ConvergedReason.DIVERGED_MAXITS)
        else:
            tao.setConvergedReason(PETSc.TAO.ConvergedReason.CONTINUE_ITERATING)

    tao.setConvergenceTest(converged)
    tao.setFromOptions()
    try:
        tao.solve()
        reason = int(tao.getConvergedReason())
    except PETSc.Error:
        reason = -1
    it = tao.getIterationNumber()
    tao.destroy()
    problem.from_vec(x)
    energy, scaled = ctx.evaluate(x)
    neg = negative_eigenvalue_count(problem) if scaled <= 1.0 else -1
    ok = scaled <= 1.0 and neg == 0
    return DescentResult(ok, it, it, e_start, energy, neg, "converged" if ok else f"tao_{reason}",
                         time.perf_counter() - t0, counts["h"] + (1 if neg >= 0 else 0), [scaled])


def _lm_descent(problem: StaticProblem, options: DescentOptions | None = None,
                newton: NewtonOptions | None = None, tolerances=None) -> DescentResult:  # noqa: ANN001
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
    ctx = _Context(problem, nopt, tolerances)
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
            neg = negative_eigenvalue_count(problem, A)
            fact += 1
            if neg == 0:
                reason = "converged"
                break
            if not _kick(problem, x, o, perturbed):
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
        pred = -_dot(F, dx) - 0.5 * _dot(dx, Kdx)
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
    return DescentResult(reason == "converged", it, accepted, e_start, energy + ctx.offset, neg, reason,
                         time.perf_counter() - t0, fact, history, ctx.rebases)
