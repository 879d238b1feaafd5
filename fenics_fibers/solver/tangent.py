r"""Linearised responses at a converged state, from one factorisation of the tangent.

* :meth:`Tangent.load_rate`: the rate of the state along the load path,
  :math:`K\, \dot x = \dot f_{ext}` on free rows and :math:`\dot x = \dot g` on prescribed
  rows (one solve), and from it the rate of every reaction, :math:`\dot R = K \dot x -
  \dot f_{ext}` on the prescribed rows. For the tensile test this is the differential
  modulus :math:`K = d\sigma / d\varepsilon` without finite differences.
* :meth:`Tangent.compliance`: diagonal entries :math:`(K^{-1})_{ii}` of the constrained
  tangent for a list of dofs (one solve each, one factorisation for all): the stiffness a
  unit point force at dof i sees is :math:`k_i = 1 / (K^{-1})_{ii}`;
  :meth:`Tangent.compliance_blocks` the translational 3x3 blocks of :math:`K^{-1}` at nodes,
  for the stiffness along any direction.

Rates of prescribed values and loads are central differences of their functions of the
load parameter (exact for the linear schedules used in practice).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from fenics_fibers._mpi import MPI
from fenics_fibers.problem import StaticProblem
from fenics_fibers.solver.newton import configure_direct_solver, prefixed_ksp, unique_prefix

import dolfinx.fem as fem  # noqa: E402
import dolfinx.fem.petsc as fem_petsc  # noqa: E402
import ufl  # noqa: E402
from petsc4py import PETSc  # noqa: E402

__all__ = ["Tangent"]


class Tangent:
    """The factorised constrained tangent of a problem at its current state.

    Args:
        problem: The problem, at a converged state.
        solver: ``mumps`` or ``superlu_dist``.
    """

    def __init__(self, problem: StaticProblem, solver: str = "mumps"):
        self.problem = p = problem
        self.comm = p.comm
        s = p.system
        self._dir = fem.Function(s.V)
        self._action = fem.form(ufl.action(s.jacobian_ufl, self._dir))
        self.A = fem_petsc.create_matrix(s.jacobian_form)
        p.to_vec(p.x)
        p.residual(p.x, p.b)
        p.jacobian(p.x, self.A)
        prefix = unique_prefix("fftangent")
        configure_direct_solver(prefix, solver)
        self.ksp = prefixed_ksp(self.comm, prefix, self.A)
        self.ksp.setUp()
        self.rhs = self.A.createVecRight()
        self.sol = self.A.createVecRight()
        self.factorizations = 1

    def _solve(self) -> None:
        self.ksp.solve(self.rhs, self.sol)
        if self.ksp.getConvergedReason() < 0:
            from fenics_fibers.errors import MechanismError

            raise MechanismError("the tangent stiffness is singular: the structure is a mechanism under these "
                                 "supports (add supports, or use a beam model instead of truss)")

    def apply_full(self, vec: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """K v without constraints (owned rows), for a local dof array v (owned + ghost)."""
        self._dir.x.array[:] = vec
        self._dir.x.scatter_forward()
        b = fem_petsc.create_vector(self.problem.system.V)
        with b.localForm() as loc:
            loc.set(0.0)
        fem_petsc.assemble_vector(b, self._action)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        out = b.array_r.copy()
        b.destroy()
        return out

    def response(self, gdot: npt.NDArray[np.float64], fdot: npt.NDArray[np.float64] | None = None
                 ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Linear response to rates of the prescribed values and of the loads.

        Args:
            gdot: Rates of the prescribed dofs (local array, owned and ghost; only the
                prescribed entries are used).
            fdot: Rates of the applied loads on owned dofs (default 0).

        Returns:
            ``(xdot, rdot)``: the state rate (local array, owned and ghost) and the rate
            of F_int - F_ext on every owned row (reaction rates on prescribed rows).
        """
        p = self.problem
        n = p.system.num_owned_dofs
        fdot = np.zeros(n) if fdot is None else fdot
        gfull = np.zeros_like(p.system.w.x.array)
        gfull[p.constrained_dofs] = gdot[p.constrained_dofs]
        rhs = fdot - self.apply_full(gfull)
        c = p.constrained
        rhs[c] = gfull[: len(c)][c]
        self.rhs.array_w[:] = rhs
        self._solve()
        tmp = fem.Function(p.system.V)
        tmp.x.array[:n] = self.sol.array_r
        tmp.x.scatter_forward()
        xdot = tmp.x.array.copy()
        return xdot, self.apply_full(xdot) - fdot

    def load_rate(self, h: float = 1e-6) -> tuple[npt.NDArray[np.float64], dict[str, npt.NDArray[np.float64]]]:
        """State rate dx/dlam (local array) and reaction rates dR/dlam per constrained group.

        Returns:
            ``(xdot, rates)`` with ``rates[group]`` a 6-vector (force uN, moment uN um per
            unit of load parameter), summed over the group's nodes.
        """
        p = self.problem
        xdot, rdot_rows = self.response(*p.load_rates(h))
        rates: dict[str, npt.NDArray[np.float64]] = {}
        for b in p._bcs:
            name = b.constraint.group
            rates.setdefault(name, np.zeros(6))
            rates[name][b.component] += float(np.sum(rdot_rows[b.owned_dofs]))
        for name in rates:
            rates[name] = self.comm.allreduce(rates[name], op=MPI.SUM)
        return xdot, rates

    def compliance(self, nodes: npt.ArrayLike, components: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """(K^-1)_ii for (node, component) pairs, um/uN (on every rank).

        Args:
            nodes: Network node indices.
            components: Component index (0-5) per node.
        """
        p = self.problem
        s = p.system
        nodes = np.asarray(nodes, dtype=np.int64)
        comps = np.asarray(components, dtype=np.int64)
        out = np.zeros(len(nodes))
        for i, (node, comp) in enumerate(zip(nodes, comps)):
            pos, dofs = s.owned_node_dofs([node])
            self.rhs.zeroEntries()
            if len(pos):
                self.rhs.array_w[dofs[0, comp]] = 1.0
            self._solve()
            val = float(self.sol.array_r[dofs[0, comp]]) if len(pos) else 0.0
            out[i] = self.comm.allreduce(val, op=MPI.SUM)
        return out

    def compliance_blocks(self, nodes: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """The translational 3x3 blocks of K^-1 at network nodes, um/uN (on every rank).

        Block i maps a point force at node i to that node's displacement; the stiffness
        along a unit vector e is ``1 / (e . C_i e)``. Three solves per node.

        Args:
            nodes: Network node indices.

        Returns:
            (len(nodes), 3, 3) array.
        """
        p = self.problem
        s = p.system
        nodes = np.asarray(nodes, dtype=np.int64)
        out = np.zeros((len(nodes), 3, 3))
        for i, node in enumerate(nodes):
            pos, dofs = s.owned_node_dofs([node])
            for j in range(3):
                self.rhs.zeroEntries()
                if len(pos):
                    self.rhs.array_w[dofs[0, j]] = 1.0
                self._solve()
                col = self.sol.array_r[dofs[0, :3]] if len(pos) else np.zeros(3)
                out[i, :, j] = self.comm.allreduce(np.asarray(col, dtype=np.float64), op=MPI.SUM)
        return 0.5 * (out + out.transpose(0, 2, 1))

    def destroy(self) -> None:
        """Free the factorisation."""
        self.ksp.destroy()
        self.A.destroy()
        self.rhs.destroy()
        self.sol.destroy()
