"""Snapshots of the solution state (to restore after a failed step, or to checkpoint).

A state is the local dof array of the unknown, the stored rotations of the incremental
Reissner form and the load parameter. :func:`gather_state` / :func:`scatter_state`
convert it to a rank-independent form keyed by network node and element, so that a
checkpoint written on 2 ranks can be resumed on 1 or 3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from fenics_fibers._mpi import MPI
from fenics_fibers.errors import InputError
from fenics_fibers.problem import StaticProblem

__all__ = ["State", "snapshot", "restore", "gather_state", "scatter_state", "gather_dof_vector",
           "scatter_dof_vector"]


@dataclass
class State:
    """A local (this rank's) copy of the solution state."""

    lam: float
    w: npt.NDArray[np.float64]
    rotations: tuple | None


def snapshot(problem: StaticProblem) -> State:
    """Copy the current state of a problem."""
    s = problem.system
    return State(problem.lam, s.w.x.array.copy(), s.rotation_state())


def restore(problem: StaticProblem, state: State) -> None:
    """Put a snapshot back (the load parameter too)."""
    s = problem.system
    s.w.x.array[:] = state.w
    s.w.x.scatter_forward()
    s.set_rotation_state(state.rotations)
    problem.set_load(state.lam)


# ----------------------------------------------------- rank-independent form
def _qpoint_index(f, bs: int) -> npt.NDArray[np.int64]:  # noqa: ANN001
    """Array indices of a quadrature function, shape (local cells, points, bs)."""
    dofs = np.asarray(f.function_space.dofmap.list, dtype=np.int64)
    return dofs[:, :, None] * bs + np.arange(bs)[None, None, :]


def _interior_dofs(system) -> npt.NDArray[np.int64] | None:  # noqa: ANN001
    """Cell-interior dofs (P2 edge dofs) of every local cell, or None for P1."""
    cols = [np.asarray(system.component_space(c).dofmap.list)[:, 2:] for c in range(6)
            if np.asarray(system.component_space(c).dofmap.list).shape[1] > 2]
    return np.concatenate(cols, axis=1) if cols else None


def gather_dof_vector(system, arr: npt.NDArray[np.float64]) -> dict[str, npt.NDArray[np.float64]]:  # noqa: ANN001
    """A local dof array in network numbering, on every rank.

    Returns:
        ``{"vertex": (N, 6)}`` plus ``{"cell": (M, k)}`` for cell-interior (P2) dofs.
    """
    nm = system.nm
    net = nm.network
    comm = system.mesh.comm
    out = {"vertex": system.nodal_values(x=arr)}
    interior = _interior_dofs(system)
    if interior is not None:
        nc = nm.num_owned_cells
        full = np.zeros((net.num_elements, interior.shape[1]))
        full[nm.cell_element[:nc]] = arr[interior[:nc]]
        out["cell"] = comm.allreduce(full, op=MPI.SUM)
    return out


def scatter_dof_vector(system, data: dict[str, npt.NDArray[np.float64]], source: object = None  # noqa: ANN001
                       ) -> npt.NDArray[np.float64]:
    """Inverse of :func:`gather_dof_vector`: a local dof array (owned and ghost)."""
    nm = system.nm
    net = nm.network
    wv = np.asarray(data["vertex"])
    if wv.shape != (net.num_nodes, 6):
        raise InputError("checkpoint does not match the network (node count)", file=source, field="vertex",
                         value=wv.shape)
    arr = np.zeros_like(system.w.x.array)
    arr[system.vertex_dofs.ravel()] = wv[nm.vertex_node].ravel()
    interior = _interior_dofs(system)
    if interior is not None:
        arr[interior.ravel()] = np.asarray(data["cell"])[nm.cell_element[: len(interior)]].ravel()
    return arr


def gather_state(problem: StaticProblem) -> dict[str, npt.NDArray[np.float64]]:
    """The state on every rank as arrays in network numbering.

    Returns:
        ``{"lam", "w_vertex" (N, 6), "w_cell" (M, k) for cell-interior dofs (P2),
        "Rn" (M, q, 9), "Kn" (M, q, 3), "node_R" (N, 9)}`` (``node_R`` for the Reissner
        model, ``Rn`` and ``Kn`` only with its ``vector`` rotation interpolation).
    """
    s = problem.system
    nm = s.nm
    comm = problem.comm
    net = nm.network
    out: dict[str, npt.NDArray[np.float64]] = {"lam": np.array(problem.lam)}
    out.update({f"w_{k}": v for k, v in gather_dof_vector(s, s.w.x.array).items()})
    if s.Rn is not None:
        nc = nm.num_owned_cells
        owned_el = nm.cell_element[:nc]
        iR, iK = _qpoint_index(s.Rn, 9)[:nc], _qpoint_index(s.Kn, 3)[:nc]
        q = iR.shape[1]
        fR = np.zeros((net.num_elements, q, 9))
        fK = np.zeros((net.num_elements, q, 3))
        fR[owned_el], fK[owned_el] = s.Rn.x.array[iR], s.Kn.x.array[iK]
        out["Rn"] = comm.allreduce(fR, op=MPI.SUM)
        out["Kn"] = comm.allreduce(fK, op=MPI.SUM)
    if s.rotation_state() is not None:
        nv = nm.num_owned_vertices
        nodeR = np.zeros((net.num_nodes, 9))
        nodeR[nm.vertex_node[:nv]] = s._node_R[:nv].reshape(-1, 9)
        out["node_R"] = comm.allreduce(nodeR, op=MPI.SUM)
        if s.node_quaternions is not None:  # exact, where node_R -> quaternion loses digits near pi
            nodeq = np.zeros((net.num_nodes, 4))
            nodeq[nm.vertex_node[:nv]] = s.node_quaternions[:nv]
            out["node_q"] = comm.allreduce(nodeq, op=MPI.SUM)
    return out


def scatter_state(problem: StaticProblem, data: dict[str, npt.NDArray[np.float64]], source: object = None) -> None:
    """Set the state of a problem from :func:`gather_state` arrays (any rank count)."""
    s = problem.system
    nm = s.nm
    vec = {"vertex": data["w_vertex"]}
    if "w_cell" in data:
        vec["cell"] = data["w_cell"]
    s.w.x.array[:] = scatter_dof_vector(s, vec, source)
    s.w.x.scatter_forward()
    if s.Rn is not None and "Rn" in data:
        iR, iK = _qpoint_index(s.Rn, 9), _qpoint_index(s.Kn, 3)
        s.Rn.x.array[iR] = np.asarray(data["Rn"])[nm.cell_element[: len(iR)]]
        s.Kn.x.array[iK] = np.asarray(data["Kn"])[nm.cell_element[: len(iK)]]
    if s.node_quaternions is not None and "node_q" in data:
        s.set_rotation_state((None, None, np.asarray(data["node_q"])[nm.vertex_node].copy()))
    elif s.rotation_state() is not None and "node_R" in data:
        s._node_R = np.asarray(data["node_R"])[nm.vertex_node].reshape(-1, 3, 3).copy()
    problem.set_load(float(data["lam"]))
