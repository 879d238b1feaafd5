r"""Virtual bead probes: a rigid sphere in the network, as in optical-tweezers microrheology.

The paper measures local stiffness with 3.5 um beads held in optical traps (Methods 2.1.2)
and simulates it with single-node displacements; this module puts both on one axis.

**Geometry.** :func:`insert_beads` splits every fiber element that crosses a bead's
surface at the intersection (reference configuration), so each bead owns the nodes inside
or on its sphere. Splitting only adds nodes along straight fibers.

**Rigid coupling, exactly.** At a stored (stretched) state the bead nodes move as one
rigid body with generalised coordinates :math:`q = (U, \Omega)` (translation, rotation
about the current bead centre :math:`c`): :math:`\delta u_i = \delta U + \delta\Omega
\times (x_i - c)` and :math:`\delta\omega_i = \delta\Omega` (converted to the rotation
unknown with :math:`T(\theta_i)^{-1}`). Prescribing the six unit rigid motions on the bead
nodes (all other supports as for single-node probes) and solving the constrained tangent
once per motion, with one factorisation, gives the bead stiffness
:math:`K_q = T^T K_{\text{condensed}} T` (6x6) by virtual work: this is the exact
elimination of the rigid-body constraint, with no penalty springs. A trapped bead is free
to rotate and to move sideways, so its stiffness along :math:`e` is :math:`k = 1/(K_q^{-1})_{ee}`
(``tangent``); ``clamped`` reports :math:`(K_q)_{ee}` (bead held in every other direction).
The ``displacement`` method moves the bead by :math:`\delta` along :math:`e` nonlinearly and
iterates the other five coordinates to zero force.

**Modulus.** A bead of radius :math:`a` in an elastic continuum of shear modulus
:math:`G` has :math:`k = 6 \pi a G` (Stokes), so :math:`G_{eff} = k / (6\pi a)`
(:func:`fenics_fibers.analysis.microrheology.effective_modulus`), and simulated and
measured values share a plot.

Approximation: the bead is attached (rigid) only while probing; during the stretch its
fibers are free, as if the bead were perfectly compliant. For beads much smaller than the
probed region this changes the local deformation little; it is stated in the outputs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from fenics_fibers._mpi import MPI
from fenics_fibers.errors import InputError
from fenics_fibers.network.inclusions import nodes_in_sphere, sphere_crossings, split_at_spheres
from fenics_fibers.network.model import Network
from fenics_fibers.physics.rotations import np_tangent_operator
from fenics_fibers.problem import Constraint, StaticProblem
from fenics_fibers.scenes.probes import probe_constraints
from fenics_fibers.solver.continuation import Continuation, ContinuationOptions
from fenics_fibers.solver.newton import NewtonOptions
from fenics_fibers.solver.state import restore, snapshot
from fenics_fibers.solver.tangent import Tangent

__all__ = ["BEAD_METHODS", "BeadOptions", "insert_beads", "choose_bead_centres", "BeadProbes"]

BEAD_METHODS = ("tangent", "clamped", "displacement")
_DIRS = {"x": 0, "y": 1, "z": 2}


@dataclass
class BeadOptions:
    """Options of the bead probes.

    Args:
        count: Number of beads (0: none).
        radius: Bead radius in um (paper: 3.5 um beads, radius 1.75 um).
        centres: Explicit bead centres (um) instead of random ones.
        seed: Random seed of the bead positions.
        region: Beads are placed in the central cube of this fraction of the box edge.
        min_fibers: A bead must be crossed by at least this many fiber elements.
        directions: Probe directions.
        methods: Among :data:`BEAD_METHODS`.
        displacement: Amplitude of the ``displacement`` method, um.
    """

    count: int = 0
    radius: float = 1.75
    centres: Sequence[Sequence[float]] | None = None
    seed: int = 0
    region: float = 0.4
    min_fibers: int = 3
    directions: Sequence[str] = ("x", "y")
    methods: Sequence[str] = ("tangent", "clamped")
    displacement: float = 0.05

    def __post_init__(self) -> None:
        if not (np.isfinite(self.radius) and self.radius > 0):
            raise InputError("bead radius must be positive (um)", field="bead_radius", value=self.radius)
        from fenics_fibers.units import check_length

        check_length(self.radius, "bead radius", field="bead_radius")
        check_length(self.displacement, "probe displacement", field="bead_displacement")
        for m in self.methods:
            if m not in BEAD_METHODS:
                raise InputError(f"unknown bead method (use {', '.join(BEAD_METHODS)})", field="bead_method", value=m)
        for d in self.directions:
            if d not in _DIRS:
                raise InputError("bead direction must be x, y or z", field="bead_directions", value=d)
        if not 0 < self.region <= 1:
            raise InputError("region must be a fraction in (0, 1]", field="bead_region", value=self.region)

    @property
    def active(self) -> bool:
        """True if there are beads."""
        return self.count > 0 or bool(self.centres)


def insert_beads(network: Network, centres: npt.ArrayLike, radius: float
                 ) -> tuple[Network, list[npt.NDArray[np.int64]]]:
    """Split the elements crossing each bead surface and collect the bead nodes.

    Args:
        network: The network.
        centres: Bead centres (B, 3), um.
        radius: Bead radius, um.

    Returns:
        ``(network, bead_nodes)``: the network with new nodes appended (old node indices
        unchanged, sub-elements in chain order) and the nodes inside or on each bead.
    """
    centres = np.atleast_2d(np.asarray(centres, dtype=np.float64))
    net = split_at_spheres(network, centres, radius, "beads")
    return net, [nodes_in_sphere(net, c, radius) for c in centres]


def choose_bead_centres(network: Network, count: int, radius: float, seed: int = 0, region: float = 0.4,
                        min_fibers: int = 3, attempts: int = 20000) -> npt.NDArray[np.float64]:
    """Reproducible random bead centres in the central region, apart and crossed by fibers.

    Args:
        network: The network (coordinates in um).
        count: Number of beads.
        radius: Bead radius (um). Centres are at least 2.5 radii apart.
        seed: Seed of the random generator (same seed, same centres).
        region: Edge of the central cube the centres are drawn from, as a fraction of the
            box edge (0.4: the central 40 %).
        min_fibers: Fewest element crossings of the bead surface for a bead to count as held
            by fibers.
        attempts: Random draws before giving up.

    Returns:
        Bead centres, shape (count, 3), um.

    Raises:
        InputError: If ``count`` beads cannot be placed.
    """
    rng = np.random.default_rng(seed)
    centre = network.box.mean(axis=0)
    half = 0.5 * region * network.size
    x = network.nodes
    chosen: list[npt.NDArray] = []
    for _ in range(attempts):
        if len(chosen) == count:
            break
        c = centre + (2 * rng.random(3) - 1) * half
        if any(np.linalg.norm(c - o) < 2.5 * radius for o in chosen):
            continue
        d0 = np.linalg.norm(x[network.elements[:, 0]] - c, axis=1)
        near = np.nonzero(d0 <= radius + network.element_length + 1e-9)[0]
        crossing = sum(1 for e in near if sphere_crossings(*x[network.elements[e]], c, radius))
        if crossing >= min_fibers:
            chosen.append(c)
    if len(chosen) < count:
        raise InputError(f"could place only {len(chosen)} beads crossed by >= {min_fibers} fibers in the central "
                         "region (make it larger or the beads fewer)", field="beads", value=count)
    return np.round(np.array(chosen), 6)


@dataclass
class BeadProbes:
    """Rigid-bead stiffness at the current state of a problem (restored afterwards).

    Args:
        stretch: The problem whose state is probed.
        supports: The stretching supports.
        bead_nodes: Network nodes of each bead.
        radius: Bead radius, um.
        options: Bead options.
        newton: Newton options for the displacement method.
        base: The face that keeps its stretching supports.
    """

    stretch: StaticProblem
    supports: Sequence[Constraint]
    bead_nodes: list[npt.NDArray[np.int64]]
    radius: float
    options: BeadOptions = field(default_factory=BeadOptions)
    newton: NewtonOptions = field(default_factory=NewtonOptions)
    base: str = "bottom"

    def __post_init__(self) -> None:
        self.base_constraints = probe_constraints(self.supports, self.base)
        self.problems = [StaticProblem(self.stretch.system, self.base_constraints + [
            Constraint(f"bead{i}", list(range(6)), 0.0, nodes=nodes, hold=True)])
            for i, nodes in enumerate(self.bead_nodes)]
        self.factorizations = 0

    def _rigid_modes(self, nodes: npt.NDArray[np.int64]) -> tuple[npt.NDArray, npt.NDArray]:
        """(modes, centre): modes[k] is the (len(nodes), 6) nodal motion of rigid mode k."""
        s = self.stretch.system
        vals = s.nodal_values(nodes)
        xcur = s.nm.network.nodes[nodes] + vals[:, :3]
        centre = xcur.mean(axis=0)
        tinv = np.linalg.inv(np_tangent_operator(vals[:, 3:])) if s.has_rotations else None
        modes = np.zeros((6, len(nodes), 6))
        for k in range(3):
            e = np.zeros(3)
            e[k] = 1.0
            modes[k, :, :3] = e
            modes[3 + k, :, :3] = np.cross(e, xcur - centre)
            if tinv is not None:
                modes[3 + k, :, 3:] = tinv @ e
        return modes, centre

    def _bead_stiffness(self, i: int) -> npt.NDArray[np.float64]:
        """K_q (6x6) of bead i at the current state."""
        p = self.problems[i]
        s = p.system
        nodes = self.bead_nodes[i]
        modes, _ = self._rigid_modes(nodes)
        pos, dofs = s.owned_node_dofs(nodes)
        v = s.nm.node_vertex(nodes)
        local = v >= 0
        tan = Tangent(p)
        self.factorizations += 1
        K = np.zeros((6, 6))
        for j in range(6):
            gdot = np.zeros_like(s.w.x.array)
            gdot[s.vertex_dofs[v[local]].ravel()] = modes[j][local].ravel()
            _, rdot = tan.response(gdot)
            for k in range(6):
                K[k, j] = float(np.sum(rdot[dofs] * modes[k][pos])) if len(pos) else 0.0
        tan.destroy()
        K = self.stretch.comm.allreduce(K, op=MPI.SUM)
        return 0.5 * (K + K.T)

    def measure(self) -> list[dict]:
        """Rows ``{bead, direction, method, k_uN_per_um, G_eff_Pa}`` for every bead."""
        o = self.options
        stored = snapshot(self.stretch)
        rows = []
        for i in range(len(self.bead_nodes)):
            self.problems[i].hold_current()
            K = self._bead_stiffness(i)
            C = np.linalg.inv(K)
            for d in o.directions:
                j = _DIRS[d]
                for method, k in (("tangent", 1.0 / C[j, j]), ("clamped", K[j, j])):
                    if method in o.methods:
                        rows.append({"bead": i, "direction": d, "method": method, "k_uN_per_um": k,
                                     "G_eff_Pa": k / (6 * np.pi * self.radius) * 1e6})
                if "displacement" in o.methods:
                    k = self._displacement_probe(i, j, K)
                    rows.append({"bead": i, "direction": d, "method": "displacement", "k_uN_per_um": k,
                                 "G_eff_Pa": k / (6 * np.pi * self.radius) * 1e6})
                    restore(self.stretch, stored)
        restore(self.stretch, stored)
        return rows

    def _displacement_probe(self, i: int, j: int, K: npt.NDArray[np.float64]) -> float:
        """Move bead i by delta along j (nonlinear), the other 5 coordinates iterated to zero force."""
        s = self.stretch.system
        nodes = self.bead_nodes[i]
        modes, _ = self._rigid_modes(nodes)
        delta = self.options.displacement
        q = np.zeros(6)
        q[j] = delta
        others = [k for k in range(6) if k != j]
        stored = snapshot(self.stretch)
        base_vals = s.nodal_values(nodes)
        f = np.zeros(6)
        for _ in range(4):
            target = base_vals + np.tensordot(q, modes, axes=1)
            cons = self.base_constraints + [
                Constraint(f"bead{i}_{c}", [c], (lambda t, n=n, v=float(target[m, c] - base_vals[m, c]): t * v),
                           nodes=np.array([n]), hold=True)
                for m, n in enumerate(nodes) for c in range(6)]
            restore(self.stretch, stored)
            prob = StaticProblem(s, cons)
            cont = Continuation(prob, self.newton, ContinuationOptions(initial_step=0.5, max_step=0.5))
            cont.run([0.5, 1.0])
            self.factorizations += cont.counters["factorizations"]
            cont.close()
            pos, dofs = s.owned_node_dofs(nodes)
            rows = prob._reaction_rows
            f = np.array([float(np.sum(rows[dofs] * modes[k][pos])) if len(pos) else 0.0 for k in range(6)])
            f = self.stretch.comm.allreduce(f, op=MPI.SUM)
            res = f[others]
            if np.max(np.abs(res)) <= 1e-6 * abs(f[j]):
                break
            q[others] -= np.linalg.solve(K[np.ix_(others, others)], res)
        return float(f[j] / delta)
