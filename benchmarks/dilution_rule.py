"""What if the seed counted z before pruning? The connectivity of the load-bearing network.

    python benchmarks/dilution_rule.py [--cells 10] [--seeds 1 2 3] [--out benchmarks/results/dilution_rule]

fenics-fibers dilutes the FCC lattice until the *pruned* network (no node of degree <= 1,
only clusters touching the bottom and the top face) has the target mean connectivity z
(:mod:`fenics_fibers.network.generate`). The seed says only that "segments were randomly
eliminated from the network until a desired average connectivity value was achieved". If
it counted z over every node left with a bond, dangling ends and loose clusters included,
its load-bearing network (which is what carries stress; dangling trees carry none) is
better connected than the target. This script dilutes the same lattice with the same
random order of bond removals both ways and reports, for each target and seed, z before
and after pruning and the node and element counts (2 elements per fiber, as the seed).

Writes ``<out>.csv`` and ``<out>.md``. Generation only: seconds.
"""

from __future__ import annotations

import argparse
import csv
import io
import sys
from pathlib import Path

import numpy as np

import fenics_fibers._mpi  # noqa: F401  (MPI before DOLFINx)
from fenics_fibers.io.atomic import write_text
from fenics_fibers.network.generate import prune_bonds
from fenics_fibers.network.lattice import fcc_lattice


def mean_degree(bonds: np.ndarray, keep: np.ndarray) -> tuple[float, int]:
    """Mean degree over the nodes that have a bond, and their number."""
    kb = bonds[keep]
    n = len(np.unique(kb))
    return (2.0 * len(kb) / n if n else 0.0), n


def unpruned_dilution(cells: int, z: float, seed: int) -> dict:
    """Remove bonds in a random order until z, counted before pruning, reaches the target.

    Args:
        cells: FCC cells per axis.
        z: Target mean connectivity, counted over every node with a bond.
        seed: Seed of the removal order (numpy's PCG64).

    Returns:
        z and counts before and after pruning.
    """
    sites, bonds = fcc_lattice(cells)
    order = np.random.default_rng(seed).permutation(len(bonds))

    def keep_after(k: int) -> np.ndarray:
        keep = np.ones(len(bonds), dtype=bool)
        keep[order[:k]] = False
        return keep

    lo, hi = 0, len(bonds)
    while hi - lo > 1:  # z(lo) >= target > z(hi)
        mid = (lo + hi) // 2
        if mean_degree(bonds, keep_after(mid))[0] >= z:
            lo = mid
        else:
            hi = mid
    keep = keep_after(lo)
    z_raw, n_raw = mean_degree(bonds, keep)
    deg = np.bincount(bonds[keep].ravel(), minlength=len(sites))
    pruned = prune_bonds(len(sites), bonds, keep, sites[:, 1] == 0, sites[:, 1] == 2 * cells)
    z_pruned, n_pruned = mean_degree(bonds, pruned)
    f_raw, f_pruned = int(keep.sum()), int(pruned.sum())
    return {"cells": cells, "target_z": z, "seed": seed, "z_counted_before_pruning": round(z_raw, 4),
            "dangling_node_fraction": round(float((deg == 1).sum()) / n_raw, 4),
            "z_load_bearing": round(z_pruned, 4), "crosslinks_before": n_raw, "fibers_before": f_raw,
            "nodes_before": n_raw + f_raw, "elements_before": 2 * f_raw,
            "crosslinks_load_bearing": n_pruned, "fibers_load_bearing": f_pruned,
            "nodes_load_bearing": n_pruned + f_pruned, "elements_load_bearing": 2 * f_pruned}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cells", type=int, default=10, help="FCC cells per axis (default 10, the paper preset)")
    ap.add_argument("--z", type=float, nargs="+", default=[3.7, 5.0], help="target connectivities")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3], help="removal-order seeds")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/dilution_rule"), help="output stem")
    args = ap.parse_args(argv)
    if args.cells < 2:
        print(f"dilution_rule: --cells must be >= 2, got {args.cells}", file=sys.stderr)
        return 2
    rows = [unpruned_dilution(args.cells, z, s) for z in args.z for s in args.seeds]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    write_text(args.out.with_suffix(".csv"), buf.getvalue())
    cols = ["target_z", "seed", "z_counted_before_pruning", "dangling_node_fraction", "z_load_bearing",
            "nodes_before", "elements_before", "nodes_load_bearing", "elements_load_bearing"]
    md = io.StringIO()
    md.write("# z counted before pruning: the load-bearing network\n\n")
    md.write(f"Written by `python benchmarks/dilution_rule.py --cells {args.cells} --z "
             f"{' '.join(f'{z:g}' for z in args.z)} --seeds {' '.join(map(str, args.seeds))}`. fenics-fibers' own "
             "networks hit the target z after pruning (z_load_bearing = target).\n\n")
    md.write("| " + " | ".join(cols) + " |\n|" + "---|" * len(cols) + "\n")
    for r in rows:
        md.write("| " + " | ".join(str(r[c]) for c in cols) + " |\n")
    write_text(args.out.with_suffix(".md"), md.getvalue())
    print(md.getvalue())
    return 0


if __name__ == "__main__":
    sys.exit(main())
