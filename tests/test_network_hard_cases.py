"""Hard cases on networks (issue 8): snap-throughs passed by the energy-descent fallback,
a one-step request to 60 % strain, lateral compression."""

from __future__ import annotations

import numpy as np
import pytest

from fenics_fibers._mpi import MPI
from fenics_fibers.errors import ConvergenceError
from fenics_fibers.network import LatticeParameters, generate_network
from fenics_fibers.scenes.probes import ProbeOptions
from fenics_fibers.scenes.tensile import TensileOptions, TensileTest
from fenics_fibers.solver.continuation import ContinuationOptions
from fenics_fibers.solver.minimize import negative_eigenvalue_count


def snapping_network():
    # the prototype's network of the notes, 5^3 cells: snaps near 48 % strain
    return generate_network(LatticeParameters(cells=5, cell_size=5.0, z=3.7, jitter=3.5, seed=1, radius=0.15))


def test_one_requested_step_to_60_percent_passes_snaps(tmp_path):
    net = snapping_network()
    opts = TensileOptions(strains=[0.6], probes=ProbeOptions(count=0), fields=False,
                          continuation=ContinuationOptions(initial_step=0.6))
    test = TensileTest(net, opts, comm=MPI.COMM_SELF)
    rows = test.run(tmp_path)
    c = test.continuation
    assert rows[-1]["strain"] == 0.6
    # the engine adapted its steps and passed at least one snap-through with the fallback
    assert c.counters["steps"] > 5
    assert c.counters["fallbacks"] >= 1 and len(c.snaps) >= 1
    for snap in c.snaps:
        assert 0.3 < snap.lam_to <= 0.6  # the last step may end in a snap
        assert snap.energy_released > 0  # a snap releases elastic energy
    # the final state is a static equilibrium (residual below Newton's own tolerance) and stable
    p = test.problem
    p.to_vec(p.x)
    p.residual(p.x, p.b)
    fn, mn = p.residual_norms(p.b)
    tf, tm = c.solver.tolerances()
    assert fn <= tf and mn <= tm
    assert negative_eigenvalue_count(p) == 0
    # the fallback log says which method converged each time
    methods = {r.method for r in c.log if r.converged}
    assert "descent" in methods and "newton" in methods


def test_newton_with_step_cutting_alone_fails_at_the_snap(tmp_path):
    net = snapping_network()
    opts = TensileOptions(strains=[0.45, 0.5], probes=ProbeOptions(count=0), fields=False, check_stability=False,
                          continuation=ContinuationOptions(fallback="none", min_step=1e-4))
    test = TensileTest(net, opts, comm=MPI.COMM_SELF)
    with pytest.raises(ConvergenceError) as info:
        test.run(tmp_path)
    # it fails between the snap's neighbours, keeps the last converged state and says where
    assert 0.45 < info.value.load < 0.5
    assert (tmp_path / "last_converged.npz").exists()
    assert "no method converged" in str(info.value)


def test_lateral_compression_softens_and_stays_stable(tmp_path):
    net = generate_network(LatticeParameters(cells=4, cell_size=5.0, z=3.7, jitter=3.5, seed=1, radius=0.15))
    opts = TensileOptions(axis="x", max_strain=-0.2, record_every=0.05, probes=ProbeOptions(count=0), fields=False,
                          continuation=ContinuationOptions(max_step=0.01))
    test = TensileTest(net, opts, comm=MPI.COMM_SELF)
    rows = test.run(tmp_path)
    assert [r["strain"] for r in rows] == pytest.approx([0.0, -0.05, -0.1, -0.15, -0.2])
    k = np.array([r["modulus_MPa"] for r in rows])
    assert np.all(np.diff(k) < 0)  # compression softening of a fiber network
    assert all(r["stress_MPa"] < 0 for r in rows[1:])
    assert all(r["negative_eigenvalues"] == 0 for r in rows)
    last = rows[-1]
    if not test.continuation.snaps:
        assert abs(last["U_total"] - last["work_uN_um"]) / last["U_total"] < 5e-3


@pytest.mark.mpi(min_size=2)
def test_snaps_on_two_ranks_equal_serial(tmp_path_factory):
    """The fallback path (2-cycle detection, descent, polish, stability check, the local
    relaxation's residual gathering) on 2 ranks gives the serial result."""
    comm = MPI.COMM_WORLD
    net = snapping_network()
    folder = comm.bcast(str(tmp_path_factory.mktemp("snap2")) if comm.rank == 0 else None)
    results = {}
    for label, c in (("par", comm), ("ser", MPI.COMM_SELF)):
        opts = TensileOptions(strains=[0.45, 0.5], probes=ProbeOptions(count=2), fields=False,
                              continuation=ContinuationOptions(local_hops=3))
        test = TensileTest(net, opts, comm=c)
        rows = test.run(f"{folder}/{label}{'' if c.size > 1 else comm.rank}")
        results[label] = (rows, test.continuation.counters["fallbacks"], [r["k_uN_per_um"] for r in test.probe_rows])
    (rp, fp, kp), (rs, fs, ks) = results["par"], results["ser"]
    assert fp == fs >= 1
    for a, b in zip(rp, rs):
        assert a["force_uN"] == pytest.approx(b["force_uN"], rel=1e-8)
    assert kp == pytest.approx(ks, rel=1e-8)
