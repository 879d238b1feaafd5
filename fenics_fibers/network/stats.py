"""Network statistics: counts, connectivity and length histograms, orientation order.

The nematic order parameter (paper Eq. 8) is ``S = <3 cos^2(theta) - 1> / 2`` over
fibers, with ``theta`` the angle between a fiber's end-to-end vector and the stretch
axis (y by default). S = 0 for isotropic fibers, 1 for fibers all along the axis,
-1/2 for fibers all perpendicular to it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from fenics_fibers.network.model import Network, NodeKind

__all__ = ["nematic_order", "fiber_vectors", "network_statistics"]


def fiber_vectors(network: Network, displacement: npt.NDArray[np.float64] | None = None
                  ) -> npt.NDArray[np.float64]:
    """End-to-end vectors of all fibers (F, 3), um, optionally in a displaced state.

    Args:
        network: The network.
        displacement: Nodal displacements (N, 3) in um, or None for the reference state.
    """
    x = network.nodes if displacement is None else network.nodes + displacement
    ends = network.fiber_ends
    return x[ends[:, 1]] - x[ends[:, 0]]


def nematic_order(vectors: npt.NDArray[np.float64], axis: int = 1) -> float:
    """Nematic order parameter S = <3 cos^2 theta - 1>/2 of a set of fiber vectors.

    Args:
        vectors: Fiber axis vectors (F, 3), any length.
        axis: Index of the reference direction (0 = x, 1 = y, 2 = z).

    Returns:
        S (dimensionless), the mean over fibers with non-zero vectors.
    """
    n = np.linalg.norm(vectors, axis=1)
    ok = n > 0
    c = vectors[ok, axis] / n[ok]
    return float(np.mean(1.5 * c**2 - 0.5)) if ok.any() else 0.0


def network_statistics(network: Network, bins: int = 16) -> dict[str, Any]:
    """Summary statistics of a network (paper Fig. S2), JSON-friendly.

    Args:
        network: The network.
        bins: Number of bins of the fiber length histogram.

    Returns:
        Dict with ``nodes``, ``crosslinks``, ``joints``, ``internal_nodes``,
        ``boundary_nodes``, ``fibers``, ``elements``, ``mean_z``, ``max_degree``,
        ``connectivity_histogram`` {degree: count}, ``box`` (um), ``fiber_length`` {min,
        mean, median, max, std} (um) and its ``histogram``, ``radius`` {min, mean, max}
        (um), ``orientation`` (mean |cos| with x, y, z) and ``nop`` (S about y).
    """
    kind = network.node_kind
    lattice = network.lattice_nodes
    deg = network.node_fiber_degree[lattice]
    hist_deg = np.bincount(deg)
    lengths = network.fiber_length
    counts, edges = np.histogram(lengths, bins=bins)
    vec = fiber_vectors(network)
    unit = vec / np.maximum(np.linalg.norm(vec, axis=1, keepdims=True), 1e-300)
    return {
        "nodes": network.num_nodes,
        "crosslinks": int(np.sum(kind == NodeKind.CROSSLINK)),
        "joints": int(np.sum(kind == NodeKind.JOINT)),
        "internal_nodes": int(np.sum(kind == NodeKind.INTERNAL)),
        "end_nodes": int(np.sum(kind == NodeKind.END)),
        "boundary_nodes": int(len(network.boundary_nodes)),
        "fibers": network.num_fibers,
        "elements": network.num_elements,
        "mean_z": float(network.mean_connectivity),
        "max_degree": int(network.node_element_degree.max()) if network.num_nodes else 0,
        "connectivity_histogram": {int(d): int(c) for d, c in enumerate(hist_deg) if c},
        "box": network.box.tolist(),
        "faces": {k: int(len(v)) for k, v in network.faces.items()},
        "fiber_length": {
            "min": float(lengths.min()), "mean": float(lengths.mean()),
            "median": float(np.median(lengths)), "max": float(lengths.max()),
            "std": float(lengths.std()),
        },
        "fiber_length_histogram": {"edges": edges.tolist(), "counts": counts.tolist()},
        "radius": {"min": float(network.fiber_radius.min()), "mean": float(network.fiber_radius.mean()),
                   "max": float(network.fiber_radius.max())},
        "orientation": {"mean_abs_cos": np.abs(unit).mean(axis=0).tolist()},
        "nop": nematic_order(vec, axis=1),
    }
