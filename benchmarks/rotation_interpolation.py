"""Rotation interpolation and rotation update: energy conservation, reaction = dU/du, cost.

The ``reissner`` beam can interpolate rotations along an element in two ways
(:data:`~fenics_fibers.physics.beam.ROTATION_INTERPOLATIONS`): ``vector`` (the rotation
vector on top of a base stored at the integration points) and ``relative`` (the objective
interpolation of Crisfield and Jelenic, 1999, from the two nodal rotations). Each is run
with each rotation update (``auto``, ``total``, ``incremental``) over the same tensile
stretch, and the script reports, for every run:

- ``|W - U - D|/U``: the boundary work W (integrated over the records) minus the energy U
  minus the energy D released by the logged snaps (descents), the largest over the
  records, relative to U there. For a conservative discretisation it is the quadrature
  error of W (records every ``--record-every``); a path-dependent one drifts.
- ``|dU/du - F|/F``: the energy rate from central differences of U over the records
  against the reaction F at the middle record, the largest over records with no snap in
  the two intervals (again a quadrature error for a conservative discretisation).
- descents, factorisations and CPU time of the whole run, and the stress at the end
  relative to the first variant.

Usage::

    .venv/bin/python benchmarks/rotation_interpolation.py                  # 4^3 cells, 0 -> 30 %
    .venv/bin/python benchmarks/rotation_interpolation.py --cells 6 --radius 0.05 --max-strain 0.425 \\
        --record-every 0.025 --variants relative/auto vector/auto

Writes ``results/rotation_interpolation_c<cells>.md`` and ``.csv``. Units: strain
dimensionless, stress MPa, energy uN um, force uN.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import csv  # noqa: E402
import platform  # noqa: E402
import shutil  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from fenics_fibers._mpi import MPI  # noqa: E402
from fenics_fibers.network import LatticeParameters, generate_network, preset  # noqa: E402
from fenics_fibers.scenes.probes import ProbeOptions  # noqa: E402
from fenics_fibers.scenes.tensile import TensileOptions, TensileTest  # noqa: E402

VARIANTS = [f"{i}/{u}" for i in ("relative", "vector") for u in ("auto", "total", "incremental")]
RESULTS = Path(__file__).parent / "results"


def run_variant(name: str, args: argparse.Namespace, comm) -> dict:  # noqa: ANN001
    """One stretch with ``interpolation/update``; its row of the table."""
    interp, update = name.split("/")
    params = {**preset("paper"), "cells": args.cells, "z": args.z, "seed": args.seed,
              "elements_per_fiber": args.elements_per_fiber}
    if args.radius is not None:
        params["radius"] = args.radius
    net = generate_network(LatticeParameters(**params))
    opts = TensileOptions(max_strain=args.max_strain, record_every=args.record_every, probes=ProbeOptions(count=0),
                          fields=False, rotation_update=update, rotation_interpolation=interp)
    out = Path(tempfile.mkdtemp(prefix="rotint"))
    cpu0, wall0 = time.process_time(), time.perf_counter()
    test = TensileTest(net, opts, comm=comm)
    rows = test.run(out)
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    snaps = test.continuation.snaps
    if comm.rank == 0:
        shutil.rmtree(out, ignore_errors=True)
    lam = np.array([r["strain"] for r in rows])
    U = np.array([r["U_total"] for r in rows])
    W = np.array([r["work_uN_um"] for r in rows])
    F = np.array([r["force_uN"] for r in rows])
    released = np.array([sum(s.energy_released for s in snaps if s.lam_to <= x + 1e-12) for x in lam])
    ok = lam >= 0.05 - 1e-12  # the first records: W is integrated from too few points
    drift = np.abs(W - U - released)[ok] / U[ok]
    at = {f"drift_{int(round(100 * x))}": float(abs(W - U - released)[k] / U[k])
          for x in (0.1, 0.2, 0.3) for k in np.nonzero(np.isclose(lam, x))[0][:1]}
    stress_at = {f"stress_{int(round(100 * x))}_MPa": float(rows[k]["stress_MPa"])
                 for x in (0.1, 0.2, 0.3) for k in np.nonzero(np.isclose(lam, x))[0][:1]}
    rate = []
    for k in range(1, len(lam) - 1):
        if any(lam[k - 1] < s.lam_to <= lam[k + 1] + 1e-12 for s in snaps) or F[k] == 0:
            continue
        dudu = (U[k + 1] - U[k - 1]) / ((lam[k + 1] - lam[k - 1]) * test.L)
        rate.append(abs(dudu - F[k]) / abs(F[k]))
    where = int(np.argmax(drift)) if len(drift) else 0
    return {"variant": name, "records": len(rows), **at, **stress_at,
            "max_drift": float(drift.max()) if len(drift) else 0.0,
            "drift_at_strain": float(lam[ok][where]) if len(drift) else 0.0,
            "max_rate_error": float(max(rate)) if rate else float("nan"), "rate_records": len(rate),
            "descents": len(snaps), "descent_strains": " ".join(f"{sn.lam_to:.4f}" for sn in snaps), "released_uN_um": float(sum(s.energy_released for s in snaps)),
            "factorizations": int(sum(r["factorizations"] for r in rows)),
            "newton_iterations": int(sum(r["newton_iterations"] for r in rows)),
            "cpu_s": cpu, "wall_s": wall, "stress_end_MPa": float(rows[-1]["stress_MPa"]),
            "U_end": float(U[-1]), "max_rotation_rad": float(max(r["max_rotation_rad"] for r in rows))}


def write(rows: list[dict], args: argparse.Namespace, comm) -> None:  # noqa: ANN001
    """The markdown table and the CSV."""
    RESULTS.mkdir(exist_ok=True)
    stem = RESULTS / (f"rotation_interpolation_c{args.cells}{'' if args.radius is None else f'_r{args.radius:g}'}"
                      f"{'' if args.elements_per_fiber == 2 else f'_e{args.elements_per_fiber}'}")
    with open(f"{stem}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = [f"# Rotation interpolation and update ({args.cells}^3 cells, z {args.z}, seed {args.seed}, "
             f"radius {'preset' if args.radius is None else f'{args.radius:g} um'}, 0 -> {args.max_strain:g} "
             f"strain, records every {args.record_every:g})", "",
             f"`python benchmarks/rotation_interpolation.py {' '.join(args.argv)}`; {comm.size} rank(s), "
             f"{platform.processor() or platform.machine()}; one run each (the counts are deterministic; CPU "
             "time is process time).", "",
             "| variant | abs(W - U - D)/U at 10 / 20 / 30 % | max from 5 % (at strain) | "
             "max abs(dU/du - F)/F (records) | descents | released D (uN um) | factorisations | Newton its | "
             "CPU (s) | wall (s) | stress at 10 / 20 / 30 % vs first | largest rotation (rad) |", "|" + "---|" * 12]
    for r in rows:
        drifts = " / ".join(f"{r[k]:.1e}" for k in ("drift_10", "drift_20", "drift_30") if k in r)
        rel = " / ".join(f"{r[k] / rows[0][k] - 1:+.1e}" for k in ("stress_10_MPa", "stress_20_MPa", "stress_30_MPa")
                         if k in r and k in rows[0])
        lines.append(f"| {r['variant']} | {drifts} | {r['max_drift']:.2e} ({r['drift_at_strain']:.3f}) | "
                     f"{r['max_rate_error']:.2e} ({r['rate_records']}) | {r['descents']} | "
                     f"{r['released_uN_um']:.2e} | {r['factorizations']} | {r['newton_iterations']} | "
                     f"{r['cpu_s']:.1f} | {r['wall_s']:.1f} | {rel} | "
                     f"{r['max_rotation_rad']:.2f} |")
    Path(f"{stem}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    """Run the variants and write the table."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cells", type=int, default=4)
    ap.add_argument("--z", type=float, default=3.7)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--radius", type=float, default=None, help="fiber radius (um; default: the paper preset's)")
    ap.add_argument("--elements-per-fiber", type=int, default=2)
    ap.add_argument("--max-strain", type=float, default=0.3)
    ap.add_argument("--record-every", type=float, default=0.005)
    ap.add_argument("--variants", nargs="+", default=VARIANTS, choices=VARIANTS)
    args = ap.parse_args(argv)
    import sys

    args.argv = sys.argv[1:] if argv is None else argv
    comm = MPI.COMM_WORLD
    rows = []
    for name in args.variants:
        rows.append(run_variant(name, args, comm))
        if comm.rank == 0:
            print(rows[-1], flush=True)
    if comm.rank == 0:
        write(rows, args, comm)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
