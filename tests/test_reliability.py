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


# ------------------------------------------------------------- 8. small tracebacks
def _beam_scene(tmp_path: Path, steps: str, extra: str = "") -> Path:
    from fenics_fibers.network.shapes import straight_beam

    write_msh(straight_beam(10.0, 4, 0.1), tmp_path / "beam.msh")
    scene = tmp_path / "scene.toml"
    scene.write_text(f'[mesh]\nfile = "beam.msh"\n\n[[support]]\ngroup = "root"\ncomponents = ["all"]\n\n'
                     f'[[load]]\ngroup = "tip"\nforce = [0.0, "1e-6*t", 0.0]\n\n{extra}\n[steps]\n{steps}\n')
    return scene


@pytest.mark.parametrize("steps,field", [
    ("values = []", "steps.values"),
    ("values = [0.5, 1.0]\nend = 2.0", "steps.end"),
    ("values = [0.5, 1.0]\ncount = 4", "steps.count"),
    ("count = 4", "steps.count"),
    ("values = [0.5, inf]", "steps.values"),
    ("values = [nan]", "steps.values"),
    ("end = inf", "steps.end"),
    ("end = -1.0", "steps.end"),
])
def test_bad_steps_tables(tmp_path, steps, field):
    scene = _beam_scene(tmp_path, steps)
    res = cli("solve", scene, "--out", tmp_path / "out")
    check_one_line(res, str(scene), field)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("ranks", [1, 2])
def test_negative_seed_network(tmp_path, ranks):
    if ranks == 2 and not MPIEXEC.exists():
        pytest.skip("no mpiexec")
    res = cli("network", "--preset", "tiny", "--seed", "-1", "-o", tmp_path / "n.msh", ranks=ranks)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "--seed" in res.stderr and "-1" in res.stderr
    assert not (tmp_path / "n.msh").exists()


def test_negative_seed_python_api():
    from fenics_fibers.errors import InputError

    with pytest.raises(InputError, match="seed = -1"):
        generate_network(LatticeParameters(cells=3, cell_size=5.0, seed=-1))


