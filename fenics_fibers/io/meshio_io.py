"""Import and export of networks in other formats, through meshio.

* :func:`read_network` reads ``.msh`` with gmsh (see :mod:`fenics_fibers.io.msh`) and
  any meshio-readable line mesh otherwise: Abaqus ``.inp`` (B31/B32/T3D2 elements, node
  sets become vertex groups, ``*BEAM SECTION, SECTION=CIRC`` gives radii), VTU, XDMF...
* :func:`export_network` writes VTU or XDMF for ParaView, with the element data
  ``fiber_id`` and ``radius`` and any extra point or cell fields.
"""

from __future__ import annotations

import os
import re
import warnings
from pathlib import Path

import numpy as np
import numpy.typing as npt

from fenics_fibers.errors import MeshFileError
from fenics_fibers.io.atomic import atomic_path
from fenics_fibers.io.msh import fibers_and_radii, read_msh
from fenics_fibers.network.generate import faces_from_box
from fenics_fibers.network.model import FACES, Network
from fenics_fibers.network.validate import validate_network

__all__ = ["read_network", "export_network", "abaqus_circular_sections"]


def abaqus_circular_sections(path: str | os.PathLike) -> dict[str, float]:
    """Radii of ``*BEAM SECTION, SECTION=CIRC`` blocks in an Abaqus input file.

    Returns:
        Element set name (upper case) -> radius (in the file's length unit).
    """
    out: dict[str, float] = {}
    lines = Path(path).read_text(errors="replace").splitlines()
    for i, line in enumerate(lines):
        if not line.strip().upper().startswith("*BEAM SECTION"):
            continue
        params = {k.strip().upper(): v.strip() for k, _, v in
                  (p.partition("=") for p in line.split(",")[1:])}
        if params.get("SECTION", "").upper() != "CIRC" or "ELSET" not in params:
            continue
        data = lines[i + 1] if i + 1 < len(lines) else ""
        try:
            out[params["ELSET"].upper()] = float(re.split(r"[,\s]+", data.strip())[0])
        except ValueError:
            raise MeshFileError("cannot read the radius of a circular beam section", file=path,
                                field=f"*BEAM SECTION ELSET={params['ELSET']}", value=data) from None
    return out


def _abaqus_element_radii(path: Path, mesh, blocks, num_lines: int) -> npt.NDArray[np.float64] | None:
    """Per-line-element radius from the circular beam sections of an Abaqus file."""
    sections = abaqus_circular_sections(path)
    if not sections:
        return None
    er = np.full(num_lines, np.nan)
    for name, ids in mesh.cell_sets.items():
        if name.upper() not in sections:
            continue
        pos = 0  # position of the block among the line cells
        for bi, block in enumerate(mesh.cells):
            if block.type != "line":
                continue
            block_ids = ids[bi] if bi < len(ids) else None
            if block_ids is not None and len(block_ids):
                er[pos + np.asarray(block_ids, dtype=np.int64)] = sections[name.upper()]
            pos += len(block.data)
    if np.isnan(er).any():
        raise MeshFileError(f"{int(np.isnan(er).sum())} elements have no circular beam section",
                            file=path, field="*BEAM SECTION")
    return er


def _meshio_read(path: Path):  # noqa: ANN202
    """``meshio.read`` with its failures turned into one :class:`MeshFileError`.

    meshio prints its own messages (to stdout and, through rich, to stderr) and calls
    ``sys.exit(1)`` when no reader accepts a file; both are captured here.

    Args:
        path: The file.

    Returns:
        The ``meshio.Mesh``.

    Raises:
        MeshFileError: The file cannot be read (the message keeps meshio's first line).
    """
    import contextlib
    import io

    import meshio

    text = io.StringIO()
    failure = None
    try:
        with contextlib.redirect_stdout(text), contextlib.redirect_stderr(text):
            mesh = meshio.read(path)
    except (Exception, SystemExit) as exc:  # meshio raises many types, and SystemExit
        failure = exc
    said = " ".join(line.strip() for line in text.getvalue().splitlines() if line.strip())
    if failure is not None:
        if isinstance(failure, SystemExit):
            what = "no meshio reader accepts it"
        else:
            what = f"{type(failure).__name__}: {failure}"
        detail = f"{what}; meshio said: {said}" if said else what
        if len(detail) > 300:
            detail = detail[:297] + "..."
        raise MeshFileError(f"cannot read it ({detail})", file=path) from None
    if said:
        warnings.warn(f"{path}: meshio: {said[:300]}", stacklevel=3)
    return mesh


