r"""A static boundary value problem: beams + supports + nodal loads, driven by a load parameter.

The total potential energy at load parameter :math:`\lambda` is

.. math::

    \Pi(w; \lambda) = U(w) - \sum_{\text{loaded nodes}} f(\lambda) \cdot u + m(\lambda) \cdot \theta,

minimised over :math:`w` with prescribed components :math:`w_c = g_c(\lambda)` on vertex
groups. Nodal loads are dead loads. A moment is conjugate to the rotation unknown: to the
total rotation vector in the ``total`` rotation form (a conservative "axial" moment), and
to the rotation increment after a rebase (``incremental``/``auto`` forms). The two give
the same equilibria for rotations about a fixed axis, but the incremental tangent then
lacks the load-stiffness term, so near-neutral modes can appear; use the ``total`` form
for moment-loaded problems that stay below 2 pi. Networks under prescribed displacements
have no applied moments. The residual is :math:`F = F_{int}(w) - F_{ext}` with
supported rows replaced by the constraint, and the reactions are :math:`F_{int} - F_{ext}`
on the supported rows.

A :class:`StaticProblem` knows nothing about how it is solved: the solvers in
:mod:`fenics_fibers.solver` call :meth:`set_load`, :meth:`residual` and
:meth:`jacobian`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from fenics_fibers._mpi import MPI
from fenics_fibers.errors import InputError
from fenics_fibers.physics.beam import BeamSystem

import dolfinx.fem as fem  # noqa: E402
import dolfinx.fem.petsc as fem_petsc  # noqa: E402
from petsc4py import PETSc  # noqa: E402

__all__ = ["COMPONENTS", "Constraint", "DofLayout", "NodalLoad", "StaticProblem", "component_index"]

#: Names of the six nodal components.
COMPONENTS = ("ux", "uy", "uz", "rx", "ry", "rz")

Value = float | Callable[[float], float]
Vector = Sequence[float] | Callable[[float], Sequence[float]]


def component_index(c: int | str) -> int:
    """Index 0-5 of a component given by index or name (ux, uy, uz, rx, ry, rz)."""
    if isinstance(c, str):
        if c not in COMPONENTS:
            raise InputError(f"unknown component (use {', '.join(COMPONENTS)})", field="components", value=c)
        return COMPONENTS.index(c)
    if not 0 <= int(c) <= 5:
        raise InputError("component index must be 0-5", field="components", value=c)
    return int(c)


@dataclass
class Constraint:
    """Prescribed nodal components on a vertex group.

    Args:
        group: Vertex group name.
        components: Components to prescribe (indices or names ``ux`` ... ``rz``).
        value: The prescribed value (um or rad): a number, or a function of the load
            parameter. Default 0 (fixed).
        nodes: Explicit network nodes instead of a group (the group name is then a label).
        hold: If True, ``value`` is added to the values the unknown has when the
            problem is created (or at :meth:`StaticProblem.hold_current`): "fixed at the
            current position".
        field: Values that differ from node to node, instead of ``value``: a function
            ``field(lam, x)`` of the load parameter and the reference coordinates ``x``
            (n, 3) of the constrained nodes (um) that returns an (n, len(components))
            array (um or rad), e.g. a radial motion about a centre.
    """

    group: str
    components: Sequence[int | str]
    value: Value = 0.0
    nodes: npt.NDArray[np.int64] | None = None
    hold: bool = False
    field: Callable[[float, npt.NDArray[np.float64]], npt.ArrayLike] | None = None

    def value_at(self, lam: float) -> float:
        """Prescribed value at load parameter ``lam`` (the same on every node)."""
        return float(self.value(lam)) if callable(self.value) else float(self.value)

    def values_at(self, lam: float, x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Prescribed values at ``lam`` on nodes at reference coordinates ``x`` (n, 3).

        Returns:
            (n, len(components)) values (um or rad).

        Raises:
            InputError: ``field`` returned another shape or a non-finite value.
        """
        k = len(self.components)
        if self.field is None:
            return np.full((len(x), k), self.value_at(lam))
        out = np.asarray(self.field(lam, x), dtype=np.float64).reshape(len(x), -1) if len(x) else np.zeros((0, k))
        if out.shape != (len(x), k) or not np.isfinite(out).all():
            raise InputError(f"a constraint field must return finite values of shape ({len(x)}, {k})",
                             field=f"constraint {self.group!r}", value=out.shape)
        return out


