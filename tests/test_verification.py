"""Verification against classical beam solutions (issue 3; references in docs/verification.md).

Every test compares with an exact or independently computed value (closed forms, the
elastica table, elliptic integrals, a shooting solution), never with a stored run. The
cases themselves live in :mod:`fenics_fibers.verification` (``benchmarks/verify.py`` writes
the full table with refinement, timings and ranks; ``fenics-fibers verify`` its quick subset
with PASS/FAIL); here each is run small. Serial tests use
``MPI.COMM_SELF``; the ``mpi`` test runs the cases on 2 ranks and checks them against the
serial values computed in the test.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from fenics_fibers._mpi import MPI
from fenics_fibers.verification import beams, cases, table

V = SimpleNamespace(**{k: getattr(m, k) for m in (beams, cases) for k in dir(m) if not k.startswith("__")},
                    DISCS=table.DISCS)

SELF = MPI.COMM_SELF
P1 = V.DISCS["P1P1-q1"]
P1Q2 = V.DISCS["P1P1-q2"]
P2 = V.DISCS["P2P1-q2"]


def _order(e_coarse: float, e_fine: float) -> float:
    return math.log(e_coarse / e_fine) / math.log(2.0)


# ------------------------------------------------------------- 1. linear cantilever
@pytest.mark.parametrize("slenderness", [100, 300])
def test_cantilever_oblique_p1_exact_discrete_error_and_order_two(slenderness):
    r = V.LENGTH / slenderness
    errs = []
    for N in (4, 8, 16, 32):
        out = V.cantilever(N, P1, r=r, comm=SELF)
        ex = out["exact"]
        # P1/P1 reduced integration: exactly the Timoshenko value minus P L^3/(12 E I N^2)
        assert out["err_deflection_p1"] < 1e-9, (N, out["deflection"], ex["deflection_p1"])
        assert out["deflection"] < ex["deflection"]  # stiffer than exact
        # twist T L / (G J) and elongation N L / (E A) are exact for linear fields
        assert out["err_twist"] < 1e-10 and out["err_elongation"] < 1e-10, out
        errs.append(out["err_deflection"])
    for a, b in zip(errs, errs[1:]):
        assert abs(_order(a, b) - 2.0) < 0.01, errs


def test_cantilever_full_integration_locks_reduced_does_not():
    r = V.LENGTH / 300
    locked = V.cantilever(8, P1Q2, r=r, comm=SELF)
    free = V.cantilever(8, P1, r=r, comm=SELF)
    assert locked["err_deflection"] > 0.9  # P1/P1 with 2 Gauss points: almost no deflection
    assert free["err_deflection"] < 5e-3
    p2 = V.cantilever(8, P2, r=r, comm=SELF)  # P2/P1, 2 points: locking-free, same as P1/P1-q1
    assert abs(p2["deflection"] - free["deflection"]) < 1e-9 * free["deflection"]


# ---------------------------------------------------------------------- 2. roll-up
@pytest.mark.parametrize("update", ["total", "incremental"])
def test_rollup_closes_the_circle(update):
    out = V.rollup(20, P1, rotation_update=update, comm=SELF)
    assert out["closure"][1] < 1e-8
    assert abs(out["tip_angle_end"] - 2 * math.pi) < 1e-8
    # exact energy of a uniformly bent beam, M^2 L / (2 E I)
    assert abs(out["energy"] - out["energy_exact"]) < 1e-9 * out["energy_exact"]


def test_rollup_intermediate_positions_converge():
    e10 = V.rollup(10, P1, comm=SELF)["position"]
    e20 = V.rollup(20, P1, comm=SELF)["position"]
    assert e20 < 1e-3
    assert abs(_order(e10, e20) - 2.0) < 0.05, (e10, e20)
    p2 = V.rollup(20, P2, comm=SELF)
    assert p2["position"] < 1e-6 and p2["closure"][1] < 1e-8


def test_rollup_p2p1_order_four_and_full_integration_overconstrains():
    e = [V.rollup(N, P2, comm=SELF)["position"] for N in (10, 20)]
    assert abs(_order(*e) - 4.0) < 0.1, e
    # three Gauss points on P2/P1 over-constrain the finite-rotation beam (cf. the notes'
    # four-point finding): the circle does not close
    q3 = V.rollup(10, V.DISCS["P2P1-q3"], comm=SELF)
    assert q3["closure"][1] > 1e-2 and q3["position"] > 1e-2


def test_rollup_two_turns_incremental():
    out = V.rollup(20, P1, turns=2, rotation_update="incremental", comm=SELF)
    assert out["closure"][1] < 1e-8 and out["closure"][2] < 1e-8
    assert abs(out["tip_angle_end"] - 4 * math.pi) < 1e-8
    assert out["position"] < 3e-3  # f = 0.25 ... 1.5, O(h^2)
    assert abs(out["energy"] - out["energy_exact"]) < 1e-9 * out["energy_exact"]


# ---------------------------------------------------------------------- 3. elastica
def test_elastica_reference_by_shooting_matches_the_table():
    for k, row in V.ELASTICA_TABLE.items():
        ref = V.elastica_reference(k)
        assert np.allclose(ref, row, rtol=0, atol=6e-6), (k, ref, row)


@pytest.mark.parametrize("disc", [P2, P1], ids=["P2P1-q2", "P1P1-q1"])
def test_elastica_table_32_elements(disc):
    out = V.elastica(32, disc, comm=SELF)
    assert out["err_table"] < 1e-3, {k: v["err_table"] for k, v in out["k"].items()}
    assert out["steps"] > 0  # reached through the continuation engine


def test_elastica_converges_to_its_model_at_order_two():
    e8 = V.elastica(8, P2, comm=SELF, ks=(1, 10))["err_model"]
    e16 = V.elastica(16, P2, comm=SELF, ks=(1, 10))["err_model"]
    assert 1.8 < _order(e8, e16) < 2.3, (e8, e16)


@pytest.mark.slow
def test_elastica_p1p1_order_two_fine_meshes():
    e = [V.elastica(N, P1, comm=SELF)["err_model"] for N in (32, 64)]
    assert 1.8 < _order(*e) < 2.3, e


# ---------------------------------------------------------------------- 4. buckling
@pytest.mark.parametrize("support,N", [("clamped-free", 16), ("pinned-pinned", 32)])
def test_critical_load_from_tangent_stiffness(support, N):
    out = V.critical_load(N, P1, support, comm=SELF)
    assert out["error"] < 5e-3, out
    assert out["P_cr"] > out["P_euler"]  # a conforming-like discretisation is stiffer


def test_critical_load_converges_at_order_two():
    e8 = V.critical_load(8, P2, "pinned-pinned", comm=SELF)["error"]
    e16 = V.critical_load(16, P2, "pinned-pinned", comm=SELF)["error"]
    assert 1.8 < _order(e8, e16) < 2.5, (e8, e16)


def test_postbuckled_branch_elliptic_integral():
    assert abs(V.postbuckling_load(V.postbuckling_angle(2.0)) - 2.0) < 1e-10
    out = V.postbuckling(16, P2, comm=SELF, ratios=(1.5, 2.0, 3.0))
    assert out["error"] < 5e-3, out["ratio"]
    assert out["error_alpha"] < 5e-3
    assert min(v["alpha"] for v in out["ratio"].values()) > 0.8  # left the straight branch


# ---------------------------------------------------------------- 5. off-axis pull
def test_offaxis_pull_bending_then_stretching():
    out = V.offaxis_pull(16, P1, angle_deg=45.0, comm=SELF)
    assert out["first_ratio"] < 1e-3  # bending dominated while the fiber swings round
    cross = out["crossing"]
    assert cross is not None and out["ratio"][-1] > 10.0
    align = 1 - math.cos(math.radians(45.0))  # grip travel at which the fiber is aligned
    assert abs(cross["lam"] - align) < 0.05 * align, cross
    assert cross["misalign_deg"] < 3.0, cross
    assert out["energy_work_error"] < 5e-3


# -------------------------------------------------- 6. reactions, work, energy parts
def test_reactions_energy_work_and_parts():
    out = V.elastica(16, P2, comm=SELF)
    assert out["balance"] < 1e-8  # reaction force and moment (deformed arm) balance the load
    assert out["energy_work_error"] < 5e-3  # trapezoid of P du along the recorded path
    assert out["energy_parts_error"] < 1e-12
    lin = V.cantilever(8, P1, comm=SELF)
    assert lin["balance"] < 1e-10 and lin["energy_work_error"] < 1e-10 and lin["energy_parts_error"] < 1e-12
    roll = V.rollup(10, P1, comm=SELF)
    assert roll["energy_work_error"] < 1e-9  # M linear in the tip angle: trapezoid exact


# ------------------------------------------------------------- library behaviour
def test_continuation_with_default_options_closes_the_rollup():
    # with the defaults (polish 1e-2) this raised ConvergenceError at 1a8822b: the polish
    # tolerance was below the round-off floor of the residual (best-effort since fa8a906)
    from fenics_fibers.problem import Constraint, NodalLoad, StaticProblem
    from fenics_fibers.solver.continuation import Continuation, ContinuationOptions

    net, system = V.build(20, 0.1, P1, comm=SELF)
    M0 = 2 * math.pi * V.Section(0.1).EI / V.LENGTH
    problem = StaticProblem(system, [Constraint("root", range(6))],
                            [NodalLoad("tip", moment=lambda lam: lam * M0 * V.BINORMAL)])
    # (the stability check is off: out of its plane the circle under an axial end moment is
    # unstable, and the check would rightly leave it; this test is about the polish)
    cont = Continuation(problem, options=ContinuationOptions(initial_step=0.05, max_step=0.05,
                                                             check_stability=False))
    try:
        cont.run([0.25, 0.5, 1.0])
        tip = system.nodal_values(net.groups["tip"])[0, :3]
        assert np.linalg.norm(V.LENGTH * V.AXIS + tip) < 1e-8 * V.LENGTH
    finally:
        V.release(problem, cont.solver)


# ---------------------------------------------------------------------- 2 ranks
def _rel(a, b) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))


@pytest.mark.mpi(min_size=2)
def test_cases_on_two_ranks_equal_serial():
    world = MPI.COMM_WORLD
    runs = {
        "cantilever": lambda c: [V.cantilever(16, P1, comm=c)[k] for k in ("deflection", "twist", "elongation")],
        "rollup": lambda c: np.concatenate(list(V.rollup(20, P1, comm=c)["tip"].values())),
        # incremental form: compare the closed states (at intermediate states its tangent is
        # nearly singular and round-off differences reach ~1e-9 L: docs/verification.md)
        "rollup_two_turns": lambda c: np.concatenate([v for k, v in V.rollup(
            20, P1, turns=2, rotation_update="incremental", comm=c)["tip"].items() if k in (1.0, 2.0)]),
        "elastica": lambda c: np.concatenate([v["fe"] for v in V.elastica(16, P2, comm=c, ks=(1, 10))["k"].values()]),
        "critical_load": lambda c: V.critical_load(16, P1, "clamped-free", comm=c)["P_cr"],
        "offaxis": lambda c: V.offaxis_pull(8, P1, comm=c, stretch=0.35, records=10)["ratio"][-1],
    }
    diffs = {}
    for name, run in runs.items():
        par, ser = run(world), run(SELF)
        diffs[name] = _rel(par, ser)
    assert all(d < 1e-10 for d in diffs.values()), diffs
    # every rank holds the same numbers
    assert world.allreduce(max(diffs.values()), op=MPI.MAX) < 1e-10


# ------------------------------------------------------------------ fenics-fibers verify
def test_verify_command_passes_and_prints_the_table(capsys):
    from fenics_fibers.cli import main

    code = main(["verify", "--only", "cantilever twist", "--only", "closure 2pi (total)"])
    out = capsys.readouterr().out
    assert code == 0, out
    lines = [x for x in out.splitlines() if "PASS" in x or "FAIL" in x]
    assert len(lines) == 2 and all("PASS" in x for x in lines), out
    assert "2 of 2 rows pass" in out


def test_verify_command_fails_on_a_failing_row(capsys, monkeypatch, tmp_path):
    """A row whose bound the result cannot meet (1e-300 on a cantilever deflection) must turn
    into FAIL and exit status 1, with the row in the CSV."""
    import dataclasses

    from fenics_fibers.cli import main

    impossible = [dataclasses.replace(s, tolerance=table.Tolerance(1e-300)) for s in table.QUICK
                  if s.case == "1 cantilever deflection"]
    assert len(impossible) == 1
    monkeypatch.setattr(table, "QUICK", impossible)
    code = main(["verify", "-o", str(tmp_path / "v.csv")])
    out = capsys.readouterr().out
    assert code == 1 and "FAIL" in out and "0 of 1 rows pass" in out, out
    assert "cantilever deflection" in (tmp_path / "v.csv").read_text() and ",False," in (tmp_path / "v.csv").read_text()


def test_verify_command_refuses_an_unknown_series(capsys):
    from fenics_fibers.cli import main

    assert main(["verify", "--only", "no such case"]) == 2
    err = capsys.readouterr().err
    assert "--only" in err and "no verification series" in err
