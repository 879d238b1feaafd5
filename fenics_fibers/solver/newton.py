"""Newton's method for one load step: PETSc SNES set up for beams.

* ``newtonls`` with the ``basic`` line search (full steps; the default ``bt`` stalls on
  beams, where forces and moments differ by EA/EI ~ 1e6), and a line-search pre-check
  that scales the Newton step so no node rotates by more than ``max_rotation_step``.
* Direct solves with MUMPS LU (METIS ordering). The symbolic factorisation is reused
  while the sparsity pattern stays the same; ``lag_jacobian > 1`` refactorises only
  every few iterations and solves with the current Jacobian by GMRES preconditioned by
  the lagged factorisation.
* Convergence is decided on the *free* rows only, force and moment rows separately:
  ``|F_force| <= tol`` and ``|F_moment| <= tol * l`` with ``tol = max(rtol * load scale,
  atol * max EA)``, the load scale being the largest reaction or applied load. SNES's own
  relative test is not used: its first residual is dominated by prescribed-displacement
  rows, so it stops early (reactions accurate to ~1e-6 only).
* Stagnation and 2-cycles (the residual going back and forth without decreasing) are
  detected after a few iterations and reported, so the caller can switch strategy
  instead of halving the step again and again.
"""

from __future__ import annotations

import time
import weakref
from dataclasses import dataclass, field

import numpy as np

import fenics_fibers._mpi  # noqa: F401  (MPI before PETSc)
from fenics_fibers.solver.options import NewtonOptions  # noqa: F401  (defined there, re-exported)
from fenics_fibers.problem import StaticProblem

from petsc4py import PETSc  # noqa: E402

# PETSc's event log (for the factorisation count) starts collectively on COMM_WORLD: at
# import, when every rank imports this module, and not inside a run on a group of ranks
if not PETSc.Log.isActive():
    PETSc.Log.begin()

__all__ = ["NewtonOptions", "NewtonResult", "NewtonSolver", "configure_direct_solver", "petsc_garbage_cleanup",
           "prefixed_ksp", "unique_prefix"]


@dataclass
class NewtonResult:
    """Outcome of a Newton solve.

    Attributes:
        converged: True if the convergence test passed.
        iterations: Newton iterations taken.
        reason: ``converged``, ``max_iterations``, ``stagnation``, ``two_cycle``,
            ``slow`` (no progress with shortened steps), ``diverged``, ``linear_solver``
            (singular Jacobian during the iterations), ``singular`` (singular Jacobian at
            the starting state) or ``nan``.
        residual: Final (force, moment) residual max norms (uN, uN um).
        history: Scaled residual (residual / tolerance) per iteration.
        time: Wall time (s).
        factorizations: Numeric factorisations done (PETSc's count).
    """

    converged: bool
    iterations: int
    reason: str
    residual: tuple[float, float]
    history: list[float] = field(default_factory=list)
    time: float = 0.0
    factorizations: int = 0


def factorization_count() -> int:
    """Numeric LU/Cholesky factorisations done so far in this process (PETSc log events)."""
    return sum(int(PETSc.Log.Event(name).getPerfInfo()["count"])
               for name in ("MatLUFactorNum", "MatCholFctrNum"))


def configure_direct_solver(prefix: str, solver: str = "mumps", symmetric: bool = False,
                            krylov: bool = False) -> None:
    """Put direct-solver options for a KSP/SNES with this options prefix into the database.

    LU (or Cholesky/LDL^T if ``symmetric``) with MUMPS (METIS ordering, no null-pivot
    fixing, so a singular matrix is an error) or SuperLU_DIST. With ``krylov`` the
    factorisation preconditions GMRES instead of being applied once.
    """
    PETSc.Options()["options_left"] = 0  # solvers that never factorise leave options unused
    opts = PETSc.Options(prefix)
    opts["ksp_type"] = "gmres" if krylov else "preonly"
    opts["pc_type"] = "cholesky" if symmetric else "lu"
    opts["pc_factor_mat_solver_type"] = solver
    if solver == "mumps":
        opts["mat_mumps_icntl_7"] = 5  # METIS ordering (fastest here)
        opts["mat_mumps_icntl_14"] = 80  # workspace margin (%)
        opts["mat_mumps_icntl_24"] = 0  # no null pivot fixing


