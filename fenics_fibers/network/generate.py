"""Random fiber networks from a diluted, jittered FCC lattice (paper Methods 2.2.1).

Recipe:

1. An FCC lattice of ``cells^3`` cubic cells of edge ``cell_size`` (corners and face
   centres, nearest-neighbour bonds; interior coordination 12).
2. Bonds are removed in a random order. After each trial removal count the network is
   *pruned*: nodes of degree <= 1 are removed repeatedly, and only the connected
   components that touch both the ``bottom`` (y = 0) and the ``top`` (y = L) face are
   kept. The number of removed bonds is chosen (by bisection) so that the mean
   connectivity *of the pruned network* hits the target ``z``.
3. Every surviving node moves to a uniformly random point of a ball of radius
   ``jitter`` around its lattice site. Nodes on a face move within the face plane
   (a disc), nodes on an edge along the edge, corners stay; every node stays inside
   the box, and fibers shorter than ``min_fiber_length`` are re-drawn.
4. Every surviving bond is a straight fiber split into ``elements_per_fiber`` equal
   elements.

The result depends only on the parameters and the paper (numpy's PCG64), never on
the number of MPI ranks: generation runs on one process.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from fenics_fibers.errors import InputError, NetworkError
from fenics_fibers.network.lattice import fcc_lattice
from fenics_fibers.network.model import FACE_AXIS, FACES, Network

__all__ = [
    "LatticeParameters",
    "generate_network",
    "prune_bonds",
    "subdivide",
    "faces_from_box",
    "RadiusSpec",
]

#: Coordinates and radii are rounded to this many decimals (1e-9 um), so that text
#: files written with 16 significant digits read back bit for bit.
DECIMALS = 9

#: A fiber radius in um: one value for all fibers, one value per fiber, or a function
#: ``f(rng, n) -> radii`` drawing ``n`` radii.
RadiusSpec = float | Sequence[float] | npt.NDArray[np.float64] | Callable[[np.random.Generator, int], Any]


@dataclass(frozen=True)
class LatticeParameters:
    """Parameters of the diluted FCC network generator.

    Args:
        cells: Conventional FCC cells along each axis (>= 2).
        cell_size: Edge of one cubic cell, in um. The box is ``cells * cell_size``.
        z: Target mean connectivity after pruning (2 <= z < 12; the paper uses 3.7, 5.0).
        jitter: Radius of the ball each node moves in, in um. ``None`` means the
            lattice bond length ``cell_size / sqrt(2)`` (the paper: "a spherical region of
            a radius equal to the fiber length").
        radius: Fiber radius in um (see :data:`RadiusSpec`).
        elements_per_fiber: Straight elements per fiber (paper: 2).
        min_fiber_length: Fibers shorter than this (um) are re-drawn during jitter.
        seed: Seed of the random generator.
        z_tolerance: Allowed |z - target| of the final network.
    """

    cells: int = 10
    cell_size: float = 9.5
    z: float = 3.7
    jitter: float | None = None
    radius: Any = 0.15
    elements_per_fiber: int = 2
    min_fiber_length: float = 0.0
    seed: int = 0
    z_tolerance: float = 0.02

    @property
    def bond_length(self) -> float:
        """Lattice nearest-neighbour distance ``cell_size / sqrt(2)``, in um."""
        return self.cell_size / np.sqrt(2.0)

    @property
    def jitter_radius(self) -> float:
        """The jitter radius actually used, in um."""
        return self.bond_length if self.jitter is None else float(self.jitter)

    def validate(self) -> None:
        """Raise :class:`InputError` naming the first out-of-range parameter."""

        def need(ok: bool, name: str, value: Any, what: str) -> None:
            if not ok:
                raise InputError(what, field=name, value=value)

        need(isinstance(self.cells, (int, np.integer)) and self.cells >= 2, "cells", self.cells,
             "need an integer number of cells >= 2")
        need(np.isfinite(self.cell_size) and self.cell_size > 0, "cell_size", self.cell_size,
             "cell size must be a positive length in um")
        from fenics_fibers.units import check_length

        check_length(self.cell_size, "cell size", field="cell_size")
        need(np.isfinite(self.z) and 2.0 <= self.z < 12.0, "z", self.z,
             "mean connectivity must satisfy 2 <= z < 12 (FCC coordination is 12)")
        if self.jitter is not None:
            need(np.isfinite(self.jitter) and self.jitter >= 0, "jitter", self.jitter,
                 "jitter radius must be >= 0 um")
        need(isinstance(self.elements_per_fiber, (int, np.integer)) and self.elements_per_fiber >= 1,
             "elements_per_fiber", self.elements_per_fiber, "need at least 1 element per fiber")
        need(np.isfinite(self.min_fiber_length) and self.min_fiber_length >= 0, "min_fiber_length",
             self.min_fiber_length, "minimum fiber length must be >= 0 um")
        need(self.z_tolerance > 0, "z_tolerance", self.z_tolerance, "tolerance must be positive")
        need(isinstance(self.seed, (int, np.integer)) and not isinstance(self.seed, bool)
             and 0 <= self.seed < 2**63, "seed", self.seed, "the random seed must be an integer in [0, 2^63)")
        if not callable(self.radius):
            r = np.asarray(self.radius, dtype=np.float64)
            need(bool(np.all(np.isfinite(r)) and np.all(r > 0)) and r.size > 0, "radius",
                 self.radius, "fiber radius must be positive (um)")
            check_length(r, "fiber radius", field="radius", shown=self.radius)
        if isinstance(self.cells, (int, np.integer)):
            from fenics_fibers.budget import check_count, estimate_network_size

            size = estimate_network_size(int(self.cells), float(self.z), int(self.elements_per_fiber))
            check_count(size["sites"], "lattice sites", field="cells", value=self.cells,
                        detail=f"about {size['nodes']:.2g} nodes and {6 * size['nodes']:.2g} unknowns")
            check_length(self.cells * self.cell_size, "box size", field="cells * cell_size",
                         shown=self.cells * self.cell_size)

    def as_dict(self) -> dict[str, Any]:
        """Parameters as a JSON-friendly dict."""
        d = asdict(self)
        d["jitter"] = self.jitter_radius
        if callable(self.radius):
            d["radius"] = "function"
        elif np.ndim(self.radius) > 0:
            d["radius"] = "per-fiber"
        return d


# --------------------------------------------------------------------- pruning
def prune_bonds(
    num_sites: int,
    bonds: npt.NDArray[np.int64],
    keep: npt.NDArray[np.bool_],
    bottom: npt.NDArray[np.bool_],
    top: npt.NDArray[np.bool_],
) -> npt.NDArray[np.bool_]:
    """Prune a bond set: drop degree <= 1 nodes repeatedly, keep top-bottom components.

    Args:
        num_sites: Number of sites.
        bonds: All bonds (B, 2).
        keep: Which bonds are present before pruning (B,).
        bottom: Sites on the bottom face (S,).
        top: Sites on the top face (S,).

    Returns:
        The bonds present after pruning (B,).
    """
    keep = keep.copy()
    while True:
        deg = np.bincount(bonds[keep].ravel(), minlength=num_sites)
        bad = keep & ((deg[bonds[:, 0]] <= 1) | (deg[bonds[:, 1]] <= 1))
        if not bad.any():
            break
        keep &= ~bad
    kb = bonds[keep]
    if len(kb) == 0:
        return keep
    graph = coo_matrix((np.ones(len(kb)), (kb[:, 0], kb[:, 1])), shape=(num_sites, num_sites))
    ncomp, labels = connected_components(graph, directed=False)
    active = np.zeros(num_sites, dtype=bool)
    active[kb.ravel()] = True
    has_bottom = np.zeros(ncomp, dtype=bool)
    has_top = np.zeros(ncomp, dtype=bool)
    has_bottom[labels[active & bottom]] = True
    has_top[labels[active & top]] = True
    good = has_bottom & has_top
    keep[keep] = good[labels[kb[:, 0]]]
    return keep


def _mean_z(bonds: npt.NDArray[np.int64], keep: npt.NDArray[np.bool_]) -> float:
    kb = bonds[keep]
    n = len(np.unique(kb))
    return 2.0 * len(kb) / n if n else 0.0


def _dilute(
    sites: npt.NDArray[np.int64], bonds: npt.NDArray[np.int64], cells: int, z: float,
    tol: float, rng: np.random.Generator,
) -> npt.NDArray[np.bool_]:
    """Random bond dilution hitting the target z after pruning (bisection on the count)."""
    n = len(sites)
    bottom = sites[:, 1] == 0
    top = sites[:, 1] == 2 * cells
    order = rng.permutation(len(bonds))

    def trial(k: int) -> tuple[float, npt.NDArray[np.bool_]]:
        keep = np.ones(len(bonds), dtype=bool)
        keep[order[:k]] = False
        pruned = prune_bonds(n, bonds, keep, bottom, top)
        return _mean_z(bonds, pruned), pruned

    z0, full = trial(0)
    if z > z0 + tol:
        raise InputError(f"the undiluted lattice only has z = {z0:.3f}", field="z", value=z)
    lo, hi = 0, len(bonds)  # z(lo) >= target > z(hi) (z of an empty network is 0)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        zm, _ = trial(mid)
        if zm >= z:
            lo = mid
        else:
            hi = mid
    candidates = [trial(k) for k in (lo, hi)]
    zbest, best = min(candidates, key=lambda c: abs(c[0] - z))
    if abs(zbest - z) > tol or not best.any():
        raise NetworkError(
            f"cannot reach z within +-{tol} on a {cells}^3 lattice (closest {zbest:.4f}); "
            "use more cells", field="z", value=z)
    return best


# ---------------------------------------------------------------------- jitter
def _ball(rng: np.random.Generator, n: int, dim: int) -> npt.NDArray[np.float64]:
    """n points uniform in the unit ball of dimension dim (0..3)."""
    if dim == 0:
        return np.zeros((n, 0))
    v = rng.standard_normal((n, dim))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return v * rng.random((n, 1)) ** (1.0 / dim)


def _jitter(
    x0: npt.NDArray[np.float64], on_face: npt.NDArray[np.bool_], length: float, radius: float,
    fibers: npt.NDArray[np.int64], min_length: float, rng: np.random.Generator,
) -> npt.NDArray[np.float64]:
    """Move nodes uniformly in balls (discs on faces, segments on edges) inside the box."""
    x = x0.copy()
    if radius == 0:
        return x
    margin = 1e-6 * length
    todo = np.ones(len(x), dtype=bool)
    for _ in range(500):
        idx = np.nonzero(todo)[0]
        # group by which axes are free (not pinned to a face)
        free = ~on_face[idx]
        keys = free @ np.array([1, 2, 4])
        for key in np.unique(keys):
            sel = idx[keys == key]
            axes = [a for a in range(3) if key & (1 << a)]
            if not axes:
                continue
            step = radius * _ball(rng, len(sel), len(axes))
            x[np.ix_(sel, axes)] = x0[np.ix_(sel, axes)] + step
        inside = np.all((x > margin) & (x < length - margin) | on_face, axis=1)
        todo[:] = False
        todo[idx] = ~inside[idx]
        if min_length > 0:
            lf = np.linalg.norm(x[fibers[:, 1]] - x[fibers[:, 0]], axis=1)
            short = fibers[lf < min_length].ravel()
            todo[short] = True
        todo &= ~np.all(on_face, axis=1)  # corners cannot move
        if not todo.any():
            return x
    raise NetworkError(
        "could not place the jittered nodes (fibers shorter than the minimum length keep appearing)",
        field="min_fiber_length", value=min_length)


# ------------------------------------------------------------------ assembling
def subdivide(
    nodes: npt.NDArray[np.float64], fibers: npt.NDArray[np.int64], m: int
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """Split straight fibers into ``m`` equal elements each.

    Args:
        nodes: Lattice node coordinates (N, 3).
        fibers: Fiber end nodes (F, 2).
        m: Elements per fiber.

    Returns:
        ``(nodes, elements, element_fiber)``: the lattice nodes followed by ``m - 1``
        new nodes per fiber (fiber by fiber), the elements (F*m, 2) in fiber order, and
        the fiber of each element.
    """
    nf = len(fibers)
    a, b = nodes[fibers[:, 0]], nodes[fibers[:, 1]]
    t = np.arange(1, m) / m
    inner = a[:, None, :] + (b - a)[:, None, :] * t[None, :, None]  # (F, m-1, 3)
    inner_ids = len(nodes) + np.arange(nf * (m - 1)).reshape(nf, m - 1)
    chain = np.concatenate([fibers[:, :1], inner_ids, fibers[:, 1:]], axis=1)  # (F, m+1)
    elements = np.stack([chain[:, :-1], chain[:, 1:]], axis=2).reshape(-1, 2)
    all_nodes = np.concatenate([nodes, inner.reshape(-1, 3)])
    return all_nodes, elements.astype(np.int64), np.repeat(np.arange(nf, dtype=np.int64), m)


def faces_from_box(
    nodes: npt.NDArray[np.float64], box: npt.NDArray[np.float64], rtol: float = 1e-9
) -> dict[str, npt.NDArray[np.int64]]:
    """Nodes lying on the six planes of the box.

    Args:
        nodes: Coordinates (N, 3), um.
        box: ``[[xmin, ymin, zmin], [xmax, ymax, zmax]]``, um.
        rtol: Distance to the plane, relative to the largest box edge, counted as on it.

    Returns:
        Face name -> sorted node indices.
    """
    tol = rtol * float(np.max(box[1] - box[0]))
    return {
        name: np.nonzero(np.abs(nodes[:, axis] - box[side, axis]) <= tol)[0].astype(np.int64)
        for name, (axis, side) in FACE_AXIS.items()
    }


def _resolve_radius(radius: RadiusSpec, n: int, rng: np.random.Generator) -> npt.NDArray[np.float64]:
    r = radius(rng, n) if callable(radius) else radius
    r = np.asarray(r, dtype=np.float64)
    if r.ndim == 0:
        r = np.full(n, float(r))
    if r.shape != (n,):
        raise InputError(f"need one radius or {n} radii (one per fiber), got shape {r.shape}",
                         field="radius", value=r.shape)
    if not np.all(np.isfinite(r) & (r > 0)):
        raise InputError("fiber radii must be positive and finite (um)", field="radius",
                         value=float(r[~(np.isfinite(r) & (r > 0))][0]))
    return r


def generate_network(params: LatticeParameters | None = None, **overrides: Any) -> Network:
    """Generate a diluted, jittered FCC fiber network.

    Args:
        params: Generator parameters (defaults: :class:`LatticeParameters`).
        **overrides: Fields of :class:`LatticeParameters` to replace.

    Returns:
        The network, with coordinates in um and the box ``[0, cells * cell_size]^3``.

    Raises:
        InputError: A parameter is out of range, the target z cannot be reached, or the
            dilution leaves a face of the box without nodes.
    """
    p = LatticeParameters() if params is None else params
    if overrides:
        p = LatticeParameters(**{**asdict(p), **overrides})
    p.validate()
    rng = np.random.default_rng(p.seed)
    sites, bonds = fcc_lattice(p.cells)
    keep = _dilute(sites, bonds, p.cells, p.z, p.z_tolerance, rng)

    kb = bonds[keep]
    used = np.unique(kb)
    renumber = -np.ones(len(sites), dtype=np.int64)
    renumber[used] = np.arange(len(used))
    fibers = renumber[kb]
    lattice = sites[used]
    length = p.cells * p.cell_size
    on_face = (lattice == 0) | (lattice == 2 * p.cells)
    x0 = lattice * (0.5 * p.cell_size)
    if p.min_fiber_length > 0 and p.jitter_radius == 0 and p.min_fiber_length > p.bond_length:
        raise InputError("longer than every lattice bond and no jitter to change it",
                         field="min_fiber_length", value=p.min_fiber_length)
    x = _jitter(x0, on_face, length, p.jitter_radius, fibers, p.min_fiber_length, rng)
    # face coordinates exactly on the planes
    x[on_face] = x0[on_face]

    radius = np.round(_resolve_radius(p.radius, len(fibers), rng), DECIMALS)
    nodes, elements, element_fiber = subdivide(x, fibers, p.elements_per_fiber)
    nodes = np.round(nodes, DECIMALS)
    box = np.array([[0.0, 0.0, 0.0], [length, length, length]])
    groups = faces_from_box(nodes, box)
    empty = [name for name, ids in groups.items() if not len(ids)]
    if empty:  # a face without nodes cannot be gripped, and a file cannot say where the box ends
        raise InputError(f"dilution left no node on the {empty[0]} face of this {p.cells}-cell lattice; use more "
                         "cells, a higher z or another seed", field="cells", value=p.cells)
    return Network(
        nodes=nodes,
        elements=elements,
        element_fiber=element_fiber,
        fiber_radius=radius,
        box=box,
        groups=groups,
        metadata={"generator": "fcc", "parameters": p.as_dict()},
    )


assert set(FACES) == set(FACE_AXIS)