def _study(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "study.toml"
    path.write_text('[study]\npreset = "tiny"\nz = [3.7]\ndiameter = [0.3]\nseeds = [1]\nprobes = [2]\n'
                    'max_strain = 0.02\nrecord_every = 0.01\nfields = false\n' + body)
    return path


def test_study_control_is_valid(tmp_path):
    """The study the cases below mutate is itself valid (so each case fails for its own reason)."""
    from fenics_fibers.scenes.study import load_study

    assert [r.name for r in load_study(_study(tmp_path, "")).runs()] == ["z3.7_d0.3_s1"]


@pytest.mark.parametrize("override,field,needle", [
    ("seeds = [-1]", "study.seeds", "-1"),
    ("diameter = [0.3, 0.30000001]", "study.diameter", "same run folder"),
    ("z = [3.7, 3.7]", "study.z", "twice"),
    ("seeds = [1, 1]", "study.seeds", "twice"),
    ("model = \"euler\"", "study.model", "euler"),
    ("element = \"Q7\"", "study.element", "Q7"),
    ("probe_method = [\"tangnet\"]", "study.probe_method", "tangnet"),
    ("probes = [-2]", "study.probes", "-2"),
])
def test_study_errors_found_before_running(tmp_path, override, field, needle):
    key = override.split(" =")[0]
    text = _study(tmp_path, "").read_text()
    text = "\n".join(override if line.startswith(key + " =") else line for line in text.splitlines())
    if not any(line.startswith(key + " =") for line in text.splitlines()):
        text = text.replace("[study]\n", f"[study]\n{override}\n")
    path = tmp_path / "study.toml"
    path.write_text(text + "\n")
    res = cli("study", path, "--out", tmp_path / "out", "--quiet")
    check_one_line(res, str(path), field, needle)
    assert not (tmp_path / "out").exists()


def test_study_run_time_error_names_the_study_file(tmp_path):
    """More probes than the tiny network's interior crosslinks: found when the run starts."""
    path = _study(tmp_path, "").read_text().replace("probes = [2]", "probes = [500]")
    (tmp_path / "study.toml").write_text(path)
    res = cli("study", tmp_path / "study.toml", "--out", tmp_path / "out", "--quiet", "--no-figures")
    line = check_one_line(res, str(tmp_path / "study.toml"), "probes = 500", "z3.7_d0.3_s1")
    assert "interior crosslinks" in line
    assert not (tmp_path / "out" / "summary").exists()


def test_study_negative_seed_two_ranks(tmp_path):
    if not MPIEXEC.exists():
        pytest.skip("no mpiexec")
    path = tmp_path / "study.toml"
    path.write_text(_study(tmp_path, "").read_text().replace("seeds = [1]", "seeds = [-1]"))
    res = cli("study", path, "--out", tmp_path / "out", "--quiet", ranks=2)
    check_one_line(res, str(path), "study.seeds", "-1")
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------- 4. expressions
@pytest.mark.parametrize("expr,needle", [
    ("1e-6/t", "t = 0"),                      # fails at t = 0 (the start of every run)
    ("1e-6*log(t)", "t = 0"),
    ("1e-6*(t - 0.6)**0.5", "complex"),       # complex past 0.6
    ("1e-6*sqrt(0.6 - t)", "t = 0.6"),        # math domain error past 0.6 (first sample past it)
    ("1e-6*sin(t, t)", "sin() takes 1 argument"),
    ("1e-6*max(t)", "max() takes at least 2"),
    ("exp(1000*t)", "t = "),                  # overflow
    ("1e-6*abs((t - 2)**0.5)", "complex"),    # a complex value hidden by abs
    ("1e-6*(t - 0.25)/(t - 0.25)", "t = 0.25"),  # 0/0 at a sample inside the first interval
])
def test_expressions_checked_at_every_load_value(tmp_path, expr, needle):
    scene = _beam_scene(tmp_path, "values = [0.5, 1.0]").read_text().replace('"1e-6*t"', f'"{expr}"')
    (tmp_path / "scene.toml").write_text(scene)
    res = cli("solve", tmp_path / "scene.toml", "--out", tmp_path / "out")
    line = check_one_line(res, str(tmp_path / "scene.toml"), "load[0].force[1]", expr, needle)
    assert "Traceback" not in line
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("value", ["inf", "nan", "-inf"])
def test_non_finite_number_in_a_load(tmp_path, value):
    scene = _beam_scene(tmp_path, "values = [1.0]").read_text().replace('"1e-6*t"', value)
    (tmp_path / "scene.toml").write_text(scene)
    res = cli("solve", tmp_path / "scene.toml", "--out", tmp_path / "out")
    check_one_line(res, str(tmp_path / "scene.toml"), "load[0].force[1]", "finite")
    assert not (tmp_path / "out").exists()


def test_expression_control_runs(tmp_path):
    """The scene the cases above mutate solves (exit 0), so each case fails for its own reason."""
    scene = _beam_scene(tmp_path, "values = [0.5, 1.0]")
    res = cli("solve", scene, "--out", tmp_path / "out")
    assert res.returncode == 0, res.stderr
    assert json.loads((tmp_path / "out" / "meta.json").read_text())["status"] == "complete"


def test_expression_failing_mid_run_marks_the_run_failed(tmp_path):
    """An expression that only fails at a load the pre-check did not sample ends the run like
    any other failure: SceneError naming key and t, meta.json "failed", last converged state kept."""
    from fenics_fibers.errors import SceneError
    from fenics_fibers.scenes.scene import load_scene, run_scene

    scene = _beam_scene(tmp_path, "values = [0.5]").read_text().replace('"1e-6*t"', '"1e-6*sqrt(0.7 - t)"')
    (tmp_path / "scene.toml").write_text(scene)
    sc = load_scene(tmp_path / "scene.toml")  # checked up to t = 0.5: fine
    sc.steps = [0.5, 1.0]                     # now the run goes past 0.7
    with pytest.raises(SceneError, match=r"load\[0\]\.force\[1\].*sqrt\(0\.7 - t\).*fails at t = 0\.[789]"):
        run_scene(sc, tmp_path / "out")
    meta = json.loads((tmp_path / "out" / "meta.json").read_text())
    assert meta["status"] == "failed" and "sqrt" in meta["error"]
    assert 0.5 <= meta["last_converged_load"] <= 0.7  # a load the expression is valid at
    assert (tmp_path / "out" / "last_converged.npz").exists()


# ------------------------------------------------------------- 6. output folders
QUICK = ("--max-strain", "0.02", "--record-every", "0.02", "--probes", "0", "--no-progress")


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("command", ["stretch", "solve", "study", "microrheology"])
def test_empty_out_is_refused(tmp_path, net, command):
    path, _ = net
    args = {"stretch": (path, *QUICK), "solve": (_beam_scene(tmp_path, "values = [1.0]"),),
            "study": (_study(tmp_path, ""), "--quiet"),
            "microrheology": ("traces.csv", "--trap-stiffness", "1e-4", "--bead-radius", "1.75",
                              "--frequency", "2")}[command]
    before = sorted(os.listdir(tmp_path))
    res = cli(command, *args, "--out", "", cwd=tmp_path)
    check_one_line(res, "--out", "empty")
    assert sorted(os.listdir(tmp_path)) == before


def test_out_folder_protection(tmp_path, net):
    """A rerun into a run's folder is refused without --resume/--force (nothing changes);
    --force deletes the old results (fields/, stretch.pvd) and keeps files it did not write."""
    path, _ = net
    out = tmp_path / "out"
    assert cli("stretch", path, *QUICK, "--out", out).returncode == 0
    assert (out / "stretch.pvd").exists() and (out / "fields").is_dir()
    assert not (out / ".fenics-fibers.lock").exists()  # released
    (out / "my_notes.md").write_text("mine")
    before = _snapshot(out)
    res = cli("stretch", path, *QUICK, "--no-fields", "--out", out)
    check_one_line(res, str(out), "--out", "--resume", "--force")
    assert _snapshot(out) == before
    check_one_line(cli("stretch", path, *QUICK, "--out", out, "--resume", "--force"), "--force", "not both")
    res = cli("stretch", path, *QUICK, "--no-fields", "--out", out, "--force")
    assert res.returncode == 0, res.stderr
    assert not (out / "stretch.pvd").exists() and not (out / "fields").exists()
    assert (out / "my_notes.md").read_text() == "mine" and "kept 1 entries" in res.stderr
    assert json.loads((out / "meta.json").read_text())["status"] == "complete"


def test_a_live_lock_keeps_a_second_run_out(tmp_path, net):
    """A second run into a folder a live run holds is refused (was: both exit 0, interleaved logs)."""
    import socket

    path, _ = net
    out = tmp_path / "out"
    out.mkdir()
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (out / ".fenics-fibers.lock").write_text(json.dumps({"pid": live.pid, "host": socket.gethostname()}))
        res = cli("stretch", path, *QUICK, "--out", out, "--force")
        check_one_line(res, str(out), "another fenics-fibers run", str(live.pid))
        assert sorted(os.listdir(out)) == [".fenics-fibers.lock"]
    finally:
        live.kill()
        live.wait()
    # the same lock, its process gone: taken over
    res = cli("stretch", path, *QUICK, "--out", out)
    assert res.returncode == 0, res.stderr
    assert not (out / ".fenics-fibers.lock").exists()


def test_a_run_killed_before_its_first_checkpoint_starts_again(tmp_path):
    from fenics_fibers.io.outdir import claim_output

    out = tmp_path / "out"
    out.mkdir()
    (out / "meta.json").write_text('{"status": "running"}')
    (out / "steps.jsonl").write_text("{}\n")
    with pytest.warns(UserWarning, match="killed before its first checkpoint"):
        with claim_output(out, comm=None):
            assert sorted(os.listdir(out)) == [".fenics-fibers.lock"]
    (out / "meta.json").write_text('{"status": "complete"}')
    from fenics_fibers.errors import InputError

    with pytest.raises(InputError, match="--resume"):
        with claim_output(out, comm=None):
            pass


def test_study_folder_rules(tmp_path):
    """A study resumes its own folder, but refuses a folder holding something else."""
    study = _study(tmp_path, "")
    other = tmp_path / "other"
    other.mkdir()
    (other / "global.csv").write_text("strain\n0\n")
    res = cli("study", study, "--out", other, "--quiet", "--no-figures")
    check_one_line(res, str(other), "--force")
    assert sorted(os.listdir(other)) == ["global.csv"]


def test_a_folder_deleted_mid_run_is_an_error(tmp_path):
    """The run's folder (or its lock) vanishing while it runs ends with an error, not exit 0 with
    half a result (the fields writer no longer recreates the folder either)."""
    import shutil

    from fenics_fibers.errors import InputError
    from fenics_fibers.io.outdir import claim_output
    from fenics_fibers.io.results import ResultFolder

    out = tmp_path / "out"
    with pytest.raises(InputError, match="deleted while the run was writing"):
        with claim_output(out, comm=None):
            shutil.rmtree(out)
    folder = ResultFolder(tmp_path / "o2")
    shutil.rmtree(tmp_path / "o2")
    network = generate_network(LatticeParameters(cells=3, cell_size=5.0, seed=2))
    with pytest.raises(InputError, match="deleted while the run was writing"):
        folder.write_fields("s", 0, 0.0, network, np.zeros((network.num_nodes, 3)), {}, {}, [])
    assert not (tmp_path / "o2").exists()


# ------------------------------------------------------------- 7. meaningless results
def _probe_cases(network):
    from fenics_fibers.scenes.probes import central_nodes

    top = int(network.groups["top"][0])
    side = int(np.setdiff1d(network.groups["x0"], np.concatenate([network.groups["bottom"],
                                                                   network.groups["top"]]))[0])
    bottom = int(network.groups["bottom"][0])
    inner = [int(n) for n in central_nodes(network, 2)]
    return top, side, bottom, inner


@pytest.mark.parametrize("case", ["top", "side", "bottom", "twice", "no method", "empty nodes",
                                  "method twice"])
def test_meaningless_probes_are_refused(tmp_path, net, case):
    path, network = net
    top, side, bottom, inner = _probe_cases(network)
    args = {"top": ["--probe-nodes", f"{inner[0]},{top}"], "side": ["--probe-nodes", str(side)],
            "bottom": ["--probe-nodes", str(bottom)],  # held in y by the stretching support
            "twice": ["--probe-nodes", f"{inner[0]},{inner[1]},{inner[0]}"],
            "no method": ["--probe-method", ","], "empty nodes": ["--probe-nodes", ","],
            "method twice": ["--probe-method", "tangent,tangent"]}[case]
    needle = {"top": f"probe_nodes = {top}", "side": f"probe_nodes = {side}",
              "bottom": f"probe_nodes = {bottom}",
              "twice": f"probe_nodes = {inner[0]}", "no method": "probe_method", "empty nodes": "probe_nodes",
              "method twice": "probe_method = 'tangent'"}[case]
    quick = [a for a in QUICK if a not in ("--probes", "0")]
    res = cli("stretch", path, *quick, *args, "--out", tmp_path / "out")
    check_one_line(res, needle)
    assert not (tmp_path / "out").exists()


def test_probes_control_runs(tmp_path, net):
    """Two interior probe nodes: the run the cases above mutate succeeds, k > 0 and not 1.0."""
    from fenics_fibers.io.results import read_csv

    path, network = net
    _, _, _, inner = _probe_cases(network)
    quick = [a for a in QUICK if a not in ("--probes", "0")]
    res = cli("stretch", path, *quick, "--probe-nodes", f"{inner[0]},{inner[1]}", "--out", tmp_path / "out")
    assert res.returncode == 0, res.stderr
    rows = read_csv(tmp_path / "out" / "probes.csv")
    assert len(rows) == 2 * 2 * 2  # 2 nodes x 2 directions x 2 strains
    assert all(float(r["k_uN_per_um"]) > 0 and float(r["k_uN_per_um"]) != 1.0 for r in rows)


def _traces(path: Path, trap, bead, f: float = 2.0, n: int = 400, span: float = 5.0) -> Path:
    t = np.linspace(0.0, span, n, endpoint=False)
    w = 2 * np.pi * f
    tr = trap(t, w) * np.ones_like(t)
    bd = bead(t, w) * np.ones_like(t)
    rows = "".join(f"{a:.17g},{b:.17g},{c:.17g}\n" for a, b, c in zip(t, tr, bd))
    path.write_text("time_s,trap_um,bead_um\n" + rows)
    return path


MR = ("--trap-stiffness", "1e-4", "--bead-radius", "1.75", "--frequency", "2")


@pytest.mark.parametrize("case,field", [
    ("constant bead", "bead_um"),
    ("constant trap", "trap_um"),
    ("zero trap", "trap_um"),
    ("zero bead", "bead_um"),
    ("stuck bead", "bead_um"),   # moves 1e-8 of the trap: G set by round-off
])
def test_degenerate_microrheology_traces(tmp_path, case, field):
    trap = {"constant trap": lambda t, w: 3.0, "zero trap": lambda t, w: 0.0}.get(
        case, lambda t, w: 0.1 * np.cos(w * t))
    bead = {"constant bead": lambda t, w: 2.0, "zero bead": lambda t, w: 0.0,
            "stuck bead": lambda t, w: 1.0 + 1e-9 * np.cos(w * t - 0.3)}.get(
        case, lambda t, w: 0.05 * np.cos(w * t - 0.3))
    data = _traces(tmp_path / "d.csv", trap, bead)
    res = cli("microrheology", data, *MR, "--out", tmp_path / "out", "--no-plot")
    check_one_line(res, str(data), field)
    assert not (tmp_path / "out").exists()


def test_microrheology_control_and_negative_modulus_flag(tmp_path):
    """A clean trace gives G > 0 silently; a bead moving more than the trap (G' < 0) is flagged."""
    from fenics_fibers.io.results import read_csv

    ok = _traces(tmp_path / "ok.csv", lambda t, w: 0.1 * np.cos(w * t),
                 lambda t, w: 0.05 * np.cos(w * t - 0.3))
    res = cli("microrheology", ok, *MR, "--out", tmp_path / "o1", "--no-plot")
    assert res.returncode == 0 and "warning" not in res.stderr, res.stderr
    assert float(read_csv(tmp_path / "o1" / "measurements.csv")[0]["G_Pa"]) > 0
    neg = _traces(tmp_path / "neg.csv", lambda t, w: 0.1 * np.cos(w * t), lambda t, w: 0.2 * np.cos(w * t))
    res = cli("microrheology", neg, *MR, "--out", tmp_path / "o2", "--no-plot")
    assert res.returncode == 0 and "negative modulus" in res.stderr, res.stderr


# ------------------------------------------------------------- 2. lengths (units)
@pytest.mark.parametrize("args,needle", [
    (["--diameter", "300"], "--diameter = 300.0"),     # nm typed as um (was: ran, 131.7 MPa)
    (["--radius", "150"], "--radius = 150.0"),
    (["--radius", "1e-5"], "--radius = 1e-05"),          # m-ish
    (["--probe-displacement", "200"], "probe_displacement = 200.0"),
])
def test_implausible_cli_lengths_stretch(tmp_path, net, args, needle):
    path, _ = net
    res = cli("stretch", path, *QUICK, *args, "--out", tmp_path / "out")
    line = check_one_line(res, needle, "plausible", "--force-units")
    assert "nanometres" in line or "metres" in line
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("args,needle", [
    (["--diameter", "300"], "--diameter = 300.0"),     # was: wrote a file that info then refused
    (["--cell-size", "5000"], "cell_size = 5000.0"),
    (["--cells", "3", "--cell-size", "0.05"], "cell_size = 0.05"),
])
def test_implausible_cli_lengths_network(tmp_path, args, needle):
    res = cli("network", "--preset", "tiny", *args, "-o", tmp_path / "n.msh")
    check_one_line(res, needle, "plausible")
    assert not (tmp_path / "n.msh").exists()


def test_force_units_overrides_with_a_warning(tmp_path, net):
    path, _ = net
    res = cli("stretch", path, *QUICK, "--radius", "0.0008", "--force-units", "--out", tmp_path / "out")
    assert res.returncode == 0, res.stderr
    assert "warning" in res.stderr and "--force-units" in res.stderr
    res = cli("stretch", path, *QUICK, "--radius", "0.0008", "--out", tmp_path / "out2")
    check_one_line(res, "--radius = 0.0008")


@pytest.mark.parametrize("scale,needle", [(1e-3, "metres"), (1e3, "nanometres")])
def test_coordinate_files_in_mm_or_nm(tmp_path, net, scale, needle):
    """The 15 um network written in mm (0.015) or in nm (15000), radii scaled alike."""
    _, network = net
    bad = Network(network.nodes * scale, network.elements, network.element_fiber,
                  network.fiber_radius * scale, network.box * scale, network.groups)
    path = tmp_path / "scaled.vtu"
    export_network(bad, path)
    line = check_one_line(cli("info", path), str(path), "plausible", needle)
    assert "box size" in line or "radius" in line
    res = cli("info", path, "--force-units")
    assert res.returncode == 0, res.stderr  # an expert may mean it


@pytest.mark.parametrize("key,value,field", [
    ("radius", "150.0", "mesh.radius"), ("diameter", "300.0", "mesh.diameter"),
    ("radius", "1e-6", "mesh.radius"),
])
def test_implausible_scene_lengths(tmp_path, key, value, field):
    scene = _beam_scene(tmp_path, "values = [1.0]")
    scene.write_text(scene.read_text().replace('file = "beam.msh"', f'file = "beam.msh"\n{key} = {value}'))
    res = cli("solve", scene, "--out", tmp_path / "out")
    check_one_line(res, str(scene), field, "plausible")
    assert not (tmp_path / "out").exists()


def test_implausible_section_radius(tmp_path):
    scene = _beam_scene(tmp_path, "values = [1.0]", extra="[[section]]\nradius = 100.0\n")
    res = cli("solve", scene, "--out", tmp_path / "out")
    check_one_line(res, str(scene), "section[0].radius", "plausible")


@pytest.mark.parametrize("override,field", [
    ("diameter = [300]", "study.diameter"),            # was: not checked at all
    ("diameter = [0.3, 100]", "study.diameter"),
])
def test_implausible_study_lengths(tmp_path, override, field):
    text = _study(tmp_path, "").read_text().replace("diameter = [0.3]", override)
    (tmp_path / "study.toml").write_text(text)
    res = cli("study", tmp_path / "study.toml", "--out", tmp_path / "out", "--quiet")
    check_one_line(res, str(tmp_path / "study.toml"), field, "plausible")
    assert not (tmp_path / "out").exists()


def test_implausible_study_cell_size(tmp_path):
    (tmp_path / "study.toml").write_text(_study(tmp_path, "[network]\ncell_size = 9500.0\n").read_text())
    res = cli("study", tmp_path / "study.toml", "--out", tmp_path / "out", "--quiet")
    check_one_line(res, str(tmp_path / "study.toml"), "network.cell_size", "plausible")


def test_implausible_bead_radius(tmp_path):
    from fenics_fibers.errors import InputError
    from fenics_fibers.scenes.beads import BeadOptions

    with pytest.raises(InputError, match="bead_radius = 1750"):
        BeadOptions(count=1, radius=1750.0)  # nm typed as um
    data = _traces(tmp_path / "d.csv", lambda t, w: 0.1 * np.cos(w * t),
                   lambda t, w: 0.05 * np.cos(w * t - 0.3))
    res = cli("microrheology", data, "--trap-stiffness", "1e-4", "--bead-radius", "1750", "--frequency", "2",
              "--out", tmp_path / "out")
    check_one_line(res, "--bead-radius", "1750", "plausible")
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------- 5. work that cannot finish
@pytest.mark.parametrize("args,needle", [
    (["--record-every", "1e-9"], "record_every = 1e-09"),  # was: 176 records, a 422 MB meta.json
    (["--record-every", "1e-5", "--max-strain", "0.5"], "recorded strains"),
])
def test_too_many_records(tmp_path, net, args, needle):
    path, _ = net
    res = cli("stretch", path, "--probes", "0", "--no-progress", *args, "--out", tmp_path / "out")
    check_one_line(res, needle, "about")
    assert not (tmp_path / "out").exists()


def test_many_records_warn(tmp_path, net):
    """1001 records: above the soft limit, a warning with the estimate. The run itself is kept from
    starting by an output folder that holds a finished run (so the test stays fast)."""
    path, _ = net
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "meta.json").write_text('{"status": "complete"}')
    res = cli("stretch", path, "--probes", "0", "--no-progress", "--record-every", "0.0005",
              "--max-strain", "0.5", "--out", tmp_path / "out")
    assert "about 1e+03 recorded strains" in res.stderr and "warning" in res.stderr, res.stderr
    assert res.returncode == 2  # the folder, not the size, stops it


