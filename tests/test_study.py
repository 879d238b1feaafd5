"""Study files: checked keys; the grid of runs; a tiny study end to end with its tables."""

from __future__ import annotations

import json

import pytest

from fenics_fibers.errors import SceneError
from fenics_fibers.io.results import read_csv
from fenics_fibers.scenes.study import Study, parse_study, run_study


@pytest.mark.parametrize("data,needle", [
    ({"study": {"zz": [3.7]}}, "study.zz"),
    ({"study": {"z": "3.7"}}, "study.z"),
    ({"study": {"z": [3.7, -1]}}, "study.z"),
    ({"study": {"diameter": []}}, "study.diameter"),
    ({"study": {"seeds": [1.5]}}, "study.seeds"),
    ({"study": {"probes": [1, 2, 3]}}, "study.probes"),
    ({"study": {"preset": "huge"}}, "study.preset"),
    ({"study": {"max_strain": 9.0}}, "study.max_strain"),
    ({"study": {"checkpoint_every": -1}}, "study.checkpoint_every"),
    ({"study": {"checkpoint_every": "10 min"}}, "study.checkpoint_every"),
    ({"solver": {"descent": "newton"}}, "solver.descent"),
    ({"solver": {"descent_iterations": 0}}, "solver.descent_iterations"),
    ({"solver": {"descent_iterations": 1.5}}, "solver.descent_iterations"),
    ({"solver": {"handover": "tao"}}, "solver.handover"),
    ({"solver": {"rescue": "yes"}}, "solver.rescue"),
    ({"solver": {"rescue": -1.0}}, "solver.rescue"),
    ({"solver": {"predictor": "quadratic"}}, "solver.predictor"),
    ({"solver": {"handover_iterations": -3}}, "solver.handover_iterations"),
    ({"solver": {"shift_memory": 1}}, "solver.shift_memory"),
    ({"network": {"cells": 2.5}}, "network.cells"),
    ({"solver": {"rtoll": 1e-9}}, "solver.rtoll"),
    ({"studies": {}}, "studies"),
    ({"study": {"grips": "glued"}}, "study.grips"),
    ({"study": {"held_rotations": "all"}}, "study.held_rotations"),
])
def test_bad_study_files_name_the_key(data, needle):
    with pytest.raises(SceneError) as info:
        parse_study(data, "s.toml")
    assert needle in str(info.value) and "s.toml" in str(info.value)


def test_checkpoint_interval_is_read():
    assert parse_study({"study": {"checkpoint_every": 60}}).checkpoint_every == 60
    assert parse_study({}).checkpoint_every == 600.0


def test_descent_keys_reach_the_runs(tmp_path):
    study = parse_study({"study": {"preset": "tiny", "z": [3.7], "diameter": [0.2], "seeds": [1], "probes": [2],
                                   "max_strain": 0.05, "record_every": 0.05, "fields": False},
                         "solver": {"descent": "lm", "descent_iterations": 123, "shift_memory": True}})
    assert [s["status"] for s in run_study(study, tmp_path, quiet=True)] == ["complete"]
    meta = json.loads((tmp_path / "runs" / "z3.7_d0.2_s1" / "meta.json").read_text())
    assert meta["options"]["descent"]["method"] == "lm" and meta["options"]["descent"]["max_iterations"] == 123
    assert meta["options"]["descent"]["shift_memory"] is True
    assert meta["options"]["grips"] == "sliding" and len(meta["pins"]) == 2


def test_grips_reach_the_runs(tmp_path):
    study = parse_study({"study": {"preset": "tiny", "z": [3.7], "diameter": [0.2], "seeds": [1], "probes": [0],
                                   "max_strain": 0.05, "record_every": 0.05, "fields": False, "grips": "clamped"}})
    assert [s["status"] for s in run_study(study, tmp_path, quiet=True)] == ["complete"]
    meta = json.loads((tmp_path / "runs" / "z3.7_d0.2_s1" / "meta.json").read_text())
    assert meta["options"]["grips"] == "clamped" and meta["pins"] == []