def read_network(
    path: str | os.PathLike, radius: float | npt.ArrayLike | None = None, infer_faces: bool | None = None
) -> Network:
    """Read a network from any supported file.

    Args:
        path: ``.msh`` (gmsh), ``.inp`` (Abaqus), ``.vtu``, ``.xdmf`` or another format
            meshio reads, containing 2-node line cells in 3D.
        radius: Fiber radius (um), scalar or per fiber; overrides radii in the file and
            is required when the file has none.
        infer_faces: Take the six faces from the bounding box (default: when the file
            has no vertex groups; a warning says so).

    Returns:
        The validated network.

    Raises:
        MeshFileError: Missing, unreadable or unsupported file.
        NetworkError: Invalid network.
    """
    path = Path(path)
    if not path.exists():
        raise MeshFileError("no such file", file=path)
    if path.is_dir():
        raise MeshFileError("is a folder, not a mesh file", file=path)
    if path.suffix.lower() == ".msh":
        return read_msh(path, radius=radius, infer_faces=infer_faces)
    mesh = _meshio_read(path)
    points = np.asarray(mesh.points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] not in (2, 3):
        raise MeshFileError("points must be 2D or 3D", file=path, field="points", value=points.shape)
    if points.shape[1] == 2:
        points = np.hstack([points, np.zeros((len(points), 1))])
    blocks = [(i, b) for i, b in enumerate(mesh.cells) if b.type == "line"]
    if not blocks:
        raise MeshFileError(f"no 2-node line cells (found {sorted({b.type for b in mesh.cells})})",
                            file=path, field="cells")
    other = {b.type: len(b.data) for b in mesh.cells if b.type not in ("line", "vertex")}
    if other:
        raise MeshFileError("the file also holds cells that are not 2-node lines ("
                            + ", ".join(f"{n} {t}" for t, n in sorted(other.items()))
                            + "); a network file may hold only line (and vertex) cells", file=path,
                            field="cells")
    elements = np.concatenate([b.data for _, b in blocks]).astype(np.int64)

    def cell_field(name: str) -> npt.NDArray[np.float64] | None:
        if name not in mesh.cell_data:
            return None
        return np.concatenate([np.asarray(mesh.cell_data[name][i]).reshape(-1) for i, _ in blocks])

    er = None if radius is not None else cell_field("radius")
    if er is None and radius is None and path.suffix.lower() == ".inp":
        er = _abaqus_element_radii(path, mesh, blocks, len(elements))
    element_fiber, fiber_radius = fibers_and_radii(path, len(points), elements, cell_field("fiber_id"), er,
                                                   radius)
    used = np.unique(elements)
    renum = -np.ones(len(points), dtype=np.int64)
    renum[used] = np.arange(len(used))
    if len(used) < len(points):
        warnings.warn(f"{path}: ignoring {len(points) - len(used)} points that belong to no element",
                      stacklevel=2)
    nodes = points[used]
    elements = renum[elements]
    groups = {}
    for name, ids in mesh.point_sets.items():
        g = renum[np.asarray(ids, dtype=np.int64)]
        groups[name] = np.unique(g[g >= 0])
    # case-insensitive face names (Abaqus upper-cases set names)
    groups = {(k.lower() if k.lower() in FACES else k): v for k, v in groups.items()}
    box = np.stack([nodes.min(axis=0), nodes.max(axis=0)])
    if infer_faces is None:
        infer_faces = not any(k in FACES for k in groups)
        if infer_faces:
            warnings.warn(f"{path}: no face groups in the file; faces taken from the bounding box",
                          stacklevel=2)
    if infer_faces:
        groups = {**groups, **faces_from_box(nodes, box)}
    net = Network(nodes=nodes, elements=elements, element_fiber=element_fiber, fiber_radius=fiber_radius,
                  box=box, groups=groups, metadata={"source": str(path)})
    return validate_network(net, source=path)


def export_network(
    network: Network,
    path: str | os.PathLike,
    point_data: dict[str, npt.ArrayLike] | None = None,
    cell_data: dict[str, npt.ArrayLike] | None = None,
    displacement: npt.ArrayLike | None = None,
) -> Path:
    """Write a network (optionally with its displacement and fields) as VTU or XDMF, atomically.

    Args:
        network: The network.
        path: Output file; the format follows the extension (``.vtu``, ``.xdmf``, ...).
        point_data: Extra nodal fields, each (N,) or (N, k).
        cell_data: Extra element fields, each (M,) or (M, k).
        displacement: Nodal displacement (N, 3) in um, written as the field
            ``displacement`` on the reference coordinates (ParaView: Warp By Vector with
            it, scale 1, shows the deformed network), with ``deformed_position`` (um).

    Returns:
        The path written.
    """
    import meshio

    path = Path(path)
    pts = network.nodes.copy()
    pdata = {"node_kind": network.node_kind.astype(np.int32)}
    if displacement is not None:
        d = np.asarray(displacement, dtype=np.float64).reshape(-1, 3)
        pdata["deformed_position"] = pts + d  # also marks the file: its points are the reference ones
        pdata["displacement"] = d
    for k, v in (point_data or {}).items():
        pdata[k] = np.asarray(v)
    cdata = {"fiber_id": [network.element_fiber.astype(np.int32)], "radius": [network.element_radius]}
    for k, v in (cell_data or {}).items():
        cdata[k] = [np.asarray(v)]
    mesh = meshio.Mesh(pts, [("line", network.elements)], point_data=pdata, cell_data=cdata)
    if path.suffix.lower() in (".xdmf", ".xmf"):
        # meshio puts the heavy data in a .h5 file beside the .xdmf (same stem)
        mesh.write(path)
    else:
        with atomic_path(path) as tmp:  # same suffix, so meshio picks the same format
            mesh.write(tmp)
    return path
