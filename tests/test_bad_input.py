"""Bad input through the command line: one line naming file/field/value, exit status 2,
no traceback, no partial output. (More cases: test_io.py, test_cli.py, test_scene.py,
test_network.py, test_microrheology.py.)"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from fenics_fibers.io.meshio_io import export_network
from fenics_fibers.io.msh import write_msh
from fenics_fibers.network import LatticeParameters, Network, generate_network

ENV = {**os.environ, "MPLBACKEND": "Agg"}


def cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "fenics_fibers.cli", *map(str, args)], capture_output=True,
                          text=True, env=ENV, cwd=cwd, timeout=600)


def check_one_line(res, *needles, code=2):
    assert res.returncode == code, (res.returncode, res.stderr)
    assert "Traceback" not in res.stderr
    lines = [x for x in res.stderr.splitlines() if x.strip() and "warning" not in x]
    assert len(lines) == 1, res.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])


@pytest.fixture(scope="module")
def net_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("nets")
    net = generate_network(LatticeParameters(cells=3, cell_size=5.0, z=3.7, jitter=1.0, seed=2))
    return write_msh(net, d / "net.msh"), net


def test_stretch_without_top_face(tmp_path, net_file):
    _, net = net_file
    groups = {k: v for k, v in net.groups.items() if k != "top"}
    bad = Network(net.nodes, net.elements, net.element_fiber, net.fiber_radius, net.box, groups)
    path = write_msh(bad, tmp_path / "notop.msh")
    res = cli("stretch", path, "--out", tmp_path / "out", "--no-progress")
    check_one_line(res, str(path), "group 'top'", "missing vertex group")
    assert not (tmp_path / "out").exists()


def test_stretch_probe_node_that_does_not_exist(tmp_path, net_file):
    path, net = net_file
    res = cli("stretch", path, "--probe-nodes", f"3,{net.num_nodes + 5}", "--out", tmp_path / "out", "--no-progress")
    check_one_line(res, "probe_nodes", str(net.num_nodes + 5), "does not exist")


@pytest.mark.parametrize("args,needles", [
    (["--probe-method", "tangent,magic"], ["probe_method", "'magic'"]),
    (["--probe-nodes", "1,x"], ["--probe-nodes", "'1,x'"]),
    (["--max-strain", "7"], ["max_strain", "7.0"]),
    (["--record-every", "0.9", "--max-strain", "0.5"], ["record_every", "0.9"]),
    (["--element", "Q9"], ["element", "'Q9'"]),
    (["--nu", "0.6"], ["nu", "0.6"]),
    (["--probes", "100000"], ["probes", "100000"]),
])
def test_stretch_bad_options(tmp_path, net_file, args, needles):
    path, _ = net_file
    res = cli("stretch", path, *args, "--out", tmp_path / "out", "--no-progress")
    check_one_line(res, *needles)
    assert not (tmp_path / "out" / "global.csv").exists()


def test_resume_without_checkpoint(tmp_path, net_file):
    path, _ = net_file
    (tmp_path / "out").mkdir()
    res = cli("stretch", path, "--resume", "--out", tmp_path / "out", "--no-progress")
    check_one_line(res, "checkpoint.npz", "nothing to resume")


def test_stretch_missing_network_file(tmp_path):
    res = cli("stretch", tmp_path / "nope.msh", "--out", tmp_path / "out")
    check_one_line(res, "nope.msh", "no such file")


def test_unsupported_cells(tmp_path):
    import meshio

    path = tmp_path / "tri.vtu"
    meshio.write(path, meshio.Mesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]]), [("triangle", [[0, 1, 2]])]))
    check_one_line(cli("info", path), str(path), "no 2-node line cells")


def test_mesh_without_radius(tmp_path, net_file):
    _, net = net_file
    inp = tmp_path / "net.inp"
    import meshio

    meshio.write(inp, meshio.Mesh(net.nodes, [("line", net.elements)]))
    check_one_line(cli("info", inp), str(inp), "radius")
    # and it works when the radius is given
    assert cli("info", inp, "--radius", "0.1").returncode == 0


def test_strain_schedule_backwards():
    from fenics_fibers.errors import InputError
    from fenics_fibers.scenes.tensile import TensileOptions

    with pytest.raises(InputError, match="strains"):
        TensileOptions(strains=[0.1, 0.3, 0.2]).record_points()


def test_truss_mechanism_is_refused(tmp_path, net_file):
    path, _ = net_file
    res = cli("stretch", path, "--model", "truss", "--out", tmp_path / "out", "--no-progress")
    check_one_line(res, "mechanism", "Maxwell", code=3)


def test_solve_scene_with_unknown_key(tmp_path, net_file):
    path, _ = net_file
    scene = tmp_path / "s.toml"
    scene.write_text(f'[mesh]\nfile = "{path}"\n[steps]\nvalues = [1.0]\n[solver]\nrtoll = 1e-9\n')
    check_one_line(cli("solve", scene, "--out", tmp_path / "out"), str(scene), "solver.rtoll", "unknown key")


def test_solve_scene_with_unknown_descent(tmp_path, net_file):
    path, _ = net_file
    scene = tmp_path / "s.toml"
    scene.write_text(f'[mesh]\nfile = "{path}"\n[steps]\nvalues = [1.0]\n[solver]\ndescent = "newton"\n')
    check_one_line(cli("solve", scene, "--out", tmp_path / "out"), str(scene), "solver.descent", "unknown descent")


def test_solve_scene_with_bad_predictor_is_refused_at_parse(tmp_path, net_file):
    path, _ = net_file
    scene = tmp_path / "s.toml"
    scene.write_text(f'[mesh]\nfile = "{path}"\n[steps]\nvalues = [1.0]\n[solver]\npredictor = "quadratic"\n')
    check_one_line(cli("solve", scene, "--out", tmp_path / "out"), str(scene), "solver.predictor")
    assert not (tmp_path / "out").exists()  # nothing was solved


def test_stretch_with_zero_descent_iterations(tmp_path, net_file):
    path, _ = net_file
    res = cli("stretch", path, "--descent-iterations", "0", "--out", tmp_path / "o", "--no-progress")
    # checked by the solver options' one definition: one error line naming the flag and value
    assert res.returncode == 2 and "Traceback" not in res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "--descent-iterations = 0" in lines[0] and "positive integer" in lines[0]
    assert not (tmp_path / "o").exists()


def test_vtu_with_nan_coordinates(tmp_path, net_file):
    _, net = net_file
    x = net.nodes.copy()
    x[5, 1] = np.nan
    bad = Network(x, net.elements, net.element_fiber, net.fiber_radius, net.box, net.groups)
    path = export_network(bad, tmp_path / "nan.vtu")
    check_one_line(cli("info", path), str(path), "node 5", "not finite")
