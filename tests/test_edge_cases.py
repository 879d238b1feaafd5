"""Numerical edge cases (issue 6): extremely slender fibers, near-isostatic networks,
fibers shorter than their radius. Each gives a correct equilibrium (residual below
Newton's own tolerance, no negative eigenvalue, finite numbers) or a clear message."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fenics_fibers._mpi import MPI
from fenics_fibers.io.msh import read_msh, write_msh
from fenics_fibers.network import LatticeParameters, generate_network
from fenics_fibers.scenes.probes import ProbeOptions
from fenics_fibers.scenes.tensile import TensileOptions, TensileTest
from fenics_fibers.solver.minimize import negative_eigenvalue_count


def _check_equilibrium(test, rows):
    p = test.problem
    p.to_vec(p.x)
    p.residual(p.x, p.b)
    fn, mn = p.residual_norms(p.b)
    tf, tm = test.continuation.solver.tolerances()
    assert fn <= tf and mn <= tm
    assert negative_eigenvalue_count(p) == 0
    for r in rows:
        for k, v in r.items():
            # NaN by definition: the lateral strain along the axis, ratios at zero strain
            if isinstance(v, float) and k not in ("Us_over_Ub", "poisson", "modulus_fd_MPa", "lateral_strain_y"):
                assert np.isfinite(v), k


def test_extremely_slender_fibers(tmp_path):
    net = generate_network(LatticeParameters(cells=3, cell_size=5.0, z=3.7, jitter=1.0, seed=2, radius=2e-3))
    kappa = net.fiber_radius**2 / (4 * net.fiber_length**2)
    assert kappa.min() < 1e-7
    test = TensileTest(net, TensileOptions(strains=[0.05, 0.1], probes=ProbeOptions(count=2), fields=False),
                       comm=MPI.COMM_SELF)
    rows = test.run(tmp_path)
    _check_equilibrium(test, rows)
    assert rows[-1]["stress_MPa"] > 0
    assert all(np.isfinite(r["k_uN_per_um"]) and r["k_uN_per_um"] > 0 for r in test.probe_rows)


def test_near_isostatic_network(tmp_path):
    net = generate_network(LatticeParameters(cells=3, cell_size=5.0, z=5.9, jitter=1.0, seed=2, radius=0.1))
    assert abs(net.mean_connectivity - 5.9) <= 0.05
    test = TensileTest(net, TensileOptions(strains=[0.05, 0.1], probes=ProbeOptions(count=2), fields=False),
                       comm=MPI.COMM_SELF)
    rows = test.run(tmp_path)
    _check_equilibrium(test, rows)
    assert all(r["modulus_MPa"] > 0 for r in rows)  # a stable state has a positive tangent modulus


def test_fibers_shorter_than_their_radius_warn_and_solve(tmp_path):
    net = generate_network(LatticeParameters(cells=3, cell_size=5.0, z=3.7, jitter=1.0, seed=2, radius=0.1))
    r = net.fiber_radius.copy()
    short = np.argsort(net.fiber_length)[:3]
    r[short] = 1.2 * net.fiber_length[short]  # thick stubs
    path = write_msh(net.with_radius(r), tmp_path / "stubs.msh")
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        thick = read_msh(path)
    assert any("shorter than their radius" in str(x.message) for x in w)
    test = TensileTest(thick, TensileOptions(strains=[0.05], probes=ProbeOptions(count=0), fields=False),
                       comm=MPI.COMM_SELF)
    rows = test.run(tmp_path / "out")
    _check_equilibrium(test, rows)


@settings(max_examples=10, deadline=None)
@given(cells=st.integers(2, 4), z=st.floats(2.8, 6.0), jitter=st.floats(0.0, 2.0), m=st.integers(1, 3),
       seed=st.integers(0, 2**31), radius=st.floats(0.01, 0.3))
def test_file_round_trip_is_exact_property(tmp_path_factory, cells, z, jitter, m, seed, radius):
    try:
        net = generate_network(LatticeParameters(cells=cells, cell_size=5.0, z=z, jitter=jitter, elements_per_fiber=m,
                                                 seed=seed, radius=radius, z_tolerance=0.1))
    except Exception:  # small lattices cannot reach every z (tested elsewhere)
        return
    path = write_msh(net, tmp_path_factory.mktemp("rt") / "n.msh")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        back = read_msh(path)
    assert back.equals(net)
    assert np.array_equal(back.node_kind, net.node_kind)


def test_locking_discretisations_warn_and_the_defaults_do_not():
    import warnings

    from fenics_fibers.errors import LockingWarning
    from fenics_fibers.physics.beam import Discretisation

    for label in ("P1P1-q2", "P2P1-q3", "P2P2-q4"):
        with pytest.warns(LockingWarning, match=label):
            Discretisation.parse(label)
    with warnings.catch_warnings():
        warnings.simplefilter("error", LockingWarning)
        for label in ("P1P1", "P2P1", "P2P1-q2", "P2P2"):
            Discretisation.parse(label)
