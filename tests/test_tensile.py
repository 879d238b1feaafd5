"""The tensile scene on a small network: energy = work, tangent modulus = finite
differences, probe methods agree at small amplitude, resume reproduces, 1 = 2 ranks."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from fenics_fibers._mpi import MPI
from fenics_fibers.io.results import read_csv
from fenics_fibers.network import LatticeParameters, generate_network
from fenics_fibers.scenes.probes import ProbeOptions, central_nodes
from fenics_fibers.scenes.tensile import TensileOptions, TensileTest, record_strains
from fenics_fibers.solver.continuation import ContinuationOptions


def small_network(cells=4, z=3.7, radius=0.15, seed=1):
    return generate_network(LatticeParameters(cells=cells, cell_size=5.0, z=z, jitter=2.0, seed=seed, radius=radius))


def test_record_strains():
    assert record_strains(0.63, 0.025)[-2:] == [0.625, 0.63]
    assert record_strains(0.1, 0.05) == [0.0, 0.05, 0.1]


def test_energy_equals_work_and_tangent_modulus(tmp_path):
    net = small_network()
    opts = TensileOptions(strains=[0.1, 0.2, 0.299, 0.3, 0.301], probes=ProbeOptions(count=0), fields=False,
                          continuation=ContinuationOptions(max_step=0.01))
    test = TensileTest(net, opts, comm=MPI.COMM_SELF)
    rows = test.run(tmp_path)
    by = {round(r["strain"], 6): r for r in rows}
    r = by[0.3]
    # no snap-through in this range, so the stored energy equals the work of the top reaction
    assert not test.continuation.snaps
    assert abs(r["U_total"] - r["work_uN_um"]) / r["U_total"] < 5e-3
    # differential modulus: tangent against a central difference with h = 1e-3
    fd = (by[0.301]["stress_MPa"] - by[0.299]["stress_MPa"]) / 0.002
    assert abs(r["modulus_MPa"] - fd) / abs(fd) < 2e-3
    # stress is force over the initial cross-section
    assert r["stress_MPa"] == pytest.approx(r["force_uN"] / (net.size[0] * net.size[2]))
    assert r["Us_over_Ub"] == pytest.approx(r["U_stretch"] / r["U_bend"])


def test_energy_parts_sum_to_form_energy():
    net = small_network(cells=3)
    test = TensileTest(net, TensileOptions(strains=[0.15], probes=ProbeOptions(count=0), fields=False),
                       comm=MPI.COMM_SELF)
    test.continuation.advance_to(0.15)
    e = test.system.energies()
    assert e["total"] == pytest.approx(test.system.total_energy(), rel=1e-12)
    el = test.system.element_energies()
    for k in ("stretch", "bending", "torsion", "shear"):
        assert el[k].sum() == pytest.approx(e[k], rel=1e-10)


def test_probe_methods_agree_at_small_amplitude(tmp_path):
    net = small_network()
    probes = ProbeOptions(count=3, methods=("tangent", "force", "displacement"), displacement=0.002,
                          force_amplitude=0.002, substeps=2)
    test = TensileTest(net, TensileOptions(strains=[0.2], probes=probes, fields=False), comm=MPI.COMM_SELF)
    test.run(tmp_path)
    rows = read_csv(tmp_path / "probes.csv")
    for strain in ("0.0", "0.2"):
        k = {}
        for r in rows:
            if r["strain"] == strain:
                k.setdefault((r["node"], r["direction"]), {})[r["method"]] = float(r["k_uN_per_um"])
        assert len(k) == 6
        for v in k.values():
            assert abs(v["force"] / v["tangent"] - 1) < 1e-2
            assert abs(v["displacement"] / v["tangent"] - 1) < 1e-2
    # fold change is relative to strain 0 of the same node, direction and method
    for r in rows:
        if r["strain"] == "0.0":
            assert float(r["fold_change"]) == 1.0
    # small finite probes are linear: no descent, the secant is the tangent, and the work of
    # the probe is the change of the elastic energy (the trapezoid rule is exact for a
    # linear response)
    tangent = {(r["strain"], r["node"], r["direction"]): float(r["k_uN_per_um"]) for r in rows
               if r["method"] == "tangent"}
    for r in rows:
        if r["method"] == "tangent":
            assert r["linear"] == "" and r["secant_to_tangent"] == ""
            continue
        kt = tangent[(r["strain"], r["node"], r["direction"])]
        assert float(r["k_tangent_uN_per_um"]) == pytest.approx(kt, rel=1e-12)
        assert float(r["secant_to_tangent"]) == pytest.approx(float(r["k_uN_per_um"]) / kt, rel=1e-12)
        assert int(r["linear"]) == 1 and int(r["probe_descents"]) == 0
        work = float(r["work_uN_um"])
        assert work > 0
        assert abs(float(r["energy_released_uN_um"])) < 1e-3 * work


def test_large_finite_probes_are_flagged_and_left_out_of_the_summaries(tmp_path):
    """A 3 um push on a 4-cell network at 20 % strain leaves the linear range: those rows
    carry linear = 0 and the summary counts them out; the tangent rows stay."""
    from fenics_fibers.analysis.curves import probe_summary

    net = small_network()
    probes = ProbeOptions(count=3, methods=("tangent", "displacement"), displacement=3.0, substeps=6)
    test = TensileTest(net, TensileOptions(strains=[0.2], probes=probes, fields=False), comm=MPI.COMM_SELF)
    test.run(tmp_path)
    rows = read_csv(tmp_path / "probes.csv")
    finite = [r for r in rows if r["method"] == "displacement"]
    flagged = [r for r in finite if r["linear"] == "0"]
    assert flagged, [(r["secant_to_tangent"], r["probe_descents"]) for r in finite]
    for r in flagged:
        assert (int(r["probe_descents"]) > 0 or abs(float(r["secant_to_tangent"]) - 1) > 0.1
                or abs(float(r["energy_released_uN_um"])) > 0.1 * float(r["work_uN_um"]))
    for r in finite:
        if r["linear"] == "1":
            assert int(r["probe_descents"]) == 0 and abs(float(r["secant_to_tangent"]) - 1) <= 0.1
    summ = probe_summary(rows)
    for q in summ:
        if q["method"] == "displacement" and q["quantity"].startswith("fold_change_"):
            d = q["quantity"][-1]
            at = [r for r in finite if float(r["strain"]) == q["strain"] and r["direction"] == d]
            assert q["excluded"] == sum(r["linear"] == "0" for r in at)
            assert q["n"] + q["excluded"] == len(at)
        if q["method"] == "tangent":
            assert q["excluded"] == 0


def test_probes_do_not_change_the_stored_state(tmp_path):
    net = small_network(cells=3)
    a = TensileTest(net, TensileOptions(strains=[0.1, 0.2], probes=ProbeOptions(count=2, methods=(
        "tangent", "force", "displacement")), fields=False), comm=MPI.COMM_SELF).run(tmp_path / "a")
    b = TensileTest(net, TensileOptions(strains=[0.1, 0.2], probes=ProbeOptions(count=0), fields=False),
                    comm=MPI.COMM_SELF).run(tmp_path / "b")
    for ra, rb in zip(a, b):
        assert ra["force_uN"] == pytest.approx(rb["force_uN"], rel=1e-12, abs=1e-300)
        assert ra["U_total"] == pytest.approx(rb["U_total"], rel=1e-12, abs=1e-300)


def test_central_probe_nodes_are_interior_crosslinks():
    net = small_network(cells=5)
    nodes = central_nodes(net, 14)
    assert len(set(nodes.tolist())) == 14
    assert np.all(net.node_fiber_degree[nodes] >= 3)
    assert not set(nodes.tolist()) & set(net.boundary_nodes.tolist())
    d = np.linalg.norm(net.nodes[nodes] - net.box.mean(axis=0), axis=1)
    others = np.setdiff1d(np.nonzero(net.node_fiber_degree >= 3)[0], net.boundary_nodes)
    others = np.setdiff1d(others, nodes)
    assert d.max() <= np.linalg.norm(net.nodes[others] - net.box.mean(axis=0), axis=1).min()


class _Interrupt(Exception):
    pass


def test_resume_after_interruption_reproduces(tmp_path):
    net = small_network()
    opts = TensileOptions(strains=[0.05, 0.1, 0.15, 0.2], probes=ProbeOptions(count=2), fields=True)
    ref = TensileTest(net, opts, comm=MPI.COMM_SELF).run(tmp_path / "ref")
    calls = {"n": 0}

    def stop(lam, counters):
        calls["n"] += 1
        if calls["n"] == 7:  # in the middle of a record interval
            raise _Interrupt

    with pytest.raises(_Interrupt):
        TensileTest(net, opts, comm=MPI.COMM_SELF).run(tmp_path / "run", progress=stop)
    done = read_csv(tmp_path / "run" / "global.csv")
    assert 0 < len(done) < len(ref)
    rows = TensileTest(net, opts, comm=MPI.COMM_SELF).run(tmp_path / "run", resume=True)
    assert len(rows) == len(ref)
    for a, b in zip(rows, ref):
        for key in ("stress_MPa", "modulus_MPa", "U_total", "work_uN_um", "nop"):
            assert a[key] == pytest.approx(b[key], rel=1e-10, abs=1e-300)
    pa, pb = read_csv(tmp_path / "run" / "probes.csv"), read_csv(tmp_path / "ref" / "probes.csv")
    assert [float(r["k_uN_per_um"]) for r in pa] == pytest.approx([float(r["k_uN_per_um"]) for r in pb], rel=1e-10)
    meta = json.loads((tmp_path / "run" / "meta.json").read_text())
    assert meta["status"] == "complete"
    # the step log holds the path once: the attempts the interruption lost are not kept

    def path(folder):
        log = [json.loads(line) for line in (folder / "steps.jsonl").read_text().splitlines()]
        return [(r["method"], r["converged"]) for r in log], [(r["lam_from"], r["lam_to"]) for r in log]

    (methods, lams), (ref_methods, ref_lams) = path(tmp_path / "run"), path(tmp_path / "ref")
    assert methods == ref_methods
    assert np.allclose(lams, ref_lams, rtol=1e-12, atol=0)


def test_resume_between_records_reproduces(tmp_path):
    """With ``checkpoint_every`` a run killed inside a record interval resumes from the state
    of its last accepted step, not from the last record, and ends as the uninterrupted run."""
    net = small_network()
    opts = TensileOptions(strains=[0.05, 0.1, 0.15, 0.2], probes=ProbeOptions(count=2), fields=False,
                          continuation=ContinuationOptions(max_step=0.02))  # several steps per record
    ref = TensileTest(net, opts, comm=MPI.COMM_SELF).run(tmp_path / "ref")
    seen = []
    records = [0.0] + opts.strains

    def stop(lam, counters):
        seen.append(lam)
        if len(seen) >= 5 and min(abs(lam - r) for r in records) > 1e-9:  # inside an interval
            raise _Interrupt

    with pytest.raises(_Interrupt):
        TensileTest(net, opts, comm=MPI.COMM_SELF).run(tmp_path / "run", progress=stop, checkpoint_every=0.0)
    meta = json.loads(str(np.load(tmp_path / "run" / "checkpoint.npz")["meta"]))
    done = [r["strain"] for r in meta["rows"]]
    # the checkpoint is the state of the last accepted step, between two records
    assert meta["partial"] is not None and meta["partial"]["lam"] == pytest.approx(seen[-1], abs=1e-15)
    assert len(done) < len(records) and done[-1] < seen[-1] < records[len(done)]
    assert meta["log_lines"] == len((tmp_path / "run" / "steps.jsonl").read_text().splitlines())
    resumed = []
    rows = TensileTest(net, opts, comm=MPI.COMM_SELF).run(
        tmp_path / "run", resume=True, checkpoint_every=0.0, progress=lambda lam, c: resumed.append(lam))
    assert resumed[0] > seen[-1]  # it went on from there: no step before the checkpoint is redone
    assert len(rows) == len(ref)
    for a, b in zip(rows, ref):
        for key in ("stress_MPa", "modulus_MPa", "U_total", "work_uN_um", "nop"):
            assert a[key] == pytest.approx(b[key], rel=1e-10, abs=1e-300)
        for key in ("steps", "newton_iterations", "factorizations", "fallbacks"):
            assert a[key] == b[key]
    pa, pb = read_csv(tmp_path / "run" / "probes.csv"), read_csv(tmp_path / "ref" / "probes.csv")
    assert [float(r["k_uN_per_um"]) for r in pa] == pytest.approx([float(r["k_uN_per_um"]) for r in pb], rel=1e-10)
    log = [json.loads(line) for line in (tmp_path / "run" / "steps.jsonl").read_text().splitlines()]
    ref_log = [json.loads(line) for line in (tmp_path / "ref" / "steps.jsonl").read_text().splitlines()]
    assert [(r["method"], r["converged"]) for r in log] == [(r["method"], r["converged"]) for r in ref_log]
    assert np.allclose([r["lam_to"] for r in log], [r["lam_to"] for r in ref_log], rtol=1e-12, atol=0)


def test_resume_refuses_other_options(tmp_path):
    from fenics_fibers.errors import InputError

    net = small_network(cells=3)
    TensileTest(net, TensileOptions(strains=[0.05], probes=ProbeOptions(count=0), fields=False),
                comm=MPI.COMM_SELF).run(tmp_path)
    with pytest.raises(InputError, match="another network or other options"):
        TensileTest(net, TensileOptions(strains=[0.05], E=5.0, probes=ProbeOptions(count=0), fields=False),
                    comm=MPI.COMM_SELF).run(tmp_path, resume=True)


def test_resume_with_another_descent_method(tmp_path):
    """The descent is solver strategy, like the Newton and continuation options: a run may go
    on with another one (here also to a larger strain), and meta.json says which was used."""
    from fenics_fibers.solver.minimize import DescentOptions

    net = small_network(cells=3)
    base = dict(record_every=0.05, probes=ProbeOptions(count=0), fields=False)
    TensileTest(net, TensileOptions(max_strain=0.05, **base), comm=MPI.COMM_SELF).run(tmp_path)
    rows = TensileTest(net, TensileOptions(max_strain=0.1, descent=DescentOptions(method="qn", max_iterations=50),
                                           **base), comm=MPI.COMM_SELF).run(tmp_path, resume=True)
    assert [r["strain"] for r in rows] == pytest.approx([0.0, 0.05, 0.1])
    used = json.loads((tmp_path / "meta.json").read_text())["options"]["descent"]
    assert used["method"] == "qn" and used["max_iterations"] == 50


def _read_all(folder):
    return {name: (folder / name).read_text() for name in ("global.csv", "probes.csv")}


def test_sigkill_and_resume_cli(tmp_path):
    """Kill `fenics-fibers stretch` with SIGKILL at three different moments; --resume completes it."""
    net = tmp_path / "net.msh"
    env = {**os.environ, "MPLBACKEND": "Agg"}
    cli = [sys.executable, "-m", "fenics_fibers.cli"]
    subprocess.run(cli + ["network", "--preset", "tiny", "--seed", "4", "-o", str(net)], check=True, env=env)
    args = ["stretch", str(net), "--max-strain", "0.2", "--record-every", "0.025", "--probes", "2",
            "--no-progress", "--no-fields"]
    subprocess.run(cli + args + ["--out", str(tmp_path / "ref")], check=True, env=env, capture_output=True)
    ref = _read_all(tmp_path / "ref")
    for k, delay in enumerate((1.5, 3.0, 4.5)):
        out = tmp_path / f"run{k}"
        # the third run also checkpoints after every accepted step (a kill may hit one of those)
        extra = ["--checkpoint-every", "0"] if k == 2 else []
        proc = subprocess.Popen(cli + args + extra + ["--out", str(out)], env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        # no half-written result file: every CSV parses and has whole rows
        if (out / "global.csv").exists():
            rows = read_csv(out / "global.csv")
            assert all(len(r) == len(rows[0]) for r in rows)
        res = subprocess.run(cli + args + extra + ["--out", str(out), "--resume"] if (out / "checkpoint.npz").exists()
                             else cli + args + extra + ["--out", str(out)], env=env, capture_output=True, text=True)
        assert res.returncode == 0, res.stderr
        got = _read_all(out)
        for name in got:
            a, b = read_csv(out / name), read_csv(tmp_path / "ref" / name)
            assert len(a) == len(b)
            for ra, rb in zip(a, b):
                for key in ra:
                    if key in ("wall_time_s",):
                        continue
                    try:
                        va, vb = float(ra[key]), float(rb[key])
                    except ValueError:
                        assert ra[key] == rb[key]
                        continue
                    assert va == pytest.approx(vb, rel=1e-9, abs=1e-300, nan_ok=True), (name, key)
    assert ref


@pytest.mark.mpi(min_size=2)
def test_resume_between_records_two_ranks(tmp_path_factory):
    """A checkpoint between records written and resumed on 2 ranks ends as the serial run."""
    comm = MPI.COMM_WORLD
    net = small_network()
    opts = TensileOptions(strains=[0.05, 0.1], probes=ProbeOptions(count=2), fields=False,
                          continuation=ContinuationOptions(max_step=0.02))
    folder = comm.bcast(str(tmp_path_factory.mktemp("mid")) if comm.rank == 0 else None)
    ser = TensileTest(net, opts, comm=MPI.COMM_SELF).run(folder + f"/s{comm.rank}")
    seen = []

    def stop(lam, counters):
        seen.append(lam)
        if len(seen) >= 3 and min(abs(lam - r) for r in (0.0, 0.05, 0.1)) > 1e-9:
            raise _Interrupt

    with pytest.raises(_Interrupt):
        TensileTest(net, opts, comm=comm).run(folder + "/p", progress=stop, checkpoint_every=0.0)
    comm.Barrier()  # rank 0 writes the checkpoint; the others may leave the run first
    meta = json.loads(str(np.load(folder + "/p/checkpoint.npz")["meta"]))
    assert meta["partial"]["lam"] == pytest.approx(seen[-1], abs=1e-15)
    par = TensileTest(net, opts, comm=comm).run(folder + "/p", resume=True, checkpoint_every=0.0)
    assert len(par) == len(ser)
    for a, b in zip(par, ser):
        for key in ("stress_MPa", "modulus_MPa", "U_total", "nop"):
            assert a[key] == pytest.approx(b[key], rel=1e-8, abs=1e-300, nan_ok=True)
        assert a["steps"] == b["steps"]


@pytest.mark.mpi(min_size=2)
def test_tensile_two_ranks_equals_serial(tmp_path_factory):
    comm = MPI.COMM_WORLD
    net = small_network()
    opts = TensileOptions(strains=[0.1, 0.2], probes=ProbeOptions(count=3), fields=False)
    folder = comm.bcast(str(tmp_path_factory.mktemp("par")) if comm.rank == 0 else None)
    par = TensileTest(net, opts, comm=comm).run(folder + "/p")
    ser = TensileTest(net, opts, comm=MPI.COMM_SELF).run(folder + f"/s{comm.rank}")
    for a, b in zip(par, ser):
        for key in ("stress_MPa", "modulus_MPa", "U_total", "U_bend", "nop", "poisson"):
            assert a[key] == pytest.approx(b[key], rel=1e-8, abs=1e-300, nan_ok=True)
    comm.Barrier()
    if comm.rank == 0:
        pp = read_csv(folder + "/p/probes.csv")
        ps = read_csv(folder + "/s0/probes.csv")
        assert [float(r["k_uN_per_um"]) for r in pp] == pytest.approx([float(r["k_uN_per_um"]) for r in ps], rel=1e-8)
        # the output files do not depend on the number of ranks (numbers equal to 1e-8)
        for name in ("global.csv", "probes.csv", "probe_summary.csv"):
            a, b = read_csv(folder + "/p/" + name), read_csv(folder + "/s0/" + name)
            assert len(a) == len(b) and a[0].keys() == b[0].keys()
            for ra, rb in zip(a, b):
                for key in ra:
                    if key in ("wall_time_s",):
                        continue
                    try:
                        assert float(ra[key]) == pytest.approx(float(rb[key]), rel=1e-8, abs=1e-14, nan_ok=True)
                    except ValueError:
                        assert ra[key] == rb[key]


def test_resume_extends_a_finished_run_to_a_larger_strain(tmp_path):
    net = small_network(cells=3)
    base = dict(record_every=0.05, probes=ProbeOptions(count=0), fields=False)
    short = TensileTest(net, TensileOptions(max_strain=0.1, **base), comm=MPI.COMM_SELF).run(tmp_path / "a")
    longer = TensileTest(net, TensileOptions(max_strain=0.15, **base), comm=MPI.COMM_SELF).run(tmp_path / "a",
                                                                                              resume=True)
    ref = TensileTest(net, TensileOptions(max_strain=0.15, **base), comm=MPI.COMM_SELF).run(tmp_path / "b")
    assert len(short) == 3 and len(longer) == len(ref) == 4
    for a, b in zip(longer, ref):
        assert a["stress_MPa"] == pytest.approx(b["stress_MPa"], rel=1e-10, abs=1e-300)


def test_resume_extends_an_unfinished_run_from_an_old_checkpoint(tmp_path):
    """A checkpoint without the schedule-free fingerprint (older versions), killed mid-run,
    resumes with a larger maximum strain: the run's own maximum strain comes from meta.json."""

    class Kill(Exception):
        pass

    def kill(lam, counters):
        if lam > 0.06:
            raise Kill

    net = small_network(cells=3)
    base = dict(record_every=0.05, probes=ProbeOptions(count=0), fields=False)
    with pytest.raises(Kill):
        TensileTest(net, TensileOptions(max_strain=0.1, **base), comm=MPI.COMM_SELF).run(tmp_path / "a",
                                                                                         progress=kill)
    ckpt = tmp_path / "a" / "checkpoint.npz"
    data = dict(np.load(ckpt))
    meta = json.loads(str(data["meta"]))
    assert [r["strain"] for r in meta["rows"]] == pytest.approx([0.0, 0.05])
    del meta["fingerprint2"]
    data["meta"] = np.array(json.dumps(meta))
    np.savez(ckpt, **data)
    longer = TensileTest(net, TensileOptions(max_strain=0.15, **base), comm=MPI.COMM_SELF).run(tmp_path / "a",
                                                                                              resume=True)
    ref = TensileTest(net, TensileOptions(max_strain=0.15, **base), comm=MPI.COMM_SELF).run(tmp_path / "b")
    assert len(longer) == len(ref) == 4
    for a, b in zip(longer, ref):
        assert a["stress_MPa"] == pytest.approx(b["stress_MPa"], rel=1e-8, abs=1e-300)
    # another network's old checkpoint is still refused
    from fenics_fibers.errors import InputError

    with pytest.raises(InputError, match="another network"):
        TensileTest(small_network(cells=3, seed=99), TensileOptions(max_strain=0.2, **base),
                    comm=MPI.COMM_SELF).run(tmp_path / "a", resume=True)


