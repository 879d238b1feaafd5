"""How much do the boundary conditions and the material move the global curve? A table of runs.

    python benchmarks/boundary_sensitivity.py RUN_DIR [RUN_DIR ...] [--out docs/results/sensitivity/table]

Each RUN_DIR is a finished ``fenics-fibers stretch`` (or study run) folder with ``meta.json``
and ``global.csv``, e.g. the same network stretched with ``--grips sliding``, ``fixed-base``
and ``clamped`` (fenics_fibers.scenes.tensile), or with another ``--nu``. For every run the
table gives its network, fiber diameter, grips, held face rotations and Poisson ratio, the critical strain
eps_cr (Us/Ub = 1, interpolated as :func:`fenics_fibers.analysis.curves.critical_strain`),
the initial modulus K(0), the fold change K/K(0), the nominal stress, Us/Ub and the Poisson
ratio of the lateral faces at a few strains, and the solver's effort and wall time.

Writes ``<out>.csv`` (one row per run), ``<out>.md`` and ``<out>.png`` (Us/Ub and K/K(0)
against strain). Post-processing only. Units: stress and modulus in Pa (the tables of the
runs are in MPa), strain dimensionless, time in s.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import sys
from pathlib import Path

import fenics_fibers._mpi  # noqa: F401  (MPI before DOLFINx)
from fenics_fibers.analysis.curves import critical_strain
from fenics_fibers.errors import InputError
from fenics_fibers.io.atomic import write_text
from fenics_fibers.io.results import read_csv

#: strains at which the table samples the curves
AT = (0.3, 0.4, 0.45, 0.6)
PA = 1e6  # Pa per MPa


def _at(rows: list[dict], strain: float, key: str) -> float:
    for r in rows:
        if abs(float(r["strain"]) - strain) < 1e-9:
            return float(r[key])
    return float("nan")


def run_row(run: Path) -> tuple[dict, list[dict]]:
    """The table row of one run and its global rows.

    Raises:
        InputError: The folder is not a finished run (no meta.json, global.csv or
            ``status`` complete), naming the file.
    """
    meta_file, table = run / "meta.json", run / "global.csv"
    for f in (meta_file, table):
        if not f.exists():
            raise InputError("not a run folder (missing file)", file=f)
    meta = json.loads(meta_file.read_text())
    if meta.get("status") != "complete":
        raise InputError("the run is not complete", file=meta_file, field="status", value=meta.get("status"))
    rows = [r for r in read_csv(table) if str(r.get("converged", "True")) in ("True", "true", "1", "1.0")]
    o = meta["options"]
    radius = o.get("radius")
    k0 = float(rows[0]["modulus_MPa"])
    row = {
        "run": run.name, "network": Path(str(meta.get("network"))).name,
        "nodes": meta["network_statistics"]["nodes"],
        "diameter_um": None if radius is None else round(2 * float(radius), 6),
        "grips": o.get("grips", "sliding"),
        "held_rotations": o.get("held_rotations", "none"), "nu": float(o["nu"]),
        "eps_cr": critical_strain(rows), "K0_Pa": k0 * PA,
    }
    for s in AT:
        pct = f"{100 * s:g}"
        row[f"K_over_K0_{pct}"] = _at(rows, s, "modulus_MPa") / k0
        row[f"stress_Pa_{pct}"] = _at(rows, s, "stress_MPa") * PA
        row[f"Us_over_Ub_{pct}"] = _at(rows, s, "Us_over_Ub")
        row[f"poisson_{pct}"] = _at(rows, s, "poisson")
    c = meta.get("counters", {})
    row.update({"steps": c.get("steps"), "fallbacks": c.get("fallbacks"), "factorizations": c.get("factorizations"),
                "wall_s": sum(float(r["wall_time_s"]) for r in rows), "ranks": meta.get("ranks")})
    return row, rows


def _fmt(v: object) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return "nan" if v != v else f"{v:.4g}"
    return str(v)


def markdown(rows: list[dict]) -> str:
    """The table as GitHub markdown (eps_cr in %)."""
    cols = ["run", "nodes", "diameter_um", "grips", "held_rotations", "nu", "eps_cr %", "K0_Pa"]
    cols += [f"K_over_K0_{100 * s:g}" for s in AT] + [f"stress_Pa_{100 * s:g}" for s in (0.4, 0.6)]
    cols += [f"Us_over_Ub_{100 * s:g}" for s in (0.3, 0.4)] + ["poisson_40", "steps", "factorizations", "wall_s"]
    out = io.StringIO()
    out.write("| " + " | ".join(cols) + " |\n|" + "---|" * len(cols) + "\n")
    for r in rows:
        eps = None if r["eps_cr"] is None else round(100 * r["eps_cr"], 2)
        vals = [eps if c == "eps_cr %" else r.get(c) for c in cols]
        out.write("| " + " | ".join(_fmt(v) for v in vals) + " |\n")
    return out.getvalue()


def plot(curves: dict[str, tuple[str, list[dict]]], path: Path) -> None:
    """Us/Ub and K/K(0) against strain, one line per run (solid: sliding grips, dashed:
    fixed base, dotted: clamped)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.5))
    colours = plt.get_cmap("tab20")
    for i, (name, (grips, rows)) in enumerate(curves.items()):
        style = {"color": colours(i % 20), "ls": {"sliding": "-", "fixed-base": "--"}.get(grips, ":"), "label": name}
        e = [float(r["strain"]) for r in rows[1:]]
        a.semilogy(e, [float(r["Us_over_Ub"]) for r in rows[1:]], **style)
        k0 = float(rows[0]["modulus_MPa"])
        b.semilogy([float(r["strain"]) for r in rows], [float(r["modulus_MPa"]) / k0 for r in rows], **style)
    a.axhline(1.0, color="r", lw=0.8)
    a.set(xlabel="strain", ylabel="Us / Ub")
    b.set(xlabel="strain", ylabel="K / K(0)")
    a.legend(fontsize=6.5)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path, help="finished run folders")
    ap.add_argument("--out", type=Path, default=Path("docs/results/sensitivity/table"),
                    help="output stem (.csv, .md, .png)")
    args = ap.parse_args(argv)
    try:
        table, curves = [], {}
        for run in args.runs:
            row, rows = run_row(run)
            table.append(row)
            curves[run.name] = (row["grips"], rows)
    except InputError as exc:
        print(f"boundary_sensitivity: {exc}", file=sys.stderr)
        return 2
    args.out.parent.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(table[0]), lineterminator="\n")
    w.writeheader()
    w.writerows(table)
    write_text(args.out.with_suffix(".csv"), buf.getvalue())
    write_text(args.out.with_suffix(".md"), "# Boundary and material sensitivity of the global curve\n\n"
               "Written by `python benchmarks/boundary_sensitivity.py " + " ".join(str(r) for r in args.runs)
               + "`.\n\n" + markdown(table))
    plot(curves, args.out.with_suffix(".png"))
    print(markdown(table))
    return 0


if __name__ == "__main__":
    sys.exit(main())