def prefixed_ksp(comm, prefix: str, A: PETSc.Mat | None = None) -> PETSc.KSP:  # noqa: ANN001
    """A new KSP that reads its options from the database under ``prefix``.

    Args:
        comm: MPI communicator of the matrix.
        prefix: PETSc options prefix, e.g. one filled by :func:`configure_direct_solver`.
        A: Operator (and preconditioning matrix), if already known; set it later with
            ``ksp.setOperators`` otherwise.

    Returns:
        The configured KSP (``setFromOptions`` done, not yet set up). The caller destroys it.
    """
    ksp = PETSc.KSP().create(comm)
    ksp.setOptionsPrefix(prefix)
    if A is not None:
        ksp.setOperators(A)
    ksp.setFromOptions()
    return ksp


def rigid_body_modes(problem) -> PETSc.NullSpace:  # noqa: ANN001
    """The six rigid-body modes of the beams as a PETSc near-null space.

    Translations ``u = e_k``; rotations ``u = e_k x (x - c)``, ``theta = e_k``, with c the
    box centre (P1 spaces: nodal values).
    """
    s = problem.system
    if s.is_mixed or s.disc.displacement_degree > 1:
        from fenics_fibers.errors import InputError

        raise InputError("the iterative solver needs P1P1 elements", field="linear_solver", value="gamg")
    vd = problem.layout.node_dofs
    nv = len(vd)
    x = problem.layout.coordinates
    vecs = []
    for k in range(6):
        v = problem.A.createVecRight()
        arr = np.zeros(s.num_owned_dofs)
        e = np.zeros(3)
        e[k % 3] = 1.0
        if k < 3:
            arr[vd[:, :3].ravel()] = np.tile(e, nv)
        else:
            arr[vd[:, :3].ravel()] = np.cross(e, x).ravel()
            if s.has_rotations:
                arr[vd[:, 3:].ravel()] = np.tile(e, nv)
        v.array_w[:] = arr
        vecs.append(v)
    # orthonormalise (PETSc wants an orthonormal basis)
    PETSc.Vec.normalize(vecs[0])
    for i in range(1, 6):
        for j in range(i):
            vecs[i].axpy(-vecs[i].dot(vecs[j]), vecs[j])
        vecs[i].normalize()
    return PETSc.NullSpace().create(vectors=vecs, comm=problem.comm)


def configure_iterative_solver(prefix: str, problem) -> None:  # noqa: ANN001
    """GMRES + smoothed-aggregation AMG (GAMG) with the rigid-body near-null space.

    For networks too large to factorise; measured to be far slower than MUMPS on the
    networks here (see BENCHMARKS.md), and only as accurate as its tolerance.
    """
    PETSc.Options()["options_left"] = 0
    opts = PETSc.Options(prefix)
    opts["ksp_type"] = "gmres"
    opts["ksp_gmres_restart"] = 100
    opts["ksp_rtol"] = 1e-10
    opts["ksp_max_it"] = 2000
    opts["pc_type"] = "gamg"
    opts["pc_gamg_threshold"] = 0.01
    opts["mg_levels_ksp_type"] = "chebyshev"
    opts["mg_levels_pc_type"] = "jacobi"
    problem.A.setNearNullSpace(rigid_body_modes(problem))


_COUNTER = [0]

#: Newton iteration from which stagnation and 2-cycles are judged (needs 4 values and one
#: before them).
_CYCLE_START = 8


def _weak(method):  # noqa: ANN001, ANN202
    """A callback calling a bound method through a weak reference to its object."""
    ref = weakref.WeakMethod(method)

    def call(*args):  # noqa: ANN002, ANN202
        m = ref()
        if m is None:  # pragma: no cover - the solver is gone
            raise RuntimeError("NewtonSolver was garbage collected")
        return m(*args)

    return call


def petsc_garbage_cleanup(comm) -> None:  # noqa: ANN001
    """Collectively destroy the PETSc objects Python has dropped on ``comm`` (petsc4py
    defers their destruction on parallel communicators; see :meth:`NewtonSolver.destroy`)."""
    PETSc.garbage_cleanup(comm)