def test_resume_accepts_other_solver_settings_but_not_other_physics(tmp_path):
    from fenics_fibers.errors import InputError
    from fenics_fibers.solver.newton import NewtonOptions

    net = small_network(cells=3)
    base = dict(record_every=0.05, probes=ProbeOptions(count=0), fields=False)
    TensileTest(net, TensileOptions(max_strain=0.05, **base), comm=MPI.COMM_SELF).run(tmp_path / "a")
    other_solver = TensileOptions(max_strain=0.1, newton=NewtonOptions(max_rotation_step=0.3),
                                  continuation=ContinuationOptions(initial_step=0.02), **base)
    rows = TensileTest(net, other_solver, comm=MPI.COMM_SELF).run(tmp_path / "a", resume=True)
    assert [r["strain"] for r in rows] == pytest.approx([0.0, 0.05, 0.1])
    with pytest.raises(InputError, match="another network or other options"):
        TensileTest(net, TensileOptions(max_strain=0.15, nu=0.4, **base), comm=MPI.COMM_SELF).run(tmp_path / "a",
                                                                                                resume=True)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_resume_trims_the_step_log_to_the_checkpoint(tmp_path, sign):
    """Attempts after the checkpoint's record and a line torn by a kill are dropped, in
    tension and in compression."""
    from fenics_fibers.scenes.runner import _trim_step_log

    log = tmp_path / "steps.jsonl"
    entries = [(0.0, 0.05), (0.05, 0.1), (0.1, 0.1), (0.1, 0.125)]
    text = "".join(json.dumps({"step": i, "lam_from": sign * a, "lam_to": sign * b}) + "\n"
                   for i, (a, b) in enumerate(entries))
    log.write_text(text + '{"step": 4, "lam_from": 0.1')
    _trim_step_log(log, sign * 0.1)
    kept = [json.loads(line) for line in log.read_text().splitlines()]
    assert [r["step"] for r in kept] == [0, 1, 2]
    assert log.read_text().endswith("\n")