@dataclass
class NodalLoad:
    """Dead force and moment applied at every node of a vertex group.

    Args:
        group: Vertex group name.
        force: Force per node (uN), a 3-vector or a function of the load parameter.
        moment: Moment per node (uN um), likewise.
        nodes: Explicit network nodes instead of a group.
    """

    group: str
    force: Vector = (0.0, 0.0, 0.0)
    moment: Vector = (0.0, 0.0, 0.0)
    nodes: npt.NDArray[np.int64] | None = None

    def at(self, lam: float) -> npt.NDArray[np.float64]:
        """(force, moment) per node at ``lam``, shape (6,)."""
        f = self.force(lam) if callable(self.force) else self.force
        m = self.moment(lam) if callable(self.moment) else self.moment
        return np.concatenate([np.asarray(f, dtype=np.float64).reshape(3), np.asarray(m, dtype=np.float64).reshape(3)])


@dataclass
class _BC:
    constraint: Constraint
    component: int
    dofs: npt.NDArray[np.int32]  # local dofs (owned and ghost)
    owned_dofs: npt.NDArray[np.int32]
    column: int = 0  # position of the component in constraint.components
    coords: npt.NDArray[np.float64] | None = None  # reference coordinates of the dofs' nodes (um)


@dataclass(frozen=True)
class DofLayout:
    """Where a problem's unknowns sit, in the terms a solver needs: nodes, their six dofs and
    their neighbours (no beams, no network).

    Args:
        comm: The MPI communicator.
        num_nodes: Nodes of the structure (global numbering, the same on every rank).
        owned_node: Global node index of every vertex this rank owns (nv,).
        node_dofs: Local dofs ``ux uy uz rx ry rz`` of every owned vertex (nv, 6).
        has_rotations: Whether the rotation dofs are unknowns of the model (not for trusses).
        coordinates: Reference coordinates of the owned vertices about the structure's
            centre (nv, 3), um.
        edges: Node pairs of every element, global numbering (M, 2).
    """

    comm: object
    num_nodes: int
    owned_node: npt.NDArray[np.int64]
    node_dofs: npt.NDArray[np.int32]
    has_rotations: bool
    coordinates: npt.NDArray[np.float64]
    edges: npt.NDArray[np.int64]

    @property
    def displacement_dofs(self) -> npt.NDArray[np.int32]:
        """Local displacement dofs of the owned vertices (nv, 3)."""
        return self.node_dofs[:, :3]

    @property
    def rotation_dofs(self) -> npt.NDArray[np.int32] | None:
        """Local rotation dofs of the owned vertices (nv, 3), or None without rotations."""
        return self.node_dofs[:, 3:] if self.has_rotations else None

    def largest_nodal(self, values: npt.ArrayLike, part: str) -> float:
        """Largest nodal norm of the ``"displacement"`` (um) or ``"rotation"`` (rad) part of a
        vector of local dof values, over all ranks (0 for rotations of a truss)."""
        dofs = self.displacement_dofs if part == "displacement" else self.rotation_dofs
        arr = np.asarray(values)
        local = float(np.max(np.linalg.norm(arr[dofs], axis=1))) if dofs is not None and len(dofs) else 0.0
        return self.comm.allreduce(local, op=MPI.MAX)

    def per_node(self, values: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """A value per owned vertex (nv,) as a value per node of the structure
        (num_nodes,), the same on every rank (element-wise maximum over the ranks)."""
        r = np.zeros(self.num_nodes)
        r[self.owned_node] = values
        out = np.empty_like(r)
        self.comm.Allreduce(r, out, op=MPI.MAX)  # element-wise (the pickle-based allreduce is not)
        return out

    def perturbation(self, size: float, seed: int, num_local_dofs: int) -> npt.NDArray[np.float64]:
        """A deterministic, rank-independent displacement of every node by ``size`` (um) in a
        random direction, as local dof values (rotations zero)."""
        rng = np.random.default_rng(seed)
        per_node = rng.standard_normal((self.num_nodes, 3))
        per_node /= np.linalg.norm(per_node, axis=1, keepdims=True)
        out = np.zeros(num_local_dofs)
        out[self.displacement_dofs.ravel()] = size * per_node[self.owned_node].ravel()
        return out

    def neighbourhood(self, seeds: npt.ArrayLike, hops: int) -> npt.NDArray[np.bool_]:
        """Nodes within ``hops`` elements of the ``seeds`` (boolean, num_nodes)."""
        from scipy.sparse import coo_matrix, identity

        e = self.edges
        adj = coo_matrix((np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])),
                         shape=(self.num_nodes,) * 2).tocsr() + identity(self.num_nodes, format="csr")
        region = np.asarray(seeds, dtype=float)
        for _ in range(hops):
            region = adj @ region
        return region > 0

    @classmethod
    def of(cls, system: BeamSystem) -> DofLayout:
        """The layout of a beam system."""
        nm = system.nm
        nv = nm.num_owned_vertices
        net = nm.network
        owned = np.asarray(nm.vertex_node[:nv], dtype=np.int64)
        return cls(nm.comm, int(net.num_nodes), owned, system.vertex_dofs[:nv], bool(system.has_rotations),
                   net.nodes[owned] - net.box.mean(axis=0), np.asarray(net.elements, dtype=np.int64))


