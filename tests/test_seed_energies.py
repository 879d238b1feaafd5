"""The seed's energy estimators (Eqs. 5-7): hand values, invariance, the large-rotation bias,
and agreement with the integrated energies of a network at small strain."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fenics_fibers.analysis.seed_energies import seed_energies, seed_energies_from_vtu
from fenics_fibers.errors import InputError
from fenics_fibers.network import LatticeParameters, generate_network
from fenics_fibers.scenes.probes import ProbeOptions
from fenics_fibers.scenes.tensile import TensileOptions, TensileTest

E, NU, R = 10.0, 0.3, 0.1
A, I = math.pi * R**2, math.pi * R**4 / 4
G, J = E / (2 * (1 + NU)), math.pi * R**4 / 2


def test_one_element_by_hand():
    X = np.array([[0.0, 0, 0], [2.0, 0, 0]])
    u = np.array([[0.0, 0, 0], [0.2, 0, 0]])  # length 2 -> 2.2
    th = np.array([[0.0, 0, 0], [0.05, 0.0, 0.1]])  # twist 0.05 about the axis, bend 0.1 about z
    e = seed_energies(X, u, th, [[0, 1]], R, E, NU)
    assert e["stretch"] == pytest.approx(0.5 * E * A * 2.0 * math.log(1.1) ** 2, rel=1e-12)
    assert e["bending"] == pytest.approx(0.5 * E * I * 0.1**2 / 2.0, rel=1e-12)
    assert e["torsion"] == pytest.approx(0.5 * G * J * 0.05**2 / 2.0, rel=1e-12)


def test_rigid_motion_has_no_energy():
    rng = np.random.default_rng(3)
    X = rng.uniform(0, 5, (6, 3))
    cells = [[0, 1], [1, 2], [2, 3], [3, 4], [4, 5], [1, 4]]
    rot = Rotation.from_rotvec([0.4, -1.1, 0.7])
    u = rot.apply(X) - X + np.array([1.0, -2.0, 0.5])
    th = np.tile(rot.as_rotvec(), (6, 1))
    e = seed_energies(X, u, th, cells, R, E, NU)
    assert max(e.values()) < 1e-25


@pytest.mark.parametrize("phi", [0.5, math.pi / 2, 2.5])
def test_bending_is_overstated_after_a_large_rotation(phi):
    """Both nodes spun by phi about the element's axis, then a small relative bend delta:
    the true bending energy is EI/2 delta^2 / L, the difference of rotation vectors is
    larger by (phi/2) / sin(phi/2) (the inverse differential of the exponential map)."""
    delta, L = 1e-5, 1.0
    Ra = Rotation.from_rotvec([phi, 0, 0])
    Rb = Ra * Rotation.from_rotvec([0, delta, 0])  # bend about the material y axis
    X = np.array([[0.0, 0, 0], [L, 0, 0]])
    th = np.array([Ra.as_rotvec(), Rb.as_rotvec()])
    e = seed_energies(X, np.zeros((2, 3)), th, [[0, 1]], R, E, NU)
    true = 0.5 * E * I * delta**2 / L
    assert e["bending"] / true == pytest.approx(((phi / 2) / math.sin(phi / 2)) ** 2, rel=1e-4)
    assert e["torsion"] < 1e-8 * true


def test_bad_input():
    X = np.zeros((2, 3))
    with pytest.raises(InputError, match="axis"):
        seed_energies(X, X, X, [[0, 1]], R, E, NU, axis="material")
    with pytest.raises(InputError, match="zero length"):
        seed_energies(X, X, X, [[0, 1]], R, E, NU)
    with pytest.raises(InputError, match="rotation"):
        seed_energies(X, X, np.zeros((3, 3)), [[0, 1]], R, E, NU)


def test_bad_file(tmp_path):
    with pytest.raises(InputError, match="unreadable VTU") as info:
        seed_energies_from_vtu(tmp_path / "missing.vtu", E, NU)
    assert "missing.vtu" in str(info.value)


def test_estimators_match_the_integrated_energies_at_small_strain(tmp_path):
    """On a network at 0.1 % strain (small rotations) Eqs. 5-7 are the integrated energies
    of the two-node elements (P1 rotations: constant curvature; measured: within 1e-4);
    at 40 % the logarithmic strain of Eq. 5 is below the engineering strain of stretched
    fibers, so the seed's U_s and U_s/U_b are lower (measured: U_s 0.93x, U_s/U_b 0.76
    against 0.81)."""
    from fenics_fibers._mpi import MPI

    net = generate_network(LatticeParameters(cells=4, cell_size=5.0, z=3.7, jitter=2.0, seed=1, radius=0.15))
    opts = TensileOptions(strains=[0.001, 0.4], probes=ProbeOptions(count=0), fields=True)
    TensileTest(net, opts, comm=MPI.COMM_SELF).run(tmp_path)
    small = seed_energies_from_vtu(tmp_path / "fields" / "stretch_0001.vtu", E, NU)
    for part in ("stretch", "bending", "torsion"):
        assert small["seed"][part] == pytest.approx(small["exact"][part], rel=1e-3), part
    large = seed_energies_from_vtu(tmp_path / "fields" / "stretch_0002.vtu", E, NU)
    s, x = large["seed"], large["exact"]
    assert s["stretch"] < 0.95 * x["stretch"]
    assert s["stretch"] / s["bending"] < 0.97 * x["stretch"] / x["bending"]