@pytest.mark.parametrize("steps,field", [
    ("end = 1.0\ncount = 100000000", "steps.count"),   # was: started silently
    ("end = 1.0\ncount = 20000", "steps.count"),
])
def test_too_many_scene_steps(tmp_path, steps, field):
    scene = _beam_scene(tmp_path, steps)
    res = cli("solve", scene, "--out", tmp_path / "out")
    check_one_line(res, str(scene), field, "load steps")
    assert not (tmp_path / "out").exists()


def test_too_small_max_step(tmp_path):
    """max_step = 1e-6 over a load range of 1: 1e6 continuation steps of at least one
    factorisation each (a legal value that ran for hours): refused before any work."""
    scene = _beam_scene(tmp_path, "values = [0.5, 1.0]",
                        extra="[solver]\nmax_step = 1e-6\ninitial_step = 1e-6\nmin_step = 1e-7\n")
    res = cli("solve", scene, "--out", tmp_path / "out")
    check_one_line(res, str(scene), "solver.max_step", "continuation steps")
    assert not (tmp_path / "out").exists()


def test_small_max_step_warns(tmp_path):
    """2e4 continuation steps: above the soft limit, a warning with the estimate (the run is kept
    from starting by an output folder that holds a finished run)."""
    scene = _beam_scene(tmp_path, "values = [1.0]", extra="[solver]\nmax_step = 5e-5\ninitial_step = 5e-5\n")
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "meta.json").write_text('{"status": "complete"}')
    res = cli("solve", scene, "--out", tmp_path / "out")
    assert "about 2e+04 continuation steps" in res.stderr and "warning" in res.stderr, res.stderr


