"""The ``relative`` rotation interpolation (objective, path independent) against ``vector``.

Each test builds states by hand (random displacements and rotations on a small network)
or runs a short stretch, and checks a property the relative form has by construction and
the vector form lacks: the energy is a function of the nodal rotations only (unchanged by
a rebase, by the route to a state and by a superposed rigid rotation), and its derivatives
are those of that energy.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fenics_fibers._mpi import MPI
from fenics_fibers.errors import InputError
from fenics_fibers.mesh import create_network_mesh
from fenics_fibers.network import LatticeParameters, generate_network
from fenics_fibers.physics.beam import BeamSystem, Discretisation
from fenics_fibers.physics.rotations import np_quat_exp, np_quat_matrix, np_quat_mul

import dolfinx.fem  # noqa: E402
import dolfinx.fem.petsc as fp  # noqa: E402
import dolfinx.la  # noqa: E402

from fenics_fibers.verification import cases as V  # noqa: E402  (the roll-up case and its reference)
from fenics_fibers.verification.table import DISCS  # noqa: E402


def _network():
    return generate_network(LatticeParameters(cells=2, cell_size=5.0, z=3.7, jitter=1.0, seed=3, radius=0.1))


def _system(interp: str, comm=MPI.COMM_SELF) -> BeamSystem:  # noqa: ANN001
    return BeamSystem(create_network_mesh(_network(), comm), rotation_interpolation=interp)


def _set(s: BeamSystem, u: np.ndarray, theta: np.ndarray) -> None:
    """Nodal displacement and rotation unknown of every local vertex (arrays per network node)."""
    v = s.nm.vertex_node
    s.w.x.array[s.vertex_dofs[:, :3]] = u[v]
    s.w.x.array[s.vertex_dofs[:, 3:]] = theta[v]
    s.w.x.scatter_forward()


def _state(n: int, spread: float = 0.8, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.normal(0, 0.3, (n, 3)), rng.normal(0, spread, (n, 3))


def _quat_log(q: np.ndarray) -> np.ndarray:
    """Rotation vectors d with np_quat_exp(d) = q exactly (sign kept: angles up to 2 pi)."""
    v = q[:, 1:]
    s = np.linalg.norm(v, axis=1, keepdims=True)
    return 2 * np.arctan2(s, q[:, :1]) * v / np.where(s > 0, s, 1.0)


def test_relative_energy_depends_on_the_nodal_rotations_only():
    """Two routes to the same nodal rotations: directly, and through a rebase at a state on
    the way. The relative form gives the same energy to round-off; the vector form does
    not (its energy after a rebase is a different function of the nodal rotations)."""
    out = {}
    for interp in ("relative", "vector"):
        s = _system(interp)
        n = s.nm.network.num_nodes
        u, th_total = _state(n)
        _, th_half = _state(n, spread=0.5, seed=2)
        _set(s, u, th_total)
        direct = s.total_energy()
        _set(s, u, th_half)
        s.rebase()
        # the increment d with exp(d) exp(th_half) = exp(th_total), as quaternions
        d = _quat_log(np_quat_mul(np_quat_exp(th_total), np_quat_exp(th_half) * np.array([1, -1, -1, -1])))
        assert np.allclose(np_quat_mul(np_quat_exp(d), np_quat_exp(th_half)), np_quat_exp(th_total), atol=1e-12)
        _set(s, u, d)
        out[interp] = (direct, s.total_energy())
    direct, routed = out["relative"]
    assert abs(routed - direct) < 1e-11 * direct, out
    direct, routed = out["vector"]
    assert abs(routed - direct) > 1e-4 * direct, out  # the property is not trivial


def test_relative_energy_is_objective():
    """A rigid rotation Q superposed on a deformed state (positions x -> Q x, nodal
    rotations R -> Q R) leaves the relative form's energy unchanged."""
    s = _system("relative")
    net = s.nm.network
    u, th = _state(net.num_nodes)
    _set(s, u, th)
    e0 = s.total_energy()
    q = np_quat_exp(np.array([0.7, -1.9, 1.2]))
    Q = np_quat_matrix(q)
    x = net.nodes + u
    _set(s, x @ Q.T - net.nodes, np.zeros_like(th))
    v = s.nm.vertex_node
    s.set_rotation_state((None, None, np_quat_mul(q[None], np_quat_mul(np_quat_exp(th[v]), s.node_quaternions))))
    assert abs(s.total_energy() - e0) < 1e-11 * e0


@pytest.mark.parametrize("spread", [0.05, 1.0])
def test_relative_derivatives_match_the_energy(spread):
    """Central differences of the energy and of the residual along a random direction,
    at a state with small and with large rotations on top of a random base."""
    s = _system("relative")
    n = len(s.nm.vertex_node)
    rng = np.random.default_rng(4)
    s.set_rotation_state((None, None, np_quat_exp(rng.normal(0, 1.5, (n, 3)))))
    u, th = _state(s.nm.network.num_nodes, spread=spread)
    _set(s, u, th)
    x0 = s.w.x.array.copy()
    d = rng.normal(0, 1, x0.size)

    def at(v: np.ndarray) -> tuple[float, np.ndarray]:
        s.w.x.array[:] = v
        s.w.x.scatter_forward()
        return s.total_energy(), fp.assemble_vector(s.residual_form).array.copy()

    _, r0 = at(x0)
    A = fp.assemble_matrix(s.jacobian_form)
    A.assemble()
    dv, jd = A.createVecs()
    dv.array[:] = d
    A.mult(dv, jd)
    # eps = 1e-6: truncation ~ eps^2, round-off ~ 1e-16 U / eps, both below 1e-8 of the slope
    # (a wrong derivative term is off by O(1))
    eps = 1e-6
    (ep, rp), (em, rm) = at(x0 + eps * d), at(x0 - eps * d)
    assert abs((ep - em) / (2 * eps) - r0 @ d) < 1e-7 * abs(r0 @ d)
    assert np.linalg.norm((rp - rm) / (2 * eps) - jd.array) < 1e-7 * np.linalg.norm(jd.array)
    A.destroy()


