"""Spherical inclusions in a network: fibers cut at a sphere's surface (beads, cells).

A bead or a cell of radius a at centre c meets the fibers where they cross the sphere
``|x - c| = a`` (reference configuration). :func:`split_at_spheres` puts a node at every
crossing (splitting only adds nodes along straight fibers); :func:`carve_sphere` also
removes what lies inside, so that the fibers end on the surface, where a cell holds them.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from fenics_fibers.errors import InputError
from fenics_fibers.network.generate import DECIMALS
from fenics_fibers.network.model import Network

__all__ = ["sphere_crossings", "split_at_spheres", "nodes_in_sphere", "carve_sphere"]


def sphere_crossings(p0: npt.NDArray, p1: npt.NDArray, c: npt.NDArray, a: float) -> list[float]:
    """Parameters t in (0, 1) where the segment p0 + t (p1 - p0) meets the sphere |x - c| = a."""
    d = p1 - p0
    f = p0 - c
    A, B, C = d @ d, 2 * f @ d, f @ f - a * a
    disc = B * B - 4 * A * C
    if disc <= 0:
        return []
    r = np.sqrt(disc)
    return [t for t in ((-B - r) / (2 * A), (-B + r) / (2 * A)) if 1e-6 < t < 1 - 1e-6]


def split_at_spheres(network: Network, centres: npt.ArrayLike, radius: float, label: str = "beads") -> Network:
    """Split every element that crosses a sphere's surface at the crossing.

    Args:
        network: The network.
        centres: Sphere centres (S, 3), um.
        radius: Sphere radius, um.
        label: Key of the spheres in the network's metadata.

    Returns:
        The network with the new nodes appended (old node indices unchanged, sub-elements
        in chain order).
    """
    centres = np.atleast_2d(np.asarray(centres, dtype=np.float64))
    x = network.nodes
    splits: dict[int, list[float]] = {}
    for c in centres:
        # candidate elements: any end within radius + element length of the centre
        d0 = np.linalg.norm(x[network.elements[:, 0]] - c, axis=1)
        near = np.nonzero(d0 <= radius + network.element_length + 1e-9)[0]
        for e in near:
            p0, p1 = x[network.elements[e]]
            ts = sphere_crossings(p0, p1, c, radius)
            if ts:
                splits.setdefault(int(e), []).extend(ts)
    new_nodes = []
    elements, element_fiber = [], []
    n = network.num_nodes
    for e, (a, b) in enumerate(network.elements):
        if e not in splits:
            elements.append((a, b))
            element_fiber.append(network.element_fiber[e])
            continue
        chain = [int(a)]
        for t in sorted(set(splits[e])):
            new_nodes.append(np.round(x[a] + t * (x[b] - x[a]), DECIMALS))
            chain.append(n + len(new_nodes) - 1)
        chain.append(int(b))
        for u, v in zip(chain[:-1], chain[1:]):
            elements.append((u, v))
            element_fiber.append(network.element_fiber[e])
    nodes = np.concatenate([x, np.array(new_nodes).reshape(-1, 3)])
    return Network(nodes=nodes, elements=np.array(elements, dtype=np.int64),
                   element_fiber=np.array(element_fiber, dtype=np.int64), fiber_radius=network.fiber_radius.copy(),
                   box=network.box.copy(), groups={k: v.copy() for k, v in network.groups.items()},
                   metadata={**network.metadata, label: {"centres": centres.tolist(), "radius": radius}})


def nodes_in_sphere(network: Network, centre: npt.ArrayLike, radius: float) -> npt.NDArray[np.int64]:
    """Nodes inside or on the sphere (to a relative 1e-9 of the radius)."""
    return np.nonzero(np.linalg.norm(network.nodes - np.asarray(centre, dtype=np.float64), axis=1)
                      <= radius * (1 + 1e-9))[0]


def carve_sphere(network: Network, centre: npt.ArrayLike, radius: float,
                 label: str = "cell") -> tuple[Network, npt.NDArray[np.int64]]:
    """Cut the fibers at a sphere and remove everything inside it.

    Args:
        network: The network.
        centre: Sphere centre (3,), um.
        radius: Sphere radius, um.
        label: Name of the vertex group of the surface nodes (and the metadata key).

    Returns:
        ``(network, surface)``: the renumbered network (groups kept, the surface nodes as
        group ``label``) and the indices of its nodes on the sphere, which hold the fibers
        that reached the inclusion.

    Raises:
        InputError: The sphere leaves the box, or no fiber reaches it.
    """
    c = np.asarray(centre, dtype=np.float64).reshape(3)
    box = network.box
    if not (radius > 0 and np.all(c - radius > box[0]) and np.all(c + radius < box[1])):
        raise InputError("the sphere must lie inside the box", field="cell", value={"centre": c.tolist(),
                                                                                      "radius": radius})
    net = split_at_spheres(network, c[None, :], radius, label)
    x = net.nodes
    mid = 0.5 * (x[net.elements[:, 0]] + x[net.elements[:, 1]])
    keep_e = np.linalg.norm(mid - c, axis=1) > radius
    used = np.unique(net.elements[keep_e])
    new_index = -np.ones(net.num_nodes, dtype=np.int64)
    new_index[used] = np.arange(len(used))
    groups = {k: new_index[v][new_index[v] >= 0] for k, v in net.groups.items()}
    surface = new_index[np.intersect1d(nodes_in_sphere(net, c, radius), used)]
    if len(surface) == 0:
        raise InputError("no fiber reaches the sphere", field="cell", value={"centre": c.tolist(), "radius": radius})
    groups[label] = np.sort(surface)
    fibers, element_fiber = np.unique(net.element_fiber[keep_e], return_inverse=True)
    out = Network(nodes=x[used], elements=new_index[net.elements[keep_e]], element_fiber=element_fiber.astype(np.int64),
                  fiber_radius=net.fiber_radius[fibers], box=box.copy(), groups=groups, metadata=net.metadata)
    return out, np.sort(surface)
