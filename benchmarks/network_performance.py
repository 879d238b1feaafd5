"""Network benchmarks: the paper stretch, cost growth with size, parallel speed-up.

    python benchmarks/network_performance.py paper --z 3.7 --diameter 0.1 --repeat 3
    mpiexec -n 2 python benchmarks/network_performance.py paper --z 3.7 --diameter 0.1
    python benchmarks/network_performance.py growth --cells 6 8 10 12 14 16 19
    python benchmarks/network_performance.py growth --cells 6 8 10 --solver gamg

Every run appends one row to ``benchmarks/results/<kind>.csv`` (ranks, sizes, counts,
time split: assembly, factorisation, triangular solves, the rest) and rewrites the
markdown table ``benchmarks/results/<kind>.md`` with medians over repeated rows.
"""

from __future__ import annotations

import argparse
import csv
import resource
import time
from pathlib import Path

import numpy as np

from fenics_fibers._mpi import MPI
from fenics_fibers.network import LatticeParameters, generate_network, preset
from fenics_fibers.scenes.probes import ProbeOptions
from fenics_fibers.scenes.tensile import TensileOptions, TensileTest
from fenics_fibers.solver.continuation import ContinuationOptions
from fenics_fibers.solver.newton import NewtonOptions
from petsc4py import PETSc

RESULTS = Path(__file__).resolve().parent / "results"
EVENTS = {"factorization": ("MatLUFactorNum", "MatCholFctrNum", "MatLUFactorSym", "MatCholFctrSym"),
          "triangular_solves": ("MatSolve",)}


def event_times() -> dict[str, float]:
    """Accumulated PETSc event times (s) on this rank."""
    if not PETSc.Log.isActive():
        PETSc.Log.begin()
    return {k: sum(PETSc.Log.Event(e).getPerfInfo()["time"] for e in names) for k, names in EVENTS.items()}


def machine() -> str:
    """One line describing the machine."""
    from fenics_fibers.io.results import machine_description

    return machine_description()


def run_stretch(net, opts: TensileOptions, comm, folder: str) -> dict:  # noqa: ANN001
    t_setup = time.perf_counter()
    test = TensileTest(net, opts, comm=comm)
    setup = time.perf_counter() - t_setup
    ev0 = event_times()
    t0 = time.perf_counter()
    try:
        rows = test.run(folder)
    finally:
        wall = time.perf_counter() - t0
        test.close()  # collective; a dropped test would be freed at the next cleanup
    ev1 = event_times()
    nt = test.continuation.solver.timings
    split = {k: comm.allreduce(ev1[k] - ev0[k], op=MPI.MAX) for k in EVENTS}
    assembly = comm.allreduce(nt["residual"] + nt["jacobian"], op=MPI.MAX)
    c = test.continuation.counters
    dofs = test.system.V.dofmap.index_map.size_global * test.system.V.dofmap.index_map_bs
    return {"wall_s": wall, "setup_s": setup, "records": len(rows), "steps": c["steps"],
            "newton_iterations": c["newton_iterations"], "fallbacks": c["fallbacks"],
            "factorizations": c["factorizations"], "assembly_s": assembly,
            "factorization_s": split["factorization"], "solves_s": split["triangular_solves"],
            "other_s": wall - assembly - split["factorization"] - split["triangular_solves"], "dofs": dofs,
            "nodes": net.num_nodes, "elements": net.num_elements, "snaps": len(test.continuation.snaps),
            "final_stress_MPa": rows[-1]["stress_MPa"], "peak_rss_MB": comm.allreduce(
                resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, op=MPI.SUM),
            "factorizations_per_record": c["factorizations"] / max(1, len(rows) - 1)}


def append(kind: str, row: dict | None, comm) -> None:  # noqa: ANN001
    """Append ``row`` to ``results/<kind>.csv`` and rewrite ``results/<kind>.md`` (rank 0);
    ``row=None`` only rewrites the table."""
    if comm.rank != 0:
        return
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / f"{kind}.csv"
    rows = list(csv.DictReader(open(path))) if path.exists() else []
    if row is not None:  # None: re-render the table from the CSV
        rows.append({k: (f"{v:.6g}" if isinstance(v, float) else str(v)) for k, v in row.items()})
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, keys)
        w.writeheader()
        w.writerows(rows)
    # markdown: medians over rows with the same configuration
    group = [k for k in ("case", "z", "diameter_um", "cells", "solver", "ranks") if k in keys]
    numeric = [k for k in keys if k not in group + ["machine", "date"]]
    out = {}
    for r in rows:
        out.setdefault(tuple(r.get(k, "") for k in group), []).append(r)
    lines = [f"# {kind}", "", f"Machine: {rows[-1].get('machine', '')}", "",
             "Medians over the repeated runs (n = number of runs).", "",
             "| " + " | ".join(group + ["n"] + numeric) + " |", "|" + "---|" * (len(group) + 1 + len(numeric))]
    for key, rs in out.items():
        med = []
        for k in numeric:
            try:
                med.append(f"{np.median([float(r[k]) for r in rs if r.get(k) not in (None, '')]):.4g}")
            except ValueError:
                med.append(rs[-1].get(k, ""))
        lines.append("| " + " | ".join(list(key) + [str(len(rs))] + med) + " |")
    if kind == "cost_growth":
        lines += ["", *growth_fits(out, group)]
    (RESULTS / f"{kind}.md").write_text("\n".join(lines) + "\n")


