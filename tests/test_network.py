"""Generator invariants: target z after pruning, no dangling nodes, planar faces,
bottom-top connectivity, determinism, node kinds, statistics."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from fenics_fibers.errors import InputError
from fenics_fibers.network import (FACES, LatticeParameters, NodeKind, generate_network, nematic_order,
                                   network_statistics)
from fenics_fibers.network.lattice import fcc_lattice


def test_fcc_lattice_counts_and_coordination():
    sites, bonds = fcc_lattice(4)
    # corners and face centres: ((2n+1)^3 + 1) / 2 sites
    assert len(sites) == (9**3 + 1) // 2
    deg = np.bincount(bonds.ravel(), minlength=len(sites))
    interior = np.all((sites > 0) & (sites < 8), axis=1)
    assert np.all(deg[interior] == 12)
    length = np.linalg.norm(sites[bonds[:, 0]] - sites[bonds[:, 1]], axis=1)
    assert np.allclose(length, np.sqrt(2.0))  # a/sqrt(2) in units of a/2
    assert len(np.unique(bonds, axis=0)) == len(bonds)


def _check_invariants(net, params):
    # target connectivity of the final network
    assert abs(net.mean_connectivity - params.z) <= params.z_tolerance
    # no lattice node of degree <= 1
    deg = net.node_fiber_degree[net.lattice_nodes]
    assert deg.min() >= 2
    # every element-degree-1 node would be a dangling end
    assert np.all(net.node_kind != NodeKind.END)
    # faces are planar and on the box
    for name in FACES:
        axis = {"bottom": 1, "top": 1, "x0": 0, "x1": 0, "z0": 2, "z1": 2}[name]
        side = 0 if name in ("bottom", "x0", "z0") else 1
        x = net.nodes[net.groups[name], axis]
        assert np.all(x == net.box[side, axis])
    # every node inside the box
    assert np.all(net.nodes >= net.box[0]) and np.all(net.nodes <= net.box[1])
    # one component that reaches both bottom and top
    e = net.elements
    g = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(net.num_nodes,) * 2)
    n, labels = connected_components(g, directed=False)
    assert set(labels[net.groups["bottom"]]) & set(labels[net.groups["top"]])
    assert set(np.unique(labels)) <= set(labels[net.groups["bottom"]]) | set(labels[net.groups["top"]])


@pytest.mark.parametrize("z", [3.7, 5.0])
def test_generator_hits_target_z_after_pruning(z):
    p = LatticeParameters(cells=6, cell_size=5.0, z=z, jitter=2.0, seed=11)
    net = generate_network(p)
    _check_invariants(net, p)
    # the jitter ball: lattice nodes moved at most R from their site (sites on a/2 grid)
    lat = net.nodes[net.lattice_nodes]
    grid = np.round(lat / 2.5) * 2.5
    # (a node can be nearer another site than its own; the bound still holds for its own)
    assert np.all(np.linalg.norm(lat - grid, axis=1) <= 2.0 + 1e-9)


@settings(max_examples=25, deadline=None)
@given(cells=st.integers(3, 5), z=st.floats(2.6, 6.5), jitter=st.floats(0.0, 3.0),
       m=st.integers(1, 4), seed=st.integers(0, 2**31))
def test_generator_invariants_property(cells, z, jitter, m, seed):
    p = LatticeParameters(cells=cells, cell_size=4.0, z=z, jitter=jitter, elements_per_fiber=m, seed=seed,
                          z_tolerance=0.05 if cells == 3 else 0.02)
    try:
        net = generate_network(p)
    except InputError as exc:  # small lattices cannot hit every z, or lose a face: must say so clearly
        assert "cannot reach z" in str(exc) or "only has z" in str(exc) or "face of this" in str(exc)
        return
    _check_invariants(net, p)
    assert net.num_elements == m * net.num_fibers


def test_same_seed_same_network_different_seed_differs():
    p = LatticeParameters(cells=4, cell_size=5.0, z=3.7, seed=5)
    a, b = generate_network(p), generate_network(p)
    assert a.equals(b)
    c = generate_network(p, seed=6)
    assert not a.equals(c)


def test_node_kinds_and_elements_per_fiber():
    net = generate_network(LatticeParameters(cells=4, cell_size=5.0, z=4.0, elements_per_fiber=3, seed=2))
    kind = net.node_kind
    deg_f = net.node_fiber_degree
    assert np.all(deg_f[kind == NodeKind.CROSSLINK] >= 3)
    assert np.all(deg_f[kind == NodeKind.JOINT] == 2)
    # internal nodes: 2 per fiber with 3 elements, each in exactly 2 elements of one fiber
    assert np.sum(kind == NodeKind.INTERNAL) == 2 * net.num_fibers
    assert np.all(net.node_element_degree[kind == NodeKind.INTERNAL] == 2)
    # fibers are straight: internal nodes on the end-to-end segment
    for f in range(0, net.num_fibers, 7):
        a, b = net.fiber_ends[f]
        els = net.fiber_elements[f]
        pts = net.nodes[np.unique(net.elements[els])]
        d = net.nodes[b] - net.nodes[a]
        cross = np.cross(pts - net.nodes[a], d)
        assert np.allclose(cross, 0.0, atol=1e-7)
        assert np.isclose(net.fiber_length[f], np.linalg.norm(d))


def test_radius_per_fiber_and_distribution():
    p = LatticeParameters(cells=3, cell_size=5.0, z=4.0, seed=1)
    net = generate_network(p, radius=lambda rng, n: rng.choice([0.05, 0.15, 0.25], size=n))
    assert set(np.unique(net.fiber_radius)) <= {0.05, 0.15, 0.25}
    assert len(np.unique(net.fiber_radius)) == 3
    r = np.linspace(0.05, 0.1, net.num_fibers)
    net2 = generate_network(p, radius=r)
    assert np.allclose(net2.fiber_radius, r)
    with pytest.raises(InputError, match="radius"):
        generate_network(p, radius=[0.1, 0.2])


@pytest.mark.parametrize("field,value", [("z", 12.0), ("z", 1.9), ("cells", 1), ("cell_size", -1.0),
                                         ("cell_size", 0.0), ("radius", -0.1), ("radius", 0.0),
                                         ("jitter", -1.0), ("elements_per_fiber", 0)])
def test_out_of_range_parameters_name_the_field(field, value):
    with pytest.raises(InputError) as info:
        generate_network(LatticeParameters(cells=3, cell_size=5.0), **{field: value})
    assert field in str(info.value) and repr(value) in str(info.value)


def test_nematic_order_limits_and_statistics(tiny_network):
    assert nematic_order(np.array([[0.0, 1.0, 0.0], [0.0, -2.0, 0.0]])) == pytest.approx(1.0)
    assert nematic_order(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 3.0]])) == pytest.approx(-0.5)
    rng = np.random.default_rng(0)
    iso = rng.standard_normal((200000, 3))
    assert abs(nematic_order(iso)) < 5e-3
    s = network_statistics(tiny_network)
    assert s["fibers"] == tiny_network.num_fibers
    assert s["elements"] == 2 * s["fibers"]
    assert sum(s["connectivity_histogram"].values()) == s["crosslinks"] + s["joints"]
    assert s["mean_z"] == pytest.approx(sum(d * c for d, c in s["connectivity_histogram"].items())
                                        / (s["crosslinks"] + s["joints"]))
    assert s["fiber_length"]["min"] <= s["fiber_length"]["mean"] <= s["fiber_length"]["max"]


def test_slenderness_is_judged_per_member_not_per_element():
    """A 10 um beam of 40 elements of 0.25 um, r = 0.15 um, with every element its own fiber
    label: each element is shorter than 2 r, but the member (root to tip) has L/r = 67 and
    must be accepted; a member truly shorter than 2 r is still refused."""
    from dataclasses import replace

    from fenics_fibers.errors import NetworkError
    from fenics_fibers.network.shapes import straight_beam
    from fenics_fibers.network.validate import validate_network

    beam = straight_beam(10.0, 40, 0.15)
    frame = replace(beam, element_fiber=np.arange(40, dtype=np.int64), fiber_radius=np.full(40, 0.15))
    assert np.allclose(frame.member_length, 10.0) and len(np.unique(frame.element_member)) == 1
    validate_network(frame)
    stub = straight_beam(1.0, 4, 0.6)  # L/r = 1.7
    with pytest.raises(NetworkError, match="member length"):
        validate_network(stub)


def test_members_split_at_junctions():
    """Three branches meeting at one node are three members; a kink (two elements) is not a split."""
    from fenics_fibers.network.model import Network

    nodes = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [1, 1, 0], [1, 2, 0], [2, 1, 0]], dtype=float)
    elements = np.array([[0, 1], [1, 2], [1, 3], [3, 4], [3, 5]])
    net = Network(nodes=nodes, elements=elements, element_fiber=np.arange(5), fiber_radius=np.full(5, 0.01),
                  box=np.array([[0, 0, 0], [2, 2, 0.0]]), groups={})
    m = net.element_member
    assert len(np.unique(m)) == 5  # nodes 1 and 3 are junctions (degree 3): every element is a member
    kink = Network(nodes=nodes[:3] + [[0, 0, 0], [0, 0.5, 0], [0, 0, 0]], elements=elements[:2],
                   element_fiber=np.arange(2), fiber_radius=np.full(2, 0.01),
                   box=np.array([[0, 0, 0], [2, 2, 0.0]]), groups={})
    assert len(np.unique(kink.element_member)) == 1
    assert kink.member_length[0] == pytest.approx(2 * np.hypot(1.0, 0.5))


def test_one_element_per_fiber_warns():
    """One P1P1 element per fiber locks (docs/defaults.md): a warning naming the share of
    single-element members; 2 elements per fiber give none."""
    import warnings

    from fenics_fibers._mpi import MPI
    from fenics_fibers.errors import LockingWarning
    from fenics_fibers.mesh import create_network_mesh
    from fenics_fibers.physics.beam import BeamSystem

    one = generate_network(LatticeParameters(cells=3, cell_size=5.0, elements_per_fiber=1, seed=1))
    with pytest.warns(LockingWarning, match="members .* are one P1P1"):
        BeamSystem(create_network_mesh(one, MPI.COMM_SELF))
    two = generate_network(LatticeParameters(cells=3, cell_size=5.0, elements_per_fiber=2, seed=1))
    with warnings.catch_warnings():
        warnings.simplefilter("error", LockingWarning)
        BeamSystem(create_network_mesh(two, MPI.COMM_SELF))
        BeamSystem(create_network_mesh(one, MPI.COMM_SELF), model="truss")


def test_face_groups_hold_the_same_material_at_every_refinement():
    """A face group holds the lattice nodes on the plane and, at m > 1 elements per fiber,
    the inner nodes of the fibers that lie in the plane - and nothing else. Along such a
    fiber the held displacement components vanish between its ends already at m = 1 (P1
    interpolation of held end values), so the boundary condition is the same at every m;
    only the node count grows."""
    nets = {m: generate_network(LatticeParameters(cells=3, cell_size=5.0, elements_per_fiber=m, seed=4))
            for m in (1, 2, 4)}
    base = nets[1]
    for face, nodes in base.groups.items():
        ref = {tuple(np.round(base.nodes[n], 9)) for n in nodes}
        for m, net in nets.items():
            grp = net.groups[face]
            lattice = {tuple(np.round(net.nodes[n], 9)) for n in grp if net.node_fiber_degree[n] != 0
                       and net.node_element_degree[n] != 2 or tuple(np.round(net.nodes[n], 9)) in ref}
            assert lattice == ref, (face, m)
            on = np.zeros(net.num_nodes, dtype=bool)
            on[grp] = True
            for n in grp:
                if tuple(np.round(net.nodes[n], 9)) in ref:
                    continue
                # an inner fiber node: every element of its fiber has both ends on the face
                fib = net.element_fiber[np.nonzero((net.elements == n).any(axis=1))[0][0]]
                assert on[net.elements[net.element_fiber == fib]].all(), (face, m, n)
    # the case is not vacuous: some fibers lie in a face plane, so the groups do grow with m
    assert sum(len(nets[4].groups[f]) - len(base.groups[f]) for f in base.groups) > 0


def test_a_lattice_whose_dilution_empties_a_face_is_refused():
    """2 cells at z 3.0, seed 2: dilution leaves no node on the z0 face; such a network could
    not be gripped there and its file would not say where the box ends (found by the
    round-trip property test)."""
    with pytest.raises(InputError, match="no node on the z0 face"):
        generate_network(LatticeParameters(cells=2, cell_size=5.0, z=3.0, jitter=0.0, elements_per_fiber=1, seed=2,
                                           radius=0.25, z_tolerance=0.1))