def test_grips_hold_the_faces_and_stiffen_the_test():
    """``sliding`` leaves the faces free in their planes, ``fixed-base`` holds the bottom
    face's translations, ``clamped`` also the top face's across the axis; each added
    constraint can only raise the energy at a given stretch (a minimum over fewer states)."""
    net = small_network(cells=3)
    bottom, top = net.groups["bottom"], net.groups["top"]
    lateral = [0, 2]
    energy, force = {}, {}
    for grips in ("sliding", "fixed-base", "clamped"):
        test = TensileTest(net, TensileOptions(grips=grips, strains=[0.05], probes=ProbeOptions(count=0),
                                               fields=False), comm=MPI.COMM_SELF)
        test.continuation.advance_to(0.05)
        u = test.system.nodal_values()[:, :3]
        assert np.allclose(u[top, 1], 0.05 * test.L, rtol=0, atol=1e-12)
        assert np.allclose(u[bottom, 1], 0.0, rtol=0, atol=1e-14)
        base_lateral = np.abs(u[np.ix_(bottom, lateral)]).max()
        top_lateral = np.abs(u[np.ix_(top, lateral)]).max()
        if grips == "sliding":
            assert base_lateral > 1e-3 and top_lateral > 1e-3   # the faces contract
        elif grips == "fixed-base":
            assert base_lateral == 0.0 and top_lateral > 1e-3
        else:
            assert base_lateral == 0.0 and top_lateral == 0.0
        energy[grips] = test.system.total_energy()
        force[grips] = test.axial_force()
    assert energy["sliding"] < energy["fixed-base"] < energy["clamped"]
    assert force["sliding"] < force["fixed-base"] < force["clamped"]
    # holding the face nodes' rotations as well: zero rotations there, more energy still
    test = TensileTest(net, TensileOptions(grips="clamped", held_rotations="both", strains=[0.05],
                                           probes=ProbeOptions(count=2), fields=False), comm=MPI.COMM_SELF)
    test.continuation.advance_to(0.05)
    theta = test.system.nodal_values()[:, 3:]
    faces = np.concatenate([bottom, top])
    assert np.abs(theta[faces]).max() == 0.0
    inner = np.setdiff1d(np.arange(net.num_nodes), faces)
    assert np.abs(theta[inner]).max() > 1e-4
    assert test.system.total_energy() > energy["clamped"]
    # and a probe keeps them held
    held = {(c.group, tuple(c.components)) for c in test.probes.constraints}
    assert {("bottom", ("rx", "ry", "rz")), ("top", ("rx", "ry", "rz"))} <= held


