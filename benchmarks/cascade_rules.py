"""Cascades of snap-throughs: the continuation's fold rules and the descent methods, measured.

A stretched sub-isostatic network with thin fibers is in a continuous cascade of snaps
beyond ~30 % strain; there the cost of a run is almost all failed Newton attempts and
energy descents (BENCHMARKS.md, section 1). This script stretches one network to a start
strain once (cached checkpoint), then runs the same strain interval from that checkpoint
with each solver variant:

``current``        the defaults (inertia descent -> LM hand-over, rotation rebase inside
                   descents, ``slow_cuts = 2``);
``no slow rule``   ``slow_cuts`` unlimited: a fold where Newton is ``slow`` at every step
                   size is cut down to ``min_step`` before the fallback (the rule before
                   2026-12-15);
``no rebase``      descents keep the rotation base of the step;
``qn hand-over``   inertia descent -> preconditioned L-BFGS;
``qn``             preconditioned L-BFGS descent alone;
``secant predictor`` after a fallback, extrapolate the last smooth step (the default
                   before 2026-12-17) instead of the tangent rate at the new state;
``lm``             Levenberg-Marquardt descent alone;
``inertia N -> lm`` the inertia stage cut at N iterations, LM (up to 400) from there;
``shift memory``   the inertia ladder with a memory (``DescentOptions.shift_memory``);
``snap step S``    ``max_snap_step = S``: one descent may jump over up to S of strain
                   (0.025: one descent per record interval).

The records at the end of the interval are equilibria and stable for every variant, but
a cascade is path dependent (a different sequence of descents can end in a different
local minimum): the table gives the end state's stress and energy relative to
``current`` as that spread, not as an error against a reference.

Usage::

    .venv/bin/python benchmarks/cascade_rules.py                 # p6 network, 35 -> 42.5 %
    .venv/bin/python benchmarks/cascade_rules.py --repeat 3 --variants current "no slow rule"
    .venv/bin/python benchmarks/cascade_rules.py --seed 2 --variants current "shift memory"

Writes ``results/cascade_rules_c<cells>.md`` and ``.csv`` (``_c<cells>_s<seed>`` for seeds other than 1, ``_m<m>`` for other than 2 elements per fiber). Costs are process CPU time (robust to
other jobs on the cores) and wall time of ``TensileTest.run`` from the checkpoint.
Units: strain dimensionless, stress MPa, energy uN um.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import csv  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import time  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

import fenics_fibers._mpi  # noqa: E402,F401  (MPI first)
from fenics_fibers._mpi import MPI  # noqa: E402
from fenics_fibers.io.atomic import write_text  # noqa: E402
from fenics_fibers.network import LatticeParameters, generate_network  # noqa: E402
from fenics_fibers.scenes.probes import ProbeOptions  # noqa: E402
from fenics_fibers.scenes.tensile import TensileOptions, TensileTest  # noqa: E402
from fenics_fibers.solver.continuation import ContinuationOptions  # noqa: E402
from fenics_fibers.solver.minimize import DescentOptions  # noqa: E402

HERE = Path(__file__).resolve().parent

#: variant -> (continuation option changes, descent options)
VARIANTS = {
    "current": ({}, DescentOptions()),
    "snap step 0.025": ({"max_snap_step": 0.025}, DescentOptions()),
    "snap step 0.005": ({"max_snap_step": 0.005}, DescentOptions()),
    "no slow rule": ({"slow_cuts": 10**6}, DescentOptions()),
    "no rebase": ({}, DescentOptions(rebase=False)),
    "qn hand-over": ({}, DescentOptions(handover="qn")),
    "qn": ({}, DescentOptions(method="qn")),
    "secant predictor": ({"predictor": "secant"}, DescentOptions()),
    "shift0 1e-3": ({}, DescentOptions(shift0=1e-3)),
    "shift memory": ({}, DescentOptions(shift_memory=True)),
    "lm": ({}, DescentOptions(method="lm")),
    "inertia 150 -> lm": ({}, DescentOptions(max_iterations=150, handover_iterations=400)),
    "inertia 60 -> lm": ({}, DescentOptions(max_iterations=60, handover_iterations=400)),
}


def network(args: argparse.Namespace):  # noqa: ANN201
    """The benchmark network: ``cells``^3 FCC cells of ``cell_size`` um, z, jitter 4 um, ``seed``."""
    return generate_network(LatticeParameters(cells=args.cells, cell_size=args.cell_size, z=args.z, jitter=4.0,
                                              min_fiber_length=1.0, seed=args.seed, radius=args.radius,
                                              elements_per_fiber=args.elements_per_fiber))


def options(args: argparse.Namespace, max_strain: float) -> TensileOptions:
    """Tensile options of every run (no probes, no fields: the stretch alone is measured)."""
    return TensileOptions(max_strain=max_strain, radius=args.radius, probes=ProbeOptions(count=0), fields=False)


def _seed_suffix(args: argparse.Namespace) -> str:
    """``_s<seed>`` and ``_m<elements per fiber>`` in file and folder names; none for seed 1 and 2 elements."""
    return ("" if args.seed == 1 else f"_s{args.seed}") + ("" if args.elements_per_fiber == 2
                                                            else f"_m{args.elements_per_fiber}")


def checkpoint(args: argparse.Namespace, net, comm) -> Path:  # noqa: ANN001
    """Stretch to the start strain once; the folder is reused by later calls."""
    folder = Path(args.work) / (f"start_c{args.cells}_a{args.cell_size}_z{args.z}_r{args.radius}_e{args.start}"
                                + _seed_suffix(args))
    if (folder / "checkpoint.npz").exists():
        return folder
    test = TensileTest(net, options(args, args.start), comm=comm)
    try:
        test.run(folder)
    finally:
        test.close()
    return folder


def run_variant(name: str, args: argparse.Namespace, net, start: Path, comm) -> dict:  # noqa: ANN001
    """One run of a variant from the checkpoint to the end strain; its row."""
    cont_changes, descent = VARIANTS[name]
    out = Path(args.work) / f"run_{start.name}_{name.replace(' ', '_')}"  # (concurrent networks: own folders)
    if comm.rank == 0:
        shutil.rmtree(out, ignore_errors=True)
        shutil.copytree(start, out)
        (out / "steps.jsonl").unlink(missing_ok=True)
    comm.Barrier()
    opts = options(args, args.end)
    opts = replace(opts, continuation=replace(ContinuationOptions(), **cont_changes))
    test = TensileTest(net, opts, comm=comm)
    test.continuation.descent = descent
    c0, t0 = time.process_time(), time.perf_counter()
    try:
        rows = test.run(out, resume=True)
    finally:
        cpu, wall = time.process_time() - c0, time.perf_counter() - t0
        counters = dict(test.continuation.counters)
        test.close()
    steps = [json.loads(line) for line in (out / "steps.jsonl").read_text().splitlines()] if comm.rank == 0 else []
    newton_failed = sum(1 for s in steps if s["method"] == "newton" and not s["converged"])
    descents = [s for s in steps if "descent" in s["method"] or s["method"].startswith("stability")]
    last = rows[-1]
    return {"variant": name, "cpu_s": comm.allreduce(cpu, op=MPI.MAX), "wall_s": comm.allreduce(wall, op=MPI.MAX),
            "steps": counters["steps"], "newton_failed": newton_failed, "descents": len(descents),
            "descent_iterations": sum(s["iterations"] for s in descents),
            "factorizations": sum(s["factorizations"] or 0 for s in steps),
            "strain": last["strain"], "stress_MPa": last["stress_MPa"], "U_total": last["U_total"],
            "negative_eigenvalues": last.get("negative_eigenvalues", "")}


def _git() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              cwd=HERE).stdout.strip()
    except OSError:
        return "unknown"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cells", type=int, default=6, help="FCC cells per axis (default 6)")
    ap.add_argument("--cell-size", type=float, default=9.5, help="cell edge in um (default 9.5, the paper's)")
    ap.add_argument("--z", type=float, default=3.7)
    ap.add_argument("--radius", type=float, default=0.05, help="fiber radius in um (default 0.05)")
    ap.add_argument("--seed", type=int, default=1, help="network seed (default 1)")
    ap.add_argument("--elements-per-fiber", type=int, default=2, help="straight elements per fiber (default 2)")
    ap.add_argument("--start", type=float, default=0.35, help="start strain (checkpoint)")
    ap.add_argument("--end", type=float, default=0.425, help="end strain")
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--work", default=str(HERE / "results" / "cascade_rules_work"))
    ap.add_argument("--out", default=None, help="output stem (default results/cascade_rules_c<cells>)")
    args = ap.parse_args(argv)
    if args.out is None:
        args.out = str(HERE / "results" / f"cascade_rules_c{args.cells}{_seed_suffix(args)}")
    comm = MPI.COMM_WORLD
    net = network(args)
    start = checkpoint(args, net, comm)
    rows = []
    for rep in range(args.repeat):
        for name in args.variants:
            row = run_variant(name, args, net, start, comm)
            row["repeat"] = rep
            rows.append(row)
            if comm.rank == 0:
                print(f"  {name:14s} cpu {row['cpu_s']:7.1f} s  wall {row['wall_s']:7.1f} s  "
                      f"descents {row['descents']:3d} ({row['descent_iterations']} its)  "
                      f"failed newton {row['newton_failed']}  fact {row['factorizations']}", flush=True)
    if comm.rank == 0:
        write(rows, args, comm.size)
    return 0


def write(rows: list[dict], args: argparse.Namespace, ranks: int) -> None:
    """Medians over the repeats; stress and energy spread against ``current``."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    write_text(args.out + ".csv", buf.getvalue())
    base = [r for r in rows if r["variant"] == "current"]
    ref = base[0] if base else rows[0]
    lines = [f"# Cascade rules and descent methods ({args.cells}^3 cells of {args.cell_size} um, z = {args.z}, "
             f"r = {args.radius * 1e3:.0f} nm, network seed {args.seed})", "",
             f"Generated by `benchmarks/cascade_rules.py` on {ranks} rank(s), {platform.machine()}, code {_git()}; "
             f"strain {args.start} -> {args.end} from one checkpoint, no probes; medians of {args.repeat} run(s). "
             "Times: process CPU (robust to other jobs on the cores) and wall. The end state's stress and energy "
             f"are given relative to `{ref['variant']}`: a cascade is path dependent, so this is the spread between "
             "solver paths, not an error.", "",
             "| variant | CPU (s) | wall (s) | steps (whole run) | failed Newton | descents | descent its | factorisations "
             "| stress / ref - 1 | U_total / ref - 1 | negative eigenvalues |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name in dict.fromkeys(r["variant"] for r in rows):
        rs = [r for r in rows if r["variant"] == name]

        def med(k: str) -> float:
            return float(np.median([r[k] for r in rs]))

        lines.append(f"| {name} | {med('cpu_s'):.1f} | {med('wall_s'):.1f} | {med('steps'):.0f} "
                     f"| {med('newton_failed'):.0f} | {med('descents'):.0f} | {med('descent_iterations'):.0f} "
                     f"| {med('factorizations'):.0f} | {rs[0]['stress_MPa'] / ref['stress_MPa'] - 1:+.2e} "
                     f"| {rs[0]['U_total'] / ref['U_total'] - 1:+.2e} | {rs[0]['negative_eigenvalues']} |")
    write_text(args.out + ".md", "\n".join(lines) + "\n")


if __name__ == "__main__":
    raise SystemExit(main())
