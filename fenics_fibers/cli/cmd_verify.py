"""``fenics-fibers verify``: run the verification cases and print PASS/FAIL per row.

The quick subset (one N per series marked for it) takes a few minutes on one core;
``--full`` runs the whole refinement table of docs/verification.md. The exit status is 0
if every judged row passes, 1 otherwise.
"""

from __future__ import annotations

import argparse
import csv
import sys

from fenics_fibers.cli.common import echo

__all__ = ["COMMANDS"]


def _add(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "verify", help="check the installation against classical beam solutions (PASS/FAIL table)",
        description="Runs the verification cases (linear cantilever, roll-up, elastica, buckling, "
        "off-axis pull, reactions and energy = work) and compares each with its exact or "
        "independent reference. Exit status 1 if a row fails.",
)
    p.add_argument("--full", action="store_true", help="every N of every series (slow: tens of minutes)")
    p.add_argument("--only", action="append", default=[], metavar="TEXT",
                   help="only the series whose case or runner contains TEXT (repeatable)")
    p.add_argument("-o", "--out", metavar="FILE", help="also write the rows to this CSV file")
    p.set_defaults(func=_verify)


def _verify(args: argparse.Namespace) -> int:
    from fenics_fibers._mpi import COMM_WORLD
    from fenics_fibers.errors import InputError
    from fenics_fibers.verification.table import QUICK, SERIES, run_table, select

    chosen = select(SERIES if args.full else QUICK, args.only)
    if not chosen:
        raise InputError("no verification series matches", field="--only", value=args.only)
    echo(f"{'case':36s} {'element':8s} {'N':>4s} {'value':>12s} {'reference':>12s} {'error':>10s} "
         f"{'tolerance':>10s}  result")

    rows = run_table(chosen, comm=COMM_WORLD, subset=not args.full)
    failed = 0
    for r in rows:
        status = {True: "PASS", False: "FAIL", None: "-"}[r.passed]
        failed += r.passed is False
        ref = f"{r.reference:12.5g}" if r.reference is not None else f"{'':12s}"
        echo(f"{r.case:36s} {r.element:8s} {r.N:4d} {r.value:12.5g} {ref} {r.error:10.2e} {r.tolerance:>10s}  "
             f"{status}" + (f"  ({r.note})" if r.note and r.passed is False else ""))
    judged = sum(r.passed is not None for r in rows)
    echo(f"{judged - failed} of {judged} rows pass" + (f"; {failed} FAIL" if failed else ""))
    if args.out and COMM_WORLD.rank == 0:
        with open(args.out, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["case", "element", "N", "value", "reference", "error", "tolerance", "passed", "note"])
            for r in rows:
                w.writerow([r.case, r.element, r.N, r.value, r.reference, r.error, r.tolerance, r.passed, r.note])
    sys.stdout.flush()
    return 1 if failed else 0


#: Example command lines per command (shown under ``--help``).
EXAMPLES = {"verify": ["fenics-fibers verify", "fenics-fibers verify --only elastica --only roll-up",
                       "fenics-fibers verify --full -o verify.csv"]}

#: The commands of this module.
COMMANDS = (_add,)
