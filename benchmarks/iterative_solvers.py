"""Iterative solvers against MUMPS on one network tangent (issue 5, benchmark 2).

    python benchmarks/iterative_solvers.py --cells 6 10 --repeat 3
    mpiexec -n 2 python benchmarks/iterative_solvers.py --cells 10

One linear system per network: the tangent K of a tensile test with the top face moved
to 1 % strain and the rest of the network still unloaded, and the out-of-balance forces
that leaves as the right-hand side (the system of a Newton iteration of a load step). Networks: lattice ``cells``^3 of 5 um cells,
jitter 3.5 um, seed 1, for the floppy case of the seed (z = 3.7, r = 50 nm) and the
stiff one (z = 5.0, r = 250 nm). Solvers: MUMPS LU (the default), and GMRES(100) to a
relative residual of 1e-10 (at most 1000 iterations) preconditioned by smoothed-aggregation
AMG (GAMG, the six rigid-body modes as near-null space, block size 6) with two smoother
choices, and by ILU(0). Reported: iterations, converged or not, the true relative
residual |K x - b| / |b|, the solve time (setup included; median of ``--repeat``), and the
memory the solver holds (resident-set growth while it is alive).

Writes ``benchmarks/results/iterative_solvers.csv`` and ``.md``.
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np

import fenics_fibers._mpi  # noqa: F401  (MPI first)
from fenics_fibers._mpi import MPI
from fenics_fibers.io.results import machine_description
from fenics_fibers.network import LatticeParameters, generate_network
from fenics_fibers.scenes.probes import ProbeOptions
from fenics_fibers.scenes.tensile import TensileOptions, TensileTest
from fenics_fibers.solver.newton import prefixed_ksp, rigid_body_modes
from petsc4py import PETSc

RESULTS = Path(__file__).resolve().parent / "results"
NETWORKS = {"z3.7_r0.05": (3.7, 0.05), "z5.0_r0.25": (5.0, 0.25)}
GMRES = {"ksp_type": "gmres", "ksp_gmres_restart": 100, "ksp_rtol": 1e-10, "ksp_atol": 0.0, "ksp_max_it": 1000}
SOLVERS = {
    "mumps LU": {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps",
                 "mat_mumps_icntl_7": 5},
    "gmres + gamg (chebyshev/jacobi)": {**GMRES, "pc_type": "gamg", "pc_gamg_threshold": 0.01,
                                        "mg_levels_ksp_type": "chebyshev", "mg_levels_pc_type": "jacobi"},
    "gmres + gamg (sor)": {**GMRES, "pc_type": "gamg", "pc_gamg_threshold": 0.0, "pc_gamg_agg_nsmooths": 1,
                           "mg_levels_ksp_type": "richardson", "mg_levels_pc_type": "sor"},
    "gmres + ilu(0)": {**GMRES, "pc_type": "bjacobi", "sub_pc_type": "ilu"},
}


def tangent_system(cells: int, z: float, radius: float, comm):  # noqa: ANN001, ANN201
    """The tensile problem of a lattice network at 1 % strain: (problem, K, b)."""
    net = generate_network(LatticeParameters(cells=cells, cell_size=5.0, z=z, jitter=3.5, seed=1, radius=radius))
    test = TensileTest(net, TensileOptions(strains=[0.01], fields=False, probes=ProbeOptions(count=0)), comm=comm)
    p = test.problem
    p.set_load(0.01)
    p.to_vec(p.x)
    p.apply_constraints(p.x)  # the boundary displacement in x: b holds the forces it causes
    p.residual(p.x, p.b)
    p.jacobian(p.x, p.A)
    b = p.b.copy()
    b.scale(-1.0)
    p.A.setNearNullSpace(rigid_body_modes(p))
    return test, p.A, b


def solve(name: str, A: PETSc.Mat, b: PETSc.Vec, comm) -> dict:  # noqa: ANN001
    """One solve with the options of ``SOLVERS[name]``: iterations, residual, time (s), memory (MB)."""
    prefix = "itbench_" + "".join(c for c in name if c.isalnum()) + "_"
    opts = PETSc.Options(prefix)
    for k, v in SOLVERS[name].items():
        opts[k] = v
    x = b.duplicate()
    mem0 = resident_MB()
    ksp = prefixed_ksp(comm, prefix, A)
    comm.Barrier()
    t0 = time.perf_counter()
    ksp.solve(b, x)
    dt = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    mem = comm.allreduce(resident_MB() - mem0, op=MPI.SUM)  # while the solver (factors, hierarchy) lives
    r = b.duplicate()
    A.mult(x, r)
    r.axpy(-1.0, b)
    relres = r.norm() / b.norm()
    # converged: KSP says so *and* the true residual is small (a singular preconditioner
    # can make GMRES report convergence of the preconditioned residual at relres ~ 1)
    out = {"iterations": ksp.getIterationNumber(), "ksp_reason": int(ksp.getConvergedReason()),
           "converged": int(ksp.getConvergedReason() > 0 and relres <= 1e-8), "relative_residual": relres,
           "time_s": dt, "solver_memory_MB": mem}
    ksp.destroy()
    return out


def resident_MB() -> float:
    """Current resident set of this process (MB), from /proc/self/statm."""
    import os

    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def write(rows: list[dict]) -> None:
    """CSV of every run and a markdown table of medians."""
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / "iterative_solvers.csv"
    old = list(csv.DictReader(open(path))) if path.exists() else []
    allrows = old + [{k: (f"{v:.6g}" if isinstance(v, float) else str(v)) for k, v in r.items()} for r in rows]
    keys = list(dict.fromkeys(k for r in allrows for k in r))
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, keys)
        w.writeheader()
        w.writerows(allrows)
    groups: dict[tuple, list[dict]] = {}
    for r in allrows:
        groups.setdefault((r["network"], r["cells"], r["dofs"], r["ranks"], r["solver"]), []).append(r)
    lines = ["# Iterative solvers against MUMPS on a network tangent", "",
             f"Machine: {allrows[-1]['machine']}", "",
             "One solve of K x = -F at 1 % strain (benchmarks/iterative_solvers.py). Medians over n runs;",
             "GMRES(100) to 1e-10 relative residual, at most 1000 iterations; converged: GMRES says so and",
             "the true residual |K x - b| / |b| is below 1e-8; solver memory: growth of the resident set",
             "while the solver object (factors or AMG hierarchy) is alive, summed over ranks.",
             "", "| network | cells | dofs | ranks | solver | n | iterations | converged | true rel. residual | "
             "time (s) | time / MUMPS | solver memory (MB) |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for key, rs in groups.items():
        med = {k: float(np.median([float(r[k]) for r in rs])) for k in
               ("iterations", "converged", "relative_residual", "time_s", "solver_memory_MB")}
        ref = groups.get(key[:4] + ("mumps LU",))
        ratio = med["time_s"] / float(np.median([float(r["time_s"]) for r in ref])) if ref else float("nan")
        lines.append(f"| {' | '.join(key)} | {len(rs)} | {med['iterations']:.0f} | "
                     f"{'yes' if med['converged'] >= 0.5 else 'no'} | {med['relative_residual']:.1e} | "
                     f"{med['time_s']:.3g} | {ratio:.3g} | {med['solver_memory_MB']:.0f} |")
    (RESULTS / "iterative_solvers.md").write_text("\n".join(lines) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, nargs="+", default=[6, 10])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    comm = MPI.COMM_WORLD
    rows = []
    for cells in args.cells:
        for label, (z, radius) in NETWORKS.items():
            test, A, b = tangent_system(cells, z, radius, comm)
            dofs = A.getSize()[0]
            for name in SOLVERS:
                for _ in range(args.repeat):
                    res = solve(name, A, b, comm)
                    rows.append({"network": label, "cells": cells, "dofs": dofs, "ranks": comm.size,
                                 "solver": name, **res, "machine": machine_description(),
                                 "date": time.strftime("%Y-%m-%d %H:%M")})
                    if comm.rank == 0:
                        print(label, cells, dofs, name, res, flush=True)
            test.continuation.close()
    if comm.rank == 0:
        write(rows)


if __name__ == "__main__":
    main()
