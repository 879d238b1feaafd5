"""The energy descents on their own, and the continuation's rule for folds where Newton is
``slow`` at every step size.

Each descent starts from the straight beam under the full roll-up moment (one turn,
2 pi EI/L): it must slide through 2 pi of rotation to the exact circle, moving the
rotation base on the way. The quasi-Newton descent must also land on the frame's
inverted state past its limit load, which the arc-length method reaches independently.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from conftest import load_benchmark

from fenics_fibers._mpi import MPI
from fenics_fibers.problem import Constraint, NodalLoad, StaticProblem
from fenics_fibers.solver.continuation import Continuation, ContinuationOptions
from fenics_fibers.solver.minimize import DescentOptions, energy_descent, negative_eigenvalue_count
from fenics_fibers.solver.newton import NewtonOptions

H = load_benchmark("hard_cases", "fenics_fibers_hard_cases_d")

SELF = MPI.COMM_SELF


def _rollup_problem(turns: float, N: int = 20, r: float = 0.1):  # noqa: ANN202
    M0 = 2 * math.pi * H.Section(r).EI / H.LENGTH
    net, system = H._beam(N, r, H.P1P1, SELF, "auto", direction=(1.0, 0.0, 0.0))
    problem = StaticProblem(system, [Constraint("root", range(6)), Constraint("all", ["uz", "rx", "ry"])],
                            [NodalLoad("tip", moment=lambda lam: (0.0, 0.0, lam * M0))])
    problem.set_load(turns)
    problem.to_vec(problem.x)
    return net, system, problem


@pytest.mark.parametrize("method", ["inertia", "qn", "lm"])
def test_descent_slides_a_straight_beam_into_the_exact_circle(method):
    net, system, problem = _rollup_problem(1.0)
    res = energy_descent(problem, DescentOptions(method=method), NewtonOptions(**H.NEWTON))
    assert res.converged, res.reason
    assert res.rebases >= 1  # the tip turns by 2 pi: the base moved with the state
    assert res.energy_end < res.energy_start  # the drops within each base add up
    # the circle's bending energy M^2 L / (2 EI) = 2 pi^2 EI / L
    EI = H.Section(0.1).EI
    assert system.total_energy() == pytest.approx(2 * math.pi**2 * EI / H.LENGTH, rel=1e-8)
    tip = system.nodal_values(net.groups["tip"])[0]
    closure = np.linalg.norm(np.array([H.LENGTH, 0.0, 0.0]) + tip[:3]) / H.LENGTH
    assert closure < 1e-8  # exact: 0, the tip is back at the root
    # the descents stop once the residual passes Newton's test (checked here on its own)
    problem.residual(problem.x, problem.b)
    fn, mn = problem.residual_norms(problem.b)
    tf, tm = problem.tolerances(H.NEWTON["rtol"], H.NEWTON["atol"])
    assert max(fn / tf, mn / tm) <= 1.0
    th = system.total_rotation()[:, 2]
    rel = (np.diff(th) + math.pi) % (2 * math.pi) - math.pi
    # and that test is all that bounds where they land: the moment tolerance here is
    # 2e-8 EI/L, and 1e-7 rad is a tip-moment error of 1e-7 EI/L. Measured: inertia 1e-11 rad
    # on earlier machines and 1.0e-8 on an AMD EPYC (2026-12-18: its 96 iterations end on a
    # Newton step from 4e4 times the tolerance, which lands at 0.17 of it; the path of a
    # nonconvex descent changes with round-off), qn 2.7e-11, LM 1.4e-8. A lost turn (2 pi) or
    # a rebase that drops its rotation (more than AUTO_REBASE_ANGLE) is far above that.
    assert abs(th[0] + rel.sum() - 2 * math.pi) < 1e-7


@pytest.mark.parametrize("method", ["inertia", "qn"])
def test_descent_analyses_the_matrix_once(method):
    """One KSP per descent: MUMPS's symbolic factorisation once, a numerical one per step."""
    from petsc4py import PETSc

    PETSc.Log.begin()
    symbolic, numeric = PETSc.Log.Event("MatCholFctrSym"), PETSc.Log.Event("MatCholFctrNum")
    s0, n0 = symbolic.getPerfInfo()["count"], numeric.getPerfInfo()["count"]
    _, _, problem = _rollup_problem(1.0)
    res = energy_descent(problem, DescentOptions(method=method), NewtonOptions(**H.NEWTON))
    assert res.converged, res.reason
    assert res.factorizations > 5
    assert numeric.getPerfInfo()["count"] - n0 == res.factorizations
    assert symbolic.getPerfInfo()["count"] - s0 == 1


def test_descent_without_rebase_keeps_the_base():
    _, _, problem = _rollup_problem(0.5)
    res = energy_descent(problem, DescentOptions(rebase=False), NewtonOptions(**H.NEWTON))
    assert res.converged and res.rebases == 0


