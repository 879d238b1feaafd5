"""Checks that a network is usable, with errors that name the file, field and value.

:func:`validate_network` is run on every network that enters the package (generated,
read from a file or built through the API). It rejects what would otherwise fail deep
inside the finite element code or give silently wrong numbers.
"""

from __future__ import annotations

import warnings

import numpy as np
import numpy.typing as npt
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from fenics_fibers.errors import NetworkError
from fenics_fibers.network.model import Network
from fenics_fibers.units import LENGTH_RANGES, check_length

__all__ = ["validate_network", "components", "require_groups", "require_path"]

#: Plausible box sizes (um): smaller boxes look like coordinates in metres or millimetres,
#: larger ones like nanometres (the one rule of :mod:`fenics_fibers.units`).
MIN_BOX_UM, MAX_BOX_UM = LENGTH_RANGES["box size"]


def components(network: Network) -> tuple[int, npt.NDArray[np.int32]]:
    """Connected components of the node graph.

    Returns:
        ``(count, labels)`` with one label per node; nodes in no element get their own.
    """
    e = network.elements
    n = network.num_nodes
    graph = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)


def _check_duplicate_elements(elements: npt.NDArray[np.int64], source: object = None) -> None:
    """Refuse two elements that join the same two nodes (in the same or reversed order).

    A duplicated element doubles a fiber's stiffness silently, and a file with every
    element listed twice has crashed the mesh partitioner (``malloc(): invalid next size``).

    Args:
        elements: Element connectivity (M, 2), node indices.
        source: File named in the message.

    Raises:
        NetworkError: Naming the first duplicated pair and how many elements are duplicates.
    """
    key = np.sort(elements, axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    ks = key[order]
    dup = np.nonzero((ks[1:] == ks[:-1]).all(axis=1))[0]
    if not len(dup):
        return
    i, j = sorted((int(order[dup[0]]), int(order[dup[0] + 1])))
    kind = "a reversed duplicate of" if elements[i, 0] != elements[j, 0] else "a duplicate of"
    raise NetworkError(f"element {j} is {kind} element {i} (both join nodes {key[i].tolist()}); "
                       f"{len(dup)} duplicated elements in all: remove them", file=source,
                       field=f"element {j}", value=elements[j].tolist())


def _length(value: object, kind: str, source: object, field: str) -> None:
    """:func:`~fenics_fibers.units.check_length`, raising :class:`NetworkError`."""
    from fenics_fibers.errors import InputError

    try:
        check_length(value, kind, file=source, field=field)
    except InputError as exc:
        raise NetworkError(exc.message, file=source, field=field,
                           value=float(np.max(value)) if np.size(value) > 1 else exc.value) from None


def validate_network(network: Network, source: object = None, *, connected: bool = True) -> Network:
    """Check a network and return it unchanged.

    Args:
        network: The network to check.
        source: File (or other origin) named in error messages.
        connected: Require a single connected component (floating clusters are
            mechanisms under any load).

    Raises:
        NetworkError: For the first problem found: non-finite coordinates, bad element
            indices, zero or near-zero element length, duplicate nodes, non-positive
            radii, a box that looks like metres or nanometres, or several components.
    """
    x, e = network.nodes, network.elements
    n, m = network.num_nodes, network.num_elements
    if x.ndim != 2 or x.shape[1] != 3:
        raise NetworkError("node coordinates must be an (N, 3) array", file=source, field="nodes",
                           value=x.shape)
    if m == 0:
        raise NetworkError("the network has no elements", file=source, field="elements", value=0)
    bad = ~np.isfinite(x).all(axis=1)
    if bad.any():
        i = int(np.nonzero(bad)[0][0])
        raise NetworkError("node coordinate is not finite", file=source, field=f"node {i}",
                           value=x[i].tolist())
    if e.ndim != 2 or e.shape[1] != 2:
        raise NetworkError("elements must be an (M, 2) array of node indices", file=source,
                           field="elements", value=e.shape)
    out = (e < 0) | (e >= n)
    if out.any():
        i = int(np.nonzero(out.any(axis=1))[0][0])
        raise NetworkError(f"element refers to a node that does not exist (N = {n})", file=source,
                           field=f"element {i}", value=e[i].tolist())
    size = float(np.max(x.max(axis=0) - x.min(axis=0)))
    if size > 0:
        _length(size, "box size", source, "nodes (box size)")
    _check_duplicate_elements(e, source)
    length = network.element_length
    same = e[:, 0] == e[:, 1]
    if same.any() or (length == 0).any():
        i = int(np.nonzero(same | (length == 0))[0][0])
        raise NetworkError("element has zero length", file=source, field=f"element {i}",
                           value=e[i].tolist())
    tiny = length < 1e-6 * np.median(length)
    if tiny.any():
        i = int(np.nonzero(tiny)[0][0])
        raise NetworkError(
            f"element length {length[i]:.3g} um is near zero (median {np.median(length):.3g} um)",
            file=source, field=f"element {i}", value=e[i].tolist())
    pairs = cKDTree(x).query_pairs(1e-9 * size, output_type="ndarray")
    if len(pairs):
        i, j = (int(v) for v in pairs[0])
        raise NetworkError(f"nodes {i} and {j} coincide; merge them or remove one", file=source,
                           field=f"node {i}", value=x[i].tolist())
    if network.element_fiber.shape != (m,):
        raise NetworkError("need one fiber index per element", file=source, field="element_fiber",
                           value=network.element_fiber.shape)
    f = network.element_fiber
    if (f < 0).any() or (f >= network.num_fibers).any():
        raise NetworkError("element fiber index out of range", file=source, field="element_fiber",
                           value=int(f[(f < 0) | (f >= network.num_fibers)][0]))
    r = network.fiber_radius
    badr = ~(np.isfinite(r) & (r > 0))
    if badr.any():
        i = int(np.nonzero(badr)[0][0])
        raise NetworkError("fiber radius must be positive and finite (um)", file=source,
                           field=f"radius of fiber {i}", value=float(r[i]))
    _length(r, "fiber radius", source, "radius")
    # slenderness per member (the polyline between junctions), not per element or fiber
    # label: a frame whose every element is its own fiber is as slender as its members
    lm = network.member_length
    re = r[f]
    if np.median(re) > 0.5 * np.median(lm):
        raise NetworkError(
            f"fiber radius (median {np.median(re):.3g} um) is not small against the member length "
            f"(median {np.median(lm):.3g} um, between junctions): radii and coordinates are in um (nm given?)",
            file=source, field="radius", value=float(np.median(re)))
    thick = lm < re
    if thick.any():
        count = len(np.unique(network.element_member[thick]))
        warnings.warn(f"{source or 'network'}: {count} members (between junctions) are shorter than "
                      "their radius (a beam model is only approximate there)", stacklevel=2)
    for name, nodes in network.groups.items():
        if len(nodes) and ((nodes < 0).any() or (nodes >= n).any()):
            raise NetworkError("vertex group refers to a node that does not exist", file=source,
                               field=f"group {name!r}", value=int(nodes.max()))
    if connected:
        count, labels = components(network)
        if count > 1:
            sizes = np.bincount(labels)
            raise NetworkError(
                f"the network has {count} disconnected clusters (sizes {sorted(sizes.tolist())[::-1][:5]} "
                "nodes): a floating cluster is a mechanism; keep only the largest component",
                file=source, field="elements", value=count)
    return network


def require_groups(network: Network, names: list[str] | tuple[str, ...], source: object = None) -> None:
    """Raise :class:`NetworkError` unless every named vertex group exists and is non-empty."""
    for name in names:
        if name not in network.groups:
            raise NetworkError(f"missing vertex group (found: {', '.join(sorted(network.groups)) or 'none'})",
                               file=source, field=f"group {name!r}")
        if len(network.groups[name]) == 0:
            raise NetworkError("vertex group is empty", file=source, field=f"group {name!r}", value=0)


def require_path(network: Network, a: str, b: str, source: object = None) -> None:
    """Raise :class:`NetworkError` unless some node of group ``a`` is connected to group ``b``."""
    require_groups(network, (a, b), source)
    _, labels = components(network)
    if not set(labels[network.groups[a]]) & set(labels[network.groups[b]]):
        raise NetworkError(f"no path through the fibers from {a!r} to {b!r}", file=source,
                           field=f"group {b!r}")
