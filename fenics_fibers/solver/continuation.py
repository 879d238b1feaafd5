r"""Load continuation with adaptive steps, predictor, cycle detection and fallback.

The load parameter :math:`\lambda` (a prescribed displacement or a load factor) goes
from its current value through a list of *record* values; the engine chooses its own
steps in between:

* step size: grow by ``grow`` after a step that took at most ``easy_iterations``
  Newton iterations, cut by ``cut`` after a failure, never below ``min_step``; steps
  land exactly on the record values;
* predictor: secant extrapolation of the last smooth increment, or after a fallback
  (where that increment is stale) the tangent rate at the state the fallback reached;
* when Newton stagnates or 2-cycles (its residual goes back and forth: the branch ends
  at a fold, the typical local snap-through of a stretched network) the step is cut at
  most ``cycle_cuts`` times, then the energy-descent fallback
  (:func:`~fenics_fibers.solver.minimize.energy_descent`) marches from the last
  converged state, with the new load, down to a stable equilibrium, and Newton polishes
  it; the same happens when the step reaches ``min_step``;
* every attempt is logged (a list of dicts, also written as JSON lines if a log file
  is given): load, step, method, iterations, residuals, outcome;
* a record value is only reported after a converged (and polished) solve; if every
  method fails, :class:`~fenics_fibers.errors.ConvergenceError` names the step and the
  load, and the problem is left in its last converged state.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from fenics_fibers.errors import ConvergenceError, MechanismError
from fenics_fibers.solver.options import ContinuationOptions  # noqa: F401  (defined there, re-exported)
from fenics_fibers.problem import Constraint, StaticProblem
from fenics_fibers.solver.minimize import DescentOptions, energy_descent
from fenics_fibers.solver.newton import NewtonOptions, NewtonSolver
from fenics_fibers.solver.state import restore, snapshot
from fenics_fibers.solver.tangent import Tangent

_log = logging.getLogger("fenics_fibers.solver")

__all__ = ["ContinuationOptions", "Continuation", "StepRecord", "SnapEvent"]


@dataclass
class StepRecord:
    """One attempted step (an entry of the machine-readable log)."""

    step: int
    lam_from: float
    lam_to: float
    method: str
    converged: bool
    iterations: int
    reason: str
    residual_force: float
    residual_moment: float
    time: float
    factorizations: int = 0
    energy_before: float | None = None
    energy_after: float | None = None


@dataclass
class SnapEvent:
    """A state reached by the fallback: where it happened and the energy released."""

    lam_from: float
    lam_to: float
    energy_released: float
    iterations: int
    method: str


@dataclass
class Continuation:
    """Drives a :class:`StaticProblem` along its load parameter.

    Args:
        problem: The problem (in a converged state at its current load).
        newton: Newton options.
        options: Continuation options.
        descent: Fallback options.
        log_file: Optional JSON-lines file to append every step to.
        work_of: Optional function returning the generalised force conjugate to the load
            parameter (uN um per unit of load parameter) at the last residual; with it the
            energy released by a snap is U_start + boundary work - U_end (displacement
            control), without it the drop of the total potential (load control).
    """

    problem: StaticProblem
    newton: NewtonOptions = field(default_factory=NewtonOptions)
    options: ContinuationOptions = field(default_factory=ContinuationOptions)
    descent: DescentOptions = field(default_factory=DescentOptions)
    log_file: str | Path | None = None
    work_of: Callable[[], float] | None = None

    def __post_init__(self) -> None:
        self.solver = NewtonSolver(self.problem, self.newton)
        self.log: list[StepRecord] = []
        self.snaps: list[SnapEvent] = []
        self.step = self.options.initial_step
        self._last_increment: np.ndarray | None = None
        self._last_dlam: float | None = None
        self.counters = {"steps": 0, "newton_iterations": 0, "fallbacks": 0, "factorizations": 0}
        self._last_reason = ""
        self._cascade: tuple[int, float, float] = (0, 0.0, 0.0)
        self._last_iterations = 0
        self._rate: np.ndarray | None = None
        self._stale = False  # predictor "tangent": the next step needs a fresh rate
        self.last_negative_eigenvalues = -1

    # --------------------------------------------------------------- logging
    def _record(self, rec: StepRecord) -> None:
        self.log.append(rec)
        if self.problem.comm.rank == 0:
            _log.debug(f"step {rec.step}: {rec.lam_from:.6g} -> {rec.lam_to:.6g} {rec.method} "
                       f"{'converged' if rec.converged else 'failed'} in {rec.iterations} iterations, "
                       f"{rec.factorizations} factorisations, {rec.time:.2f} s ({rec.reason})")
            if self.log_file is not None:
                with open(self.log_file, "a") as fh:
                    fh.write(json.dumps(asdict(rec)) + "\n")

    # ------------------------------------------------------------------- core
    def set_rate(self, rate: np.ndarray | None) -> None:
        """Give the state rate dx/dlam at the current state (for example from
        :meth:`~fenics_fibers.solver.tangent.Tangent.load_rate`): the next step then starts
        from the tangent predictor x + dlam * rate instead of the secant one."""
        self._rate = None if rate is None else np.asarray(rate).copy()

    def _refresh_rate(self) -> None:
        """Predictor ``tangent``: the rate dx/dlam at the current (converged) state, if the
        secant increment is stale (after a fallback or a rebase)."""
        if self.options.predictor != "tangent" or not self._stale or self._rate is not None:
            return
        start = snapshot(self.problem)
        solver = self.newton.linear_solver if self.newton.linear_solver in ("mumps", "superlu_dist") else "mumps"
        tan = Tangent(self.problem, solver)
        try:
            self._rate = tan.load_rate()[0]
        except MechanismError:  # a singular tangent: no rate, the step goes on without
            self._rate = None
        finally:
            tan.destroy()
            restore(self.problem, start)
        self.counters["factorizations"] += 1
        self._stale = False

    def _predict(self, dlam: float) -> None:
        if self.options.predictor == "none":
            return
        self._refresh_rate()
        s = self.problem.system
        if self._rate is not None:
            s.w.x.array[:] += dlam * self._rate
        elif self._last_increment is not None and self._last_dlam:
            s.w.x.array[:] += (dlam / self._last_dlam) * self._last_increment
        else:
            return
        s.w.x.scatter_forward()

    def _newton(self, lam_from: float, lam_to: float, tight: bool = False) -> bool:
        """Newton at ``lam_to``; ``tight`` polishes a converged state (best effort).

        A polish asks for tolerances ``polish`` times tighter. It may stop at round-off
        before reaching them; then the state it ends in is kept if it still passes the
        normal tolerances, else the converged state it started from is restored. A
        polish therefore never turns a converged state into a failure.
        """
        p = self.problem
        p.set_load(lam_to)
        if tight:
            o = self.solver.options
            saved = (o.rtol, o.atol)
            o.rtol, o.atol = o.rtol * self.options.polish, o.atol * self.options.polish
            before = snapshot(p)
        try:
            res = self.solver.solve()
        finally:
            if tight:
                o.rtol, o.atol = saved
        if tight and not res.converged:
            fn, mn = p.residual_norms(p.b)
            tf, tm = self.solver.tolerances()
            if not (fn <= tf and mn <= tm):
                restore(p, before)
                p.to_vec(p.x)
                p.residual(p.x, p.b)
                fn, mn = p.residual_norms(p.b)
            res.converged = fn <= tf and mn <= tm
            res.reason = "converged_roundoff" if res.converged else res.reason
        self.counters["newton_iterations"] += res.iterations
        self.counters["factorizations"] += res.factorizations
        self._record(StepRecord(self.counters["steps"], lam_from, lam_to, "polish" if tight else "newton",
                                res.converged, res.iterations, res.reason, res.residual[0], res.residual[1],
                                res.time, res.factorizations))
        self._last_reason = res.reason
        self._last_iterations = res.iterations
        if not res.converged and not tight and self.options.local_hops > 0:
            self._failure_residual = self._node_residual()
        return res.converged

    def _node_residual(self) -> np.ndarray:
        """Scaled residual per node of the structure at the current iterate (on every rank)."""
        p = self.problem
        s = p.system
        arr = p.b.array_r
        tf, tm = self.solver.tolerances()
        vd = p.layout.node_dofs
        n = s.num_owned_dofs
        free = ~p.constrained
        f = np.where(free[vd[:, :3]], np.abs(arr[vd[:, :3]]), 0.0).max(axis=1) / tf
        m = np.where(free[vd[:, 3:]], np.abs(arr[vd[:, 3:]]), 0.0).max(axis=1) / tm if n else 0.0
        return p.layout.per_node(np.maximum(f, m))

    def _local_region(self, residual: np.ndarray) -> np.ndarray | None:
        """Nodes of the out-of-equilibrium region (network numbering), or None if not local."""
        layout = self.problem.layout
        if not np.isfinite(residual).all() or residual.max() <= 0:
            return None
        inside = layout.neighbourhood(residual >= 0.1 * residual.max(), self.options.local_hops)
        if inside.sum() > self.options.local_fraction * layout.num_nodes:
            return None
        return np.nonzero(inside)[0]

    def _local_relaxation(self, lam_from: float, lam_to: float, start) -> bool:  # noqa: ANN001
        """Relax the snapping region with the rest held, then Newton on the whole problem."""
        residual = getattr(self, "_failure_residual", None)
        if residual is None or self.options.local_hops <= 0:
            return False
        region = self._local_region(residual)
        if region is None:
            return False
        p = self.problem
        outside = np.setdiff1d(np.arange(p.layout.num_nodes), region)
        restore(p, start)
        p.set_load(lam_to)
        self._predict(lam_to - lam_from)
        local = StaticProblem(p.system, list(p.constraints) + [
            Constraint("frozen", list(range(6)), 0.0, nodes=outside, hold=True)], list(p.loads))
        local.set_load(lam_to)
        res = energy_descent(local, self.descent, self.newton, tolerances=self.solver.tolerances)
        self.counters["factorizations"] += res.factorizations
        fn, mn = local.residual_norms(local.b)
        self._record(StepRecord(self.counters["steps"], lam_from, lam_to, f"local descent ({len(region)} nodes)",
                                res.converged, res.iterations, res.reason, fn, mn, res.time, res.factorizations,
                                res.energy_start, res.energy_end))
        del local
        if not res.converged:
            return False
        return self._newton(lam_from, lam_to)  # Newton from the relaxed state itself

    def _energy_of(self, state) -> tuple[float, float]:  # noqa: ANN001
        """(internal energy, conjugate force) of a snapshot, restoring the current state."""
        p = self.problem
        now = snapshot(p)
        restore(p, state)
        p.to_vec(p.x)
        p.residual(p.x, p.b)
        out = (p.system.total_energy(), self.work_of() if self.work_of else 0.0, p.potential_energy())
        restore(p, now)
        return out

    def _snap_from(self, start, before, lam_from: float, lam_to: float, method: str) -> None:  # noqa: ANN001
        """Record a snap event from the energies before (see :meth:`_energy_of`) and now."""
        p = self.problem
        u_start, q_start, pi_start = before
        if self.work_of:
            released = u_start + 0.5 * (q_start + self.work_of()) * (lam_to - lam_from) - p.system.total_energy()
        else:
            released = pi_start - p.potential_energy()
        self.snaps.append(SnapEvent(lam_from, lam_to, released, 0, method))

    def _descend(self, lam_from: float, lam_to: float, label: str):  # noqa: ANN202
        """Energy descent from the current state, logged as ``label``.

        A stagnating ``inertia`` descent (a long slide along a floppy mode, where the
        shifted Newton steps only find round-off decreases) hands over to
        Levenberg-Marquardt, which goes on from the lower-energy state it reached
        (measured on the paper network, z = 3.7, d = 300 nm at 45.9 % strain: inertia
        stuck for 400 iterations, LM converged in 117; docs/solver.md).

        Returns:
            The descent result (iterations of both stages) and the method name.
        """
        p = self.problem
        res = energy_descent(p, self.descent, self.newton, tolerances=self.solver.tolerances)
        self._rebased(res)
        self.counters["factorizations"] += res.factorizations
        fn, mn = p.residual_norms(p.b)
        self._record(StepRecord(self.counters["steps"], lam_from, lam_to, label, res.converged, res.iterations,
                                res.reason, fn, mn, res.time, res.factorizations, res.energy_start, res.energy_end))
        hand = self.descent.handover
        if res.converged or self.descent.method != "inertia" or hand == "none" or res.reason not in (
                "stagnation", "max_iterations", "line_search"):
            return res, "descent"
        stage = replace(self.descent, method=hand)
        if self.descent.handover_iterations is not None:
            stage = replace(stage, max_iterations=self.descent.handover_iterations)
        lm = energy_descent(p, stage, self.newton, tolerances=self.solver.tolerances)
        self._rebased(lm)
        self.counters["factorizations"] += lm.factorizations
        fn, mn = p.residual_norms(p.b)
        self._record(StepRecord(self.counters["steps"], lam_from, lam_to, f"{label} ({hand})", lm.converged,
                                lm.iterations, lm.reason, fn, mn, lm.time, lm.factorizations, lm.energy_start,
                                lm.energy_end))
        # energies in the terms of the first stage's starting base (each stage adds back its own rebases)
        return replace(lm, iterations=res.iterations + lm.iterations, energy_start=res.energy_start,
                       energy_end=lm.energy_end + (res.energy_end - lm.energy_start)), f"descent + {hand}"

    def _rescue(self, lam_from: float, lam_to: float) -> bool:
        """Newton from the end of a descent that stopped just above the tolerance (see
        ``ContinuationOptions.rescue``); True if it converged to a stable state."""
        p = self.problem
        if not self.options.rescue:
            return False
        fn, mn = p.residual_norms(p.b)
        tf, tm = self.solver.tolerances()
        if not max(fn / tf, mn / tm) <= self.options.rescue:
            return False
        if not self._newton(lam_from, lam_to):
            return False
        from fenics_fibers.solver.minimize import negative_eigenvalue_count

        t0 = time.perf_counter()
        neg = negative_eigenvalue_count(p)
        self.counters["factorizations"] += 1
        fn, mn = p.residual_norms(p.b)
        self._record(StepRecord(self.counters["steps"], lam_from, lam_to, "rescue check", neg == 0, 0,
                                "stable" if neg == 0 else f"{neg} negative eigenvalues", fn, mn,
                                time.perf_counter() - t0, 1))
        return neg == 0

    def _rebased(self, res) -> None:  # noqa: ANN001
        """Forget the predictors after a descent that moved the rotation base (their
        rotation parts refer to the old base)."""
        if res.rebases:
            self._last_increment = None
            self._rate = None

    def _fallback(self, lam_from: float, lam_to: float, start) -> bool:  # noqa: ANN001
        p = self.problem
        restore(p, start)
        p.to_vec(p.x)
        p.residual(p.x, p.b)  # reactions of the start state
        u_start = p.system.total_energy()
        q_start = self.work_of() if self.work_of else 0.0
        p.set_load(lam_to)
        pi_start = p.potential_energy()
        # start from the predicted state: the global response to the load step is then
        # already there and the descent only has to resolve the local snap
        self._predict(lam_to - lam_from)
        self.counters["fallbacks"] += 1
        res, snap_method = self._descend(lam_from, lam_to, "descent")
        if not res.converged and not self._rescue(lam_from, lam_to):
            return False
        ok = self._newton(lam_from, lam_to, tight=True)
        if ok:
            if self.work_of:  # displacement control: U_start + boundary work - U_end
                q_end = self.work_of()
                released = u_start + 0.5 * (q_start + q_end) * (lam_to - lam_from) - p.system.total_energy()
            else:  # load control: drop of the total potential at the new load
                released = pi_start - p.potential_energy()
            self.snaps.append(SnapEvent(lam_from, lam_to, released, res.iterations, snap_method))
        return ok

    def _ensure_stable(self, lam: float) -> None:
        """Inertia check at a converged state; descend off a saddle if needed."""
        from fenics_fibers.solver.minimize import negative_eigenvalue_count

        p = self.problem
        neg = negative_eigenvalue_count(p)
        self.counters["factorizations"] += 1
        self.last_negative_eigenvalues = neg
        if neg == 0:
            return
        start = snapshot(p)
        e0 = p.potential_energy()
        self.counters["fallbacks"] += 1
        res, method = self._descend(lam, lam, f"stability ({neg} negative eigenvalues)")
        if not (res.converged and self._newton(lam, lam, tight=True)):
            restore(p, start)
            raise ConvergenceError(f"the equilibrium at load {lam:.6g} is unstable ({neg} negative eigenvalues) and no "
                                   "stable state was found from it", step=self.counters["steps"], load=lam)
        # the descent ends only where the tangent is positive definite: the recorded state
        # is a local minimum (the count above was that of the saddle it started from)
        self.last_negative_eigenvalues = 0
        self.snaps.append(SnapEvent(lam, lam, e0 - p.potential_energy(), res.iterations,
                                    "stability" if method == "descent" else method.replace("descent", "stability")))

    def advance_to(self, target: float, on_step: Callable[[float], None] | None = None) -> None:
        """Advance the load parameter to ``target`` (converged and polished there).

        Raises:
            ConvergenceError: If no method reaches equilibrium for some step.
        """
        p = self.problem
        o = self.options
        lam = p.lam
        direction = 1.0 if target >= lam else -1.0
        fallbacks_here = 0
        cycle_cuts = 0  # cycle failures since the last fallback or 3 clean steps in a row
        slow_cuts = 0  # "slow" failures in a row (since the last accepted step)
        clean = 0
        # a cascade goes on across record points: its state is kept between calls
        # streak > 0 right after fallbacks (folds come in cascades, avalanches);
        # smooth_step: the last step Newton converged on without a fallback;
        # last_step: the last accepted step (a fallback's included)
        streak, smooth_step, last_step = self._cascade
        while direction * (target - lam) > 1e-14 * max(1.0, abs(target)):
            # rebase the rotations at the start of a step, never between a converged step
            # and its record: a rebase changes the discrete rotation interpolation, so the
            # state is re-equilibrated by the step's own Newton iterations
            if p.system.needs_rebase():
                p.system.rebase()
                self._last_increment = None  # rotation increments refer to the old base
                self._rate = None
                self._stale = True
            start = snapshot(p)
            step = min(self.step, o.max_step or np.inf, abs(target - lam))
            lam_to = target if abs(target - lam) - step <= 1e-12 * max(1.0, abs(target)) else lam + direction * step
            self._predict(lam_to - lam)
            ok = self._newton(lam, lam_to)
            if self._last_reason == "singular":
                restore(p, start)
                raise MechanismError(
                    f"the tangent stiffness is singular at load {lam:.6g}: the structure is a mechanism under "
                    "these supports (a free rigid-body motion or a floppy mode); add supports, or use a beam "
                    "model instead of truss", step=self.counters["steps"], load=lam)
            # in a cascade (right after a fallback, steps up to max_snap_step) a Newton that
            # only crawls ("slow": its steps damped by the rotation cap) at a step no larger
            # than twice the last accepted one is another fold
            cascade = streak > 0 and step <= (o.max_snap_step or np.inf) * (1 + 1e-9)
            method_cycle = self._last_reason in ("two_cycle", "stagnation") or (
                self._last_reason == "slow" and cascade and step <= 2.0 * last_step * (1 + 1e-9))
            snapped = False
            # a Newton that is "slow" at every step size is at a fold too
            slow_fold = (self._last_reason == "slow" and slow_cuts >= o.slow_cuts
                         and step <= (o.max_snap_step or np.inf) * (1 + 1e-9))
            # in a cascade of snaps, the next fold goes to the fallback at once
            if not ok and o.fallback == "descent" and (
                    (method_cycle and (cycle_cuts >= o.cycle_cuts or cascade)) or slow_fold
                    or step <= o.min_step * 1.0001):
                e_before = self._energy_of(start)
                ok = self._local_relaxation(lam, lam_to, start)
                if ok:
                    self.counters["fallbacks"] += 1
                    self._snap_from(start, e_before, lam, lam_to, "local descent")
                else:
                    ok = self._fallback(lam, lam_to, start)
                fallbacks_here += 1
                cycle_cuts = slow_cuts = 0
                snapped = ok
                if ok:
                    streak = 2
                    # the next step jumps further (a cascade is passed in fewer descents), but
                    # on the scale of the smooth steps before the snap, not of the request
                    self.step = min(max(self.step, step, smooth_step) * 2.0, o.max_step or np.inf,
                                    o.max_snap_step or np.inf)
                if not ok and fallbacks_here > o.max_fallbacks:
                    break
            if ok:
                # secant predictor: the increment of the last smooth step; a snap's jump is
                # not part of the path's slope (extrapolated, it would replay the jump,
                # scaled by the step ratio, into the next step's start)
                if not snapped:
                    self._last_increment = p.system.w.x.array - start.w
                    self._last_dlam = lam_to - lam
                    smooth_step = abs(lam_to - lam)
                self._rate = None
                self._stale = snapped
                last_step = abs(lam_to - lam)
                lam = lam_to
                self.counters["steps"] += 1
                clean += 1
                slow_cuts = 0
                if clean >= 3:  # crawling towards a fold with tiny steps does not reset the count
                    cycle_cuts = 0
                if self._last_reason == "converged" and self.log and self.log[-1].method == "newton":
                    streak = max(0, streak - 1)
                if self._last_iterations <= o.easy_iterations:
                    self.step = min(self.step * o.grow, o.max_step or np.inf)
                if on_step:
                    self._cascade = (streak, smooth_step, last_step)  # for a checkpoint taken here
                    on_step(lam)
                continue
            restore(p, start)
            clean = 0
            if method_cycle:
                cycle_cuts += 1
            if self._last_reason != "slow":
                slow_cuts = 0
            elif step <= (o.max_snap_step or np.inf) * (1 + 1e-9):
                slow_cuts += 1
            if step <= o.min_step * 1.0001:
                break
            self.step = max(step * o.cut, o.min_step)
            self._last_increment = None if self.options.predictor == "none" else self._last_increment
        else:
            self._cascade = (streak, smooth_step, last_step)
            # at the target: polish, then make sure the state is stable
            converged = snapshot(p)
            if not self._newton(lam, lam, tight=True):
                restore(p, converged)
                raise ConvergenceError(f"could not polish the state at load {lam:.6g}", step=self.counters["steps"],
                                       load=lam)
            if o.check_stability:
                self._ensure_stable(lam)
            return
        raise ConvergenceError(
            f"no method converged for the step from load {lam:.6g} to {lam_to:.6g} "
            f"(last Newton outcome: {self._last_reason}); the last converged state is load {lam:.6g}",
            step=self.counters["steps"], load=lam_to)

    def run(self, targets: Sequence[float], on_record: Callable[[float], None] | None = None,
            on_step: Callable[[float], None] | None = None) -> None:
        """Advance through every record value, calling ``on_record(lam)`` at each."""
        for t in targets:
            self.advance_to(float(t), on_step=on_step)
            if on_record:
                on_record(float(t))

    def close(self) -> None:
        """Free the PETSc objects of the Newton solver."""
        self.solver.destroy()

    def get_state(self) -> dict:
        """Step-control state (step size, predictor increment, counters) for checkpoints."""
        return {"step": self.step, "last_dlam": self._last_dlam, "counters": dict(self.counters),
                "last_increment": self._last_increment, "rate": self._rate, "cascade": list(self._cascade),
                "stale": self._stale}

    def set_state(self, state: dict) -> None:
        """Restore :meth:`get_state` output."""
        self.step = float(state["step"])
        self._last_dlam = state["last_dlam"]
        self.counters.update(state["counters"])
        self._last_increment = state["last_increment"]
        self._rate = state.get("rate")
        self._stale = bool(state.get("stale", False))
        streak, smooth, last = state.get("cascade", (0, 0.0, 0.0))
        self._cascade = (int(streak), float(smooth), float(last))

