"""Hard cases for the nonlinear solvers (issue 8): big steps, post-buckling, snap-through.

The cases live in ``benchmarks/hard_cases.py`` (which also writes the table with
iterations, factorisations and times); here each is run small and checked against an
exact or independent reference: the closed roll-up circle, the elastica table with the
discretisation error measured by refinement, the elliptic-integral post-buckling
solution, the analytic von Mises truss, and a shooting solution (scipy) of the planar
Reissner beam for the two-bar frame. Serial tests use ``MPI.COMM_SELF``; the ``mpi``
test compares 2 ranks with the serial run inside the test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import load_benchmark

from fenics_fibers._mpi import MPI
from fenics_fibers.errors import ConvergenceError, InputError

H = load_benchmark("hard_cases", "fenics_fibers_hard_cases")

SELF = MPI.COMM_SELF


@pytest.fixture(scope="module")
def frame_ref() -> dict:
    """Shooting solution of the two-bar frame (independent of the FE code)."""
    return H.frame_reference()


# ----------------------------------------------------------------------- 1. roll-up
@pytest.mark.parametrize("update,method", [("total", "newton"), ("auto", "newton"), ("auto", "arc")])
def test_rollup_one_turn_asked_in_one_step_closes_the_circle(update, method):
    res = H.rollup(1, rotation_update=update, comm=SELF, method=method)
    assert res.error < 1e-9, res  # |tip - root| / L, exact 0
    assert abs(res.extra["angle"] - 2 * math.pi) < 1e-8, res.extra


def test_rollup_two_turns_incremental_in_one_requested_step():
    res = H.rollup(2, rotation_update="incremental", comm=SELF)
    assert res.error < 1e-9, res
    assert abs(res.extra["angle"] - 4 * math.pi) < 1e-8, res.extra


# ---------------------------------------------------------------------- 2. elastica
@pytest.mark.parametrize("disc", [H.P2P1, H.P1P1], ids=lambda d: d.name)
def test_elastica_k10_in_one_step_within_the_measured_discretisation_error(disc):
    coarse = H.elastica(32, disc, comm=SELF)
    fine = H.elastica(64, disc, comm=SELF)
    ref = np.array(H.ELASTICA_K10)
    fe32, fe64 = coarse.extra["fe"], fine.extra["fe"]
    # discretisation error of N = 32 measured by refinement (order 2: e_32 ~ 4/3 |v32 - v64|)
    est = np.abs(fe32 - fe64) * 4 / 3 / ref
    assert np.all(est < 1e-3), est
    # extensibility and shear at L/r = 300 (P/EA ~ k r^2/(4 L^2) ~ 3e-5, shear ~ 2.6x that)
    # and the table's rounding: a model difference below 1e-4
    model = 1e-4
    err32 = np.abs(fe32 - ref) / ref
    assert np.all(err32 <= 1.5 * est + model), (err32, est)
    extrapolated = fe64 + (fe64 - fe32) / 3
    assert np.all(np.abs(extrapolated - ref) / ref < model), extrapolated


def test_elastica_arc_length_lands_on_the_same_equilibrium_as_newton():
    newton = H.elastica(32, H.P2P1, comm=SELF, method="newton")
    arc = H.elastica(32, H.P2P1, comm=SELF, method="arc")
    assert np.max(np.abs(arc.extra["fe"] - newton.extra["fe"])) < 1e-9
    assert arc.cuts == 0


# ---------------------------------------------------------------- 3. post-buckling
def test_postbuckling_arc_length_follows_the_stable_branch_past_twice_the_critical_load():
    eps = 1e-4
    coarse = H.postbuckling(16, eps=eps, comm=SELF)
    fine = H.postbuckling(32, eps=eps, comm=SELF)
    for lam in (2.0, 2.5):
        exact = H.postbuckling_angle(lam)
        a16, a32 = coarse.extra["alpha"][lam], fine.extra["alpha"][lam]
        est = abs(a16 - a32) / 3  # order 2
        # the imperfection shifts the angle by ~ -0.3 eps rad at 2 P_cr (measured)
        assert abs(a32 - exact) <= 1.5 * est + 0.5 * eps, (lam, a32, exact, est)
        assert fine.extra["negative"][lam] == 0  # a stable state (positive definite tangent)
    assert fine.extra["load_error"] < 1e-3  # every record with P >= 1.3 P_cr on the elastica
    assert fine.cuts == 0


# ---------------------------------------------------------------- 4. snap-through
def test_vonmises_truss_arc_length_is_the_analytic_path_through_both_limit_points():
    res = H.vonmises_truss(comm=SELF)
    assert res.error < 1e-10, res.error  # |P - P_truss(v)| / P_lim on every record
    lims = res.extra["limits"]
    assert [x["kind"] for x in lims] == ["max", "min"]
    assert abs(lims[0]["lam"] - 1.0) < 1e-4  # limit load P_lim (parabola fit of the records)
    assert abs(lims[1]["lam"] + 1.0) < 1e-4  # P(v) is odd about v = h: minimum -P_lim
    lam = np.array([r.lam for r in res.extra["records"]])
    assert lam.max() > 1.0 - 1e-3 and lam[-1] > 0 and lam.min() < -0.99  # up, down, up again


def test_frame_arc_length_limit_load_converges_to_the_shooting_solution(frame_ref):
    r8 = H.frame_arclength(8, comm=SELF, stability=True)
    r16 = H.frame_arclength(16, comm=SELF)
    ref = frame_ref["P_lim"]
    e8, e16 = (r8.value - ref) / ref, (r16.value - ref) / ref
    assert abs(e16) < 2e-3, (e8, e16)
    assert 3.0 < e8 / e16 < 5.5, (e8, e16)  # second order (P1 rotations)
    assert abs((r16.value + (r16.value - r8.value) / 3 - ref) / ref) < 2e-4
    # the load goes up to the limit point, down, and up again beyond the minimum
    lims = r16.extra["limits"]
    assert [x["kind"] for x in lims] == ["max", "min"] and lims[1]["lam"] < lims[0]["lam"]
    assert r16.extra["P"][-1] > r16.value
    # the limit point is the first instability: the tangent is positive definite before
    # it, has one negative eigenvalue on the descending branch, none after the minimum
    recs = r8.extra["records"]
    imax, imin = r8.extra["limits"][0]["index"], r8.extra["limits"][1]["index"]
    neg = np.array([rc.values["negative"] for rc in recs])
    assert np.all(neg[:imax] == 0), neg
    assert np.all(neg[imax + 2: imin - 1] == 1) and np.all(neg[imin + 2:] == 0), neg
    # symmetric deformation (no sway, no apex rotation)
    assert max(abs(rc.values["ux"]) + abs(rc.values["rz"]) for rc in recs) < 1e-12
    assert r8.cuts == 0 and r16.cuts == 0


def test_frame_displacement_control_reaction_equals_arc_length_load(frame_ref):
    arc = H.frame_arclength(16, comm=SELF)
    dc = H.frame_displacement_control(arc.extra["v"][1:], 16, comm=SELF)
    ref = frame_ref["P_lim"]
    diff = np.abs(dc.extra["P"] - arc.extra["P"][1:]) / ref
    assert np.max(diff) < 1e-7, np.max(diff)  # same curve, point by point, through the fold
    assert abs(dc.value - arc.value) / ref < 1e-5  # same limit load
    assert abs(dc.value - ref) / ref < 2e-3
    assert dc.fallbacks == 0


def test_frame_load_control_past_the_limit_snaps_to_the_arc_length_state():
    target = 1.2  # P_truss; the limit load of the N = 8 frame is 1.179 P_truss
    arc = H.frame_arclength(8, comm=SELF, target_load=target)
    assert arc.extra["records"][-1].kind == "landing" and arc.extra["records"][-1].lam == target
    v_arc = -arc.extra["records"][-1].values["v"]
    assert v_arc > 1.5 * H.FRAME["h"]  # on the inverted branch, beyond the load minimum
    lc = H.frame_load_control(target, 8, comm=SELF)  # Newton + cuts + energy-descent fallback
    assert abs(lc.value - v_arc) < 1e-7 * v_arc, (lc.value, v_arc)
    assert lc.extra["negative"] == 0  # a stable state


# ------------------------------------------------------------- arc length: contract
def _truss_problem(load=None, extra=()):  # noqa: ANN001, ANN202
    from fenics_fibers.problem import Constraint, NodalLoad, StaticProblem

    a, h, r = 10.0, 1.0, 0.2
    plim, _, P = H.truss_limit(a, h, H.Section(r).EA)
    net, system = H._two_bar(1, r, SELF, model="truss", a=a, h=h)
    load = load or (lambda lam: (0.0, -lam * plim, 0.0))
    problem = StaticProblem(system, [Constraint("supports", ["ux", "uy", "uz"]), *extra],
                            [NodalLoad("apex", force=load)])
    return problem, plim, P


def test_arc_length_holds_load_dependent_constraints_and_rejects_nonproportional_loads():
    from fenics_fibers.problem import Constraint
    from fenics_fibers.solver.arclength import ArcLength, ArcLengthOptions

    problem, plim, P = _truss_problem(extra=[Constraint("apex", ["uz"], value=lambda lam: 0.5 * lam)])
    al = ArcLength(problem, ArcLengthOptions(initial_dlam=0.1, target_load=0.5), probes={"v": (1, "uy"),
                                                                                       "w": (1, "uz")})
    al.run()
    al.close()
    assert al.stop_reason == "target_load" and al.records[-1].lam == 0.5
    assert all(rc.values["w"] == 0.0 for rc in al.records)  # held at its start value
    # equilibrium at the landed load (residual tolerance: 1e-12 EA = 2.6e-9 P_lim here)
    assert abs(0.5 * plim - P(-al.records[-1].values["v"])) < 1e-8 * plim

    bad, _, _ = _truss_problem(load=lambda lam: (0.0, -(lam**2) * 1e-3, 0.0),
                               extra=[Constraint("apex", ["uz"])])
    with pytest.raises(InputError, match="proportional"):
        ArcLength(bad)


def test_arc_length_raises_convergence_error_and_keeps_the_last_converged_state():
    from fenics_fibers.problem import Constraint, NodalLoad, StaticProblem
    from fenics_fibers.solver.arclength import ArcLength, ArcLengthOptions

    r = 0.1
    m0 = 2 * math.pi * H.Section(r).EI / H.LENGTH
    net, system = H._beam(20, r, H.P1P1, SELF, direction=(1.0, 0.0, 0.0))
    problem = StaticProblem(system, [Constraint("root", range(6))],
                            [NodalLoad("tip", moment=lambda lam: (0.0, 0.0, lam * m0))])
    # roll-up steps of a quarter turn and less need 5+ corrections: allow 2 and 2 cuts
    opts = ArcLengthOptions(initial_dlam=0.5, max_iterations=2, max_cuts=2, max_rotation_step=None)
    al = ArcLength(problem, opts, probes={"tip": (net.groups["tip"][0], "uy")})
    with pytest.raises(ConvergenceError) as info:
        al.run()
    al.close()
    assert info.value.step == 1 and info.value.load == 0.0
    assert al.counters["cuts"] == 3 and len(al.records) == 1  # only the (converged) start
    assert problem.lam == 0.0
    assert np.all(problem.system.w.x.array == 0.0)  # back at the last converged state
    assert problem.residual_norms(problem.b) == (0.0, 0.0)


# ------------------------------------------------------------------------- 2 ranks
@pytest.mark.mpi(min_size=2)
def test_frame_arc_length_two_ranks_equal_one_rank():
    comm = MPI.COMM_WORLD
    par = H.frame_arclength(8, comm=comm)
    ser = H.frame_arclength(8, comm=SELF)
    assert par.steps == ser.steps and par.iterations == ser.iterations
    assert abs(par.value - ser.value) <= 1e-8 * abs(ser.value)
    scale = np.max(np.abs(ser.extra["P"]))
    assert np.max(np.abs(par.extra["P"] - ser.extra["P"])) <= 1e-8 * scale
    assert np.max(np.abs(par.extra["v"] - ser.extra["v"])) <= 1e-8 * np.max(np.abs(ser.extra["v"]))
    # every rank sees the same records
    lams = comm.allgather(np.array([r.lam for r in par.extra["records"]]))
    assert all(np.array_equal(lams[0], x) for x in lams)


@pytest.mark.parametrize("N", [16, 32])
def test_load_control_past_buckling_ends_on_the_stable_branch(N):
    """Load control asked for 2 and 2.5 P_cr in one step each converges on the straight
    (unstable) branch; the stability check at the target finds the negative eigenvalues,
    descends to the buckled state, and reports the state it keeps (0 negative). N = 32
    failed (the descent stalled on the near-neutral rotation of the buckled plane) until
    the descents rebased the rotations (docs/solver.md)."""
    res = H.postbuckling(N, eps=1e-4, comm=SELF, method="newton")
    for lam in (2.0, 2.5):
        assert res.extra["negative"][lam] == 0
        # the buckled state: the elastica's tip rotation (discretisation error of N = 16)
        assert res.extra["alpha"][lam] == pytest.approx(H.postbuckling_angle(lam), rel=2e-3)
