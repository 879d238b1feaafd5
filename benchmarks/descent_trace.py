"""Inside the descents of a snap cascade: what each iteration of the ``inertia`` descent does.

Runs one strain interval of the cascade benchmark (``cascade_rules.py``'s network and
checkpoint) and writes, per accepted descent iteration: the energy, the scaled residual
split into force and moment rows, the shift, the step length and rotation cap, the
largest nodal displacement and rotation steps, the largest total rotation, and the
recorded quantities at that iterate (top stress, stretching and bending energies). The
question it answers: when a descent's tail creeps on for a hundred iterations, do the
quantities a record reports still change?

Usage::

    .venv/bin/python benchmarks/descent_trace.py                       # 35 -> 37.5 %
    .venv/bin/python benchmarks/descent_trace.py --end 0.4 --out /tmp/trace

Writes ``<out>.csv`` (one row per iteration) and ``<out>.png`` (energy gap, residual and
relative change of stress, U_stretch and U_bend against the iteration, per descent).
Units: stress MPa, energy uN um, lengths um, rotations rad.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import csv  # noqa: E402
import io  # noqa: E402
import shutil  # noqa: E402
import sys  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

import fenics_fibers._mpi  # noqa: E402,F401  (MPI first)
from fenics_fibers._mpi import MPI  # noqa: E402
from fenics_fibers.io.atomic import write_text  # noqa: E402
from fenics_fibers.scenes.tensile import TensileTest  # noqa: E402
from fenics_fibers.solver import descent_core  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import cascade_rules  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cells", type=int, default=6)
    ap.add_argument("--cell-size", type=float, default=9.5)
    ap.add_argument("--z", type=float, default=3.7)
    ap.add_argument("--radius", type=float, default=0.05)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--elements-per-fiber", type=int, default=2)
    ap.add_argument("--start", type=float, default=0.35)
    ap.add_argument("--end", type=float, default=0.375)
    ap.add_argument("--work", default=str(HERE / "results" / "cascade_rules_work"))
    ap.add_argument("--out", default=str(HERE / "results" / "descent_trace"))
    ap.add_argument("--variant", default="current", choices=list(cascade_rules.VARIANTS),
                    help="solver variant of cascade_rules.py (default: current)")
    args = ap.parse_args(argv)
    comm = MPI.COMM_WORLD
    net = cascade_rules.network(args)
    start = cascade_rules.checkpoint(args, net, comm)
    run = Path(args.work) / f"trace_{start.name}_{args.variant.replace(' ', '_')}"
    if comm.rank == 0:
        shutil.rmtree(run, ignore_errors=True)
        shutil.copytree(start, run)
        (run / "steps.jsonl").unlink(missing_ok=True)
    comm.Barrier()
    cont_changes, descent_options = cascade_rules.VARIANTS[args.variant]
    opts = cascade_rules.options(args, args.end)
    opts = replace(opts, continuation=replace(opts.continuation, **cont_changes))
    test = TensileTest(net, opts, comm=comm)
    test.continuation.descent = descent_options
    rows: list[dict] = []
    descent = [0]

    def monitor(problem, info: dict) -> None:  # noqa: ANN001
        if info["it"] == 1:
            descent[0] += 1
        s = problem.system
        problem.from_vec(problem.x)
        e = s.energies()
        fn, mn = problem.residual_norms(problem.b)
        tf, tm = problem.tolerances(test.options.newton.rtol, test.options.newton.atol)
        rows.append({"descent": descent[0], **info, "force_scaled": fn / tf, "moment_scaled": mn / tm,
                     "max_rotation": s.max_rotation(), "stress_MPa": test.axial_force() / test.area,
                     "U_stretch": e["stretch"], "U_bend": e["bending"]})

    descent_core.MONITOR = monitor
    try:
        test.run(run, resume=True)
    finally:
        descent_core.MONITOR = None
        test.close()
    if comm.rank == 0 and rows:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
        write_text(args.out + ".csv", buf.getvalue())
        plot(rows, args.out + ".png")
        summary(rows)
    return 0


def summary(rows: list[dict]) -> None:
    """Per descent: iterations, and the iteration after which each recorded quantity stays
    within 1e-3 / 1e-4 of its final value."""
    for d in sorted({r["descent"] for r in rows}):
        rs = [r for r in rows if r["descent"] == d]
        n = len(rs)
        out = [f"descent {d}: {n} its, E {rs[0]['energy']:.6e} -> {rs[-1]['energy']:.6e}, scaled "
               f"{rs[0]['scaled']:.1e} -> {rs[-1]['scaled']:.1e}"]
        for key in ("stress_MPa", "U_stretch", "U_bend"):
            final = rs[-1][key]
            rel = np.array([abs(r[key] / final - 1) for r in rs])
            for tol in (1e-3, 1e-4):
                bad = np.nonzero(rel > tol)[0]
                out.append(f"{key}<{tol:g} from it {bad[-1] + 2 if len(bad) else 1}")
        print("; ".join(out), flush=True)


def plot(rows: list[dict], path: str) -> None:
    """Energy above the descent's end, scaled residual and the recorded quantities' distance
    from their end values, per iteration, one line per descent."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2), constrained_layout=True)
    for d in sorted({r["descent"] for r in rows}):
        rs = [r for r in rows if r["descent"] == d]
        its = np.arange(1, len(rs) + 1)
        e = np.array([r["energy"] for r in rs])
        # rebases shift the discrete energy slightly: the gap is only indicative after one
        axes[0].semilogy(its, np.maximum(e - e[-1], 1e-16) / abs(e[-1]), label=f"descent {d}")
        axes[1].semilogy(its, [r["scaled"] for r in rs])
        for key, ls in (("stress_MPa", "-"), ("U_bend", ":")):
            v = np.array([r[key] for r in rs])
            axes[2].semilogy(its, np.maximum(np.abs(v / v[-1] - 1), 1e-16), ls, color=f"C{d - 1}")
    axes[0].set(xlabel="descent iteration", ylabel="(E - E_end) / |E_end|", title="energy above the end state")
    axes[1].set(xlabel="descent iteration", ylabel="residual / tolerance", title="scaled residual")
    axes[2].set(xlabel="descent iteration", ylabel="|q / q_end - 1|",
                title="recorded quantities\n(solid: stress, dotted: U_bend)")
    axes[0].legend(fontsize=7)
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
