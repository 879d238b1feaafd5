"""The ``fenics-fibers microrheology`` command (optical-tweezers analysis, the paper's Eq. 1).

``fenics-fibers microrheology DATA.csv --trap-stiffness K --bead-radius A --frequency F --out DIR``
reads trap and bead traces, fits amplitude and phase at F, evaluates
``G = Re{kappa / (6 pi a) (A_trap / A_bead exp(i dphi) - 1)}`` per bead and direction and
writes ``measurements.csv``, ``beads.csv``, ``summary.csv``, ``microrheology.json`` and
``microrheology.png`` into DIR (see ``docs/microrheology.md``). Numbers are parsed here,
not by argparse, so that a bad value gives the usual one-line error and exit status 2.
"""

from __future__ import annotations

import argparse
import math

from fenics_fibers.cli.common import add_force_option, echo, rank, status
from fenics_fibers.errors import InputError

__all__ = ["COMMANDS", "parse_number"]


def parse_number(text: str, option: str, *, integer: bool = False, positive: bool = True,
                 minimum: float | None = None) -> float | int:
    """A command-line number, with an :class:`InputError` naming the option on failure.

    Args:
        text: The text given on the command line.
        option: The option name (for the message), e.g. ``--trap-stiffness``.
        integer: Require an integer.
        positive: Require a value > 0.
        minimum: Require a value >= minimum.

    Returns:
        The number (int if ``integer``); its unit is that of the option.
    """
    try:
        value = int(text) if integer else float(text)
    except ValueError:
        kind = "an integer" if integer else "a number"
        raise InputError(f"not {kind}", field=option, value=text) from None
    if not math.isfinite(value):
        raise InputError("must be finite", field=option, value=text)
    if positive and value <= 0:
        raise InputError("must be > 0", field=option, value=value)
    if minimum is not None and value < minimum:
        raise InputError(f"must be >= {minimum:g}", field=option, value=value)
    return value


def _microrheology_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "microrheology", help="optical-tweezers microrheology: G, fold changes, anisotropy (paper Eq. 1)",
        description="Fit trap and bead oscillations (a cos + b sin + polynomial drift) at the driving "
        "frequency and compute G = Re{kappa/(6 pi a) (A_trap/A_bead exp(i dphi) - 1)} per bead and "
        "direction, fold changes against strain 0, Y/X anisotropy and mean +- s.e. over beads and samples. "
        "dphi = phi_trap - phi_bead (> 0 when the bead lags). CSV columns: time_s, trap_um, bead_um "
        "[, sample, bead_id, direction (x|y, y = stretch axis), strain (fraction)].")
    p.add_argument("data", metavar="DATA.csv", help="trace file (tidy CSV, one row per time sample)")
    p.add_argument("--trap-stiffness", required=True, metavar="K",
                   help="trap stiffness kappa in uN/um (= N/m; 1 pN/nm = 1e-3 uN/um)")
    p.add_argument("--bead-radius", required=True, metavar="A", help="bead radius a in um")
    p.add_argument("--frequency", required=True, metavar="F", help="trap oscillation frequency in Hz")
    p.add_argument("--drift-degree", default="1", metavar="D",
                   help="degree of the drift polynomial fitted with the oscillation "
                   "(default 1; 0 = offset only)")
    p.add_argument("--min-samples-per-period", default="4", metavar="N",
                   help="refuse traces sampled more coarsely (default 4)")
    p.add_argument("-o", "--out", required=True, metavar="DIR", help="output folder (created if needed)")
    p.add_argument("--no-plot", action="store_true", help="do not write microrheology.png")
    add_force_option(p)
    p.set_defaults(func=_microrheology)


def _microrheology(args: argparse.Namespace) -> int:
    from fenics_fibers.analysis.microrheology import run_microrheology

    kappa = parse_number(args.trap_stiffness, "--trap-stiffness")
    a = parse_number(args.bead_radius, "--bead-radius")
    from fenics_fibers.units import check_length

    check_length(a, "bead radius", field="--bead-radius", shown=args.bead_radius)
    f = parse_number(args.frequency, "--frequency")
    d = parse_number(args.drift_degree, "--drift-degree", integer=True, positive=False, minimum=0)
    if d > 10:
        raise InputError("must be <= 10", field="--drift-degree", value=d)
    spp = parse_number(args.min_samples_per_period, "--min-samples-per-period", minimum=2.0)
    if rank() != 0:  # serial analysis; only rank 0 reads and writes
        return 0
    from fenics_fibers.io.outdir import claim_output

    with claim_output(args.out, force=args.force, comm=None, inputs=[args.data]):
        res = run_microrheology(args.data, args.out, trap_stiffness=kappa, bead_radius=a, frequency=f,
                                drift_degree=int(d), min_samples_per_period=spp, plot=not args.no_plot)
    names = ", ".join(p.name for p in res["files"].values())
    status(f"wrote {args.out}: {names} ({len(res['measurements'])} measurements)")
    if not res["beads"]:
        status("no direction column: fold changes and anisotropy need direction x/y and strain 0")
        return 0
    table = {(r["strain"], r["quantity"]): r for r in res["summary"] if r["level"] == "samples"}
    beads = {(r["strain"], r["quantity"]): r for r in res["summary"] if r["level"] == "beads"}
    echo(f"{'strain':>7} {'G_x (Pa)':>10} {'G_y (Pa)':>10} {'fold x':>14} {'fold y':>14} {'Y/X':>14}  n")
    for e in sorted({k[0] for k in table}):
        cells = []
        for q in ("fold_change_x", "fold_change_y", "anisotropy_yx"):
            r = table[(e, q)] if table[(e, q)]["n"] >= 2 else beads[(e, q)]
            cells.append(f"{r['mean']:.3g} +- {r['sem']:.2g}".rjust(14))
        n = f"{table[(e, 'G_y_Pa')]['n']} samples, {beads[(e, 'G_y_Pa')]['n']} beads"
        echo(f"{100 * e:6.1f}% {table[(e, 'G_x_Pa')]['mean']:10.4g} {table[(e, 'G_y_Pa')]['mean']:10.4g} "
             + " ".join(cells) + f"  {n}")
    return 0


#: Example command lines per command (shown under ``--help``).
EXAMPLES = {"microrheology": ["fenics-fibers microrheology traces.csv --trap-stiffness 1e-4 --bead-radius 1.75 "
                              "--frequency 2 --out mr"]}

#: The commands of this module.
COMMANDS = (_microrheology_command,)
