"""The canonical network file: gmsh ``.msh`` 4.1 written and read with the gmsh API.

Layout of a network file:

* one discrete curve entity holding every node and every 2-node line element
  (element tag = element index + 1, node tag = node index + 1), in physical group
  ``fibers`` (dimension 1);
* vertex groups as physical groups of dimension 0: the six faces ``bottom`` (y = min),
  ``top`` (y = max), ``x0``, ``x1``, ``z0``, ``z1``, and any other named group;
* ``$ElementData`` views ``fiber_id`` and ``radius`` (um), and a ``$NodeData`` view
  ``node_kind`` (0 end, 1 internal, 2 joint, 3 crosslink) for viewing in gmsh.

Files are written on one process and atomically. Reading works on any file gmsh can
open with line elements; fiber ids default to unbranched chains and radii must then be
given by the caller.
"""

from __future__ import annotations

import contextlib
import os
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import numpy.typing as npt

from fenics_fibers.errors import MeshFileError
from fenics_fibers.io.atomic import atomic_path
from fenics_fibers.network.generate import faces_from_box
from fenics_fibers.network.model import FACES, Network
from fenics_fibers.network.validate import validate_network

__all__ = ["write_msh", "read_msh", "fiber_chains", "gmsh_session"]

_LINE = 1  # gmsh element type: 2-node line
_POINT = 15  # gmsh element type: 1-node point


@contextlib.contextmanager
def gmsh_session() -> Iterator[object]:
    """Initialise gmsh quietly (no signal handlers, no config files) for a block."""
    import gmsh

    owner = not gmsh.isInitialized()
    if owner:
        gmsh.initialize(readConfigFiles=False, interruptible=False)
    gmsh.option.setNumber("General.Terminal", 0)
    try:
        gmsh.clear()
        yield gmsh
    finally:
        if owner:
            gmsh.finalize()


def write_msh(network: Network, path: str | os.PathLike) -> Path:
    """Write a network to a gmsh ``.msh`` 4.1 file (ASCII), atomically.

    Args:
        network: The network to write.
        path: Target file name (``.msh``).

    Returns:
        The path written.
    """
    path = Path(path)
    n, m = network.num_nodes, network.num_elements
    with gmsh_session() as gmsh, atomic_path(path, suffix=".msh") as tmp:
        gmsh.model.add("network")
        curve = gmsh.model.addDiscreteEntity(1)
        gmsh.model.mesh.addNodes(1, curve, np.arange(1, n + 1), network.nodes.ravel())
        gmsh.model.mesh.addElementsByType(curve, _LINE, np.arange(1, m + 1), (network.elements + 1).ravel())
        gmsh.model.addPhysicalGroup(1, [curve], tag=1, name="fibers")
        # one point entity per grouped node, shared between groups
        grouped = np.unique(np.concatenate([v for v in network.groups.values()] or [np.zeros(0, int)]))
        point_of = {}
        next_el = m + 1
        for node in grouped:
            p = gmsh.model.addDiscreteEntity(0)
            gmsh.model.mesh.addElementsByType(p, _POINT, [next_el], [int(node) + 1])
            next_el += 1
            point_of[int(node)] = p
        names = [f for f in FACES if f in network.groups] + sorted(k for k in network.groups if k not in FACES)
        for tag, name in enumerate(names, start=1):
            gmsh.model.addPhysicalGroup(0, [point_of[int(v)] for v in network.groups[name]], tag=tag, name=name)
        gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
        gmsh.option.setNumber("Mesh.Binary", 0)
        gmsh.option.setNumber("Mesh.SaveAll", 0)
        gmsh.write(str(tmp))
        gmsh.option.setNumber("PostProcessing.SaveMesh", 0)
        etags = np.arange(1, m + 1)
        for name, data in (("fiber_id", network.element_fiber.astype(np.float64)),
                           ("radius", network.element_radius)):
            v = gmsh.view.add(name)
            gmsh.view.addHomogeneousModelData(v, 0, "network", "ElementData", etags, data)
            gmsh.view.write(v, str(tmp), append=True)
        v = gmsh.view.add("node_kind")
        gmsh.view.addHomogeneousModelData(v, 0, "network", "NodeData", np.arange(1, n + 1),
                                          network.node_kind.astype(np.float64))
        gmsh.view.write(v, str(tmp), append=True)
    return path