def test_tensile_max_step_budget():
    from fenics_fibers.errors import InputError
    from fenics_fibers.scenes.tensile import TensileOptions
    from fenics_fibers.solver.continuation import ContinuationOptions

    with pytest.raises(InputError, match="continuation steps"):
        TensileOptions(max_strain=0.6, continuation=ContinuationOptions(max_step=1e-6)).record_points()
    with pytest.raises(InputError, match="continuation steps"):
        TensileOptions(strains=[0.1, 0.6], continuation=ContinuationOptions(max_step=1e-6)).record_points()
    assert len(TensileOptions(max_strain=0.6, continuation=ContinuationOptions(max_step=1e-3)).record_points()) > 1


def test_too_many_scene_values(tmp_path):
    values = ", ".join(f"{(i + 1) * 1e-4:.4f}" for i in range(10001))
    scene = _beam_scene(tmp_path, f"values = [{values}]")
    check_one_line(cli("solve", scene, "--out", tmp_path / "out"), str(scene), "steps.values", "load steps")


@pytest.mark.parametrize("cells", [100, 64])
def test_network_too_large(tmp_path, cells):
    res = cli("network", "--preset", "paper", "--cells", cells, "-o", tmp_path / "n.msh", timeout=60)
    check_one_line(res, f"cells = {cells}", "lattice sites", "unknowns")
    assert not (tmp_path / "n.msh").exists()


