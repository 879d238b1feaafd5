"""The cell-contraction scene: geometry, the linear regime against hand-built supports, energy =
work, resume, the command line, and 2 ranks against 1."""

from __future__ import annotations

import sys
import subprocess
from dataclasses import replace

import numpy as np
import pytest

from fenics_fibers._mpi import MPI
from fenics_fibers.network import LatticeParameters, generate_network
from fenics_fibers.network.inclusions import carve_sphere
from fenics_fibers.network.model import FACES
from fenics_fibers.scenes.contraction import CellContraction, ContractionOptions
from fenics_fibers.solver.options import ContinuationOptions, NewtonOptions

CENTRE = np.array([19.0, 19.0, 19.0])


def network():
    """4^3 FCC cells of 9.5 um (z 3.7, fibers 300 nm): a 38 um box around a 5 um cell."""
    return generate_network(LatticeParameters(cells=4, cell_size=9.5, z=3.7, jitter=4.0, min_fiber_length=1.0,
                                              seed=1, radius=0.15))


def test_carve_sphere_cuts_fibers_on_the_surface():
    net = network()
    out, surface = carve_sphere(net, CENTRE, 5.0)
    r = np.linalg.norm(out.nodes - CENTRE, axis=1)
    assert np.all(r >= 5.0 * (1 - 1e-9))  # nothing left inside
    assert np.allclose(r[surface], 5.0, rtol=1e-6) and len(surface) >= 5
    assert np.array_equal(out.groups["cell"], surface)
    # every surface node ends one fiber piece (a cut fiber), and every element is outside
    deg = np.bincount(out.elements.ravel(), minlength=out.num_nodes)
    assert np.all(deg[surface] == 1)
    mid = 0.5 * (out.nodes[out.elements[:, 0]] + out.nodes[out.elements[:, 1]])
    assert np.all(np.linalg.norm(mid - CENTRE, axis=1) > 5.0)
    # the far field is untouched: the faces keep their nodes (renumbered)
    for f in FACES:
        assert len(out.groups[f]) == len(net.groups[f])


def test_linear_regime_matches_hand_built_supports(tmp_path):
    """With the linear beam model the scene's solution is the one of a problem built by hand
    (one constraint per surface node and component, constant values) and is linear in the
    contraction."""
    from fenics_fibers.mesh import create_network_mesh
    from fenics_fibers.physics.beam import BeamSystem
    from fenics_fibers.problem import Constraint, StaticProblem
    from fenics_fibers.solver.continuation import Continuation

    opts = ContractionOptions(radius=5.0, max_contraction=0.02, record_every=0.01, model="linear", fields=False)
    test = CellContraction(network(), opts, comm=MPI.COMM_SELF)
    rows = test.run(tmp_path)
    u_scene = test.system.nodal_values()[:, :3]
    force = rows[-1]["contraction_force_uN"]
    test.close()
    net, surface = carve_sphere(network(), CENTRE, 5.0)
    assert net.equals(test.network)
    n = (net.nodes[surface] - CENTRE) / 5.0
    lam = 0.02
    cons = [Constraint(f, ["ux", "uy", "uz"]) for f in FACES]
    for node, ni in zip(surface, n):
        for k, comp in enumerate(("ux", "uy", "uz")):
            cons.append(Constraint(f"s{node}{comp}", [comp], value=lambda t, v=-5.0 * ni[k]: t * v,
                                   nodes=np.array([node])))
    system = BeamSystem(create_network_mesh(net, MPI.COMM_SELF), model="linear")
    problem = StaticProblem(system, cons)
    cont = Continuation(problem, NewtonOptions(), ContinuationOptions(initial_step=lam))
    try:
        cont.advance_to(lam)
    finally:
        cont.close()
    u_hand = system.nodal_values()[:, :3]
    scale = np.abs(u_hand).max()
    assert np.abs(u_scene - u_hand).max() <= 1e-8 * scale
    # the contraction force is the surface reactions' inward pull
    reaction = np.array([problem.reactions(f"s{node}{c}")[k] for node in surface
                         for k, c in enumerate(("ux", "uy", "uz"))]).reshape(-1, 3)
    assert force == pytest.approx(float(np.sum(reaction * -n)), rel=1e-8)
    # linear in the contraction: the record at 0.01 is half the one at 0.02
    assert rows[1]["contraction_force_uN"] == pytest.approx(0.5 * force, rel=1e-8)
    assert rows[1]["U_total"] == pytest.approx(0.25 * rows[2]["U_total"], rel=1e-8)


def _work_error(tmp_path, model: str, h: float) -> float:
    """(work - U) / U at contraction 0.05 with continuation steps of h."""
    opts = ContractionOptions(radius=5.0, max_contraction=0.05, record_every=0.05, rotation_update="total",
                              fields=False, model=model, continuation=ContinuationOptions(max_step=h, initial_step=h))
    test = CellContraction(network(), opts, comm=MPI.COMM_SELF)
    r = test.run(tmp_path / f"{model}_{h}")[-1]
    test.close()
    assert r["fallbacks"] == 0 and r["negative_eigenvalues"] == 0 and r["contraction_force_uN"] > 0
    return (r["work_uN_um"] - r["U_total"]) / r["U_total"]


def test_energy_equals_work(tmp_path):
    """The work of the surface reactions is the stored energy up to the error of the work
    quadrature (the parabola through the last three converged points): exact for the linear
    model (a linear force), third order in the step for geometrically exact fibers (measured:
    1.3e-4, 1.6e-5, 2.0e-6 of U at steps of 0.01, 0.005, 0.0025)."""
    assert abs(_work_error(tmp_path, "linear", 0.01)) <= 1e-9
    coarse, fine = _work_error(tmp_path, "reissner", 0.01), _work_error(tmp_path, "reissner", 0.005)
    assert abs(fine) <= 1e-4 and 5.0 <= coarse / fine <= 11.0  # third order: 8