def test_grips_are_physics_for_a_resume_and_checked(tmp_path):
    from fenics_fibers.errors import InputError

    net = small_network(cells=3)
    base = dict(strains=[0.05], probes=ProbeOptions(count=0), fields=False)
    TensileTest(net, TensileOptions(grips="clamped", **base), comm=MPI.COMM_SELF).run(tmp_path / "a")
    with pytest.raises(InputError, match="another network or other options"):
        TensileTest(net, TensileOptions(**base), comm=MPI.COMM_SELF).run(tmp_path / "a", resume=True)
    # the default keeps the fingerprint that checkpoints written before grips existed carry
    import hashlib

    t = TensileTest(net, TensileOptions(**base), comm=MPI.COMM_SELF)
    old = t.options.as_dict()
    del old["grips"], old["held_rotations"], old["descent"], old["rotation_interpolation"]
    del old["probes"]["linearity_tolerance"]
    data = json.dumps({"options": old, "nodes": net.num_nodes, "elements": net.num_elements,
                       "coords": hashlib.sha256(net.nodes.tobytes()).hexdigest()}, sort_keys=True)
    assert t._fingerprint() == hashlib.sha256(data.encode()).hexdigest()[:16]
    with pytest.raises(InputError, match="grips"):
        TensileTest(net, TensileOptions(grips="glued", **base), comm=MPI.COMM_SELF)
    with pytest.raises(InputError, match="held_rotations"):
        TensileTest(net, TensileOptions(held_rotations="top", **base), comm=MPI.COMM_SELF)