def test_quasi_newton_descent_lands_on_the_inverted_frame_of_the_arc_length_method():
    target = 1.2  # P_truss, past the limit load (1.179 P_truss at N = 8)
    arc = H.frame_arclength(8, comm=SELF, target_load=target)
    v_arc = -arc.extra["records"][-1].values["v"]
    problem, _ = H._frame_problem(8, SELF)
    problem.set_load(target)
    problem.to_vec(problem.x)
    res = energy_descent(problem, DescentOptions(method="qn"), NewtonOptions(**H.NEWTON))
    assert res.converged, res.reason
    # far fewer factorisations than steps: the preconditioner is reused
    assert res.factorizations < res.iterations / 2
    v = -float(problem.system.nodal_values([1])[0, 1])
    assert abs(v - v_arc) < 1e-6 * v_arc, (v, v_arc)
    assert negative_eigenvalue_count(problem) == 0


def _patched_run(monkeypatch, cont, problem, patches: dict, target: float = 0.02) -> None:  # noqa: ANN001
    """Advance ``cont`` to ``target`` with ``{(owner, name): replacement}`` patched in."""
    for (owner, name), value in patches.items():
        monkeypatch.setattr(owner, name, value)
    try:
        cont.advance_to(target)
    finally:
        cont.close()
    assert problem.lam == pytest.approx(target)


def _fold_run(slow_cuts: int, monkeypatch, predictor: str = "tangent"  # noqa: ANN001
              ) -> tuple[list[float], list[float]]:
    """A continuation whose Newton is ``slow`` at every step size below the load 0.005 (a
    fold that no step passes); the fallback is replaced by a plain converged Newton.

    Returns:
        The load steps the fallback was called with, and the norm of the residual at the
        predicted start of the first step after the first fallback (its load applied).
    """
    problem, _ = H._frame_problem(4, SELF)
    cont = Continuation(problem, NewtonOptions(**H.NEWTON),
                        ContinuationOptions(initial_step=0.01, slow_cuts=slow_cuts, predictor=predictor,
                                            check_stability=False))
    real = Continuation._newton
    steps: list[float] = []
    ends: list[float] = []
    entry: list[float] = []

    def newton(self, lam_from, lam_to, tight=False):  # noqa: ANN001, ANN202
        if not tight and ends and lam_from == ends[0] and not entry:
            problem.set_load(lam_to)
            problem.to_vec(problem.x)
            problem.residual(problem.x, problem.b)
            entry.append(problem.b.norm())
            problem.set_load(lam_from)
        if not tight and lam_from < 0.005:
            self._last_reason, self._last_iterations = "slow", 8
            return False
        return real(self, lam_from, lam_to, tight)

    def fallback(self, lam_from, lam_to, start):  # noqa: ANN001, ANN202
        steps.append(lam_to - lam_from)
        ends.append(lam_to)
        return real(self, lam_from, lam_to, True)

    _patched_run(monkeypatch, cont, problem, {(Continuation, "_newton"): newton, (Continuation, "_fallback"): fallback})
    assert steps and entry
    return steps, entry


def test_a_fold_where_newton_is_slow_at_every_step_goes_to_the_fallback_after_slow_cuts(monkeypatch):
    steps, _ = _fold_run(2, monkeypatch)
    # 0.01, 0.005 and 0.0025 fail (all at most max_snap_step): the third goes to the fallback
    assert steps[0] == pytest.approx(0.0025)
    assert min(steps) > 1e-3  # never cut down to min_step
    # the old rule (no limit on slow cuts) halves down to min_step first
    steps_old, _ = _fold_run(10**6, monkeypatch)
    assert steps_old[0] == pytest.approx(ContinuationOptions().min_step)


_REAL_NEWTON = Continuation._newton


def _stalled_fallback_run(monkeypatch, rescue: float, offset: float):  # noqa: ANN202
    """The frame, Newton made to fail ``slow`` three times (the third goes to the fallback);
    the descent really converges, then its state is pushed off equilibrium by ``offset``
    um on every free dof and reported as stalled (as LM stops when its energy test is at
    round-off). Returns the continuation's snaps and log, and the scaled residual the
    stalled descent handed over."""
    import fenics_fibers.solver.continuation as C

    problem, _ = H._frame_problem(4, SELF)
    cont = Continuation(problem, NewtonOptions(**H.NEWTON),
                        ContinuationOptions(initial_step=0.01, rescue=rescue, check_stability=False))
    real_newton, real_descent = _REAL_NEWTON, energy_descent  # not the patches of an earlier call
    calls, handed = [0], []

    def newton(self, lam_from, lam_to, tight=False):  # noqa: ANN001, ANN202
        if not tight and calls[0] < 3:
            calls[0] += 1
            self._last_reason, self._last_iterations = "slow", 8
            return False
        return real_newton(self, lam_from, lam_to, tight)

    def stalled(prob, options, newton_options, tolerances=None):  # noqa: ANN001, ANN202
        res = real_descent(prob, options, newton_options, tolerances=tolerances)
        assert res.converged
        free = np.ones(prob.x.getLocalSize(), dtype=bool)
        free[prob.constrained] = False
        prob.x.array_w[free] += offset
        prob.from_vec(prob.x)
        prob.residual(prob.x, prob.b)
        fn, mn = prob.residual_norms(prob.b)
        tf, tm = tolerances()
        handed.append(max(fn / tf, mn / tm))
        return replace(res, converged=False, reason="linear_solver")

    _patched_run(monkeypatch, cont, problem, {(Continuation, "_newton"): newton, (C, "energy_descent"): stalled})
    return cont.snaps, cont.log, handed