def growth_fits(groups: dict, keys: list[str]) -> list[str]:
    """Least-squares exponents b of t = a dofs^b (median time per step, median peak memory)
    for every (solver, ranks) series with at least 3 sizes."""
    series: dict[tuple, list[tuple[float, float, float]]] = {}
    for key, rs in groups.items():
        k = dict(zip(keys, key))
        med = lambda f: float(np.median([float(r[f]) for r in rs]))  # noqa: E731
        series.setdefault((k.get("solver", ""), k.get("ranks", "")), []).append(
            (med("dofs"), med("time_per_step_s"), med("peak_rss_MB")))
    out = ["Fitted exponents (least squares in log-log over the sizes measured):", ""]
    for (solver, ranks), pts in sorted(series.items()):
        if len(pts) < 3:
            continue
        d, t, m = (np.log(np.array(c)) for c in zip(*sorted(pts)))
        bt, bm = np.polyfit(d, t, 1)[0], np.polyfit(d, m, 1)[0]
        out.append(f"- {solver}, {ranks} rank(s): time per step ~ dofs^{bt:.2f}, peak memory ~ dofs^{bm:.2f} "
                   f"({len(pts)} sizes, {np.exp(d[0]):.3g}-{np.exp(d[-1]):.3g} dofs)")
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("kind", choices=["paper", "growth"])
    ap.add_argument("--z", type=float, default=3.7)
    ap.add_argument("--diameter", type=float, default=0.1)
    ap.add_argument("--probes", type=int, default=14)
    ap.add_argument("--max-strain", type=float, default=0.6)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--cells", type=int, nargs="+", default=[6, 8, 10, 12, 14, 16, 19])
    ap.add_argument("--solver", default="mumps")
    ap.add_argument("--folder", default="/tmp/ff-bench")
    ap.add_argument("--render", action="store_true", help="only rewrite the markdown table from the CSV")
    args = ap.parse_args()
    comm = MPI.COMM_WORLD
    if args.render:
        append({"paper": "paper_stretch", "growth": "cost_growth"}[args.kind], None, comm)
        return
    stamp = time.strftime("%Y-%m-%d %H:%M")
    if args.kind == "paper":
        net = generate_network(LatticeParameters(z=args.z, seed=1, **{**preset("paper"), "radius": args.diameter / 2}))
        for _ in range(args.repeat):
            opts = TensileOptions(max_strain=args.max_strain, record_every=0.025, fields=False,
                                  probes=ProbeOptions(count=args.probes), newton=NewtonOptions(linear_solver=args.solver))
            res = run_stretch(net, opts, comm, f"{args.folder}/paper_{comm.size}")
            append("paper_stretch", {"case": "paper", "z": args.z, "diameter_um": args.diameter, "ranks": comm.size,
                                     "solver": args.solver, **res, "machine": machine(), "date": stamp}, comm)
            if comm.rank == 0:
                print(res, flush=True)
    else:
        for cells in args.cells:
            net = generate_network(LatticeParameters(cells=cells, cell_size=5.0, z=args.z, jitter=3.5, seed=1,
                                                     radius=args.diameter / 2))
            for _ in range(args.repeat):
                # four fixed load steps of 1 % from the unloaded state, tangent probes at the end
                opts = TensileOptions(strains=[0.04], fields=False, probes=ProbeOptions(count=args.probes),
                                      check_stability=False, newton=NewtonOptions(linear_solver=args.solver),
                                      continuation=ContinuationOptions(initial_step=0.01, max_step=0.01))
                res = run_stretch(net, opts, comm, f"{args.folder}/growth_{cells}_{comm.size}")
                res["time_per_step_s"] = res["wall_s"] / max(1, res["steps"])
                append("cost_growth", {"case": "growth", "cells": cells, "ranks": comm.size, "solver": args.solver,
                                       **res, "machine": machine(), "date": stamp}, comm)
                if comm.rank == 0:
                    print(cells, res, flush=True)


if __name__ == "__main__":
    main()