def test_boundary_sensitivity_table(tmp_path, capsys):
    """benchmarks/boundary_sensitivity.py tables finished runs and refuses unfinished ones."""
    from conftest import load_benchmark

    bs = load_benchmark("boundary_sensitivity")
    net = small_network(cells=3)
    for grips in ("sliding", "clamped"):
        TensileTest(net, TensileOptions(grips=grips, strains=[0.05, 0.1], probes=ProbeOptions(count=0), fields=False),
                    comm=MPI.COMM_SELF).run(tmp_path / grips)
    out = tmp_path / "t" / "table"
    assert bs.main([str(tmp_path / "sliding"), str(tmp_path / "clamped"), "--out", str(out)]) == 0
    rows = {r["grips"]: r for r in read_csv(out.with_suffix(".csv"))}
    assert set(rows) == {"sliding", "clamped"}
    ks = {g: float(r["K0_Pa"]) for g, r in rows.items()}
    assert ks["clamped"] > ks["sliding"] > 0
    assert out.with_suffix(".png").stat().st_size > 0 and "| clamped |" in out.with_suffix(".md").read_text()
    meta = tmp_path / "sliding" / "meta.json"
    m = json.loads(meta.read_text())
    m["status"] = "running"
    meta.write_text(json.dumps(m))
    assert bs.main([str(tmp_path / "sliding"), "--out", str(out)]) == 2
    assert "not complete" in capsys.readouterr().err


