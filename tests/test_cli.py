"""The command line: network/info/render, and bad input -> one line, exit status 2."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from fenics_fibers.cli import main

ENV = {**os.environ, "MPLBACKEND": "Agg"}


def run_cli(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fenics_fibers.cli", *args], capture_output=True, text=True,
                          env=ENV, cwd=cwd, timeout=600)


def test_network_info_render(tmp_path, capsys):
    out = tmp_path / "net.msh"
    assert main(["network", "--preset", "tiny", "--z", "3.7", "--seed", "1", "-o", str(out)]) == 0
    assert out.exists()
    capsys.readouterr()
    assert main(["info", str(out)]) == 0
    stats = json.loads(capsys.readouterr().out)
    for key in ("nodes", "crosslinks", "fibers", "elements", "mean_z", "box", "fiber_length", "nop"):
        assert key in stats
    assert abs(stats["mean_z"] - 3.7) <= 0.02
    assert set(stats["fiber_length"]) >= {"min", "mean", "max"}
    png = tmp_path / "net.png"
    assert main(["render", str(out), "-o", str(png), "--field", "length"]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_paper_preset_hits_z_and_is_reproducible(tmp_path, capsys):
    for z in (3.7, 5.0):
        a, b = tmp_path / f"a{z}.msh", tmp_path / f"b{z}.msh"
        assert main(["network", "--preset", "paper", "--z", str(z), "--seed", "1", "-o", str(a)]) == 0
        assert main(["network", "--preset", "paper", "--z", str(z), "--seed", "1", "-o", str(b)]) == 0
        assert a.read_bytes() == b.read_bytes()
        capsys.readouterr()
        main(["info", str(a)])
        stats = json.loads(capsys.readouterr().out)
        assert abs(stats["mean_z"] - z) <= 0.02
        assert stats["box"] == [[0.0, 0.0, 0.0], [95.0, 95.0, 95.0]]


@pytest.mark.parametrize("args,needle", [
    (["network", "--preset", "tiny", "--z", "12", "-o", "{tmp}/n.msh"], "z = 12.0"),
    (["network", "--preset", "tiny", "--z", "1.5", "-o", "{tmp}/n.msh"], "z = 1.5"),
    (["network", "--preset", "tiny", "--cells", "1", "-o", "{tmp}/n.msh"], "cells = 1"),
    (["network", "--preset", "tiny", "--cell-size", "-2", "-o", "{tmp}/n.msh"], "cell_size = -2.0"),
    (["network", "--preset", "tiny", "--jitter", "-1", "-o", "{tmp}/n.msh"], "jitter = -1.0"),
    (["network", "--preset", "nonsense", "-o", "{tmp}/n.msh"], "preset = 'nonsense'"),
    (["network", "--preset", "tiny", "-o", "{tmp}/n.txt"], "--out"),
    (["network", "--preset", "tiny", "-o", "{tmp}/no/such/folder/n.msh"], "does not exist"),
    (["info", "{tmp}/missing.msh"], "no such file"),
    (["info", "{tmp}/junk.msh"], "not a gmsh .msh file"),
])
def test_bad_input_one_line_exit_2(tmp_path, args, needle):
    (tmp_path / "junk.msh").write_text("junk\n")
    res = run_cli(*[a.format(tmp=tmp_path) for a in args])
    assert res.returncode == 2, res.stderr
    lines = [x for x in res.stderr.splitlines() if x.strip()]
    assert len(lines) == 1, res.stderr
    assert needle in lines[0]
    assert "Traceback" not in res.stderr
    assert not (tmp_path / "n.msh").exists()


def test_negative_radius_rejected_by_argparse(tmp_path):
    res = run_cli("network", "--preset", "tiny", "--radius", "-0.1", "-o", str(tmp_path / "n.msh"))
    assert res.returncode == 2 and "--radius" in res.stderr and "Traceback" not in res.stderr


def test_unwritable_output_folder(tmp_path):
    # /sys refuses new files even to root, so this runs for every user
    res = run_cli("network", "--preset", "tiny", "-o", "/sys/n.msh")
    assert res.returncode == 2 and "not writable" in res.stderr and "Traceback" not in res.stderr
    afile = tmp_path / "file"
    afile.write_text("x")
    res = run_cli("network", "--preset", "tiny", "-o", str(afile / "n.msh"))
    assert res.returncode == 2 and "not a folder" in res.stderr


def test_stretch_cli_compresses_along_another_axis(tmp_path):
    """`stretch --axis x --max-strain -0.05`: strains and the axial stress are negative."""
    import csv

    net = tmp_path / "net.msh"
    assert run_cli("network", "--preset", "tiny", "--seed", "2", "-o", str(net)).returncode == 0
    res = run_cli("stretch", str(net), "--axis", "x", "--max-strain", "-0.05", "--record-every", "0.025",
                  "--probes", "0", "--no-fields", "--no-progress", "--out", str(tmp_path / "c"))
    assert res.returncode == 0, res.stderr
    rows = list(csv.DictReader(open(tmp_path / "c" / "global.csv")))
    assert [float(r["strain"]) for r in rows] == pytest.approx([0.0, -0.025, -0.05])
    assert all(float(r["stress_MPa"]) < 0 for r in rows[1:])
    assert json.loads((tmp_path / "c" / "meta.json").read_text())["options"]["axis"] == "x"


def test_stretch_cli_rejects_zero_strain(tmp_path):
    res = run_cli("stretch", str(tmp_path / "n.msh"), "--max-strain", "0", "--out", str(tmp_path / "o"))
    assert res.returncode == 2 and "--max-strain" in res.stderr and "Traceback" not in res.stderr


def test_pictures_without_pyvista_say_how_to_install_it(tmp_path, monkeypatch, capsys):
    """pyvista is the optional ``render`` extra: without it a picture is one error line."""
    from fenics_fibers.cli import main

    monkeypatch.setitem(sys.modules, "pyvista", None)  # import pyvista raises ImportError
    code = main(["network", "--preset", "tiny", "--picture", str(tmp_path / "p.png"), "-o", str(tmp_path / "n.msh")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "fenics-fibers[render]" in err[0], err
    assert not (tmp_path / "p.png").exists()


@pytest.mark.parametrize("command", ["network", "render", "stretch", "solve", "study", "microrheology"])
def test_every_command_spells_its_output_option_the_same(command, capsys):
    """-o/--out on every command that writes something."""
    from fenics_fibers.cli import main

    with pytest.raises(SystemExit):
        main([command, "--help"])
    assert "-o, --out" in capsys.readouterr().out


def test_status_lines_go_to_stderr_data_to_stdout_and_quiet_silences_them(tmp_path):
    """stdout carries only data (the JSON of info), so it can be piped; status lines and the
    progress bar are on stderr; -q leaves only warnings and errors."""
    net = tmp_path / "net.msh"
    res = run_cli("network", "--preset", "tiny", "-o", str(net))
    assert res.returncode == 0 and res.stdout == "" and f"wrote {net}" in res.stderr, res
    res = run_cli("network", "--preset", "tiny", "-o", str(tmp_path / "b.msh"), "-q")
    assert res.returncode == 0 and res.stdout == "" and res.stderr == "", res
    res = run_cli("info", str(net), "-q")
    assert json.loads(res.stdout)["nodes"] > 0 and res.stderr == ""
    res = run_cli("stretch", str(net), "--max-strain", "0.02", "--record-every", "0.01", "--probes", "0",
                  "--no-fields", "--out", str(tmp_path / "s"))
    assert res.returncode == 0 and res.stdout == "", res.stdout
    assert "done: strain 0.020" in res.stderr and "stretch" in res.stderr
    res = run_cli("stretch", str(net), "--max-strain", "0.02", "--record-every", "0.01", "--probes", "0",
                  "--no-fields", "--out", str(tmp_path / "s2"), "-q")
    assert res.returncode == 0 and res.stdout == "" and res.stderr == "", res


def test_every_solver_option_is_a_flag_and_reaches_its_objects():
    """The flags come from the one definition; one rotation cap reaches Newton and the descents."""
    from fenics_fibers.cli import build_parser
    from fenics_fibers.cli.options import flag, solver_from_args
    from fenics_fibers.solver.options import SOLVER_OPTIONS

    stretch = build_parser()._subparsers._group_actions[0].choices["stretch"]
    flags = {s for a in stretch._actions for s in a.option_strings}
    assert {flag(k) for k in SOLVER_OPTIONS} <= flags
    args = build_parser().parse_args(["stretch", "n.msh", "--out", "o", "--grow", "2", "--max-rotation-step", "0.3",
                                      "--no-check-stability", "--descent", "qn", "--max-step", "none"])
    newton, cont, descent = solver_from_args(args)
    assert (cont.grow, cont.check_stability, cont.max_step) == (2.0, False, None)
    assert newton.max_rotation_step == descent.max_rotation_step == 0.3 and descent.method == "qn"
    default = solver_from_args(build_parser().parse_args(["stretch", "n.msh", "--out", "o"]))
    assert default[0].rtol == 1e-10 and default[2].max_rotation_step == 0.5  # flags not given: library defaults


def test_bad_solver_flag_names_the_flag(capsys):
    from fenics_fibers.cli import main

    code = main(["stretch", "n.msh", "--out", "o", "--line-search", "cp"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--line-search = 'cp'" in err[0] and "critical-point" in err[0]


def test_every_command_has_a_description_and_examples():
    from fenics_fibers.cli import build_parser

    commands = build_parser()._subparsers._group_actions[0].choices
    for name, p in commands.items():
        assert p.description, name
        text = p.format_help()
        assert "examples:\n  " in text and f"fenics-fibers {name}" in text.split("examples:")[1], name


def test_plot_formats(tmp_path):
    """plot --format writes each figure in each format (PDF and SVG read back as such) and
    refuses an unknown format with one line."""
    from fenics_fibers.cli import main
    from fenics_fibers.scenes.tensile import GLOBAL_COLUMNS

    rows = [{c: (0.1 * i if c in ("strain",) else 1.0 + i) for c in GLOBAL_COLUMNS} for i in range(3)]
    with open(tmp_path / "global.csv", "w") as fh:
        fh.write(",".join(GLOBAL_COLUMNS) + "\n" + "\n".join(",".join(str(r[c]) for c in GLOBAL_COLUMNS)
                                                        for r in rows) + "\n")
    assert main(["plot", str(tmp_path), "--format", "pdf,svg"]) == 0
    assert (tmp_path / "stress.pdf").read_bytes()[:5] == b"%PDF-"
    assert b"<svg" in (tmp_path / "energies.svg").read_bytes()[:1000]
    assert not (tmp_path / "stress.png").exists()
    assert main(["plot", str(tmp_path), "--format", "jpg"]) == 2
