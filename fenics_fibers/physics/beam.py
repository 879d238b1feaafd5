r"""The beam system on a network mesh: function space, unknowns, energy and its derivatives.

The unknown :math:`w = (u, \theta)` has six components per node: displacement
:math:`u` (um) and rotation vector :math:`\theta` (rad). Shared nodes weld the fibers
(they transmit forces and moments). The internal energy is

.. math::

    U(w) = \int_{\text{network}} W(\Gamma(w), K(w))\, ds,

with the strain measures of the chosen model (:mod:`~fenics_fibers.physics.models`) and
the energy density of :mod:`~fenics_fibers.physics.energy`, integrated with
``quadrature_points`` Gauss points per element. The residual is :math:`F = \partial U /
\partial w` (uN, uN um) and the Jacobian its symmetric Hessian; both are UFL
derivatives of the one energy, so they are consistent by construction.

Discretisations (measured in ``benchmarks/``): P1 displacement / P1 rotation with one
Gauss point (reduced integration, as Abaqus B31) is locking-free and the default, and on
networks the most accurate per dof; P2/P1 with two points converges faster on single
smooth beams (roll-up, elastica). More Gauss points than the reduced rule lock and give a
:class:`~fenics_fibers.errors.LockingWarning` (docs/defaults.md).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import numpy.typing as npt

from fenics_fibers._mpi import MPI
from fenics_fibers.errors import InputError
from fenics_fibers.mesh import NetworkMesh
from fenics_fibers.physics.energy import ENERGY_PARTS, energy_density
from fenics_fibers.physics.material import Material, section_stiffness
from fenics_fibers.physics.models import MODELS, reissner_relative_strains
from fenics_fibers.physics.rotations import (
    np_quat_exp,
    np_quat_matrix,
    np_quat_mul,
    np_quaternion,
    np_rotation_matrix,
    np_rotation_vector,
    rotation_matrix,
    tangent_operator,
)

import basix.ufl  # noqa: E402
import dolfinx.fem as fem  # noqa: E402
import dolfinx.fem.petsc  # noqa: E402,F401
import dolfinx.la  # noqa: E402
import ufl  # noqa: E402

__all__ = ["Discretisation", "BeamSystem", "ROTATION_UPDATES", "ROTATION_INTERPOLATIONS",
           "check_rotation_interpolation"]

#: How rotations are carried between load steps: ``total`` (rotation vector from the
#: reference; singular at 2 pi), ``incremental`` (rebase before every load step) or
#: ``auto`` (rebase before a step once a nodal rotation exceeds :data:`AUTO_REBASE_ANGLE`;
#: identical to ``total`` until then).
ROTATION_UPDATES = ("total", "incremental", "auto")

#: How the rotation field is built between the nodes of an element (``reissner`` model):
#: ``relative`` (the rotation of the first end node times the exponential of the relative
#: rotation of the two ends; objective, and a rebase leaves the energy unchanged; needs P1
#: rotations) or ``vector`` (the rotation vector interpolated on top of a base rotation
#: stored at the integration points; a rebase changes the energy slightly).
ROTATION_INTERPOLATIONS = ("relative", "vector")

#: Rotation (rad) beyond which ``auto`` rebases. A rebase leaves a residual of the order of
#: |T(theta) - I| ~ theta^2/6 times the moments (the discrete rotation interpolation
#: changes), which the next step's Newton iterations remove; 1 rad keeps it small.
AUTO_REBASE_ANGLE = 1.0


def check_rotation_interpolation(value: str | None, disc: Discretisation) -> str:
    """The rotation interpolation to use (None: ``vector``), checked against the element.

    Raises:
        InputError: Not one of :data:`ROTATION_INTERPOLATIONS`, or ``relative`` with
            quadratic rotations.
    """
    value = "vector" if value is None else value
    if value not in ROTATION_INTERPOLATIONS:
        raise InputError(f"choose from {', '.join(ROTATION_INTERPOLATIONS)}", field="rotation_interpolation",
                         value=value)
    if value == "relative" and disc.rotation_degree != 1:
        raise InputError("the relative interpolation needs linear rotations (P1P1, P2P1); use vector",
                         field="rotation_interpolation", value=value)
    return value


@dataclass(frozen=True)
class Discretisation:
    """Finite element choice.

    Args:
        displacement_degree: Lagrange degree of u (1 or 2).
        rotation_degree: Lagrange degree of theta (1 or 2).
        quadrature_points: Gauss points per element (1 = reduced integration for P1).
    """

    displacement_degree: int = 1
    rotation_degree: int = 1
    quadrature_points: int = 1

    def __post_init__(self) -> None:
        for name in ("displacement_degree", "rotation_degree"):
            if getattr(self, name) not in (1, 2):
                raise InputError("degree must be 1 or 2", field=name, value=getattr(self, name))
        if not (1 <= self.quadrature_points <= 6):
            raise InputError("need 1 to 6 Gauss points per element", field="quadrature_points",
                             value=self.quadrature_points)
        if self.quadrature_points > max(self.displacement_degree, self.rotation_degree):
            import warnings

            from fenics_fibers.errors import LockingWarning

            warnings.warn(f"element {self.name}: more Gauss points than the reduced rule "
                          f"(q{max(self.displacement_degree, self.rotation_degree)}) lock for slender fibers "
                          "(measured: P1P1-q2 cantilever error 0.95 at L/r = 100; P2P1-q3 stress error 0.86 on a "
                          "network at 40 % strain; docs/verification.md, docs/defaults.md)",
                          LockingWarning, stacklevel=3)

    @property
    def quadrature_degree(self) -> int:
        """Polynomial degree integrated exactly by ``quadrature_points`` Gauss points."""
        return 2 * self.quadrature_points - 1

    @property
    def name(self) -> str:
        """Short label, e.g. ``P1P1-q1``."""
        return f"P{self.displacement_degree}P{self.rotation_degree}-q{self.quadrature_points}"

    @classmethod
    def parse(cls, text: str) -> Discretisation:
        """From a label ``PaPb`` or ``PaPb-qN`` (default N: 1 for P1P1, 2 otherwise)."""
        import re

        m = re.fullmatch(r"P([12])P([12])(?:-q(\d))?", text.strip())
        if not m:
            raise InputError("expected P1P1, P2P1, P2P2 or e.g. P2P1-q2", field="element", value=text)
        du, dr = int(m.group(1)), int(m.group(2))
        q = int(m.group(3)) if m.group(3) else (1 if du == dr == 1 else 2)
        return cls(du, dr, q)


def _warn_single_element_members(network, disc: Discretisation) -> None:  # noqa: ANN001
    """Warn when most members of a network are a single linear element.

    A P1-displacement element welded to junctions at both ends bends only through its end
    rotations: on a network with one element per fiber the stress at 0-40 % strain is 790 %
    off the converged value (docs/defaults.md, "elements per fiber").
    """
    label = network.element_member
    count = np.bincount(label)
    if disc.displacement_degree != 1 or len(count) < 10 or np.mean(count == 1) <= 0.5:
        return
    import warnings

    from fenics_fibers.errors import LockingWarning

    warnings.warn(f"{np.mean(count == 1):.0%} of the {len(count)} members (fibers between junctions) are one "
                  f"{disc.name} element: such a network is far too stiff (measured: stress 790 % off at "
                  "0-40 % strain against 8 elements per fiber; docs/defaults.md); use 2 or more elements per "
                  "fiber (the paper's 2, or 4 for absolute stiffness) or a P2 displacement element",
                  LockingWarning, stacklevel=3)


class BeamSystem:
    """Beams on a network mesh: spaces, unknown, energy, residual and Jacobian forms.

    Args:
        nm: The distributed network mesh.
        model: ``reissner`` (default), ``linear`` or ``truss``.
        material: Material (E in MPa, nu).
        discretisation: Element choice.
        rotation_update: See :data:`ROTATION_UPDATES`.
        rotation_interpolation: See :data:`ROTATION_INTERPOLATIONS` (None: ``vector``).
        element_E: Optional Young's modulus per network element (MPa).
        energy: Energy density law ``f(strains, t0, EA, GAs, GJ, EI) -> {part: UFL expr}``
            (default :func:`~fenics_fibers.physics.energy.energy_density`); the parts
            must include ``stretch``, ``bending``, ``torsion`` and ``shear``.
    """

    def __init__(self, nm: NetworkMesh, model: str = "reissner", material: Material | None = None,
                 discretisation: Discretisation | None = None, rotation_update: str = "auto",
                 element_E: npt.ArrayLike | None = None, energy=energy_density,  # noqa: ANN001
                 rotation_interpolation: str | None = None) -> None:
        if model not in MODELS:
            raise InputError(f"unknown beam model (choose from {', '.join(MODELS)})", field="model", value=model)
        if rotation_update not in ROTATION_UPDATES:
            raise InputError(f"choose from {', '.join(ROTATION_UPDATES)}", field="rotation_update",
                             value=rotation_update)
        self.nm = nm
        self.mesh = nm.mesh
        self.model = model
        self.material = material or Material()
        strain_fn, self.has_rotations, self.nonlinear = MODELS[model]
        self.rotation_update = rotation_update if model == "reissner" else "total"
        self._no_rebase = False
        self.disc = discretisation or Discretisation()
        if model != "truss":
            _warn_single_element_members(nm.network, self.disc)
        rotation_interpolation = check_rotation_interpolation(rotation_interpolation, self.disc)
        self.rotation_interpolation = rotation_interpolation if model == "reissner" else "vector"
        mesh = self.mesh
        cell = mesh.basix_cell()

        # --- function space: (u, theta), blocked when both are P1
        du, dr = self.disc.displacement_degree, self.disc.rotation_degree
        if du == dr:
            self.V = fem.functionspace(mesh, basix.ufl.element("Lagrange", cell, du, shape=(6,)))
            self._subs = [self.V.sub(c) for c in range(6)]
        else:
            me = basix.ufl.mixed_element([basix.ufl.element("Lagrange", cell, du, shape=(3,)),
                                          basix.ufl.element("Lagrange", cell, dr, shape=(3,))])
            self.V = fem.functionspace(mesh, me)
            self._subs = [self.V.sub(c // 3).sub(c % 3) for c in range(6)]
        self.w = fem.Function(self.V, name="w")
        self.dw = ufl.TrialFunction(self.V)
        self.v = ufl.TestFunction(self.V)
        self.u = ufl.as_vector([self.w[i] for i in range(3)])
        self.theta = ufl.as_vector([self.w[i] for i in range(3, 6)])

        # --- geometry: unit tangent of the straight reference element
        jac = ufl.Jacobian(mesh)
        self.t0 = ufl.as_vector([jac[i, 0] for i in range(3)]) / ufl.sqrt(sum(jac[i, 0] ** 2 for i in range(3)))

        # --- sections (DG0, per element)
        self.DG0 = fem.functionspace(mesh, ("DG", 0))
        net = nm.network
        st = section_stiffness(net.element_radius, self.material,
                               E=None if element_E is None else np.asarray(element_E, dtype=np.float64))
        cells_dg = self.DG0.dofmap.list[:, 0]
        self.sections = {}
        for name in ("EA", "GAs", "GJ", "EI"):
            f = fem.Function(self.DG0, name=name)
            f.x.array[cells_dg] = getattr(st, name)[nm.cell_element]
            self.sections[name] = f
        self.section_values = st

        # --- quadrature and stored rotations (incremental form)
        q = self.disc.quadrature_degree
        self.dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": q, "quadrature_rule": "default"})
        self.Rn = self.Kn = self.base = None
        if model == "reissner" and self.rotation_interpolation == "relative":
            self.base = fem.Function(fem.functionspace(mesh, basix.ufl.element("Lagrange", cell, 1, shape=(4,))),
                                     name="base_rotation")
            self._base_dofs = self._vertex_dofs_of(self.base.function_space)
            self.base.x.array[:] = np.tile([1.0, 0.0, 0.0, 0.0], self.base.x.array.size // 4)
            if self.disc.quadrature_points == 1:
                xi = 0.5  # the one Gauss point is the midpoint
            else:
                xi = fem.Function(fem.functionspace(mesh, ("DG", 1)), name="xi")
                xi_dofs = np.asarray(xi.function_space.dofmap.list)
                xi.x.array[xi_dofs[:, 0]], xi.x.array[xi_dofs[:, 1]] = 0.0, 1.0
            length = ufl.sqrt(sum(jac[i, 0] ** 2 for i in range(3)))
            strains = reissner_relative_strains(self.u, self.theta, self.t0, self.base, xi, length)
        elif model == "reissner":
            Qt = basix.ufl.quadrature_element(cell, value_shape=(3, 3), scheme="default", degree=q)
            Qv = basix.ufl.quadrature_element(cell, value_shape=(3,), scheme="default", degree=q)
            self.Rn = fem.Function(fem.functionspace(mesh, Qt), name="Rn")
            self.Kn = fem.Function(fem.functionspace(mesh, Qv), name="Kn")
            self._reset_stored_rotations()
        if self.base is None:
            strains = strain_fn(self.u, self.theta, self.t0, self.Rn, self.Kn)
        self.strains = strains
        s = self.sections
        self.density = energy(strains, self.t0, s["EA"], s["GAs"], s["GJ"], s["EI"])
        missing = [k for k in ENERGY_PARTS if k not in self.density]
        if missing:
            raise InputError("the energy density must return every part", field="energy", value=missing)
        energy = sum(self.density.values())
        self.energy_ufl = energy * self.dx
        self.residual_ufl = ufl.derivative(self.energy_ufl, self.w, self.v)
        self.jacobian_ufl = ufl.derivative(self.residual_ufl, self.w, self.dw)
        self.residual_form = fem.form(self.residual_ufl)
        self.jacobian_form = fem.form(self.jacobian_ufl)
        self.energy_form = fem.form(self.energy_ufl)
        self._part_forms = {k: fem.form(v * self.dx) for k, v in self.density.items()}
        qdg = ufl.TestFunction(self.DG0)
        self._cell_part_forms = {k: fem.form(v * qdg * self.dx) for k, v in self.density.items()}
        # nodal rotation matrices for output of total rotations (owned + ghost vertices)
        self._node_R = np.tile(np.eye(3), (len(nm.vertex_node), 1, 1))
        if self.Rn is not None and self.base is None:
            self._rebase_R = fem.Expression(rotation_matrix(self.theta) * self.Rn,
                                            self.Rn.function_space.element.interpolation_points)
            self._rebase_K = fem.Expression(
                self.Rn.T * (tangent_operator(self.theta).T * ufl.dot(ufl.grad(self.theta), self.t0)) + self.Kn,
                self.Kn.function_space.element.interpolation_points)

    # ------------------------------------------------------------------ dofs
    def component_space(self, c: int) -> fem.FunctionSpace:
        """Sub-space of component c (0-2: u_x, u_y, u_z; 3-5: theta_x, theta_y, theta_z)."""
        return self._subs[c]

    @cached_property
    def vertex_dofs(self) -> npt.NDArray[np.int32]:
        """Local dof index of every (local vertex, component): shape (num_vertices, 6)."""
        out = -np.ones((len(self.nm.vertex_node), 6), dtype=np.int32)
        for c, sub in enumerate(self._subs):
            out[:, c] = self._vertex_dofs_of(sub)
        return out

    def _vertex_dofs_of(self, space: fem.FunctionSpace) -> npt.NDArray[np.int32]:
        """Dofmap entry (block index for a blocked space) of every local vertex."""
        c2v = self.mesh.topology.connectivity(1, 0).array.reshape(-1, 2)
        out = -np.ones(len(self.nm.vertex_node), dtype=np.int32)
        out[c2v.ravel()] = np.asarray(space.dofmap.list)[:, :2].ravel()
        return out

    @cached_property
    def num_owned_dofs(self) -> int:
        """Owned dofs on this rank (unrolled)."""
        im = self.V.dofmap.index_map
        return im.size_local * self.V.dofmap.index_map_bs

    def owned_node_dofs(self, nodes: npt.ArrayLike) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int32]]:
        """Network nodes owned by this rank, and their dofs.

        Returns:
            ``(positions, dofs)``: positions in ``nodes`` of the owned ones, and their
            dofs (len(positions), 6).
        """
        nodes = np.asarray(nodes, dtype=np.int64)
        v = self.nm.node_vertex(nodes)
        mine = (v >= 0) & (v < self.nm.num_owned_vertices)
        return np.nonzero(mine)[0], self.vertex_dofs[v[mine]]

    @property
    def is_mixed(self) -> bool:
        """True if u and theta have different degrees (mixed space)."""
        return self.disc.displacement_degree != self.disc.rotation_degree

    # --------------------------------------------------------------- values
    def nodal_values(self, nodes: npt.ArrayLike | None = None, x: npt.NDArray | None = None
                     ) -> npt.NDArray[np.float64]:
        """Displacement and rotation increment of network nodes, on every rank.

        Args:
            nodes: Network node indices (default: all nodes).
            x: Local dof array to read (default: the current unknown).

        Returns:
            Array (len(nodes), 6): u (um) and theta (rad) per node. The rotation is the
            unknown rotation vector (the increment since the last rebase; see
            :meth:`total_rotation` for the total rotation).
        """
        nodes = np.arange(self.nm.network.num_nodes) if nodes is None else np.asarray(nodes, dtype=np.int64)
        arr = self.w.x.array if x is None else x
        pos, dofs = self.owned_node_dofs(nodes)
        out = np.zeros((len(nodes), 6))
        out[pos] = arr[dofs]
        return self.mesh.comm.allreduce(out, op=MPI.SUM)

    def total_rotation(self, nodes: npt.ArrayLike | None = None) -> npt.NDArray[np.float64]:
        """Total rotation vector (angle in [0, pi]) of network nodes, on every rank."""
        nodes = np.arange(self.nm.network.num_nodes) if nodes is None else np.asarray(nodes, dtype=np.int64)
        v = self.nm.node_vertex(nodes)
        mine = (v >= 0) & (v < self.nm.num_owned_vertices)
        theta = self.w.x.array[self.vertex_dofs[v[mine]][:, 3:]]
        rot = np_rotation_matrix(theta) @ self._node_R[v[mine]]
        out = np.zeros((len(nodes), 3))
        out[mine] = np_rotation_vector(rot) if self.rotation_update != "total" else theta
        return self.mesh.comm.allreduce(out, op=MPI.SUM)

    def max_rotation(self) -> float:
        """Largest |theta| of the unknown rotation over all nodes (rad)."""
        if not self.has_rotations:
            return 0.0
        th = self.w.x.array[self.vertex_dofs[: self.nm.num_owned_vertices, 3:]]
        local = float(np.max(np.linalg.norm(th, axis=1))) if len(th) else 0.0
        return self.mesh.comm.allreduce(local, op=MPI.MAX)

    # -------------------------------------------------------------- energies
    def energies(self) -> dict[str, float]:
        """Internal energy parts and their sum at the current state (uN um)."""
        comm = self.mesh.comm
        out = {k: comm.allreduce(fem.assemble_scalar(f), op=MPI.SUM) for k, f in self._part_forms.items()}
        out["total"] = sum(out[k] for k in ENERGY_PARTS)
        return out

    def total_energy(self) -> float:
        """Internal energy U (uN um), from the energy form itself."""
        return self.mesh.comm.allreduce(fem.assemble_scalar(self.energy_form), op=MPI.SUM)

    def element_energies(self) -> dict[str, npt.NDArray[np.float64]]:
        """Energy of every network element, per part (uN um), on every rank."""
        m = self.nm.network.num_elements
        nc = self.nm.num_owned_cells
        cells_dg = self.DG0.dofmap.list[:nc, 0]
        out = {}
        for k, f in self._cell_part_forms.items():
            vec = fem.assemble_vector(f)
            vec.scatter_reverse(dolfinx.la.InsertMode.add)
            full = np.zeros(m)
            full[self.nm.cell_element[:nc]] = vec.array[cells_dg]
            out[k] = self.mesh.comm.allreduce(full, op=MPI.SUM)
        return out

    # ------------------------------------------------------------- rotations
    def _reset_stored_rotations(self) -> None:
        n = self.Rn.x.array.size // 9
        self.Rn.x.array[:] = np.tile(np.eye(3).ravel(), n)
        self.Kn.x.array[:] = 0.0

    def _rebase_allowed(self) -> bool:
        """A base to move (rotations), an update rule that moves it (not ``total``), and not
        inside :meth:`rebases_suspended`."""
        has_base = self.Rn is not None or self.base is not None
        return has_base and self.rotation_update != "total" and not self._no_rebase

    def needs_rebase(self) -> bool:
        """Whether the rotation update rule asks for a rebase at the current state (never
        inside :meth:`rebases_suspended`)."""
        if not self._rebase_allowed():
            return False
        return self.rotation_update == "incremental" or self.max_rotation() > AUTO_REBASE_ANGLE

    def rotation_too_large(self) -> bool:
        """Whether the largest nodal rotation unknown exceeds ``AUTO_REBASE_ANGLE`` (rad) and a
        rebase is allowed (see :meth:`needs_rebase`): the rule the energy descents move their
        base by, under every update rule."""
        return self._rebase_allowed() and self.max_rotation() > AUTO_REBASE_ANGLE

    @contextlib.contextmanager
    def rebases_suspended(self) -> Iterator[None]:
        """No rebase inside this block (:meth:`needs_rebase` is False).

        For small excursions from a stored state, such as a stiffness probe: under the
        ``vector`` interpolation a rebase changes the discrete energy slightly, so a probe
        that rebased at its first step would measure the response of a re-equilibrated,
        different state (docs/notes/probes.md).
        """
        before, self._no_rebase = self._no_rebase, True
        try:
            yield
        finally:
            self._no_rebase = before

    def rebase(self) -> None:
        """Make the current rotations the base and zero the rotation unknown.

        ``relative``: the nodal base rotations become :math:`R(\theta_I) B_I` (the energy is
        unchanged to round-off). ``vector``: R = R(theta) R_n and K are stored at the
        quadrature points (the energy changes slightly; call only at a converged state).
        Afterwards the unknown rotation is the increment from this state.
        """
        if self.base is not None:  # composed as quaternions: no matrix -> quaternion conversion
            theta = self.w.x.array[self.vertex_dofs[:, 3:]]
            self._set_node_quaternions(np_quat_mul(np_quat_exp(theta), self._node_q))
            self._zero_rotations()
            return
        if self.Rn is None:
            return
        Rnew = fem.Function(self.Rn.function_space)
        Knew = fem.Function(self.Kn.function_space)
        Rnew.interpolate(self._rebase_R)
        Knew.interpolate(self._rebase_K)
        self.Rn.x.array[:] = Rnew.x.array
        self.Kn.x.array[:] = Knew.x.array
        theta = self.w.x.array[self.vertex_dofs[:, 3:]]
        self._node_R = np_rotation_matrix(theta) @ self._node_R
        self._zero_rotations()

    def _zero_rotations(self) -> None:
        for c in range(3, 6):  # every rotation dof (vertex and, for P2, edge dofs)
            self.w.x.array[np.asarray(self._subs[c].dofmap.list).ravel()] = 0.0
        self.w.x.scatter_forward()

    @property
    def _node_R(self) -> npt.NDArray[np.float64]:
        """Base rotation matrix of every local vertex (owned and ghost), (num_vertices, 3, 3)."""
        if self.base is not None:
            return np_quat_matrix(self._node_q)
        return self._node_R_array

    @_node_R.setter
    def _node_R(self, value: npt.NDArray[np.float64]) -> None:
        if self.base is not None:
            self._set_node_quaternions(np_quaternion(value))
        else:
            self._node_R_array = value

    def _set_node_quaternions(self, q: npt.NDArray[np.float64]) -> None:
        """Base rotations of the relative form, as unit quaternions per local vertex (the
        field the energy reads, too)."""
        self._node_q = q / np.linalg.norm(q, axis=1, keepdims=True)
        self.base.x.array.reshape(-1, 4)[self._base_dofs] = self._node_q

    @property
    def node_quaternions(self) -> npt.NDArray[np.float64] | None:
        """Base rotations of the relative form per local vertex (unit quaternions, scalar
        first), or None for the other forms."""
        return None if self.base is None else self._node_q

    def rotation_state(self) -> tuple[npt.NDArray, npt.NDArray, npt.NDArray] | None:
        """Copy of the stored rotation state (R_n, K_n, nodal R), or None; for the relative
        form (None, None, nodal base quaternions)."""
        if self.base is not None:
            return None, None, self._node_q.copy()
        if self.Rn is None:
            return None
        return self.Rn.x.array.copy(), self.Kn.x.array.copy(), self._node_R.copy()

    def set_rotation_state(self, state: tuple[npt.NDArray, npt.NDArray, npt.NDArray] | None) -> None:
        """Restore a state from :meth:`rotation_state`."""
        if state is None:
            return
        if self.base is not None:
            self._set_node_quaternions(state[2].copy())
        elif self.Rn is not None:
            self.Rn.x.array[:], self.Kn.x.array[:], self._node_R = state[0], state[1], state[2].copy()

