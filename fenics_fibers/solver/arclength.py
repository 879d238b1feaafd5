r"""Arc-length continuation (Crisfield / Riks) for proportional loading through limit points.

Load control fails at a limit point (a fold of the load-displacement path, where the load
reaches a maximum and the structure snaps through): beyond it there is no equilibrium
near the last one at a higher load. Arc-length continuation makes the load factor
:math:`\lambda` an unknown and prescribes instead the length of each step along the path.

Loading
    Proportional: :math:`f_{ext}(\lambda) = f_0 + \lambda\, p` with
    :math:`p = f_{ext}(1) - f_{ext}(0)` of the :class:`~fenics_fibers.problem.StaticProblem`
    (checked: the nodal loads must be affine in the load parameter). Prescribed
    components (supports, or non-zero prescribed displacements) are *held* at the values
    they have in the starting state, even if their :class:`~fenics_fibers.problem.Constraint`
    value depends on the load parameter. Residual :math:`R(x, \lambda) = F_{int}(x) - f_0 -
    \lambda p` on free rows, :math:`x - x_{held}` on prescribed rows.

Constraint
    For the increment :math:`(\Delta x, \Delta\lambda)` from the last converged point

    .. math::

        \|\Delta x\|_D^2 + \psi^2\, \Delta\lambda^2\, c^2 \|p\|^2 = \Delta s^2,

    with the dof scaling :math:`\|v\|_D^2 = \frac{1}{n} \big(\sum_{\text{displacement dofs}}
    v_i^2 + \ell^2 \sum_{\text{rotation dofs}} v_i^2\big)` (um^2), the sums over the
    :math:`n` free dofs: the arc length is a root-mean-square nodal displacement (um),
    independent of the mesh size. A rotation (rad) counts as the displacement it causes
    over the length :math:`\ell` (``rotation_length``; default the median element length
    of the problem, so that nodal rotations weigh like the relative displacements of
    neighbouring nodes, and a pure-rotation path still has a non-zero length). Forces and
    moments never enter the norm, so their different units (EA/EI ~ 1e6 here) do not
    matter. Prescribed dofs do not count (their increments are zero). The load term is
    made a length by the compliance of the starting state, :math:`c = \|K_0^{-1} p\|_D /
    \|p\|`, so :math:`\psi` is dimensionless: ``psi = 0`` is Crisfield's cylindrical
    method (the default), ``psi = 1`` weighs the load and the displacement equally at the
    start (spherical).

Steps
    * Predictor along the tangent :math:`t = K^{-1} p`,
      :math:`\Delta\lambda = \pm \Delta s / \sqrt{\|t\|_D^2 + \psi^2 c^2 \|p\|^2}`, with the
      sign of the D-scaled inner product of the new tangent with the previous converged
      increment (``direction`` for the first step). The sign therefore follows the path
      through a limit point (the load decreases after it) instead of turning back. By
      default :math:`t` is the :math:`K^{-1} p` of the last corrector iterate (its
      factorisation is at hand: no extra one per step); ``fresh_tangent`` factorises
      :math:`K` at the converged point instead.
    * Newton corrections with two solves per iteration and one factorisation of the
      current tangent :math:`K`: :math:`K \delta x_R = -R`, :math:`K \delta x_p = p`,
      :math:`\delta x = \delta x_R + \delta\lambda\, \delta x_p`. ``crisfield``: :math:`\delta\lambda`
      from the quadratic constraint, root with the smaller angle to the current increment
      (if the roots are complex, that iteration uses the linearised constraint);
      ``riks``: the linearised constraint every iteration (updated normal plane).
    * Convergence (after at least one correction): the free-row force and moment
      residuals pass the Newton test of the library (``|R_force| <= max(rtol * load
      scale, atol * max EA)``, moments times the element length); the constraint then
      holds exactly (crisfield) or to second order (riks).
    * Adaptive :math:`\Delta s`: x ``grow`` after a step with at most ``easy_iterations``
      corrections, x ``cut`` after a failure (no convergence in ``max_iterations``,
      divergence, a singular tangent, a correction rotating a node by more than
      ``max_rotation_correction``, or a converged increment pointing back along the path:
      against the predictor or the previous increment);
      predictors are shortened so no node rotates by more than ``max_rotation_step`` and
      the load changes by at most ``max_dlam``.
    * Stops: ``target_load`` (when a step crosses it, a load-controlled Newton solve lands
      exactly on it), ``max_arc_length``, ``max_steps``, or a user ``stop`` callback.

Every reported :class:`ArcLengthRecord` is a converged equilibrium. If the step cannot be
completed even at ``min_ds`` (or after ``max_cuts`` cuts in a row), the problem is put
back in its last converged state and :class:`~fenics_fibers.errors.ConvergenceError` names
the step and the load. All reductions go through the problem's communicator and all
vectors are PETSc vectors of the problem (the tangent is assembled into a matrix of its
own), so the same code runs on any number of ranks.
Units: um, uN, uN um; the load factor is dimensionless (the load parameter of the problem).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fenics_fibers._mpi import MPI
from fenics_fibers.errors import ConvergenceError, InputError
from fenics_fibers.problem import StaticProblem, component_index
from fenics_fibers.solver.newton import configure_direct_solver, prefixed_ksp, unique_prefix
from fenics_fibers.solver.state import restore, snapshot

from petsc4py import PETSc  # noqa: E402

__all__ = ["ArcLengthOptions", "ArcLengthRecord", "ArcLength", "limit_points"]


@dataclass
class ArcLengthOptions:
    """Options of the arc-length method.

    Args:
        initial_dlam: Load-factor increment of the first predictor; it fixes the first
            arc length ``ds`` (unless ``initial_ds`` is given).
        initial_ds: First arc length (um, RMS nodal displacement: the D norm), instead of
            ``initial_dlam``.
        min_ds: Smallest arc length before giving up (default 1e-6 x the first one).
        max_ds: Largest arc length (default: no limit).
        max_dlam: Largest |load-factor increment| of a predictor (default: no limit).
        grow: Arc-length growth factor after an easy step.
        easy_iterations: A step is easy with at most this many corrections.
        cut: Arc-length reduction factor after a failed step.
        max_cuts: Failed attempts in a row allowed for one step.
        max_iterations: Corrections per step before the step counts as failed.
        fresh_tangent: Factorise the tangent at every converged point for the predictor.
            If False, the predictor uses the tangent of the last corrector iterate, whose
            factorisation is at hand (one factorisation less per step); after a rotation
            rebase the tangent is always fresh.
        reuse_tangent: The first correction of a step uses the factorisation the
            predictor tangent came from instead of a new one at the predicted point; later
            corrections refactorise. Saves up to half the factorisations on stiff
            structures (the two-bar frame), but fails on slender beams: the tangent
            without the geometric stiffness of the predicted state turns the second-order
            axial residual of the predictor into huge bending corrections (EA >> EI).
        method: ``crisfield`` (quadratic constraint) or ``riks`` (linearised constraint).
        psi: Weight of the load term (dimensionless; 0: cylindrical).
        rotation_length: Length ``l`` (um) converting rotations to displacements in the
            D norm (default: the problem's median element length).
        direction: Sign of the first load increment (+1 or -1).
        max_rotation_step: Largest nodal rotation of a predictor (rad), or None.
        max_rotation_correction: A correction rotating a node by more than this (rad)
            fails the step, or None.
        rtol: Residual tolerance relative to the load scale (largest reaction or load).
        atol: Absolute floor as a fraction of the largest EA (the force floor is atol * EA in
            uN); moments use atol * EA * l (uN um).
        divergence_factor: The step fails when the scaled residual grows by this factor.
        linear_solver: ``mumps`` or ``superlu_dist``.
        target_load: Stop when the load factor reaches this value (landing on it exactly).
        max_arc_length: Stop when the accumulated arc length reaches this value (um).
        max_steps: Stop after this many converged steps.
    """

    initial_dlam: float = 0.1
    initial_ds: float | None = None
    min_ds: float | None = None
    max_ds: float | None = None
    max_dlam: float | None = None
    grow: float = 1.5
    easy_iterations: int = 4
    cut: float = 0.5
    max_cuts: int = 12
    max_iterations: int = 15
    fresh_tangent: bool = False
    reuse_tangent: bool = False
    method: str = "crisfield"
    psi: float = 0.0
    rotation_length: float | None = None
    direction: float = 1.0
    max_rotation_step: float | None = 0.5
    max_rotation_correction: float | None = 1.5
    rtol: float = 1e-10
    atol: float = 1e-12
    divergence_factor: float = 1e8
    linear_solver: str = "mumps"
    target_load: float | None = None
    max_arc_length: float | None = None
    max_steps: int = 500

    def __post_init__(self) -> None:
        if self.method not in ("crisfield", "riks"):
            raise InputError("choose crisfield or riks", field="method", value=self.method)
        if self.initial_ds is None and not (math.isfinite(self.initial_dlam) and self.initial_dlam != 0):
            raise InputError("need a non-zero first load increment", field="initial_dlam",
                             value=self.initial_dlam)
        if not (0 < self.cut < 1):
            raise InputError("cut must be in (0, 1)", field="cut", value=self.cut)
        if self.grow < 1:
            raise InputError("grow must be >= 1", field="grow", value=self.grow)
        if self.psi < 0:
            raise InputError("psi must be >= 0", field="psi", value=self.psi)


@dataclass
class ArcLengthRecord:
    """A converged point of the path.

    Attributes:
        step: Converged step index (0: the starting state).
        lam: Load factor.
        dlam: Load-factor increment of the step.
        ds: Arc length of the step (um, D norm; 0 for the start and a landing step).
        arc_length: Accumulated arc length (um).
        iterations: Newton corrections of the step.
        cuts: Failed attempts before this step converged.
        factorizations: Factorisations spent on this step (failed attempts included).
        residual_force: Free force residual max norm (uN).
        residual_moment: Free moment residual max norm (uN um).
        time: Wall time of the step (s), failed attempts included.
        kind: ``start``, ``arc`` (arc-length step) or ``landing`` (load-controlled solve
            onto ``target_load``).
        values: Probe values (see :class:`ArcLength`).
    """

    step: int
    lam: float
    dlam: float
    ds: float
    arc_length: float
    iterations: int
    cuts: int
    factorizations: int
    residual_force: float
    residual_moment: float
    time: float
    kind: str = "arc"
    values: dict[str, float] = field(default_factory=dict)


class _StepFailed(Exception):
    def __init__(self, reason: str, iterations: int):
        self.reason = reason
        self.iterations = iterations
        super().__init__(reason)


class ArcLength:
    """Arc-length continuation of a load-controlled :class:`StaticProblem`.

    Args:
        problem: The problem, at its starting state (the load parameter is the start of
            the load factor; the state is equilibrated first if it is not converged).
        options: Options.
        probes: ``name -> (network node, component)`` values stored in every record
            (displacements in um; rotation components are the total rotation vector,
            :meth:`~fenics_fibers.physics.beam.BeamSystem.total_rotation`).
        observe: Optional ``f(problem) -> {name: value}`` called (on every rank) at every
            converged point; its values are stored in the records too.
        log_file: Optional JSON-lines file for every attempt (rank 0 writes).
    """

    def __init__(self, problem: StaticProblem, options: ArcLengthOptions | None = None,
                 probes: Mapping[str, tuple[int, int | str]] | None = None,
                 observe: Callable[[StaticProblem], Mapping[str, float]] | None = None,
                 log_file: str | Path | None = None):
        self.problem = p = problem
        self.options = o = options or ArcLengthOptions()
        self.comm = p.comm
        self.probes = {k: (int(n), component_index(c)) for k, (n, c) in (probes or {}).items()}
        self.observe = observe
        self.log_file = log_file
        self.records: list[ArcLengthRecord] = []
        self.log: list[dict] = []
        self.counters = {"steps": 0, "iterations": 0, "factorizations": 0, "solves": 0, "cuts": 0,
                         "residuals": 0}
        self.stop_reason = ""
        s = p.system
        self._n = s.num_owned_dofs
        # --- proportional load p and base load f0 (owned rows, zero on prescribed rows)
        f0 = p.external_force(0.0)
        f1 = p.external_force(1.0)
        pv = f1 - f0
        scale = self.comm.allreduce(float(np.max(np.abs(np.concatenate([f0, f1, [0.0]])))), op=MPI.MAX)
        for lam in (-1.5, 0.5, 3.0, p.lam):
            dev = float(np.max(np.abs(p.external_force(lam) - f0 - lam * pv), initial=0.0))
            dev = self.comm.allreduce(dev, op=MPI.MAX)
            if dev > 1e-10 * max(scale, 1e-300):
                raise InputError("arc length needs loads proportional to the load parameter "
                                 "(f(lam) = f(0) + lam (f(1) - f(0)))", field="loads",
                                 value=f"deviation {dev:.3g} uN")
        pv[p.constrained] = 0.0
        pnorm = self.comm.allreduce(float(np.max(np.abs(pv), initial=0.0)), op=MPI.MAX)
        if pnorm == 0.0:
            raise InputError("the load pattern f(1) - f(0) is zero on the free dofs", field="loads",
                             value=0.0)
        self.p = p.x.duplicate()
        self.p.array_w[:] = pv
        # --- D scaling: 1 on free displacement dofs, l^2 on free rotation dofs, 0 on prescribed
        ell = o.rotation_length if o.rotation_length is not None else p.length_scale
        self.rotation_length = float(ell)
        self.D = p.x.duplicate()
        darr = np.zeros(self._n)
        n_free = self.comm.allreduce(len(p.free_force) + len(p.free_moment), op=MPI.SUM)
        darr[p.free_force] = 1.0 / max(n_free, 1)
        darr[p.free_moment] = self.rotation_length**2 / max(n_free, 1)
        self.D.array_w[:] = darr
        # --- work vectors and the direct solver
        self.x_n = p.x.duplicate()
        self.dx = p.x.duplicate()
        self.dx_prev: PETSc.Vec | None = None
        self.dlam_prev: float | None = None
        self.duR = p.x.duplicate()
        self.dup = p.x.duplicate()
        self.t = p.x.duplicate()
        self.rhs = p.x.duplicate()
        self.tmp = p.x.duplicate()
        self.held = np.zeros(0)
        self.prefix = unique_prefix("ffarclength")
        configure_direct_solver(self.prefix, o.linear_solver)
        # an own matrix: callbacks (e.g. an inertia check) may reassemble problem.A
        self.A = p.A.duplicate()
        self.ksp = prefixed_ksp(self.comm, self.prefix, self.A)
        self.ksp.setErrorIfNotConverged(False)
        self.load_weight = 0.0  # psi^2 c^2 |p|^2 (um^2), set at the start
        self.ds: float | None = None
        self.arc_length = 0.0
        self._step_factorizations = 0
        self._tangent_factored = False

    # ------------------------------------------------------------ utilities
    def _ddot(self, a: PETSc.Vec, b: PETSc.Vec) -> float:
        """D-scaled inner product (um^2), over all ranks."""
        return self._ddots((a, b))[0]

    def _ddots(self, *pairs: tuple[PETSc.Vec, PETSc.Vec]) -> list[float]:
        """Several D-scaled inner products with one reduction over the ranks."""
        d = self.D.array_r
        local = np.array([float(np.dot(d * a.array_r, b.array_r)) for a, b in pairs])
        return list(self.comm.allreduce(local, op=MPI.SUM))

    def _max_rotation(self, v: PETSc.Vec) -> float:
        return self.problem.layout.largest_nodal(v.array_r, "rotation")

    def _log(self, **entry) -> None:  # noqa: ANN003
        self.log.append(entry)
        if self.log_file is not None and self.comm.rank == 0:
            with open(self.log_file, "a") as fh:
                fh.write(json.dumps(entry) + "\n")

    def tolerances(self) -> tuple[float, float]:
        """Current (force, moment) tolerances (uN, uN um), as in the Newton solver."""
        return self.problem.tolerances(self.options.rtol, self.options.atol)

    def _residual(self, lam: float) -> float:
        """R(x, lam) into problem.b (prescribed rows: x - held); returns the scaled residual."""
        p = self.problem
        p.set_load(lam)
        p.residual(p.x, p.b)
        c = p.constrained
        arr = p.b.array_w
        arr[c] = p.x.array_r[c] - self.held
        self.counters["residuals"] += 1
        fn, mn = p.residual_norms(p.b)
        tf, tm = self.tolerances()
        self._norms = (fn, mn)
        return max(fn / tf, mn / tm)

    def _factor(self) -> None:
        """Assemble and factorise K at problem.x."""
        p = self.problem
        self._tangent_factored = False
        p.jacobian(p.x, self.A)
        self.ksp.setOperators(self.A)
        try:
            self.ksp.setUp()
        except PETSc.Error as exc:  # e.g. a zero pivot exactly at a singular point
            raise _StepFailed("linear_solver", 0) from exc
        if self.ksp.getPC().getFailedReason() not in (0, None):
            raise _StepFailed("linear_solver", 0)
        self.counters["factorizations"] += 1
        self._step_factorizations += 1

    def _solve(self, b: PETSc.Vec, x: PETSc.Vec) -> None:
        try:
            self.ksp.solve(b, x)
        except PETSc.Error as exc:
            raise _StepFailed("linear_solver", 0) from exc
        self.counters["solves"] += 1
        if self.ksp.getConvergedReason() < 0:
            raise _StepFailed("linear_solver", 0)
        if not np.isfinite(x.norm()):
            raise _StepFailed("nan", 0)

    def _values(self) -> dict[str, float]:
        p = self.problem
        s = p.system
        out: dict[str, float] = {}
        if self.probes:
            nodes = np.array([n for n, _ in self.probes.values()], dtype=np.int64)
            vals = s.nodal_values(nodes)
            need_rot = s.has_rotations and any(c >= 3 for _, c in self.probes.values())
            rots = s.total_rotation(nodes) if need_rot else None
            for i, (name, (_, c)) in enumerate(self.probes.items()):
                out[name] = float(vals[i, c]) if c < 3 else float(rots[i, c - 3])
        if self.observe is not None:
            out.update({k: float(v) for k, v in self.observe(p).items()})
        return out

    def _record(self, kind: str, lam: float, dlam: float, ds: float, iterations: int, cuts: int, t: float
                ) -> ArcLengthRecord:
        rec = ArcLengthRecord(len(self.records), lam, dlam, ds, self.arc_length, iterations, cuts,
                              self._step_factorizations, self._norms[0], self._norms[1], t, kind,
                              self._values())
        self.records.append(rec)
        self._step_factorizations = 0
        return rec

    # --------------------------------------------------------------- solves
    def _fixed_load_newton(self, lam: float) -> int:
        """Load-controlled Newton at ``lam`` from problem.x; returns the iterations."""
        o = self.options
        first = None
        for it in range(o.max_iterations + 1):
            scaled = self._residual(lam)
            if not np.isfinite(scaled):
                raise _StepFailed("nan", it)
            if scaled <= 1.0:
                return it
            first = scaled if first is None else first
            if it == o.max_iterations:
                raise _StepFailed("max_iterations", it)
            if scaled > o.divergence_factor * max(first, 1.0):
                raise _StepFailed("diverged", it)
            self._factor()
            self.problem.b.copy(self.rhs)
            self.rhs.scale(-1.0)
            self._solve(self.rhs, self.duR)
            if o.max_rotation_correction and self._max_rotation(self.duR) > o.max_rotation_correction:
                raise _StepFailed("rotation", it + 1)
            self.problem.x.axpy(1.0, self.duR)
        raise _StepFailed("max_iterations", o.max_iterations)  # pragma: no cover

    def _tangent(self) -> float:
        """Factorise K at the converged state problem.x and solve K t = p into ``t``.

        Returns:
            ||t||_D^2 (um^2 per unit load factor squared).
        """
        self._factor()
        self._solve(self.p, self.t)
        self._tangent_factored = True
        return self._ddot(self.t, self.t)

    def _arc_step(self, lam_n: float, ds: float) -> tuple[float, int]:
        """One arc-length step of length ds from the converged (x_n, lam_n) (already in problem.x).

        Uses the tangent in ``t`` (from :meth:`_tangent`). Returns (dlam, iterations);
        problem.x holds the converged state.
        """
        o = self.options
        p = self.problem
        w = self.load_weight
        tt = self._ddot(self.t, self.t)
        sign = o.direction if self.dx_prev is None else \
            (1.0 if self._ddot(self.dx_prev, self.t) + w * self.dlam_prev >= 0 else -1.0)
        dlam = sign * ds / math.sqrt(tt + w)
        # predictor
        self.t.copy(self.dx)
        self.dx.scale(dlam)
        self.x_n.copy(p.x)
        p.x.axpy(1.0, self.dx)
        dlam_pred = dlam
        first = None
        for it in range(o.max_iterations + 1):
            scaled = self._residual(lam_n + dlam)
            if not np.isfinite(scaled):
                raise _StepFailed("nan", it)
            if scaled <= 1.0 and it > 0:
                # the corrector may end on the other intersection of the constraint with
                # the path (behind the start): it must not point against the predictor
                if dlam_pred * (self._ddot(self.dx, self.t) + w * dlam) < 0.0:
                    raise _StepFailed("reversal", it)
                return dlam, it
            first = scaled if first is None else first
            if it == o.max_iterations:
                raise _StepFailed("max_iterations", it)
            if scaled > o.divergence_factor * max(first, 1.0):
                raise _StepFailed("diverged", it)
            p.b.copy(self.rhs)
            self.rhs.scale(-1.0)
            if it == 0 and o.reuse_tangent and self._tangent_factored:
                # first correction with the factorised tangent of the converged point
                self._solve(self.rhs, self.duR)
                self.t.copy(self.dup)
            else:
                self._factor()
                self._solve(self.rhs, self.duR)
                self._solve(self.p, self.dup)
            # a = dx + duR
            self.dx.copy(self.rhs)
            self.rhs.axpy(1.0, self.duR)
            d_pp, d_pa, d_px, d_ax, d_aa, d_xx, d_xr = self._ddots(
                (self.dup, self.dup), (self.dup, self.rhs), (self.dup, self.dx), (self.rhs, self.dx),
                (self.rhs, self.rhs), (self.dx, self.dx), (self.dx, self.duR))
            dlam_lin = None
            if o.method == "crisfield":
                qa = d_pp + w
                qb = 2.0 * (d_pa + w * dlam)
                qc = d_aa + w * dlam**2 - ds**2
                disc = qb * qb - 4.0 * qa * qc
                if disc >= 0.0 and qa > 0.0:
                    sq = math.sqrt(disc)
                    roots = ((-qb + sq) / (2 * qa), (-qb - sq) / (2 * qa))
                    # the root whose new increment makes the smaller angle with the current one
                    cos = [d_ax + r * d_px + w * (dlam + r) * dlam for r in roots]
                    delta = roots[0] if cos[0] >= cos[1] else roots[1]
                else:
                    dlam_lin = True
            if o.method == "riks" or dlam_lin:
                g = 0.5 * (d_xx + w * dlam**2 - ds**2)
                den = d_px + w * dlam
                if den == 0.0:
                    raise _StepFailed("constraint", it + 1)
                delta = -(g + d_xr) / den
            # dx_new = a + delta dup
            self.rhs.axpy(delta, self.dup)
            self.rhs.copy(self.tmp)
            self.tmp.axpy(-1.0, self.dx)  # the correction
            if o.max_rotation_correction and self._max_rotation(self.tmp) > o.max_rotation_correction:
                raise _StepFailed("rotation", it + 1)
            self.rhs.copy(self.dx)
            dlam += delta
            self.x_n.copy(p.x)
            p.x.axpy(1.0, self.dx)
        raise _StepFailed("max_iterations", o.max_iterations)  # pragma: no cover

    # ------------------------------------------------------------------ run
    def _start(self) -> None:
        p = self.problem
        o = self.options
        t0 = time.perf_counter()
        p.to_vec(p.x)
        self.held = p.x.array_r[p.constrained].copy()
        try:
            it = self._fixed_load_newton(p.lam)
            tt = self._tangent()
        except _StepFailed as exc:
            raise ConvergenceError(f"arc length: the starting state at load {p.lam:.6g} is not in "
                                   f"equilibrium and Newton failed ({exc.reason})", step=0,
                                   load=p.lam) from None
        self.counters["iterations"] += it
        # psi^2 c^2 |p|^2 with c = |t0|_D / |p|: the load term is psi^2 dlam^2 |t0|_D^2
        self.load_weight = o.psi**2 * tt
        if o.initial_ds is not None:
            self.ds = o.initial_ds
        else:
            self.ds = abs(o.initial_dlam) * math.sqrt(tt + self.load_weight)
        if not (self.ds > 0 and math.isfinite(self.ds)):
            raise InputError("first arc length must be positive", field="initial_ds", value=self.ds)
        self._ds0 = self.ds
        self._record("start", p.lam, 0.0, 0.0, it, 0, time.perf_counter() - t0)

    def _land(self, lam_n: float, lam_new: float, target: float, t0: float, cuts: int) -> bool:
        """From the converged step (x_n, lam_n) -> (x, lam_new) crossing target: solve at target."""
        p = self.problem
        crossed = snapshot(p)
        frac = (target - lam_n) / (lam_new - lam_n)
        # predictor: linear interpolation of the step
        p.x.copy(self.tmp)
        self.tmp.axpy(-1.0, self.x_n)  # increment of the step
        self.x_n.copy(p.x)
        p.x.axpy(frac, self.tmp)
        try:
            it = self._fixed_load_newton(target)
        except _StepFailed as exc:
            self._log(step=self.counters["steps"], kind="landing", lam_from=lam_n, lam_to=target,
                      converged=False, reason=exc.reason, iterations=exc.iterations)
            restore(p, crossed)
            p.to_vec(p.x)
            self._residual(lam_new)
            return False
        self.counters["iterations"] += it
        self._log(step=self.counters["steps"], kind="landing", lam_from=lam_n, lam_to=target, converged=True,
                  reason="converged", iterations=it)
        self._residual(target)
        self._record("landing", target, target - lam_n, 0.0, it, cuts, time.perf_counter() - t0)
        return True

    def run(self, stop: Callable[[ArcLengthRecord], bool] | None = None, target_load: float | None = None
            ) -> list[ArcLengthRecord]:
        """Follow the path from the problem's current state until a stop criterion.

        ``run`` may be called again to continue (e.g. with the next target load); the
        records accumulate.

        Args:
            stop: Optional ``f(record) -> bool``, called (on every rank, with identical
                records) after every converged step; True stops.
            target_load: Overrides ``options.target_load`` (and replaces it).

        Returns:
            The records (also in :attr:`records`); the problem holds the last one. The
            reason for stopping is :attr:`stop_reason` (``target_load``, ``target_crossed``
            when landing failed and the first point beyond the target was kept,
            ``max_arc_length``, ``max_steps`` or ``callback``).

        Raises:
            ConvergenceError: If a step fails at the smallest arc length.
        """
        o = self.options
        p = self.problem
        if target_load is not None:
            o.target_load = float(target_load)
        if not self.records:
            self._start()
        else:  # continuing: the state may have been landed or rebased since the last tangent
            p.to_vec(p.x)
            try:
                self._residual(p.lam)
                self._tangent()
            except _StepFailed as exc:
                raise ConvergenceError(f"arc length: singular tangent at load {p.lam:.6g} ({exc.reason})",
                                       step=self.counters["steps"], load=p.lam) from None
        self.stop_reason = ""
        min_ds = o.min_ds if o.min_ds is not None else 1e-6 * self._ds0
        while True:
            if self.counters["steps"] >= o.max_steps:
                self.stop_reason = "max_steps"
                break
            if o.max_arc_length is not None and self.arc_length >= o.max_arc_length * (1 - 1e-12):
                self.stop_reason = "max_arc_length"
                break
            start = snapshot(p)
            p.to_vec(p.x)
            p.x.copy(self.x_n)
            lam_n = p.lam
            t0 = time.perf_counter()
            cuts = 0
            ds = float(self.ds)
            if o.max_ds is not None:
                ds = min(ds, o.max_ds)
            if o.max_arc_length is not None:
                ds = min(ds, o.max_arc_length - self.arc_length)
            tt = self._ddot(self.t, self.t)
            trot = self._max_rotation(self.t) if o.max_rotation_step else 0.0
            while True:
                it = 0
                try:
                    if cuts:
                        restore(p, start)
                        p.to_vec(p.x)
                    # shorten the predictor: load-increment and rotation limits
                    dl = ds / math.sqrt(tt + self.load_weight)
                    if o.max_dlam is not None and dl > o.max_dlam:
                        ds *= o.max_dlam / dl
                        dl = o.max_dlam
                    if o.max_rotation_step and dl * trot > o.max_rotation_step:
                        ds *= o.max_rotation_step / (dl * trot)
                    dlam, it = self._arc_step(lam_n, ds)
                    # a converged increment pointing back along the path is the wrong branch point
                    if self.dx_prev is not None:
                        cos = (self._ddot(self.dx, self.dx_prev) + self.load_weight * dlam * self.dlam_prev)
                        if cos < 0.0:
                            raise _StepFailed("reversal", it)
                    ok = True
                except _StepFailed as exc:
                    ok = False
                    reason, it = exc.reason, exc.iterations
                self.counters["iterations"] += it
                self._log(step=self.counters["steps"], kind="arc", lam_from=lam_n, ds=ds, converged=ok,
                          reason="converged" if ok else reason, iterations=it,
                          lam_to=(lam_n + dlam) if ok else None)
                if ok:
                    break
                cuts += 1
                self.counters["cuts"] += 1
                if ds * o.cut < min_ds or cuts > o.max_cuts:
                    restore(p, start)
                    p.to_vec(p.x)
                    self._residual(lam_n)
                    raise ConvergenceError(
                        f"arc length: no convergence for step {self.counters['steps'] + 1} from load "
                        f"{lam_n:.6g} (last outcome: {reason}, arc length {ds:.3g} um after {cuts} cuts); "
                        f"the problem is in its last converged state", step=self.counters["steps"] + 1,
                        load=lam_n)
                ds *= o.cut
            # converged step
            lam_new = lam_n + dlam
            if self.dx_prev is None:
                self.dx_prev = self.dx.duplicate()
            self.dx.copy(self.dx_prev)
            self.dlam_prev = dlam
            self.counters["steps"] += 1
            arc_n = self.arc_length
            self.arc_length += ds
            p.from_vec(p.x)
            s = p.system
            target = o.target_load
            crossing = (target is not None and (lam_n - target) * (lam_new - target) <= 0
                        and lam_new != lam_n and lam_n != target)
            if crossing:
                self.arc_length = arc_n + ds * (target - lam_n) / (lam_new - lam_n)
                if self._land(lam_n, lam_new, target, t0, cuts):
                    self.stop_reason = "target_load"
                else:
                    self.arc_length = arc_n + ds
                    self._record("arc", lam_new, dlam, ds, it, cuts, time.perf_counter() - t0)
                    self.stop_reason = "target_crossed"
                if s.needs_rebase():
                    s.rebase()
                p.to_vec(p.x)
                break
            rec = self._record("arc", lam_new, dlam, ds, it, cuts, time.perf_counter() - t0)
            rebased = s.needs_rebase()
            if rebased:
                s.rebase()
                p.to_vec(p.x)
            # next arc length
            if it <= o.easy_iterations and cuts == 0:
                self.ds = ds * o.grow
            else:
                self.ds = ds
            if o.max_ds is not None:
                self.ds = min(self.ds, o.max_ds)
            if stop is not None and stop(rec):
                self.stop_reason = "callback"
                break
            if not (o.fresh_tangent or rebased):
                # tangent of the last corrector iterate (its factorisation is current)
                self.dup.copy(self.t)
                self._tangent_factored = True
                continue
            try:
                self._tangent()
            except _StepFailed:
                # K is (numerically) singular at the converged point: predict along the
                # previous increment instead
                self.dx.copy(self.t)
                self.t.scale(1.0 / dlam if dlam else 1.0)
        # leave problem.b / reactions consistent with the final state
        p.to_vec(p.x)
        self._residual(p.lam)
        return self.records

    def close(self) -> None:
        """Free the PETSc objects."""
        for v in (self.p, self.D, self.x_n, self.dx, self.duR, self.dup, self.t, self.rhs, self.tmp,
                  self.dx_prev):
            if v is not None:
                v.destroy()
        self.ksp.destroy()
        self.A.destroy()


def limit_points(records: Sequence[ArcLengthRecord]) -> list[dict[str, float]]:
    """Load extrema along a recorded path (limit points), refined by a parabola.

    A limit point is where the load increment changes sign between consecutive arc-length
    steps. The load is fitted as a parabola of the accumulated arc length through the
    three records around the extremum.

    Returns:
        One dict per limit point: ``lam`` (fitted extremum), ``arc_length`` (where),
        ``index`` (record with the extreme load), ``kind`` (``max`` or ``min``).
    """
    recs = [r for r in records if r.kind in ("arc", "start")]
    out = []
    for i in range(1, len(recs) - 1):
        a, b, c = recs[i - 1], recs[i], recs[i + 1]
        d1, d2 = b.lam - a.lam, c.lam - b.lam
        if d1 * d2 < 0:
            s = np.array([a.arc_length, b.arc_length, c.arc_length])
            lam = np.array([a.lam, b.lam, c.lam])
            coef = np.polyfit(s - s[1], lam, 2)
            if coef[0] != 0:
                s_ext = -coef[1] / (2 * coef[0])
                lam_ext = float(np.polyval(coef, s_ext))
            else:  # pragma: no cover
                s_ext, lam_ext = 0.0, float(b.lam)
            out.append({"lam": lam_ext, "arc_length": float(s_ext + s[1]), "index": b.step,
                        "kind": "max" if d1 > 0 else "min"})
    return out