def test_relative_rollup_closes_the_circle():
    """The end-moment roll-up (one turn, rotations rebased past 1 rad): the circle closes
    and the energy is the exact M^2 L / (2 EI), as for the vector form."""
    out = V.rollup(20, DISCS["P1P1-q1"], rotation_update="auto", comm=MPI.COMM_SELF,
                   rotation_interpolation="relative")
    assert out["closure"][1] < 1e-8
    assert abs(out["tip_angle_end"] - 2 * math.pi) < 1e-8
    assert abs(out["energy"] - out["energy_exact"]) < 1e-9 * out["energy_exact"]


def test_relative_records_are_the_same_under_every_rotation_update(tmp_path):
    """A short stretch with auto, total and incremental rotation updates: with the relative
    form every record (stress, energy) agrees to solver tolerance."""
    from fenics_fibers.scenes.probes import ProbeOptions
    from fenics_fibers.scenes.tensile import TensileOptions, TensileTest

    net = generate_network(LatticeParameters(cells=3, cell_size=5.0, z=3.7, jitter=2.0, seed=1, radius=0.15))
    rows = {}
    for update in ("auto", "total", "incremental"):
        test = TensileTest(net, TensileOptions(max_strain=0.2, record_every=0.05, probes=ProbeOptions(count=0),
                                               fields=False, rotation_update=update,
                                               rotation_interpolation="relative"), comm=MPI.COMM_SELF)
        rows[update] = test.run(tmp_path / update)
    assert max(r["max_rotation_rad"] for r in rows["auto"]) > 1.0  # rebases happened
    U = max(r["U_total"] for r in rows["auto"])
    sigma = max(abs(r["stress_MPa"]) for r in rows["auto"])
    for update in ("total", "incremental"):
        assert len(rows[update]) == len(rows["auto"])
        for a, b in zip(rows["auto"], rows[update]):
            assert abs(a["U_total"] - b["U_total"]) < 1e-8 * U, (update, a["strain"])
            assert abs(a["stress_MPa"] - b["stress_MPa"]) < 1e-7 * sigma, (update, a["strain"])


def test_relative_state_round_trip():
    """gather_state / scatter_state keep the nodal base quaternions exactly."""
    from fenics_fibers.problem import Constraint, StaticProblem
    from fenics_fibers.solver.state import gather_state, scatter_state

    probs = []
    for _ in range(2):
        s = _system("relative")
        probs.append(StaticProblem(s, [Constraint(next(iter(s.nm.network.groups)), range(6))]))
    s = probs[0].system
    u, th = _state(s.nm.network.num_nodes, spread=1.2)
    _set(s, u, th)
    s.rebase()
    _set(s, u, 0.3 * th)
    data = gather_state(probs[0])
    scatter_state(probs[1], data)
    assert probs[1].system.total_energy() == pytest.approx(s.total_energy(), rel=1e-14)


def test_relative_needs_linear_rotations():
    nm = create_network_mesh(_network(), MPI.COMM_SELF)
    with pytest.raises(InputError, match="rotation_interpolation"):
        BeamSystem(nm, discretisation=Discretisation(2, 2, 2), rotation_interpolation="relative")
    with pytest.raises(InputError, match="rotation_interpolation"):
        BeamSystem(nm, rotation_interpolation="quaternion")


@pytest.mark.mpi
def test_relative_energy_on_two_ranks_matches_one():
    """The same state (random base, rotations and displacements) gives the same energy and
    residual norm on 1 rank and on the ranks of COMM_WORLD (ghost base rotations agree)."""
    vals = []
    for comm in (MPI.COMM_SELF, MPI.COMM_WORLD):
        s = _system("relative", comm)
        n = s.nm.network.num_nodes
        rng = np.random.default_rng(7)
        base = np_quat_exp(rng.normal(0, 1.5, (n, 3)))
        s.set_rotation_state((None, None, base[s.nm.vertex_node]))
        u, th = _state(n, spread=1.0)
        _set(s, u, th)
        b = dolfinx.fem.assemble_vector(s.residual_form)
        b.scatter_reverse(dolfinx.la.InsertMode.add)
        nown = s.num_owned_dofs
        norm2 = comm.allreduce(float(b.array[:nown] @ b.array[:nown]), op=MPI.SUM)
        vals.append((s.total_energy(), math.sqrt(norm2)))
    assert vals[1][0] == pytest.approx(vals[0][0], rel=1e-12)
    assert vals[1][1] == pytest.approx(vals[0][1], rel=1e-12)