def unique_prefix(base: str) -> str:
    """A fresh PETSc options prefix (solvers must not share option settings)."""
    _COUNTER[0] += 1
    return f"{base}{_COUNTER[0]}_"


class NewtonSolver:
    """SNES Newton solver for a :class:`StaticProblem`.

    Args:
        problem: The problem (its current unknown is the initial guess).
        options: Newton options.
        prefix: PETSc options prefix (command-line ``-<prefix>snes_...`` overrides).
    """

    def __init__(self, problem: StaticProblem, options: NewtonOptions | None = None, prefix: str | None = None):
        self.problem = problem
        self.options = options or NewtonOptions()
        self.prefix = prefix or unique_prefix("ffnewton")
        self._build()
        self.timings = {"residual": 0.0, "jacobian": 0.0, "solve": 0.0, "precheck": 0.0}
        self.counts = {"residual": 0, "jacobian": 0, "solves": 0}
        self._history: list[float] = []
        self._damped: list[bool] = []
        self._norms = (np.inf, np.inf)
        self._reason = ""

    def _build(self) -> None:
        """Create the SNES (again after a failed factorisation, which PETSc cannot reuse)."""
        problem, opts, prefix = self.problem, self.options, self.prefix
        self.snes = snes = PETSc.SNES().create(problem.comm)
        snes.setOptionsPrefix(prefix)
        snes.setType("newtonls")
        # callbacks through weak references: SNES holding bound methods would make a
        # reference cycle through a PETSc object that Python's collector cannot break
        snes.setFunction(_weak(self._residual), problem.b)
        snes.setJacobian(_weak(self._jacobian), problem.A)
        snes.setTolerances(rtol=0.0, atol=0.0, stol=0.0, max_it=opts.max_iterations)
        snes.getLineSearch().setType(opts.line_search)
        ksp = snes.getKSP()
        if opts.linear_solver == "gamg":
            configure_iterative_solver(prefix, problem)
        else:
            configure_direct_solver(prefix, opts.linear_solver, krylov=opts.lag_jacobian > 1)
        if opts.lag_jacobian > 1:
            # the current Jacobian is the Krylov operator; its factorisation is only
            # refreshed every lag_jacobian iterations and preconditions GMRES meanwhile
            po = PETSc.Options(prefix)
            po["snes_lag_preconditioner"] = opts.lag_jacobian
            po["snes_lag_preconditioner_persists"] = True
            po["ksp_gmres_restart"] = 50
            ksp.setTolerances(rtol=1e-10, atol=0.0, max_it=100)
        ksp.setErrorIfNotConverged(False)
        snes.setConvergenceTest(_weak(self._converged))
        if opts.max_rotation_step or opts.max_displacement_step:
            snes.setLineSearchPreCheck(_weak(self._precheck))
        snes.setFromOptions()

    # -------------------------------------------------------------- callbacks
    def _residual(self, snes: PETSc.SNES, x: PETSc.Vec, b: PETSc.Vec) -> None:
        t = time.perf_counter()
        self.problem.residual(x, b)
        self.timings["residual"] += time.perf_counter() - t
        self.counts["residual"] += 1

    def _jacobian(self, snes: PETSc.SNES, x: PETSc.Vec, A: PETSc.Mat, P: PETSc.Mat) -> None:
        t = time.perf_counter()
        self.problem.jacobian(x, A)
        self.timings["jacobian"] += time.perf_counter() - t
        self.counts["jacobian"] += 1

    def _precheck(self, x: PETSc.Vec, y: PETSc.Vec) -> None:
        t = time.perf_counter()
        arr = y.array_r
        scale = 1.0
        o = self.options
        layout = self.problem.layout
        rmax = layout.largest_nodal(arr, "rotation") if o.max_rotation_step else 0.0
        umax = layout.largest_nodal(arr, "displacement") if o.max_displacement_step else 0.0
        if o.max_rotation_step and rmax > o.max_rotation_step:
            scale = min(scale, o.max_rotation_step / rmax)
        if o.max_displacement_step and umax > o.max_displacement_step:
            scale = min(scale, o.max_displacement_step / umax)
        if scale < 1.0:
            y.scale(scale)
        self._damped.append(scale < 1.0)
        self.timings["precheck"] += time.perf_counter() - t

    def tolerances(self) -> tuple[float, float]:
        """Current (force, moment) tolerances (uN, uN um)."""
        return self.problem.tolerances(self.options.rtol, self.options.atol)

    def _converged(self, snes: PETSc.SNES, it: int, norms: tuple[float, float, float]) -> int:
        F = snes.getFunction()[0]
        fn, mn = self.problem.residual_norms(F)
        self._norms = (fn, mn)
        tol_f, tol_m = self.tolerances()
        scaled = max(fn / tol_f, mn / tol_m)
        self._history.append(scaled)
        R = PETSc.SNES.ConvergedReason
        if not np.isfinite(scaled):
            self._reason = "nan"
            return R.DIVERGED_FUNCTION_NANORINF
        if scaled <= 1.0:
            self._reason = "converged"
            return R.CONVERGED_FNORM_ABS
        h = self._history
        if scaled > self.options.divergence_factor * max(h[0], 1.0):
            self._reason = "diverged"
            return R.DIVERGED_DTOL
        if self.options.detect_cycles and it >= _CYCLE_START:
            recent, before = min(h[-4:]), min(h[:-4])
            if recent > 0.5 * before:
                # No progress in 4 iterations. With full Newton steps this is a 2-cycle (the
                # values alternate) or stagnation: the branch has most likely ended. While the
                # pre-check shortens the steps it only means the load step is too large.
                a, b, c, d = h[-4:]
                two = abs(np.log(a / c)) < 0.1 and abs(np.log(b / d)) < 0.1 and abs(np.log(a / b)) > 0.5
                if any(self._damped[-4:]):
                    self._reason = "slow"
                else:
                    self._reason = "two_cycle" if two else "stagnation"
                return R.DIVERGED_LINE_SEARCH
        if it >= self.options.max_iterations:
            self._reason = "max_iterations"
            return R.DIVERGED_MAX_IT
        return R.ITERATING

    # ------------------------------------------------------------------ solve
    def solve(self) -> NewtonResult:
        """Solve from the current state of the problem's unknown (constraints applied first)."""
        p = self.problem
        t0 = time.perf_counter()
        f0 = factorization_count()
        p.apply_constraints(p.x)
        self._history = []
        self._damped: list[bool] = []
        self._reason = ""
        try:
            self.snes.solve(None, p.x)
            reason = self.snes.getConvergedReason()
            it = self.snes.getIterationNumber()
        except PETSc.Error:  # e.g. MUMPS refusing to solve with a failed factorisation
            reason, it = PETSc.SNES.ConvergedReason.DIVERGED_LINEAR_SOLVE, len(self._history)
        if reason == PETSc.SNES.ConvergedReason.DIVERGED_LINEAR_SOLVE:
            # a singular tangent (direct solve) or a Krylov failure (lagged Jacobian); the
            # factorisation is unusable, so start a new SNES
            direct = self.options.lag_jacobian <= 1 and self.options.linear_solver != "gamg"
            self._reason = "singular" if (it == 0 and direct) else "linear_solver"
            self.snes.destroy()
            self._build()
        elif not self._reason:
            self._reason = f"snes_{reason}"

        converged = reason > 0 and self._reason == "converged"
        p.from_vec(p.x)  # on failure the caller restores its last converged state
        dt = time.perf_counter() - t0
        self.timings["solve"] += dt
        self.counts["solves"] += 1
        nfact = factorization_count() - f0
        return NewtonResult(converged, it, self._reason, self._norms, list(self._history), dt, nfact)

    def destroy(self) -> None:
        """Free the PETSc objects (collective: call it on every rank at the same point).

        There is deliberately no ``__del__`` doing this: Python's cyclic garbage collector
        runs at different moments on different ranks, and destroying a SNES whose MUMPS
        factorisation is alive is collective, so a destroy from ``__del__`` deadlocked a
        two-rank run (measured: ``benchmarks/network_performance.py growth`` under
        ``mpiexec -n 2`` hung in the third network, rank 0 in ``__del__``, rank 1 in a JIT
        broadcast). An object that is only dropped is handed by petsc4py to PETSc's
        delayed destruction and freed at the next :func:`petsc_garbage_cleanup`.
        """
        self.snes.destroy()