def test_fields_read_back_with_meshio_as_reference_points_plus_displacement(tmp_path):
    """stretch.pvd lists one VTU per record; each holds the reference coordinates, the
    nodal displacement of global.csv's state, the rotation and the four element energies,
    so ParaView's Warp By Vector (displacement, scale 1) shows the deformed network once."""
    import meshio

    from fenics_fibers.io.results import read_pvd

    net = small_network(cells=3)
    test = TensileTest(net, TensileOptions(strains=[0.05, 0.1], probes=ProbeOptions(count=0)), comm=MPI.COMM_SELF)
    rows = test.run(tmp_path / "out")
    entries = read_pvd(tmp_path / "out" / "stretch.pvd")
    assert [t for t, _ in entries] == pytest.approx([r["strain"] for r in rows])
    mesh = meshio.read(entries[-1][1])
    assert np.array_equal(mesh.points, net.nodes)
    u = test.system.nodal_values()[:, :3]
    assert np.allclose(mesh.point_data["displacement"], u, rtol=0, atol=1e-12)
    assert np.allclose(mesh.point_data["deformed_position"], net.nodes + u, rtol=0, atol=1e-12)
    from fenics_fibers.analysis.seed_energies import read_record

    assert np.allclose(read_record(entries[-1][1])["reference"], net.nodes, rtol=0, atol=1e-12)
    assert np.abs(u[:, test.axis]).max() > 0.05 * net.size[test.axis]  # a real deformation was written
    assert mesh.point_data["rotation"].shape == (net.num_nodes, 3)
    energies = test.system.element_energies()
    for part in ("stretch", "bending", "torsion", "shear"):
        assert np.allclose(mesh.cell_data[f"energy_{part}"][0], energies[part], rtol=1e-12, atol=1e-300)


