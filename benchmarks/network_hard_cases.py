"""Hard cases on networks (issue 8, cases 5 and 6): snaps in sub-isostatic networks.

Case 5 of the issue: the generator's sub-isostatic networks (z = 3.7 after pruning, 8^3 FCC
cells of 5 um, jitter 3.5 um, 2 elements per fiber, seed 1) with fiber radius 50 nm and
150 nm, stretched along y to 60 % strain asked for in **one** step
(``ContinuationOptions(initial_step=0.6)``): the engine has to adapt its steps and pass the
snap-throughs with its energy-descent fallback. The same stretch with Newton and step
cutting only (``fallback="none"``) shows where Newton alone stops. Case 6: a network
laterally compressed by 20 % (fibers buckle).

For every run the table gives steps, Newton iterations, fallbacks, factorisations, wall
time, the final equilibrium residual (force and moment, against Newton's tolerances), the
number of negative eigenvalues of the final tangent (0: a local energy minimum), and
every snap: the strain interval, the energy released and the descent iterations.

``python benchmarks/network_hard_cases.py`` (about 15-30 min on 2 shared cores) writes
``benchmarks/results/network_hard_cases.md`` and ``network_hard_cases.csv``; ``--quick``
runs only the r = 150 nm stretch. Units: um, uN, MPa; energies in uN um (= pJ).
"""

from __future__ import annotations

import argparse
import csv
import io
import platform
import sys
import tempfile
import time
from pathlib import Path

import fenics_fibers._mpi  # noqa: F401  (MPI first)
from fenics_fibers._mpi import MPI
from fenics_fibers.errors import ConvergenceError
from fenics_fibers.io.atomic import write_text
from fenics_fibers.network import LatticeParameters, generate_network
from fenics_fibers.scenes.probes import ProbeOptions
from fenics_fibers.scenes.tensile import TensileOptions, TensileTest
from fenics_fibers.solver.continuation import ContinuationOptions
from fenics_fibers.solver.minimize import negative_eigenvalue_count

CASES = [
    # label, radius (um), axis, strain, fallback
    ("5: stretch 60 % in one step, r = 150 nm", 0.15, "y", 0.6, "descent"),
    ("5: stretch 60 % in one step, r = 50 nm", 0.05, "y", 0.6, "descent"),
    ("5: Newton + step cutting only, r = 150 nm", 0.15, "y", 0.6, "none"),
    ("6: lateral compression 20 % (x), r = 150 nm", 0.15, "x", -0.2, "descent"),
]


def network(radius: float):  # noqa: ANN201
    """The issue's sub-isostatic network: 8^3 cells of 5 um, z = 3.7, jitter 3.5 um."""
    return generate_network(LatticeParameters(cells=8, cell_size=5.0, z=3.7, jitter=3.5, seed=1, radius=radius))


def run_case(label: str, radius: float, axis: str, strain: float, fallback: str, comm) -> dict:  # noqa: ANN001
    """Run one case and return its row (with the snap list)."""
    net = network(radius)
    cont = ContinuationOptions(initial_step=abs(strain), fallback=fallback, min_step=1e-4 if fallback == "none"
                               else ContinuationOptions().min_step)
    opts = TensileOptions(axis=axis, strains=[strain], probes=ProbeOptions(count=0), fields=False,
                          continuation=cont, check_stability=fallback != "none")
    test = TensileTest(net, opts, comm=comm)
    folder = comm.bcast(tempfile.mkdtemp(prefix="nhc") if comm.rank == 0 else None)
    t0 = time.perf_counter()
    row = {"case": label, "nodes": net.num_nodes, "dofs": 6 * net.num_nodes, "radius_um": radius,
           "requested_steps": 1, "reached": strain, "failure": ""}
    try:
        test.run(folder)
    except ConvergenceError as exc:
        row["failure"] = str(exc).splitlines()[0]
        row["reached"] = exc.load
    row["time_s"] = time.perf_counter() - t0
    c = test.continuation
    row.update(steps=c.counters["steps"], newton_iterations=c.counters["newton_iterations"],
               fallbacks=c.counters["fallbacks"], factorizations=c.counters["factorizations"])
    p = test.problem
    p.to_vec(p.x)
    p.residual(p.x, p.b)
    fn, mn = p.residual_norms(p.b)
    tf, tm = c.solver.tolerances()
    row.update(residual_force=fn, residual_moment=mn, tol_force=tf, tol_moment=tm,
               negative_eigenvalues=negative_eigenvalue_count(p) if not row["failure"] else "")
    if row["failure"]:
        # the state left behind is the last converged one: where Newton alone stopped
        row["reached"] = float(p.lam)
    row["snaps"] = [(s.lam_from, s.lam_to, s.energy_released, s.iterations, s.method) for s in c.snaps]
    row["energy_released"] = sum(s.energy_released for s in c.snaps)
    c.close()
    return row