def test_resume_extends_a_run(tmp_path):
    """A run to 0.1, then extended to 0.15 from its checkpoint, ends as the whole run."""
    opts = ContractionOptions(radius=5.0, max_contraction=0.15, record_every=0.05, fields=False,
                              continuation=ContinuationOptions(max_step=0.01))
    test = CellContraction(network(), opts, comm=MPI.COMM_SELF)
    rows = test.run(tmp_path / "a")
    test.close()
    part = CellContraction(network(), replace(opts, max_contraction=0.1), comm=MPI.COMM_SELF)
    part.run(tmp_path / "b")
    part.close()
    again = CellContraction(network(), opts, comm=MPI.COMM_SELF)
    resumed = again.run(tmp_path / "b", resume=True)
    again.close()
    assert len(resumed) == len(rows) == 4
    for ra, rb in zip(resumed, rows):
        for key in ("contraction_force_uN", "U_total", "work_uN_um", "steps"):
            assert ra[key] == pytest.approx(rb[key], rel=1e-10, abs=1e-300)


def test_command_line_and_bad_cell(tmp_path):
    from fenics_fibers.io.msh import write_msh

    path = tmp_path / "net.msh"
    write_msh(network(), path)
    cmd = [sys.executable, "-m", "fenics_fibers.cli", "contract", str(path), "--max-contraction", "0.1",
           "--record-every", "0.05", "--no-fields", "--no-progress", "--out"]
    res = subprocess.run(cmd + [str(tmp_path / "out")], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    from fenics_fibers.io.results import read_csv

    rows = read_csv(tmp_path / "out" / "global.csv")
    prof = read_csv(tmp_path / "out" / "profiles.csv")
    assert [float(r["contraction"]) for r in rows] == [0.0, 0.05, 0.1]
    assert len(prof) == 3 * 8 and float(prof[-8]["u_radial_um"]) < 0  # the shell next to the cell moves in
    res = subprocess.run(cmd + [str(tmp_path / "bad"), "--cell-radius", "30"], capture_output=True, text=True,
                         timeout=600)
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1 and "inside the box" in lines[0] and "Traceback" not in res.stderr
    res = subprocess.run(cmd + [str(tmp_path / "bad2"), "--centre", "1,2"], capture_output=True, text=True,
                         timeout=600)
    assert res.returncode == 2 and "--centre" in res.stderr.strip().splitlines()[-1]
    for extra, needle in ((["--max-contraction", "1.5"], "max_contraction = 1.5"),
                          (["--record-every", "0.5"], "max_contraction]")):
        res = subprocess.run(cmd + [str(tmp_path / "bad3"), *extra], capture_output=True, text=True, timeout=600)
        lines = res.stderr.strip().splitlines()
        assert res.returncode == 2 and len(lines) == 1 and needle in lines[0], res.stderr


@pytest.mark.mpi(min_size=2)
def test_contraction_two_ranks_equals_serial(tmp_path_factory):
    comm = MPI.COMM_WORLD
    folder = comm.bcast(str(tmp_path_factory.mktemp("contract")) if comm.rank == 0 else None)
    opts = ContractionOptions(radius=5.0, max_contraction=0.1, record_every=0.05, fields=False)
    ser = CellContraction(network(), opts, comm=MPI.COMM_SELF)
    a = ser.run(folder + f"/s{comm.rank}")
    ser.close()
    par = CellContraction(network(), opts, comm=comm)
    b = par.run(folder + "/p")
    par.close()
    for ra, rb in zip(a, b):
        for key in ("contraction_force_uN", "U_total", "U_bend", "work_uN_um"):
            assert rb[key] == pytest.approx(ra[key], rel=1e-8, abs=1e-300)


def test_probe_stiffness_is_the_response_to_a_point_force(tmp_path):
    """A probe's radial stiffness at contraction 0 (the tangent's compliance block) is the
    force over the displacement of a point force along the radial direction, solved as a
    load case with the scene's supports (linear model)."""
    from fenics_fibers.mesh import create_network_mesh
    from fenics_fibers.physics.beam import BeamSystem
    from fenics_fibers.problem import Constraint, NodalLoad, StaticProblem
    from fenics_fibers.solver.continuation import Continuation

    opts = ContractionOptions(radius=5.0, max_contraction=0.02, record_every=0.02, model="linear", fields=False,
                              probes_per_shell=1)
    test = CellContraction(network(), opts, comm=MPI.COMM_SELF)
    test.run(tmp_path)
    test.close()
    at0 = [r for r in test.probe_rows if r["contraction"] == 0.0]
    assert len(at0) == 8 and all(r["fold_change_radial"] == 1.0 for r in at0)
    net = test.network
    for row in at0[::3]:
        node = row["node"]
        n = (net.nodes[node] - CENTRE) / np.linalg.norm(net.nodes[node] - CENTRE)
        cons = [Constraint(f, ["ux", "uy", "uz"]) for f in (*FACES, "cell")]
        force = 1e-3  # uN
        problem = StaticProblem(BeamSystem(create_network_mesh(net, MPI.COMM_SELF), model="linear"), cons,
                                [NodalLoad("probe", force=lambda lam, f=force * n: lam * f, nodes=np.array([node]))])
        cont = Continuation(problem, NewtonOptions(), ContinuationOptions(initial_step=1.0))
        try:
            cont.advance_to(1.0)
        finally:
            cont.close()
        u = problem.system.nodal_values([node])[0, :3]
        assert row["k_radial_uN_per_um"] == pytest.approx(force / float(u @ n), rel=1e-8)