def test_a_descent_stalled_just_above_the_tolerance_is_finished_by_newton(monkeypatch):
    snaps, log, handed = _stalled_fallback_run(monkeypatch, 1e4, 1e-9)
    assert 1 < handed[0] < 1e4  # off equilibrium, but within the rescue factor
    assert [s.lam_to for s in snaps] == [pytest.approx(0.0025)]  # the fallback's state was kept
    checks = [r for r in log if r.method == "rescue check"]
    assert len(checks) == 1 and checks[0].converged and checks[0].reason == "stable"
    # off, or too far off: the stalled fallback fails and the step is cut
    for rescue, offset in ((0.0, 1e-9), (1e4, 1e-3)):
        snaps, log, handed = _stalled_fallback_run(monkeypatch, rescue, offset)
        assert snaps == [] and not [r for r in log if r.method == "rescue check"]
        if rescue:
            assert handed[0] > 1e4
    # Newton converges, but to a saddle (the inertia count made to say so): not kept
    import fenics_fibers.solver.minimize as M

    monkeypatch.setattr(M, "negative_eigenvalue_count", lambda problem, A=None: 2)
    snaps, log, _ = _stalled_fallback_run(monkeypatch, 1e4, 1e-9)
    checks = [r for r in log if r.method == "rescue check"]
    assert snaps == [] and len(checks) == 1 and not checks[0].converged and "2 negative" in checks[0].reason


def test_tangent_predictor_restarts_the_path_after_a_fallback(monkeypatch):
    # after a fallback the secant increment is stale (here: there is none, no smooth step
    # came before), so "secant" starts the next step from the converged state itself and
    # its residual is O(dlam); "tangent" starts from x + dlam dx/dlam, O(dlam^2)
    r_tangent = _fold_run(2, monkeypatch, "tangent")[1][0]
    r_secant = _fold_run(2, monkeypatch, "secant")[1][0]
    assert r_tangent < 0.05 * r_secant, (r_tangent, r_secant)


def test_unknown_predictor_is_an_input_error():
    from fenics_fibers.errors import InputError

    with pytest.raises(InputError, match="predictor"):
        ContinuationOptions(predictor="quadratic")


def test_lm_takes_a_larger_shift_when_the_shifted_tangent_is_singular():
    """A two-bar truss with a middle node in each bar: at the straight reference state the
    middle nodes have no transverse stiffness, so K is singular and LM started with no
    shift (mu0 = 0) meets a failed factorisation first. It must raise the shift on a fresh
    solver and go on (it used to stop with ``linear_solver``), converging under tension
    (apex pulled up: geometric stiffness holds the middle nodes)."""
    a, h, r = H.FRAME["a"], H.FRAME["h"], H.FRAME["r"]
    p0, _, _ = H.truss_limit(a, h, H.Section(r).EA)
    _, system = H._two_bar(2, r, SELF, model="truss")
    problem = StaticProblem(system, [Constraint("supports", ["ux", "uy", "uz"])],
                            [NodalLoad("apex", force=lambda lam: (0.0, -lam * p0, 0.0))])
    problem.set_load(-0.5)
    problem.to_vec(problem.x)
    res = energy_descent(problem, DescentOptions(method="lm", mu0=0.0), NewtonOptions(**H.NEWTON))
    assert res.converged, res.reason
    assert res.factorizations > res.accepted  # the failed factorisation is counted
    # the apex rises: tension in both bars
    assert float(system.nodal_values([1])[0, 1]) > 0


def _column_past_buckling(descent: DescentOptions):  # noqa: ANN202
    """Clamped-free column (N = 16, L/r = 300) asked for 2 P_cr in one step: Newton lands on
    the straight, unstable branch and the stability check descends to the buckled one."""
    r = H.LENGTH / 300
    pcr = math.pi**2 * H.Section(r).EI / (4 * H.LENGTH**2)
    net, system = H._beam(16, r, H.P1P1, SELF)
    problem = StaticProblem(system, [Constraint("root", range(6))],
                            [NodalLoad("tip", force=lambda lam: lam * pcr * (-H.AXIS + 1e-4 * H.NORMAL))])
    cont = Continuation(problem, newton=NewtonOptions(**H.NEWTON),
                        options=ContinuationOptions(initial_step=2.0, polish=1.0), descent=descent)
    return cont, problem, net