def _version() -> str:
    import subprocess

    try:
        return subprocess.run(["git", "describe", "--always", "--dirty"], capture_output=True, text=True,
                              cwd=Path(__file__).parent, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


VERSION = _version()  # the code this process loaded, not whatever is checked out later


def write_results(rows: list[dict], out: Path, comm) -> None:  # noqa: ANN001
    """Write the CSV (one row per run) and the markdown table (runs, then snaps)."""
    if comm.rank != 0:
        return
    out.mkdir(parents=True, exist_ok=True)
    keys = [k for k in rows[0] if k != "snaps"] + ["snap_strains"]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys)
    w.writeheader()
    for r in rows:
        w.writerow({**{k: r[k] for k in keys if k != "snap_strains"},
                    "snap_strains": ";".join(f"{a:.4f}-{b:.4f}" for a, b, *_ in r["snaps"])})
    write_text(out / "network_hard_cases.csv", buf.getvalue())
    lines = ["# Hard cases on networks (issue 8, cases 5 and 6)", "",
             f"Generated by `benchmarks/network_hard_cases.py` on {comm.size} rank(s), "
             f"{platform.processor() or platform.machine()}, code {VERSION}, 2 cores shared with other jobs "
             "(wall times are indicative). Network: 8^3 FCC cells of 5 um, z = 3.7 after pruning, "
             "jitter 3.5 um, 2 elements per fiber, seed 1, E = 10 MPa, nu = 0.3, `reissner`, P1P1-q1. "
             "Every run asked for its whole strain in one step.", "",
             "| case | nodes | reached strain | steps | Newton its | fallbacks | factorizations | time (s) "
             "| residual F / tol | residual M / tol | negative eigenvalues | snaps | energy released (uN um) "
             "| failure |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['case']} | {r['nodes']} | {r['reached']:.4f} | {r['steps']} | {r['newton_iterations']} "
                     f"| {r['fallbacks']} | {r['factorizations']} | {r['time_s']:.0f} "
                     f"| {r['residual_force'] / r['tol_force']:.2g} | {r['residual_moment'] / r['tol_moment']:.2g} "
                     f"| {r['negative_eigenvalues']} | {len(r['snaps'])} | {r['energy_released']:.3e} "
                     f"| {r['failure'].replace('|', '/')} |")
    lines += ["", "## Snaps", "",
              "Each snap: the step on which Newton cycled or stagnated (strain from -> to), passed by "
              "the energy-descent fallback; energy released = elastic energy at the start of the step "
              "+ work of the top reaction over the step (trapezoidal rule) - elastic energy after "
              "the snap (the energy dissipated by the jump; for a smooth step it is ~0).", "",
              "| case | strain from | strain to | energy released (uN um) | descent iterations | method |",
              "|---|---|---|---|---|---|"]
    for r in rows:
        for a, b, e, it, m in r["snaps"]:
            lines.append(f"| {r['case']} | {a:.4f} | {b:.4f} | {e:.3e} | {it} | {m} |")
    write_text(out / "network_hard_cases.md", "\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="only the r = 150 nm one-step stretch")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results"))
    args = ap.parse_args(argv)
    comm = MPI.COMM_WORLD
    rows = []
    for case in CASES[:1] if args.quick else CASES:
        if comm.rank == 0:
            print(f"{case[0]} ...", flush=True)
        rows.append(run_case(*case, comm=comm))
        if comm.rank == 0:
            r = rows[-1]
            print(f"  reached {r['reached']:.4f}, steps {r['steps']}, fallbacks {r['fallbacks']}, "
                  f"{r['time_s']:.0f} s {r['failure']}", flush=True)
        write_results(rows, Path(args.out), comm)
    return 0


if __name__ == "__main__":
    sys.exit(main())