def test_grid_order_and_names():
    s = parse_study({"study": {"z": [3.7, 5.0], "diameter": [0.1, 0.3], "seeds": [1, 2], "probes": [14, 10]}})
    runs = s.runs()
    assert len(runs) == 8
    assert runs[0].name == "z3.7_d0.1_s1" and runs[-1].name == "z5_d0.3_s2"
    assert {r.probes for r in runs if r.z == 5.0} == {10}


def test_tiny_study_end_to_end(tmp_path):
    study = Study(preset="tiny", z=[3.7], diameter=[0.2, 0.3], seeds=[1], probes=[2], max_strain=0.1,
                  record_every=0.05, fields=False)
    status = run_study(study, tmp_path, quiet=True)
    assert [s["status"] for s in status] == ["complete", "complete"]
    g = read_csv(tmp_path / "summary" / "global.csv")
    assert {r["run"] for r in g} == {"z3.7_d0.2_s1", "z3.7_d0.3_s1"}
    per_run = read_csv(tmp_path / "runs" / "z3.7_d0.3_s1" / "global.csv")
    assert [r["stress_MPa"] for r in g if r["run"] == "z3.7_d0.3_s1"] == [r["stress_MPa"] for r in per_run]
    # the global stiffening table is K / K(0) of each run
    gs = {(r["diameter_um"], r["strain"]): float(r["mean"]) for r in read_csv(tmp_path / "summary" /
                                                                               "global_stiffening.csv")}
    k0 = float(per_run[0]["modulus_MPa"])
    assert gs[("0.3", "0.1")] == pytest.approx(float(per_run[-1]["modulus_MPa"]) / k0)
    # starting again skips the completed runs
    again = run_study(study, tmp_path, quiet=True)
    assert all("skipped" in s["status"] for s in again)


def test_report_only_tables_the_completed_runs_and_runs_nothing(tmp_path, capsys):
    from fenics_fibers.cli import main

    grid = ('[study]\npreset = "tiny"\nz = [3.7]\ndiameter = [{d}]\nseeds = [1]\nprobes = [2]\n'
            'max_strain = 0.05\nrecord_every = 0.05\nfields = false\n')
    part, full = tmp_path / "part.toml", tmp_path / "full.toml"
    part.write_text(grid.format(d="0.2"))
    full.write_text(grid.format(d="0.2, 0.3"))
    out = tmp_path / "out"
    assert main(["study", str(part), "--out", str(out), "--quiet", "--no-figures"]) == 0
    capsys.readouterr()
    assert main(["study", str(full), "--out", str(out), "--report-only", "--no-figures"]) == 0
    text = capsys.readouterr().err  # the status lines (stderr)
    assert "z3.7_d0.3_s1: not complete" in text and "z3.7_d0.2_s1: complete" in text
    assert not (out / "runs" / "z3.7_d0.3_s1").exists()  # nothing was run
    assert {r["run"] for r in read_csv(out / "summary" / "global.csv")} == {"z3.7_d0.2_s1"}
    # a folder without runs is an input error, not an empty report
    assert main(["study", str(full), "--out", str(tmp_path / "empty"), "--report-only"]) == 2


@pytest.mark.parametrize("n_runs,size,expected", [
    (12, 2, [(2, 0), (2, 1)]),            # more runs than ranks: one rank per run
    (1, 2, [(1, 0), (1, 0)]),             # one run left: both ranks solve it
    (2, 3, [(2, 0), (2, 1), (2, 0)]),     # groups of 2 and 1 ranks
    (0, 2, [(1, 0), (1, 0)]),             # nothing to do: one (idle) group
])
def test_rank_groups(n_runs, size, expected):
    from fenics_fibers.scenes.study import rank_groups

    assert [rank_groups(n_runs, size, r) for r in range(size)] == expected


def _group_study(comm, tmp_path_factory, diameters):
    from fenics_fibers._mpi import MPI

    study = Study(preset="tiny", z=[3.7], diameter=diameters, seeds=[1], probes=[2], max_strain=0.1,
                  record_every=0.05, fields=False)
    root = comm.bcast(str(tmp_path_factory.mktemp("groups")) if comm.rank == 0 else None)
    status = run_study(study, root + "/par", comm=comm, quiet=True)
    serial = run_study(study, root + f"/ser{comm.rank}", comm=MPI.COMM_SELF, quiet=True)
    return study, root, status, serial