def test_handover_has_its_own_iteration_limit():
    """The inertia stage cut at 60 iterations hands over to LM, which needs 200-300 more
    on this slide (measured 269): with the stage's own limit (the default) LM stops at 60
    too and the run fails; with ``handover_iterations = 400`` it ends on the buckled branch."""
    from fenics_fibers.errors import ConvergenceError

    cont, _, _ = _column_past_buckling(DescentOptions(max_iterations=60))
    try:
        with pytest.raises(ConvergenceError, match="unstable"):
            cont.advance_to(2.0)
    finally:
        cont.close()
    cont, problem, net = _column_past_buckling(DescentOptions(max_iterations=60, handover_iterations=400))
    try:
        cont.advance_to(2.0)
    finally:
        cont.close()
    stages = [s for s in cont.log if s.method.startswith("stability")]
    assert [s.reason for s in stages] == ["max_iterations", "converged"]
    assert stages[0].iterations == 60 and 60 < stages[1].iterations <= 400
    assert negative_eigenvalue_count(problem) == 0
    # the buckled state: the elastica's tip rotation (discretisation error of N = 16)
    tip = float(np.linalg.norm(problem.system.total_rotation(net.groups["tip"])[0]))
    assert tip == pytest.approx(H.postbuckling_angle(2.0), rel=2e-3)


def test_shift_memory_holds_a_refused_shift_and_climbs_from_the_recent_ones(monkeypatch):
    """``shift_memory``: after an iteration whose lowered shift was refused the next one
    starts at the shift that worked, and every climb starts at a tenth of the largest shift
    of the last ``SHIFT_MEMORY`` iterations (never below ``shift0``); the column still ends
    on its buckled branch, certified stable."""
    import fenics_fibers.solver.descent_core as m

    calls = []  # (first shift tried, start of a climb from K, shift taken, factorisations)
    orig = m.shifted_factorization

    def traced(A, B, D, mu, mu0, prefix, comm, ksp=None):  # noqa: ANN001, ANN202
        out = orig(A, B, D, mu, mu0, prefix, comm, ksp)
        calls.append((mu, mu0, out[1], out[3]))
        return out

    monkeypatch.setattr(m, "shifted_factorization", traced)
    o = DescentOptions(shift_memory=True)
    cont, problem, net = _column_past_buckling(o)
    try:
        cont.advance_to(2.0)
    finally:
        cont.close()
    stages = [s for s in cont.log if s.method.startswith("stability")]
    assert [s.reason for s in stages] == ["converged"]
    assert len(calls) == stages[0].iterations  # one ladder per iteration of the one descent
    held = 0
    for i in range(1, len(calls)):
        recent = [c[2] for c in calls[max(0, i - m.SHIFT_MEMORY):i]]
        assert calls[i][1] == max(o.shift0, max(recent) / 10.0)
        first, _, taken, fact = calls[i - 1]
        if fact > 1 and first > m.INERTIA_TOLERANCE:  # the lower shift was refused
            assert calls[i][0] == taken
            held += 1
    assert held >= 1 and any(c[1] > o.shift0 for c in calls)  # both rules were exercised
    assert negative_eigenvalue_count(problem) == 0
    tip = float(np.linalg.norm(problem.system.total_rotation(net.groups["tip"])[0]))
    assert tip == pytest.approx(H.postbuckling_angle(2.0), rel=2e-3)


@pytest.mark.mpi(min_size=2)
@pytest.mark.parametrize("method", ["qn", "inertia"])
def test_descent_two_ranks_equal_one_rank(method):
    """The descents are collective: the same steps and the same end state on 2 ranks as
    on one (the frame snapped to its inverted state past the limit load)."""
    out = {}
    for comm in (SELF, MPI.COMM_WORLD):
        problem, _ = H._frame_problem(8, comm)
        problem.set_load(1.2)
        problem.to_vec(problem.x)
        res = energy_descent(problem, DescentOptions(method=method), NewtonOptions(**H.NEWTON))
        v = problem.system.nodal_values([1])  # every rank gets the apex
        out[comm.size] = (res, -float(v[0, 1]))
    (r1, v1), (r2, v2) = out[1], out[MPI.COMM_WORLD.size]
    assert r1.converged and r2.converged
    assert abs(v2 - v1) <= 1e-8 * abs(v1)
    assert abs(r2.iterations - r1.iterations) <= 2  # round-off may move a line search by a step
