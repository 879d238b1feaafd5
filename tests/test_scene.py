"""Scene files: the README example runs as written; bad scene files name the key."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fenics_fibers.errors import SceneError
from fenics_fibers.io.msh import write_msh
from fenics_fibers._mpi import MPI
from fenics_fibers.io.results import read_csv
from fenics_fibers.network.shapes import straight_beam
from fenics_fibers.scenes.expressions import compile_expression
from fenics_fibers.scenes.scene import load_scene, parse_scene, run_scene

README = Path(__file__).resolve().parents[1] / "README.md"


def readme_scene() -> str:
    text = README.read_text()
    m = re.search(r"```toml\n(# scene: roll-up.*?)```", text, re.S)
    assert m, "the README must contain the roll-up scene example"
    return m.group(1)


@pytest.mark.parametrize("interpolation", ["vector", "relative"])
def test_readme_scene_example_runs_as_written(tmp_path, interpolation):
    write_msh(straight_beam(10.0, 20, 0.1), tmp_path / "beam.msh")
    text = readme_scene()
    assert 'rotation_interpolation = "vector"' in text
    (tmp_path / "rollup.toml").write_text(text.replace('rotation_interpolation = "vector"',
                                                       f'rotation_interpolation = "{interpolation}"'))
    res = subprocess.run([sys.executable, "-m", "fenics_fibers.cli", "solve", "rollup.toml", "--out", "out"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    rows = [r for r in read_csv(tmp_path / "out" / "nodes.csv") if r["group"] == "tip"]
    # exact: at fraction f of 2 pi EI/L the tip is at x = L sin(2 pi f)/(2 pi f), y = L (1-cos)/(2 pi f)
    # (20 P1 elements: the discretisation error of the tip position is ~1e-3 L at f = 1/2)
    for r in rows:
        f = float(r["load"])
        x = 10.0 * np.sin(2 * np.pi * f) / (2 * np.pi * f)
        y = 10.0 * (1 - np.cos(2 * np.pi * f)) / (2 * np.pi * f)
        assert 10.0 + float(r["ux"]) == pytest.approx(x, abs=1e-2)
        assert float(r["uy"]) == pytest.approx(y, abs=1e-2)
    assert float(rows[-1]["ux"]) == pytest.approx(-10.0, abs=1e-8)
    reac = read_csv(tmp_path / "out" / "reactions.csv")
    # the clamp carries the applied moment
    mz = [float(r["Mz"]) for r in reac if r["load"] == "1.0" and r["group"] == "root"][0]
    EI = 10.0 * np.pi * 0.1**4 / 4
    assert mz == pytest.approx(-2 * np.pi * EI / 10.0, rel=1e-8)
    assert (tmp_path / "out" / "scene.pvd").exists()


def base_scene(mesh="beam.msh"):
    return {"mesh": {"file": mesh, "radius": 0.1}, "steps": {"values": [0.5, 1.0]},
            "support": [{"group": "root", "components": ["all"]}],
            "load": [{"group": "tip", "force": [0.0, "1e-6*t", 0.0]}]}


@pytest.mark.parametrize("mutate,needle", [
    (lambda d: d.update({"mesh_": {}}), "mesh_"),
    (lambda d: d["mesh"].update({"radius": "thin"}), "mesh.radius"),
    (lambda d: d["mesh"].update({"radius": -0.1}), "mesh.radius"),
    (lambda d: d.update({"material": {"E": 10, "nuu": 0.3}}), "material.nuu"),
    (lambda d: d.update({"material": {"nu": 0.7}}), "material.nu"),
    (lambda d: d["support"][0].update({"components": ["uq"]}), "support[0].components"),
    (lambda d: d["support"][0].update({"value": "2*x"}), "support[0].value"),
    (lambda d: d["support"][0].update({"value": "__import__('os')"}), "support[0].value"),
    (lambda d: d["load"][0].update({"force": [0, 1]}), "load[0].force"),
    (lambda d: d.update({"steps": {"values": [0.5, 0.25]}}), "steps.values"),
    (lambda d: d.update({"steps": {}}), "steps"),
    (lambda d: d.update({"model": {"name": "euler"}}), "model.name"),
    (lambda d: d.update({"model": {"element": "Q7"}}), "model.element"),
    (lambda d: d.update({"model": {"rotation_interpolation": "slerp"}}), "model.rotation_interpolation"),
    (lambda d: d.update({"model": {"element": "P2P2", "rotation_interpolation": "relative"}}),
     "model.rotation_interpolation"),
    (lambda d: d.update({"solver": {"rtol": "tight"}}), "solver.rtol"),
    (lambda d: d.update({"solver": {"max_iterations": 2.5}}), "solver.max_iterations"),
    (lambda d: d.pop("mesh"), "mesh"),
])
def test_bad_scene_keys_are_named(mutate, needle):
    d = base_scene()
    mutate(d)
    with pytest.raises(SceneError) as info:
        parse_scene(d, "scene.toml")
    assert needle in str(info.value) and "scene.toml" in str(info.value)


def test_scene_file_errors(tmp_path):
    with pytest.raises(SceneError, match="no such file"):
        load_scene(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[mesh\nfile = 'x'\n")
    with pytest.raises(SceneError, match="TOML syntax"):
        load_scene(bad)


def test_scene_group_and_fiber_checks(tmp_path):
    write_msh(straight_beam(10.0, 4, 0.1), tmp_path / "beam.msh")
    d = base_scene(str(tmp_path / "beam.msh"))
    d["support"][0]["group"] = "clamp"
    with pytest.raises(SceneError, match="no such vertex group"):
        run_scene(parse_scene(d, tmp_path / "s.toml"), tmp_path / "out")
    d = base_scene(str(tmp_path / "beam.msh"))
    d["section"] = [{"fibers": [3], "radius": 0.2}]
    with pytest.raises(SceneError, match="fiber id out of range"):
        run_scene(parse_scene(d, tmp_path / "s.toml"), tmp_path / "out")


def test_expressions():
    assert compile_expression("2*pi*t")(0.5) == pytest.approx(np.pi)
    assert compile_expression(3)(7.0) == 3.0
    assert compile_expression("sin(pi*t)**2 + max(t, 0.1)")(0.5) == pytest.approx(1.5)
    for bad in ("t.real", "open('f')", "lambda: 1", "t if t else 1", "[t]"):
        with pytest.raises(SceneError):
            compile_expression(bad)


def test_cantilever_scene_linear_matches_timoshenko(tmp_path):
    d = np.array([1.0, 2.0, 0.5]) / np.linalg.norm([1.0, 2.0, 0.5])
    net = straight_beam(8.0, 16, 0.1, direction=d)
    write_msh(net, tmp_path / "beam.msh")
    n = np.cross(d, [0.0, 0.0, 1.0])
    n /= np.linalg.norm(n)
    P = 1e-7
    scene = {"mesh": {"file": "beam.msh"}, "model": {"name": "linear"}, "steps": {"values": [1.0]},
             "support": [{"group": "root", "components": ["all"]}],
             "load": [{"group": "tip", "force": [f"{float(P * c)!r}*t" for c in n]}],
             "output": {"fields": False, "groups": ["tip"]}}
    run_scene(parse_scene(scene, tmp_path / "s.toml"), tmp_path / "out")
    r = read_csv(tmp_path / "out" / "nodes.csv")[0]
    w = np.array([float(r["ux"]), float(r["uy"]), float(r["uz"])]) @ n
    E, nu, rr, L, N = 10.0, 0.3, 0.1, 8.0, 16
    I, A, G = np.pi * rr**4 / 4, np.pi * rr**2, E / (2 * (1 + nu))
    ks = 6 * (1 + nu) / (7 + 6 * nu)
    exact_discrete = P * L**3 / (3 * E * I) + P * L / (ks * G * A) - P * L**3 / (12 * E * I * N**2)
    assert w == pytest.approx(exact_discrete, rel=1e-9)


def test_solve_echoes_its_input_in_meta_json(tmp_path):
    """meta.json of `solve` holds the scene file's text and the material, supports, loads
    (expressions as written) and solver options it ran with."""
    write_msh(straight_beam(10.0, 20, 0.1), tmp_path / "beam.msh")
    text = readme_scene()
    (tmp_path / "rollup.toml").write_text(text)
    res = subprocess.run([sys.executable, "-m", "fenics_fibers.cli", "solve", "rollup.toml", "--out", "out"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    meta = json.loads((tmp_path / "out" / "meta.json").read_text())
    assert meta["scene_text"] == text
    assert meta["material"] == {"E_MPa": 10.0, "nu": 0.3}
    assert meta["loads"][0]["moment"][2] == "2*pi*10*(pi*0.1**4/4)/10 * t"
    assert meta["supports"] == [
        {"group": "root", "components": ["ux", "uy", "uz", "rx", "ry", "rz"], "value": "0.0"},
        {"group": "all", "components": ["uz", "rx", "ry"], "value": "0.0"}]
    assert meta["solver"]["rtol"] == 1e-10 and meta["rotation_interpolation"] == "vector"


@pytest.mark.parametrize("check", [True, False])
def test_scene_records_say_whether_they_are_stable(tmp_path, check):
    """A clamped-free column under a dead axial load of 2 P_cr (Euler, K = 2): the straight
    state is unstable. With the stability check every record of energies.csv has
    negative_eigenvalues = 0 and the column has buckled out of the straight line; without it
    the column stays straight and the records say -1 (not checked)."""
    L, r, E = 10.0, 0.1, 10.0
    write_msh(straight_beam(L, 16, r), tmp_path / "beam.msh")
    P_cr = np.pi**2 * E * np.pi * r**4 / 4 / (2 * L) ** 2
    scene = {"mesh": {"file": "beam.msh"}, "steps": {"values": [0.5, 2.0]},
             "support": [{"group": "root", "components": ["all"]}],
             "load": [{"group": "tip", "force": [f"-{P_cr!r}*t", "0.0", "0.0"]}],
             "solver": {"check_stability": check}, "output": {"fields": False, "groups": ["tip"]}}
    run_scene(parse_scene(scene, tmp_path / "s.toml"), tmp_path / "out")
    rows = read_csv(tmp_path / "out" / "energies.csv")
    assert [int(r["negative_eigenvalues"]) for r in rows] == ([0, 0] if check else [-1, -1])
    tip = read_csv(tmp_path / "out" / "nodes.csv")[-1]
    sideways = np.hypot(float(tip["uy"]), float(tip["uz"]))
    assert (sideways > 0.1 * L) if check else (sideways < 1e-9 * L), sideways


def test_scene_arc_length_follows_the_frame_through_its_limit_point(tmp_path):
    """The two-bar beam frame of the hard cases as a scene file with [arclength]: the same
    records as the Python ArcLength run (same options), the load up to the limit point, down
    and up to the target; the records count one negative eigenvalue on the descending branch
    and none before the limit point or after the load minimum."""
    from conftest import load_benchmark

    from fenics_fibers.network.shapes import polyline_structure

    H = load_benchmark("hard_cases", "fenics_fibers_hard_cases")
    a, h, r = H.FRAME["a"], H.FRAME["h"], H.FRAME["r"]
    p0 = float(H.truss_limit(a, h, H.Section(r).EA)[0])
    net = polyline_structure([[-a, 0, 0], [0, h, 0], [a, 0, 0]], [[0, 1], [1, 2]], 8, r,
                             {"supports": [0, 2], "apex": [1]})
    write_msh(net, tmp_path / "frame.msh")
    scene = {"mesh": {"file": "frame.msh"}, "material": {"E": H.E, "nu": H.NU},
             "support": [{"group": "supports", "components": ["ux", "uy", "uz", "rx", "ry"]}],
             "load": [{"group": "apex", "force": ["0.0", f"-{p0!r}*t", "0.0"]}],
             "arclength": {"initial_dlam": 0.05, "max_ds": 0.01 * h, "target_load": 1.2},
             "output": {"fields": False, "groups": ["apex"]}}
    run_scene(parse_scene(scene, tmp_path / "s.toml"), tmp_path / "out")
    rows = read_csv(tmp_path / "out" / "energies.csv")
    lam = np.array([float(x["load"]) for x in rows])
    neg = np.array([int(x["negative_eigenvalues"]) for x in rows])
    ref = H.frame_arclength(8, comm=MPI.COMM_SELF, target_load=1.2).extra["records"]
    assert np.allclose(lam, [rc.lam for rc in ref if rc.kind != "start"][:len(lam)], rtol=1e-9, atol=1e-12)
    assert len(lam) == len([rc for rc in ref if rc.kind != "start"])
    imax = int(np.argmax(lam[lam < 1.19]))  # the limit point (1.179 P_truss at N = 8)
    imin = imax + int(np.argmin(lam[imax:]))  # the load minimum after it
    assert 1.15 < lam[imax] < 1.19 and lam[imin] < 0.5 * lam[imax] and lam[-1] == pytest.approx(1.2, abs=1e-12)
    assert np.all(neg[:imax] == 0) and np.all(neg[imax + 2: imin - 1] == 1) and np.all(neg[imin + 2:] == 0), neg
    meta = json.loads((tmp_path / "out" / "meta.json").read_text())
    assert meta["arclength"]["stop_reason"] == "target_load"


def test_scene_needs_steps_or_arclength_not_both(tmp_path):
    scene = base_scene()
    scene["arclength"] = {"target_load": 1.0}
    with pytest.raises(SceneError, match="one of them"):
        parse_scene(scene, tmp_path / "s.toml")
    del scene["steps"]
    scene["arclength"] = {"target_load": 1.0, "method": "newton"}
    with pytest.raises(SceneError, match="arclength.method"):
        parse_scene(scene, tmp_path / "s.toml")
    scene["arclength"] = {"target_load": 1.0}
    scene["solver"] = {"rtol": 1e-8}  # would be ignored by arc length: refused
    with pytest.raises(SceneError, match=r"\[solver\] applies to load control"):
        parse_scene(scene, tmp_path / "s.toml")