def test_study_too_many_records_and_sites(tmp_path):
    (tmp_path / "study.toml").write_text(_study(tmp_path, "").read_text().replace("record_every = 0.01",
                                                                                  "record_every = 1e-9"))
    res = cli("study", tmp_path / "study.toml", "--out", tmp_path / "out", "--quiet")
    check_one_line(res, str(tmp_path / "study.toml"), "study.record_every", "recorded strains")
    (tmp_path / "study.toml").write_text(_study(tmp_path, "[network]\ncells = 100\n").read_text())
    res = cli("study", tmp_path / "study.toml", "--out", tmp_path / "out", "--quiet")
    check_one_line(res, str(tmp_path / "study.toml"), "network.cells", "lattice sites")
    assert not (tmp_path / "out").exists()


def test_problem_size_estimate():
    from fenics_fibers.budget import check_network_size, dofs_per_node
    from fenics_fibers.errors import InputError

    assert dofs_per_node("P1P1") == 6 and dofs_per_node("P2P1-q3") == 9 and dofs_per_node("P2P2") == 12
    assert check_network_size(1000) == 6000
    with pytest.raises(InputError, match="unknowns"):
        check_network_size(2_000_000, "P2P1", file="big.msh")


# ------------------------------------------------------------- 3. solver options as a whole
@pytest.mark.parametrize("solver,key,needle", [
    ("initial_step = -0.1", "solver.initial_step", "> 0"),    # was: walked the load to t = -44 for ever
    ("max_iterations = 0", "solver.max_iterations", ">= 4"),  # was: never ended
    ("max_iterations = 1", "solver.max_iterations", ">= 4"),  # was: a 1e5-step crawl of descents
    ('line_search = "cp"', "solver.line_search", "critical-point"),  # was: the same crawl (Newton ended at it 0)
    ('line_search = "wolfe"', "solver.line_search", "basic"),  # was: a PETSc traceback
    ('linear_solver = "umfpack"', "solver.linear_solver", "mumps"),  # was: exit 3, a convergence failure
    ("rtol = -1e-8", "solver.rtol", ">= 1e-14"),
    ("rtol = 10.0", "solver.rtol", "<= 0.001"),               # was: stress 9 % off, silently
    ("rtol = nan", "solver.rtol", "finite"),
    ("min_step = 0.1\ninitial_step = 0.1\nmax_step = 0.01", "solver.min_step", "larger than max_step"),
    ("min_step = 0.1\ninitial_step = 0.01", "solver.min_step", "larger than initial_step"),
    ("initial_step = 0.5\nmax_step = 0.1", "solver.initial_step", "larger than max_step"),
    ("max_rotation_step = 10.0", "solver.max_rotation_step", "<= 3.14"),
    ("lag_jacobian = 0", "solver.lag_jacobian", ">= 1"),
    ("atol = -1.0", "solver.atol", ">= 0"),
    ("rescue = -1.0", "solver.rescue", "rescue"),
    ('descent = "newton"', "solver.descent", "inertia"),
    ("descent_iterations = 0", "solver.descent_iterations", "positive"),
    ("max_displacement_step = -1.0", "solver.max_displacement_step", ">= 1e-06"),
    ("max_rotation_step = 1e-12", "solver.max_rotation_step", ">= 0.001"),  # was: cut and descended for ever
])
def test_bad_scene_solver_options(tmp_path, solver, key, needle):
    scene = _beam_scene(tmp_path, "values = [1.0]", extra=f"[solver]\n{solver}\n")
    res = cli("solve", scene, "--out", tmp_path / "out", timeout=120)
    check_one_line(res, str(scene), key, needle)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("solver,key", [
    ("rtol = 10.0", "solver.rtol"), ("initial_step = -0.01", "solver.initial_step"),
    ("min_step = 0.5", "solver.min_step"), ('descent = "bfgs"', "solver.descent"),
])
def test_bad_study_solver_options(tmp_path, solver, key):
    path = _study(tmp_path, f"[solver]\n{solver}\n")
    res = cli("study", path, "--out", tmp_path / "out", "--quiet")
    check_one_line(res, str(path), key)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("args,needle", [
    (["--rtol", "10"], "--rtol = 10.0"), (["--rtol", "1e-20"], "--rtol = 1e-20"),
    (["--max-rotation-step", "7"], "--max-rotation-step = 7.0"),
])
def test_bad_cli_solver_options(tmp_path, net, args, needle):
    path, _ = net
    res = cli("stretch", path, *QUICK, *args, "--out", tmp_path / "out")
    check_one_line(res, needle)
    assert not (tmp_path / "out").exists()


