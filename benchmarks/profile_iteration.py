"""Cost of one Newton iteration on a network: residual, Jacobian, factorisation, solve.

Usage: python benchmarks/profile_iteration.py [--preset paper] [--z 3.7] [--diameter 0.3] [--repeat 5]
       [--symmetric] [--fresh] [--mumps icntl_35=1 ...]
Writes a markdown table to stdout (medians of the repeats).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fenics_fibers._mpi import MPI
from fenics_fibers.network import LatticeParameters, generate_network, preset
from fenics_fibers.scenes.probes import ProbeOptions
from fenics_fibers.scenes.tensile import TensileOptions, TensileTest
from fenics_fibers.solver.newton import configure_direct_solver, prefixed_ksp, unique_prefix
from petsc4py import PETSc


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--z", type=float, default=3.7)
    ap.add_argument("--diameter", type=float, default=0.3)
    ap.add_argument("--element", default="P1P1")
    ap.add_argument("--strain", type=float, default=0.05)
    ap.add_argument("--rotation-interpolation", choices=("relative", "vector"), default=None,
                    help="rotation interpolation of the reissner model (default: the package default)")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--solver", default="mumps")
    ap.add_argument("--symmetric", action="store_true", help="LDL^T (MUMPS sym = 2) instead of LU")
    ap.add_argument("--spd", action="store_true",
                    help="with --symmetric: declare the matrix SPD (MUMPS sym = 1, LDL^T without pivoting)")
    ap.add_argument("--fresh", action="store_true",
                    help="also time a factorisation on a new KSP each time (MUMPS analysis + numerical factorisation)")
    ap.add_argument("--mumps", action="append", default=[], metavar="KEY=VALUE",
                    help="extra MUMPS option, e.g. icntl_35=1 (block low-rank) or icntl_7=3; repeatable")
    args = ap.parse_args()
    if args.spd and not args.symmetric:
        ap.error("--spd declares the matrix of a symmetric factorisation SPD: add --symmetric")
    comm = MPI.COMM_WORLD
    net = generate_network(LatticeParameters(z=args.z, seed=1, **{**preset(args.preset), "radius": args.diameter / 2}))
    test = TensileTest(net, TensileOptions(strains=[args.strain], element=args.element, probes=ProbeOptions(count=0),
                                           fields=False, rotation_interpolation=args.rotation_interpolation), comm=comm)
    p = test.problem
    test.continuation.advance_to(args.strain)
    p.to_vec(p.x)
    times = {"residual": [], "jacobian": [], "factorization": [], "solve": []}
    if args.fresh:
        times["factorization, new KSP"] = []
    prefix = unique_prefix("ffprof")
    configure_direct_solver(prefix, args.solver, symmetric=args.symmetric)
    for item in args.mumps:
        key, _, value = item.partition("=")
        PETSc.Options(prefix)[f"mat_mumps_{key}"] = value
    if args.symmetric:
        p.A.setOption(PETSc.Mat.Option.SYMMETRIC, True)
        if args.spd:
            p.A.setOption(PETSc.Mat.Option.SPD, True)
    def new_ksp() -> PETSc.KSP:
        return prefixed_ksp(comm, prefix, p.A)

    ksp = new_ksp()
    for _ in range(args.repeat):
        t = time.perf_counter()
        p.residual(p.x, p.b)
        times["residual"].append(time.perf_counter() - t)
        t = time.perf_counter()
        p.jacobian(p.x, p.A)
        times["jacobian"].append(time.perf_counter() - t)
        t = time.perf_counter()
        ksp.setOperators(p.A)
        ksp.setUp()
        times["factorization"].append(time.perf_counter() - t)
        y = p.b.duplicate()
        t = time.perf_counter()
        ksp.solve(p.b, y)
        times["solve"].append(time.perf_counter() - t)
        if args.symmetric and args.solver == "mumps":
            F = ksp.getPC().getFactorMatrix()
            negative, entries = F.getMumpsInfog(12), F.getMumpsInfog(29)  # global counts, on every rank
            if comm.rank == 0:
                print(f"negative pivots {negative}, factor entries {entries}", flush=True)
        if args.fresh:
            t = time.perf_counter()
            fresh = new_ksp()
            fresh.setUp()
            times["factorization, new KSP"].append(time.perf_counter() - t)
            fresh.destroy()
    dofs = p.system.V.dofmap.index_map.size_global * p.system.V.dofmap.index_map_bs
    factorisation = ("LDL^T, SPD" if args.spd else "LDL^T") if args.symmetric else "LU"
    if comm.rank == 0:
        print(f"| preset {args.preset} z {args.z} d {args.diameter} {args.element} "
              f"{p.system.rotation_interpolation} | dofs {dofs} | ranks {comm.size} "
              f"| {factorisation} {' '.join(args.mumps)} |")
        print("| part | median (s) | first (s) |")
        print("|---|---|---|")
        for k, v in times.items():
            print(f"| {k} | {np.median(v[1:] if len(v) > 1 else v):.4f} | {v[0]:.4f} |")
        # "factorization" reuses one KSP (numerical factorisation only after the first);
        # "factorization, new KSP" redoes MUMPS's analysis each time, as the descents did


if __name__ == "__main__":
    main()
