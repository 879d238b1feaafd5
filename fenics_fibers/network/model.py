"""The fiber network as a graph embedded in 3D: nodes, elements, fibers, radii, faces.

A :class:`Network` is plain data (numpy arrays), the same on every MPI rank. It is
what the generator produces, what the mesh files store, and what the finite
element mesh is built from. Units: micrometres (um).

Vocabulary:
    * *element*: a straight two-node line segment, one finite element cell.
    * *fiber*: a chain of ``m`` elements between two lattice nodes; it has one radius.
    * *crosslink*: a node where three or more fibers meet (degree >= 3).
    * *joint*: a node where exactly two fibers meet (a welded kink).
    * *internal node*: a node inside one fiber (between its elements).
    * *face*: one of the six planar boundary faces of the box (``bottom`` is y = y_min,
      ``top`` is y = y_max, ``x0``/``x1`` and ``z0``/``z1`` the lateral faces).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = ["FACES", "FACE_AXIS", "NodeKind", "Network"]

#: The six boundary faces, in the order used for tags (tag = index + 1).
FACES: tuple[str, ...] = ("bottom", "top", "x0", "x1", "z0", "z1")

#: Face name -> (axis, side) with side 0 = minimum, 1 = maximum of the box.
FACE_AXIS: dict[str, tuple[int, int]] = {
    "bottom": (1, 0),
    "top": (1, 1),
    "x0": (0, 0),
    "x1": (0, 1),
    "z0": (2, 0),
    "z1": (2, 1),
}


class NodeKind:
    """Integer codes of node kinds (see module docstring)."""

    END = 0  #: degree-1 end of a fiber (only in imported or unpruned networks)
    INTERNAL = 1  #: inside a fiber
    JOINT = 2  #: two fibers welded together
    CROSSLINK = 3  #: three or more fibers

    NAMES = {END: "end", INTERNAL: "internal", JOINT: "joint", CROSSLINK: "crosslink"}


@dataclass(frozen=True, eq=False)
class Network:
    """A fiber network: a line mesh in 3D with fibers, radii and boundary faces.

    Args:
        nodes: Node coordinates, shape (N, 3), in um.
        elements: Element connectivity (node indices), shape (M, 2).
        element_fiber: Fiber index of every element, shape (M,). The elements of one
            fiber form a chain; they are stored in order along the fiber.
        fiber_radius: Radius of every fiber, shape (F,), in um.
        box: Bounding box ``[[xmin, ymin, zmin], [xmax, ymax, zmax]]`` in um. The faces
            are the planes of this box.
        groups: Vertex group name -> sorted node indices. The six box faces use the
            names in :data:`FACES`; other names (``tip``, ``root``, ...) are allowed.
        metadata: Free-form description (generator parameters, source file, ...).
    """

    nodes: npt.NDArray[np.float64]
    elements: npt.NDArray[np.int64]
    element_fiber: npt.NDArray[np.int64]
    fiber_radius: npt.NDArray[np.float64]
    box: npt.NDArray[np.float64]
    groups: dict[str, npt.NDArray[np.int64]]
    metadata: dict[str, Any] = field(default_factory=dict)

    # ----------------------------------------------------------------- sizes
    @property
    def num_nodes(self) -> int:
        """Number of nodes N."""
        return int(self.nodes.shape[0])

    @property
    def num_elements(self) -> int:
        """Number of elements M."""
        return int(self.elements.shape[0])

    @property
    def num_fibers(self) -> int:
        """Number of fibers F."""
        return int(self.fiber_radius.shape[0])

    @property
    def size(self) -> npt.NDArray[np.float64]:
        """Edge lengths of the box (3,), in um."""
        return self.box[1] - self.box[0]

    # ------------------------------------------------------------- derived
    @cached_property
    def element_radius(self) -> npt.NDArray[np.float64]:
        """Radius of every element (M,), in um."""
        return self.fiber_radius[self.element_fiber]

    @cached_property
    def element_length(self) -> npt.NDArray[np.float64]:
        """Length of every element (M,), in um."""
        d = self.nodes[self.elements[:, 1]] - self.nodes[self.elements[:, 0]]
        return np.linalg.norm(d, axis=1)

    @cached_property
    def fiber_elements(self) -> list[npt.NDArray[np.int64]]:
        """Element indices of every fiber, in chain order."""
        order = np.argsort(self.element_fiber, kind="stable")
        splits = np.searchsorted(self.element_fiber[order], np.arange(1, self.num_fibers))
        return np.split(order, splits)

    @cached_property
    def fiber_ends(self) -> npt.NDArray[np.int64]:
        """End nodes of every fiber, shape (F, 2).

        The ends of a fiber are the nodes that appear in exactly one of its elements,
        the first in element order first. A closed loop (no ends) reports the nodes of
        its first element.
        """
        pairs = np.stack([np.repeat(self.element_fiber, 2), self.elements.ravel()], axis=1)
        uniq, first, counts = np.unique(pairs, axis=0, return_index=True, return_counts=True)
        single = counts == 1
        order = np.lexsort((first[single], uniq[single, 0]))
        fib, node = uniq[single][order, 0], uniq[single][order, 1]
        ends = self.elements[[els[0] for els in self.fiber_elements]].copy()
        start = np.searchsorted(fib, np.arange(self.num_fibers))
        has = np.bincount(fib, minlength=self.num_fibers) == 2
        ends[has, 0] = node[start[has]]
        ends[has, 1] = node[start[has] + 1]
        return ends

    @cached_property
    def fiber_length(self) -> npt.NDArray[np.float64]:
        """Contour length of every fiber (F,), in um."""
        return np.bincount(self.element_fiber, weights=self.element_length, minlength=self.num_fibers)

    @cached_property
    def element_member(self) -> npt.NDArray[np.int64]:
        """Member index of every element (M,).

        A member is the polyline between two nodes that are not plain chain nodes (ends,
        junctions: nodes where one or three or more elements meet): the structural piece
        of a fiber or a frame, whatever the number of elements or fiber labels it is split
        into. The elements at a node of element degree 2 belong to one member.
        """
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        m = self.num_elements
        ends = self.elements.ravel()
        elem = np.repeat(np.arange(m), 2)
        on_chain = self.node_element_degree[ends] == 2
        order = np.argsort(ends[on_chain], kind="stable")
        pairs = elem[on_chain][order].reshape(-1, 2)  # the two elements at each chain node
        graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(m, m))
        return connected_components(graph, directed=False)[1].astype(np.int64)

    @cached_property
    def member_length(self) -> npt.NDArray[np.float64]:
        """Length of the member (see :attr:`element_member`) of every element (M,), in um."""
        label = self.element_member
        return np.bincount(label, weights=self.element_length)[label]

    @cached_property
    def node_fiber_degree(self) -> npt.NDArray[np.int64]:
        """Number of distinct fibers meeting at every node (N,)."""
        pairs = np.unique(
            np.stack([self.elements.ravel(), np.repeat(self.element_fiber, 2)], axis=1), axis=0
        )
        return np.bincount(pairs[:, 0], minlength=self.num_nodes)

    @cached_property
    def node_element_degree(self) -> npt.NDArray[np.int64]:
        """Number of elements meeting at every node (N,)."""
        return np.bincount(self.elements.ravel(), minlength=self.num_nodes)

    @cached_property
    def node_kind(self) -> npt.NDArray[np.int8]:
        """Kind of every node (see :class:`NodeKind`)."""
        deg_f = self.node_fiber_degree
        deg_e = self.node_element_degree
        kind = np.full(self.num_nodes, NodeKind.INTERNAL, dtype=np.int8)
        kind[deg_e == 1] = NodeKind.END
        kind[deg_f == 2] = NodeKind.JOINT
        kind[deg_f >= 3] = NodeKind.CROSSLINK
        return kind

    @cached_property
    def lattice_nodes(self) -> npt.NDArray[np.int64]:
        """Nodes that are fiber ends (crosslinks, joints and free ends)."""
        return np.unique(self.fiber_ends.ravel())

    @property
    def faces(self) -> dict[str, npt.NDArray[np.int64]]:
        """The vertex groups that are box faces (names in :data:`FACES`)."""
        return {k: v for k, v in self.groups.items() if k in FACES}

    @cached_property
    def boundary_nodes(self) -> npt.NDArray[np.int64]:
        """Nodes on any of the six faces."""
        parts = [v for v in self.faces.values() if len(v)]
        return np.unique(np.concatenate(parts)) if parts else np.zeros(0, dtype=np.int64)

    @cached_property
    def mean_connectivity(self) -> float:
        """Mean connectivity z: mean number of fibers per lattice node (2 F / N_lattice)."""
        n = len(self.lattice_nodes)
        return 2.0 * self.num_fibers / n if n else 0.0

    def with_radius(self, radius: float | npt.ArrayLike) -> Network:
        """A copy with new fiber radii (scalar or one per fiber), in um.

        Raises:
            InputError: A radius that is not positive, finite and plausible
                (:func:`fenics_fibers.units.check_length`).
        """
        from fenics_fibers.units import check_length

        r = np.broadcast_to(np.asarray(radius, dtype=np.float64), (self.num_fibers,)).copy()
        check_length(r, "fiber radius", field="radius",
                     shown=radius if np.ndim(radius) == 0 else float(r.max()))
        return Network(
            nodes=self.nodes,
            elements=self.elements,
            element_fiber=self.element_fiber,
            fiber_radius=r,
            box=self.box,
            groups=self.groups,
            metadata=dict(self.metadata),
        )

    def collapse_fibers(self) -> tuple[Network, npt.NDArray[np.int64]]:
        """One straight element per fiber (end to end), dropping the fiber-internal nodes.

        Used by the truss model, for which a node inside a fiber is a free hinge.

        Returns:
            ``(network, new_index)``: the collapsed network and, for every old node, its
            new index (-1 for removed nodes). Vertex groups keep their surviving nodes.
        """
        ends = self.fiber_ends
        keep = np.unique(ends.ravel())
        new_index = -np.ones(self.num_nodes, dtype=np.int64)
        new_index[keep] = np.arange(len(keep))
        groups = {k: new_index[v][new_index[v] >= 0] for k, v in self.groups.items()}
        net = Network(nodes=self.nodes[keep], elements=new_index[ends], element_fiber=np.arange(self.num_fibers),
                      fiber_radius=self.fiber_radius.copy(), box=self.box.copy(), groups=groups,
                      metadata={**self.metadata, "collapsed": True})
        return net, new_index

    def equals(self, other: Network, rtol: float = 0.0) -> bool:
        """True if both networks have the same graph, coordinates, radii and faces."""
        if self.nodes.shape != other.nodes.shape or self.elements.shape != other.elements.shape:
            return False
        same = (
            np.array_equal(self.elements, other.elements)
            and np.array_equal(self.element_fiber, other.element_fiber)
            and np.allclose(self.nodes, other.nodes, rtol=rtol, atol=0)
            and np.allclose(self.fiber_radius, other.fiber_radius, rtol=rtol, atol=0)
            and np.allclose(self.box, other.box, rtol=rtol, atol=0)
            and set(self.groups) == set(other.groups)
        )
        return same and all(np.array_equal(self.groups[k], other.groups[k]) for k in self.groups)
