"""Reliability, round 2 (issue 29): every class of bad input ends with one line naming the
file, the field and the value and exit status 2 (3 for a genuine failure of the run), never
with a traceback, a hang or a silent result. The cases and outcomes are listed in
docs/reliability.md; each test below can fail (it checks the exit status, the one line and
what the line names, and that no result was written)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fenics_fibers.io.meshio_io import export_network
from fenics_fibers.io.msh import write_msh
from fenics_fibers.network import LatticeParameters, Network, generate_network

ENV = {**os.environ, "MPLBACKEND": "Agg", "OMP_NUM_THREADS": "1"}
MPIEXEC = Path(sys.executable).parent / "mpiexec"


def cli(*args, cwd=None, ranks: int = 1, timeout: float = 600) -> subprocess.CompletedProcess:
    """Run ``fenics-fibers ARGS`` in a new process (under ``mpiexec -n ranks`` if ranks > 1)."""
    cmd = [sys.executable, "-m", "fenics_fibers.cli", *map(str, args)]
    if ranks > 1:
        cmd = [str(MPIEXEC) if MPIEXEC.exists() else "mpiexec", "-n", str(ranks), *cmd]
    return subprocess.run(cmd, capture_output=True, text=True, env=ENV, cwd=cwd, timeout=timeout)


def check_one_line(res: subprocess.CompletedProcess, *needles: str, code: int = 2) -> str:
    """The process exited with ``code`` and printed exactly one error line containing every needle."""
    assert res.returncode == code, (res.returncode, res.stderr[-3000:])
    assert "Traceback" not in res.stderr, res.stderr[-3000:]
    lines = [x for x in res.stderr.splitlines() if x.strip() and "warning" not in x]
    assert len(lines) == 1, res.stderr[-3000:]
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


@pytest.fixture(scope="module")
def net(tmp_path_factory):
    """A small network (3^3 cells, 5 um) and its .msh file."""
    d = tmp_path_factory.mktemp("rel")
    network = generate_network(LatticeParameters(cells=3, cell_size=5.0, z=3.7, jitter=1.0, seed=2))
    return write_msh(network, d / "net.msh"), network


def _with_elements(network: Network, elements: np.ndarray, element_fiber: np.ndarray) -> Network:
    return Network(network.nodes, elements, element_fiber, network.fiber_radius, network.box, network.groups)


# ------------------------------------------------------------- 1. malformed meshes
def _duplicated(network: Network, how: str) -> Network:
    e, f = network.elements, network.element_fiber
    if how == "all twice":
        return _with_elements(network, np.concatenate([e, e]), np.concatenate([f, f]))
    if how == "all reversed":
        return _with_elements(network, np.concatenate([e, e[:, ::-1]]), np.concatenate([f, f]))
    if how == "one reversed":
        return _with_elements(network, np.concatenate([e, e[7:8, ::-1]]), np.concatenate([f, f[7:8]]))
    raise AssertionError(how)


@pytest.mark.parametrize("how", ["all twice", "all reversed", "one reversed"])
@pytest.mark.parametrize("suffix", [".msh", ".vtu"])
def test_duplicate_elements_are_refused(tmp_path, net, how, suffix):
    _, network = net
    bad = _duplicated(network, how)
    path = tmp_path / f"dup{suffix}"
    write_msh(bad, path) if suffix == ".msh" else export_network(bad, path)
    line = check_one_line(cli("info", path), str(path), "duplicate")
    assert ("reversed duplicate" in line) == (how != "all twice")
    res = cli("stretch", path, "--out", tmp_path / "out", "--no-progress", "--probes", "2")
    check_one_line(res, str(path), "duplicate")
    assert not (tmp_path / "out").exists()


def test_duplicate_elements_two_ranks(tmp_path, net):
    """Under 2 ranks: the same one line, exit 2 (was: a DOLFINx RuntimeError and MPI_Abort)."""
    _, network = net
    path = write_msh(_duplicated(network, "all twice"), tmp_path / "dup.msh")
    res = cli("stretch", path, "--out", tmp_path / "out", "--no-progress", "--probes", "2", ranks=2)
    check_one_line(res, str(path), "duplicate")


def _mixed_mesh(network: Network, path: Path) -> Path:
    """The network's lines plus one triangle: through meshio for VTU, through gmsh for .msh (meshio's
    gmsh writer with float cell data writes a file gmsh itself cannot read)."""
    if path.suffix == ".msh":
        from fenics_fibers.io.msh import gmsh_session

        write_msh(network, path)
        with gmsh_session() as gmsh:
            gmsh.open(str(path))
            surf = gmsh.model.addDiscreteEntity(2)
            gmsh.model.mesh.addElementsByType(surf, 2, [10 ** 6], [1, 2, 3])  # type 2: 3-node triangle
            gmsh.option.setNumber("Mesh.SaveAll", 1)
            gmsh.write(str(path))
            for v in gmsh.view.getTags():  # the fiber_id and radius element data
                gmsh.view.write(v, str(path), append=True)
        return path
    import meshio

    tri = np.array([[0, 1, 2]])
    meshio.write(path, meshio.Mesh(network.nodes, [("line", network.elements), ("triangle", tri)],
                                   cell_data={"radius": [network.element_radius, np.array([0.1])]}))
    return path


@pytest.mark.parametrize("suffix", [".vtu", ".msh"])
def test_other_cell_types_are_refused(tmp_path, net, suffix):
    """Triangles beside the lines were dropped silently."""
    _, network = net
    path = _mixed_mesh(network, tmp_path / f"mixed{suffix}")
    check_one_line(cli("info", path), str(path), "triangle")


@pytest.mark.parametrize("name,content", [
    ("garbage.vtu", b"this is not a VTU file\n"),
    ("garbage.inp", b"\x00\x01\x02\xff\xfe binary junk"),
    ("empty.vtk", b""),
    ("net.unknownformat", b"1 2 3\n"),
    ("trunc.xdmf", b"<?xml version='1.0'?><Xdmf><Domain><Grid"),
    ("folder.vtu", None),
])
def test_files_meshio_cannot_read(tmp_path, name, content):
    """meshio calls sys.exit(1) and prints its own text for some of these."""
    path = tmp_path / name
    if content is None:
        path.mkdir()
    else:
        path.write_bytes(content)
    res = cli("info", path)
    line = check_one_line(res, str(path))
    assert line.startswith("fenics-fibers info: error: ") and res.stdout == ""
    assert "\n" not in res.stderr.strip()  # meshio's own text (printed before sys.exit) is not shown apart