def _same_tables(a, b):
    for name in ("global.csv", "probe_summary.csv"):
        ra, rb = read_csv(f"{a}/{name}"), read_csv(f"{b}/{name}")
        assert len(ra) == len(rb) > 0
        for x, y in zip(ra, rb):
            for key in x:
                if key == "wall_time_s":
                    continue
                try:
                    u, v = float(x[key]), float(y[key])
                except ValueError:  # a flag or a name
                    assert x[key] == y[key], (name, key)
                else:
                    assert u == pytest.approx(v, rel=1e-8, abs=1e-14, nan_ok=True), (name, key)


@pytest.mark.mpi(min_size=2)
def test_one_run_on_two_ranks_solves_it_in_parallel(tmp_path_factory):
    """Fewer runs than ranks: the run is solved on both ranks, and its tables equal the serial run's."""
    from fenics_fibers._mpi import MPI

    comm = MPI.COMM_WORLD
    study, root, status, serial = _group_study(comm, tmp_path_factory, [0.3])
    comm.Barrier()
    # started again with nothing left to do: the run is reported once, as skipped
    again = run_study(study, root + "/par", comm=comm, quiet=True)
    if comm.rank == 0:
        assert [s["status"] for s in again] == ["complete (skipped)"]
        assert [s["status"] for s in status] == ["complete"]
        meta = json.loads(open(root + "/par/runs/z3.7_d0.3_s1/meta.json").read())
        assert meta["status"] == "complete" and meta["ranks"] == comm.size
        _same_tables(root + "/par/runs/z3.7_d0.3_s1", root + "/ser0/runs/z3.7_d0.3_s1")
    else:
        assert status == []  # the group's first rank reports the run


@pytest.mark.mpi(min_size=3)
def test_study_groups_three_ranks(tmp_path_factory):
    """Two runs on three ranks: groups of 2 and 1 ranks; both runs equal the serial ones."""
    from fenics_fibers._mpi import MPI

    comm = MPI.COMM_WORLD
    if comm.size != 3:
        pytest.skip("written for exactly 3 ranks")
    _, root, status, serial = _group_study(comm, tmp_path_factory, [0.2, 0.3])
    comm.Barrier()
    if comm.rank == 0:
        assert sorted(s["run"] for s in status) == ["z3.7_d0.2_s1", "z3.7_d0.3_s1"]
        assert all(s["status"] == "complete" for s in status)
        ranks = {d: json.loads(open(f"{root}/par/runs/z3.7_d{d}_s1/meta.json").read())["ranks"]
                 for d in ("0.2", "0.3")}
        assert ranks == {"0.2": 2, "0.3": 1}
        for d in ("0.2", "0.3"):
            _same_tables(f"{root}/par/runs/z3.7_d{d}_s1", f"{root}/ser0/runs/z3.7_d{d}_s1")


@pytest.mark.parametrize("groups", [1, 2, 3, 5, 12])
def test_assign_runs_partitions_and_spreads_the_thin_fibers(groups):
    from fenics_fibers.scenes.study import assign_runs

    runs = Study().runs()  # the seed's grid: 12 runs, 4 of them with D = 100 nm
    parts = assign_runs(runs, groups)
    assert len(parts) == groups
    assert sorted(r.name for p in parts for r in p) == sorted(r.name for r in runs)  # each run once
    thin = [sum(r.diameter == 0.1 for r in p) for p in parts]
    assert max(thin) - min(thin) <= 1  # the four D 100 nm runs spread out
    assert max(thin) == -(-4 // groups)
    assert assign_runs(runs, groups) == parts  # deterministic (every rank computes the same)
    # the old round-robin (run i on group i mod groups) put all four on one group of 3
    if groups == 3:
        assert [sum(r.diameter == 0.1 for r in runs[c::3]) for c in range(3)] == [4, 0, 0]