def fiber_chains(num_nodes: int, elements: npt.NDArray[np.int64],
                 element_key: npt.ArrayLike | None = None) -> npt.NDArray[np.int64]:
    """Fiber index of every element: maximal unbranched chains of elements.

    A chain continues through nodes shared by exactly two elements and ends at nodes of
    any other degree (ends, crosslinks), and where ``element_key`` changes (for
    example the radius). Closed loops become one fiber each.

    Args:
        num_nodes: Number of nodes.
        elements: Element connectivity (M, 2).
        element_key: Optional per-element value; a chain only joins equal values.

    Returns:
        Fiber index per element (M,), numbered in order of first element.
    """
    m = len(elements)
    deg = np.bincount(elements.ravel(), minlength=num_nodes)
    node_elems: list[list[int]] = [[] for _ in range(num_nodes)]
    for i, (a, b) in enumerate(elements):
        node_elems[a].append(i)
        node_elems[b].append(i)
    key = None if element_key is None else np.asarray(element_key)
    fiber = -np.ones(m, dtype=np.int64)
    count = 0
    for start in range(m):
        if fiber[start] >= 0:
            continue
        fiber[start] = count
        stack = [start]
        while stack:
            el = stack.pop()
            for node in elements[el]:
                if deg[node] == 2:
                    for other in node_elems[node]:
                        if fiber[other] < 0 and (key is None or key[other] == key[el]):
                            fiber[other] = count
                            stack.append(other)
        count += 1
    return fiber