def test_solver_option_table_is_the_one_definition():
    """Scene and study keys, and every default, come from (and pass) the one table."""
    from fenics_fibers.scenes import scene, study
    from fenics_fibers.solver.continuation import ContinuationOptions
    from fenics_fibers.solver.minimize import DescentOptions
    from fenics_fibers.solver.newton import NewtonOptions
    from fenics_fibers.solver.options import SOLVER_OPTIONS, check_solver_options, option_owners

    for keys in (scene._SOLVER_KEYS, study._SOLVER_KEYS):
        assert keys == {k: spec.kind for k, spec in SOLVER_OPTIONS.items()}  # every option, every entry point
    owners = {"newton": NewtonOptions, "continuation": ContinuationOptions, "descent": DescentOptions}
    for k, spec in SOLVER_OPTIONS.items():
        for owner in option_owners(k):
            assert spec.attr in owners[owner].__dataclass_fields__, k
    check_solver_options(NewtonOptions(), ContinuationOptions(), DescentOptions())  # defaults are valid


# ------------------------------------------------------------- the MPI-relevant cases on 2 ranks
@pytest.mark.parametrize("case", ["expression", "solver", "diameter", "out not empty", "steps"])
def test_two_ranks_one_line(tmp_path, net, case):
    """Errors decided on rank 0 (output folder) or on every rank (scene, options, lengths) end
    with the same one line and exit 2 under mpiexec -n 2, and no hang."""
    if not MPIEXEC.exists():
        pytest.skip("no mpiexec")
    path, _ = net
    out = tmp_path / "out"
    if case in ("expression", "solver", "steps"):
        extra = "[solver]\ninitial_step = -0.1\n" if case == "solver" else ""
        steps = "values = []" if case == "steps" else "values = [0.5, 1.0]"
        scene = _beam_scene(tmp_path, steps, extra=extra)
        if case == "expression":
            scene.write_text(scene.read_text().replace('"1e-6*t"', '"1e-6*log(t)"'))
        args, needle = ("solve", scene, "--out", out), {"expression": "load[0].force[1]",
                                                         "solver": "solver.initial_step",
                                                         "steps": "steps.values"}[case]
    elif case == "diameter":
        args, needle = ("stretch", path, *QUICK, "--diameter", "300", "--out", out), "--diameter = 300.0"
    else:
        out.mkdir()
        (out / "global.csv").write_text("strain\n0\n")
        args, needle = ("stretch", path, *QUICK, "--out", out), "--force"
    res = cli(*args, ranks=2, timeout=300)
    check_one_line(res, needle)
    if case == "out not empty":
        assert sorted(os.listdir(out)) == ["global.csv"]
    else:
        assert not out.exists()