def test_rebases_are_suspended_inside_the_block():
    from fenics_fibers.mesh import create_network_mesh
    from fenics_fibers.physics.beam import BeamSystem

    s = BeamSystem(create_network_mesh(small_network(cells=2), MPI.COMM_SELF), rotation_update="incremental")
    assert s.needs_rebase()
    with pytest.raises(RuntimeError):
        with s.rebases_suspended():
            assert not s.needs_rebase() and not s.rotation_too_large()
            raise RuntimeError("leaves the block")
    assert s.needs_rebase()


@pytest.mark.slow
def test_finite_probes_match_the_tangent_where_a_rebase_is_due(tmp_path):
    """5^3 network, seed 7, D 300 nm, to 30 %: at 20 and 30 % the largest rotation is past the
    rebase angle. The force probe (0.02 um) must match the tangent and release no energy: a
    probe that rebased the rotations at its first step would measure a re-equilibrated state
    (docs/notes/probes.md). ~100 s."""
    net = generate_network(LatticeParameters(cells=5, z=3.7, seed=7, radius=0.15))
    probes = ProbeOptions(count=4, methods=("tangent", "force", "displacement"))
    TensileTest(net, TensileOptions(max_strain=0.3, record_every=0.05, probes=probes, fields=False),
                comm=MPI.COMM_SELF).run(tmp_path)
    rows = read_csv(tmp_path / "probes.csv")
    assert {r["strain"] for r in rows} >= {"0.2", "0.3"}
    for r in rows:
        if r["method"] == "force":
            assert abs(float(r["secant_to_tangent"]) - 1) < 0.01, r
        if r["method"] != "tangent":
            assert abs(float(r["energy_released_uN_um"])) < 2e-3 * float(r["work_uN_um"]), r
            assert r["linear"] == "1", r