class StaticProblem:
    """Beams with supports and dead nodal loads, parametrised by a load parameter.

    Args:
        system: The beam system.
        constraints: Prescribed components.
        loads: Nodal loads.
    """

    def __init__(self, system: BeamSystem, constraints: Sequence[Constraint] = (),
                 loads: Sequence[NodalLoad] = ()):
        self.system = system
        self.comm = system.mesh.comm
        self.constraints = list(constraints)
        self.loads = list(loads)
        nm = system.nm
        net = nm.network
        self._bcs: list[_BC] = []
        n_owned_v = nm.num_owned_vertices
        nown = system.num_owned_dofs
        for con in self.constraints:
            nodes = self._nodes_of(con.group, con.nodes)
            verts = nm.node_vertex(nodes)
            verts = np.sort(verts[verts >= 0]).astype(np.int32)
            coords = net.nodes[nm.vertex_node[verts]] if con.field is not None else None
            for k, comp in enumerate(con.components):
                c = component_index(comp)
                dofs = system.vertex_dofs[verts, c].astype(np.int32)
                self._bcs.append(_BC(con, c, dofs, dofs[dofs < nown], k, coords))
        if not system.has_rotations:  # truss: rotations are not unknowns
            for c in range(3, 6):
                dofs = np.unique(np.asarray(system.component_space(c).dofmap.list).ravel()).astype(np.int32)
                self._bcs.append(_BC(Constraint("all", [c]), c, dofs, dofs[dofs < nown]))
        # Prescribed values live in a plain array over the local dofs (they differ per
        # dof for "hold" constraints). DOLFINx DirichletBCs (one per component, value
        # unused) only mark the rows/columns that assembly turns into identity rows.
        nlocal = system.w.x.array.size
        self._g = np.zeros(nlocal)
        self._g_base = np.zeros(nlocal)
        all_dofs = np.unique(np.concatenate([b.dofs for b in self._bcs])) if self._bcs else np.zeros(0, np.int32)
        self.constrained_dofs = all_dofs.astype(np.int32)
        self.bcs = []
        for c in range(6):
            dofs_c = [b.dofs for b in self._bcs if b.component == c]
            if dofs_c:
                zero = fem.Constant(system.mesh, PETSc.ScalarType(0.0))
                self.bcs.append(fem.dirichletbc(zero, np.unique(np.concatenate(dofs_c)).astype(np.int32),
                                                system.component_space(c)))
        # loads: owned dofs and their nodes
        self._loads = []
        for load in self.loads:
            nodes = self._nodes_of(load.group, load.nodes)
            _, dofs = system.owned_node_dofs(nodes)
            self._loads.append((load, dofs))
        self.lam = 0.0
        self._fext = np.zeros(system.num_owned_dofs)
        # constrained / free owned dofs and the force / moment split of free ones
        constrained = np.zeros(nown, dtype=bool)
        constrained[all_dofs[all_dofs < nown]] = True
        self.constrained = constrained
        vd = system.vertex_dofs[:n_owned_v]
        is_rot = np.zeros(nown, dtype=bool)
        rot = vd[:, 3:].ravel()
        is_rot[rot[rot < nown]] = True
        if system.is_mixed or system.disc.rotation_degree > 1:
            for c in range(3, 6):
                d = np.asarray(system.component_space(c).dofmap.list).ravel()
                is_rot[d[d < nown]] = True
        self._is_force = ~is_rot
        self.free_force = np.nonzero(~constrained & ~is_rot)[0]
        self.free_moment = np.nonzero(~constrained & is_rot)[0]
        self._reaction_rows = np.zeros(nown)
        self.A = fem_petsc.create_matrix(system.jacobian_form)
        self.b = fem_petsc.create_vector(system.V)
        self.x = fem_petsc.create_vector(system.V)
        # scale of forces and moments for convergence tests: uN and uN um
        st = system.section_values
        self.length_scale = float(np.median(net.element_length))
        #: Where the unknowns sit (what the solvers use instead of the network).
        self.layout = DofLayout.of(system)
        self.force_scale = float(np.max(st.EA))
        self.hold_current()  # also sets the load to 0

    def _nodes_of(self, group: str, nodes: npt.NDArray[np.int64] | None) -> npt.NDArray[np.int64]:
        if nodes is not None:
            return np.asarray(nodes, dtype=np.int64)
        groups = self.system.nm.network.groups
        if group not in groups:
            raise InputError(f"no such vertex group (have: {', '.join(sorted(groups)) or 'none'})", field="group",
                             value=group)
        return groups[group]

    # ------------------------------------------------------------------ load
    def set_load(self, lam: float) -> None:
        """Set the load parameter: prescribed values and nodal loads.

        Every value is computed before anything changes, so a value function that raises
        (e.g. a scene expression outside its domain) leaves the problem at its old load.
        """
        fields: dict[int, npt.NDArray[np.float64]] = {}  # one evaluation per field constraint
        values = []
        for b in self._bcs:
            con = b.constraint
            if con.field is None:
                values.append(con.value_at(lam))
                continue
            if id(con) not in fields:
                fields[id(con)] = con.values_at(lam, b.coords)
            values.append(fields[id(con)][:, b.column])
        fext = self.external_force(lam)
        self.lam = float(lam)
        g = self._g
        for b, v in zip(self._bcs, values):
            g[b.dofs] = self._g_base[b.dofs] + v
        self._fext = fext

    def hold_current(self) -> None:
        """Take the current unknown as the base of every ``hold`` constraint."""
        base = np.zeros_like(self._g)
        arr = self.system.w.x.array
        for b in self._bcs:
            if b.constraint.hold:
                base[b.dofs] = arr[b.dofs]
        self._g_base = base
        self.set_load(self.lam)

    def external_force(self, lam: float | None = None) -> npt.NDArray[np.float64]:
        """Applied nodal loads on the owned dofs at ``lam`` (default: current), uN / uN um."""
        if lam is None:
            return self._fext.copy()
        out = np.zeros(self.system.num_owned_dofs)
        for load, dofs in self._loads:
            if len(dofs):
                out[dofs] += load.at(lam)[None, :]
        return out

    def apply_constraints(self, x: PETSc.Vec | None = None) -> None:
        """Write the prescribed values into the unknown (and ``x`` if given)."""
        w = self.system.w
        w.x.array[self.constrained_dofs] = self._g[self.constrained_dofs]
        w.x.scatter_forward()
        if x is not None:
            self.to_vec(x)

    def to_vec(self, x: PETSc.Vec) -> None:
        """Copy the unknown's owned values into a PETSc vector."""
        n = self.system.num_owned_dofs
        x.array_w[:] = self.system.w.x.array[:n]

    def from_vec(self, x: PETSc.Vec) -> None:
        """Set the unknown from a PETSc vector (and update ghosts)."""
        n = self.system.num_owned_dofs
        self.system.w.x.array[:n] = x.array_r
        self.system.w.x.scatter_forward()

    # ------------------------------------------------------------- assembly
    def internal_force(self, b: PETSc.Vec) -> None:
        """b = F_int(w) (no constraints), owned rows complete."""
        with b.localForm() as loc:
            loc.set(0.0)
        fem_petsc.assemble_vector(b, self.system.residual_form)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)

    def residual(self, x: PETSc.Vec, b: PETSc.Vec) -> None:
        """b = F_int(x) - F_ext on free rows, x - g on constrained rows; stores reactions."""
        self.from_vec(x)
        self.internal_force(b)
        arr = b.array_w
        arr -= self._fext
        self._reaction_rows = arr.copy()
        c = self.constrained
        arr[c] = x.array_r[c] - self._g[: len(c)][c]

    def jacobian(self, x: PETSc.Vec, A: PETSc.Mat) -> None:
        """A = dF/dw at x with identity rows/columns for constrained dofs."""
        self.from_vec(x)
        A.zeroEntries()
        fem_petsc.assemble_matrix(A, self.system.jacobian_form, bcs=self.bcs)
        A.assemble()

    # ----------------------------------------------------- residual measures
    def residual_norms(self, b: PETSc.Vec) -> tuple[float, float]:
        """Max norms of the free force rows (uN) and free moment rows (uN um) of b."""
        arr = b.array_r
        f = float(np.max(np.abs(arr[self.free_force]))) if len(self.free_force) else 0.0
        m = float(np.max(np.abs(arr[self.free_moment]))) if len(self.free_moment) else 0.0
        return self.comm.allreduce(f, op=MPI.MAX), self.comm.allreduce(m, op=MPI.MAX)

    def load_scale(self) -> float:
        """Force scale of the current loading (uN), over all ranks.

        The largest reaction force or applied force; moments (reactions or applied)
        count as force moment / l with l the median element length.
        """
        r = self._reaction_rows
        c = self.constrained
        f, m = self._is_force[: len(r)], ~self._is_force[: len(r)]
        vals = [np.abs(r[c & f]).max(initial=0.0), np.abs(self._fext[f]).max(initial=0.0),
                np.abs(r[c & m]).max(initial=0.0) / self.length_scale,
                np.abs(self._fext[m]).max(initial=0.0) / self.length_scale]
        return self.comm.allreduce(float(max(vals)), op=MPI.MAX)

    def tolerances(self, rtol: float, atol: float) -> tuple[float, float]:
        """Equilibrium tolerances of the current loading, as every solver applies them.

        Args:
            rtol: Relative tolerance on ``load_scale()``.
            atol: Absolute tolerance on ``force_scale`` (the largest EA, uN).

        Returns:
            ``(force tolerance (uN), moment tolerance (uN um))``; the moment tolerance is the
            force tolerance times the median element length. A state is in equilibrium when
            ``residual_norms`` are below both.
        """
        tol_f = max(rtol * self.load_scale(), atol * self.force_scale)
        return tol_f, tol_f * self.length_scale

    # ------------------------------------------------------------ reactions
    def reactions(self, group: str) -> npt.NDArray[np.float64]:
        """Total reaction (force uN, moment uN um) on a constrained group at the last residual.

        Only components constrained on the group are meaningful; others are zero.
        """
        out = np.zeros(6)
        for b in self._bcs:
            if b.constraint.group == group:
                out[b.component] = np.sum(self._reaction_rows[b.owned_dofs])
        return self.comm.allreduce(out, op=MPI.SUM)

    def load_rates(self, h: float = 1e-6) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Rates of the prescribed values and of the applied loads per unit load parameter.

        Central differences of :meth:`set_load` at the current load (exact for the linear
        schedules used in practice); the load is left as it was.

        Returns:
            ``(gdot, fdot)``: prescribed-value rates on the local dofs (um or rad; only the
            prescribed entries are meaningful) and load rates on the owned dofs (uN, uN um).
        """
        lam = self.lam
        hh = h * max(1.0, abs(lam))
        self.set_load(lam + hh)
        g_plus, f_plus = self._g.copy(), self.external_force()
        self.set_load(lam - hh)
        g_minus, f_minus = self._g.copy(), self.external_force()
        self.set_load(lam)
        return (g_plus - g_minus) / (2 * hh), (f_plus - f_minus) / (2 * hh)

    def load_power(self) -> float:
        """Work rate of the prescribed motions per unit load parameter (uN um), at the last residual.

        The sum over constrained dofs of the reaction times the rate of the prescribed
        value (:meth:`load_rates`): the generalised force conjugate to the load parameter,
        whose integral over the load is the work done on the structure. For a face moved by
        ``lam * L`` it is the face's force times L.
        """
        c = self.constrained
        rate = self.load_rates()[0][: len(c)]
        return self.comm.allreduce(float(np.sum(self._reaction_rows[c] * rate[c])), op=MPI.SUM)

    def external_work_potential(self) -> float:
        """sum f_ext . w over owned dofs (uN um): the potential of the dead loads is minus this."""
        n = self.system.num_owned_dofs
        return self.comm.allreduce(float(self._fext @ self.system.w.x.array[:n]), op=MPI.SUM)

    def potential_energy(self) -> float:
        """Total potential Pi = U - f_ext . w (uN um) at the current state and load."""
        return self.system.total_energy() - self.external_work_potential()