def fibers_and_radii(
    path: Path, num_nodes: int, elements: npt.NDArray[np.int64], fiber_id: npt.NDArray[np.float64] | None,
    element_radius: npt.NDArray[np.float64] | None, radius: float | npt.ArrayLike | None,
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    """Fiber of every element and radius of every fiber, from whatever a file provides.

    Args:
        path: The file (for messages).
        num_nodes: Number of nodes.
        elements: Elements (M, 2).
        fiber_id: Per-element fiber ids from the file, or None (then fibers are the
            unbranched chains of equal radius).
        element_radius: Per-element radii (um) from the file, or None.
        radius: Caller's radius (um), scalar or per fiber; overrides the file.

    Raises:
        MeshFileError: No radius anywhere, bad fiber ids, or a radius varying along a fiber.
    """
    if radius is None and element_radius is None:
        raise MeshFileError("the file has no fiber radii: give the radius (--radius R in um)", file=path,
                            field="radius")
    if fiber_id is None:
        element_fiber = fiber_chains(num_nodes, elements, None if radius is not None else element_radius)
    else:
        if not np.all(np.isfinite(fiber_id)) or np.any(fiber_id < 0) or np.any(fiber_id != np.round(fiber_id)):
            raise MeshFileError("fiber ids must be non-negative integers", file=path, field="fiber_id")
        element_fiber = np.unique(fiber_id.astype(np.int64), return_inverse=True)[1].astype(np.int64)
    nf = int(element_fiber.max()) + 1
    if radius is not None:
        r = np.asarray(radius, dtype=np.float64)
        fiber_radius = np.full(nf, float(r)) if r.ndim == 0 else r.copy()
        if fiber_radius.shape != (nf,):
            raise MeshFileError(f"need one radius or {nf} radii (one per fiber)", file=path, field="radius",
                                value=r.shape)
        return element_fiber, fiber_radius
    fiber_radius = np.zeros(nf)
    fiber_radius[element_fiber] = element_radius
    if np.any(fiber_radius[element_fiber] != element_radius):
        f = int(element_fiber[np.nonzero(fiber_radius[element_fiber] != element_radius)[0][0]])
        raise MeshFileError("radius varies along a fiber", file=path, field=f"radius of fiber {f}")
    return element_fiber, fiber_radius


def _check_is_msh(path: Path) -> None:
    if not path.exists():
        raise MeshFileError("no such file", file=path)
    if path.is_dir():
        raise MeshFileError("is a folder, not a mesh file", file=path)
    with open(path, "rb") as fh:
        head = fh.read(64).lstrip()
    if not head.startswith(b"$MeshFormat"):
        raise MeshFileError("not a gmsh .msh file (no $MeshFormat header)", file=path)


def read_msh(
    path: str | os.PathLike,
    radius: float | npt.ArrayLike | None = None,
    infer_faces: bool | None = None,
) -> Network:
    """Read a network from a gmsh ``.msh`` file.

    Args:
        path: The file.
        radius: Fiber radius in um (scalar or per fiber), overriding the file's
            ``radius`` view; required if the file has none.
        infer_faces: Take the six faces from the bounding box. Default: only if the
            file has no vertex groups at all (with a warning).

    Returns:
        The validated network.

    Raises:
        MeshFileError: Missing, non-gmsh, truncated or unsupported file.
        NetworkError: The network in the file is invalid.
    """
    path = Path(path)
    _check_is_msh(path)
    with gmsh_session() as gmsh:
        try:
            gmsh.open(str(path))
        except Exception as exc:  # gmsh raises plain Exception with its own message
            raise MeshFileError(f"gmsh cannot read it ({exc}); truncated or corrupt?", file=path) from None
        tags, coords, _ = gmsh.model.mesh.getNodes()
        if len(tags) == 0:
            raise MeshFileError("the file has no nodes", file=path)
        others = [t for t in gmsh.model.mesh.getElementTypes() if t not in (_LINE, _POINT)]
        if others:
            found = ", ".join(f"{len(gmsh.model.mesh.getElementsByType(t)[0])} "
                              f"{gmsh.model.mesh.getElementProperties(t)[0].lower()}" for t in sorted(others))
            raise MeshFileError(f"the file also holds elements that are not 2-node lines ({found}); "
                                "a network file may hold only line (and point) elements", file=path,
                                field="elements")
        types = gmsh.model.mesh.getElementTypes(1)
        if len(types) == 0:
            raise MeshFileError("the file has no line elements (dimension 1)", file=path)
        if any(t != _LINE for t in types):
            names = [gmsh.model.mesh.getElementProperties(t)[0] for t in types if t != _LINE]
            raise MeshFileError(f"only 2-node line elements are supported, found {names}", file=path,
                                field="elements")
        etags, enodes = gmsh.model.mesh.getElementsByType(_LINE)
        groups_raw = {}
        for dim, tag in gmsh.model.getPhysicalGroups(0):
            name = gmsh.model.getPhysicalName(dim, tag) or f"group{tag}"
            groups_raw[name] = gmsh.model.mesh.getNodesForPhysicalGroup(dim, tag)[0]
        views = {}
        for v in gmsh.view.getTags():
            name = gmsh.option.getString(f"View[{gmsh.view.getIndex(v)}].Name")
            kind, vtags, data, _, _ = gmsh.view.getHomogeneousModelData(v, 0)
            views[name] = (kind, np.asarray(vtags), np.asarray(data))

    # node numbering: sorted tags -> 0..N-1, keeping only nodes used by elements
    tags = np.asarray(tags, dtype=np.int64)
    order = np.argsort(tags)
    tags, coords = tags[order], np.asarray(coords).reshape(-1, 3)[order]
    enodes = np.asarray(enodes, dtype=np.int64).reshape(-1, 2)
    pos = np.searchsorted(tags, enodes)
    if (pos >= len(tags)).any() or (tags[np.minimum(pos, len(tags) - 1)] != enodes).any():
        raise MeshFileError("an element refers to a node tag that is not in the file", file=path,
                            field="elements")
    used = np.unique(pos)
    if len(used) < len(tags):
        warnings.warn(f"{path}: ignoring {len(tags) - len(used)} nodes that belong to no element",
                      stacklevel=2)
    renum = -np.ones(len(tags), dtype=np.int64)
    renum[used] = np.arange(len(used))
    elements = renum[pos]
    nodes = coords[used]
    eorder = np.argsort(np.asarray(etags, dtype=np.int64), kind="stable")
    elements = elements[eorder]
    etags_sorted = np.asarray(etags, dtype=np.int64)[eorder]

    def element_view(name: str) -> npt.NDArray[np.float64] | None:
        if name not in views or views[name][0] != "ElementData":
            return None
        _, vtags, data = views[name]
        lookup = dict(zip(vtags.tolist(), data.tolist()))
        try:
            return np.array([lookup[int(t)] for t in etags_sorted])
        except KeyError:
            raise MeshFileError(f"view {name!r} does not cover every element", file=path, field=name) from None

    element_fiber, fiber_radius = fibers_and_radii(path, len(nodes), elements, element_view("fiber_id"),
                                                   element_view("radius"), radius)
    box = np.stack([nodes.min(axis=0), nodes.max(axis=0)])
    groups = {k: np.unique(renum[np.searchsorted(tags, np.asarray(v, dtype=np.int64))]) for k, v in groups_raw.items()}
    groups = {k: v[v >= 0] for k, v in groups.items()}
    if infer_faces is None:
        infer_faces = not groups
        if infer_faces:
            warnings.warn(f"{path}: no vertex groups in the file; faces taken from the bounding box",
                          stacklevel=2)
    if infer_faces:
        groups = {**faces_from_box(nodes, box), **{k: v for k, v in groups.items() if k not in FACES}}
    net = Network(nodes=nodes, elements=elements, element_fiber=element_fiber,
                  fiber_radius=fiber_radius, box=box, groups=groups,
                  metadata={"source": str(path)})
    return validate_network(net, source=path)
