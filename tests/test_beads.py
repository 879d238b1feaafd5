"""Virtual bead probes: fiber splitting, exact rigid coupling, agreement of methods, and the
small-bead limit (a bead around one crosslink is the single-node probe)."""

from __future__ import annotations

import numpy as np
import pytest

from fenics_fibers._mpi import MPI
from fenics_fibers.io.results import read_csv
from fenics_fibers.network import LatticeParameters, generate_network
from fenics_fibers.physics.rotations import np_tangent_operator
from fenics_fibers.scenes.beads import BeadOptions, choose_bead_centres, insert_beads
from fenics_fibers.scenes.probes import ProbeOptions, central_nodes
from fenics_fibers.scenes.tensile import TensileOptions, TensileTest


@pytest.fixture(scope="module")
def net():
    return generate_network(LatticeParameters(cells=5, cell_size=5.0, z=3.7, jitter=2.0, seed=1, radius=0.15))


def test_insert_beads_splits_at_the_surface(net):
    c = choose_bead_centres(net, 2, 1.75, seed=3)
    new, beads = insert_beads(net, c, 1.75)
    assert np.array_equal(new.nodes[: net.num_nodes], net.nodes)
    added = new.nodes[net.num_nodes:]
    d = np.min(np.linalg.norm(added[:, None, :] - c[None, :, :], axis=2), axis=1)
    assert np.allclose(d, 1.75, atol=1e-8)  # every new node is on a bead surface
    assert np.isclose(new.fiber_length.sum(), net.fiber_length.sum(), rtol=1e-12)  # splitting keeps lengths
    assert np.array_equal(new.fiber_ends, net.fiber_ends)
    for b, centre in zip(beads, c):
        assert len(b) >= 3
        assert np.all(np.linalg.norm(new.nodes[b] - centre, axis=1) <= 1.75 * (1 + 1e-9))


def test_np_tangent_operator_identity():
    th = np.array([0.3, -0.2, 0.5])
    # T(theta) theta = theta, and T(0) = I
    assert np.allclose(np_tangent_operator(th) @ th, th)
    assert np.allclose(np_tangent_operator(np.zeros(3)), np.eye(3))


def test_bead_methods_agree_and_clamped_is_stiffer(net, tmp_path):
    opts = TensileOptions(strains=[0.15], probes=ProbeOptions(count=0), fields=False,
                          beads=BeadOptions(count=2, seed=3, methods=("tangent", "clamped", "displacement"),
                                            displacement=0.002))
    TensileTest(net, opts, comm=MPI.COMM_SELF).run(tmp_path)
    rows = read_csv(tmp_path / "beads.csv")
    k = {}
    for r in rows:
        k.setdefault((r["strain"], r["bead"], r["direction"]), {})[r["method"]] = float(r["k_uN_per_um"])
    assert len(k) == 8
    for v in k.values():
        assert abs(v["displacement"] / v["tangent"] - 1) < 1e-2
        assert v["clamped"] >= v["tangent"] * (1 - 1e-9)
    g = [float(r["G_eff_Pa"]) for r in rows]
    kk = [float(r["k_uN_per_um"]) for r in rows]
    assert np.allclose(g, np.array(kk) / (6 * np.pi * 1.75) * 1e6)


def test_tiny_bead_around_a_crosslink_is_the_node_probe(net, tmp_path):
    node = int(central_nodes(net, 1)[0])
    adjacent = np.nonzero((net.elements == node).any(axis=1))[0]
    # a rigid bead of radius r shortens each attached fiber by r: stiffness error ~ 3 r / l
    r = 2e-3 * float(np.min(net.element_length[adjacent]))
    opts = TensileOptions(strains=[0.1], fields=False, probes=ProbeOptions(nodes=[node]),
                          beads=BeadOptions(centres=[net.nodes[node].tolist()], radius=r, min_fibers=1,
                                            methods=("tangent",)))
    test = TensileTest(net, opts, comm=MPI.COMM_SELF)
    test.run(tmp_path)
    nodes = {(r["strain"], r["direction"]): float(r["k_uN_per_um"]) for r in read_csv(tmp_path / "probes.csv")}
    beads = {(r["strain"], r["direction"]): float(r["k_uN_per_um"]) for r in read_csv(tmp_path / "beads.csv")}
    for key in nodes:
        assert beads[key] == pytest.approx(nodes[key], rel=1e-2)
