"""Commands that solve or report: ``stretch``, ``solve`` (scene files), ``study`` and ``plot``."""

from __future__ import annotations

import argparse
from pathlib import Path

from fenics_fibers.cli.common import (Progress, add_force_option, add_radius_options, is_root, nonzero, positive,
                                      radius_from_args, status)
from fenics_fibers.cli.options import add_solver_flags, solver_from_args
from fenics_fibers.errors import InputError

__all__ = ["COMMANDS", "add_model_options"]


def add_model_options(p: argparse.ArgumentParser) -> None:
    """The beam model and material options, and every solver option (:mod:`fenics_fibers.cli.options`)."""
    g = p.add_argument_group("model")
    g.add_argument("--model", default="reissner", choices=["reissner", "linear", "truss"],
                   help="beam model (default reissner: geometrically exact)")
    g.add_argument("--element", default="P1P1", help="discretisation: P1P1 (default), P2P1, P2P1-q3, ...")
    g.add_argument("--E", type=positive(), default=10.0, help="Young's modulus in MPa (default 10)")
    g.add_argument("--nu", type=float, default=0.3, help="Poisson ratio (default 0.3)")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_solver_flags(p)


def _stretch_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("stretch", help="uniaxial tensile test with local stiffness probes",
                       description="Stretch (or, with a negative --max-strain, compress) a network along y, or "
                       "--axis (bottom u_y = 0, top u_y = strain * L, lateral faces free), and record stress, "
                       "modulus, energies, nematic order and local probes.")
    p.add_argument("network", help="network file (.msh, or any importable line mesh)")
    add_radius_options(p)
    p.add_argument("--axis", choices=("x", "y", "z"), default="y", help="loading axis (default y)")
    p.add_argument("--grips", choices=("sliding", "fixed-base", "clamped"), default="sliding",
                   help="how the base and loaded faces are held across the axis: sliding (free in their planes, "
                        "default), fixed-base (base face: all translations zero), clamped (both faces held "
                        "across the axis)")
    p.add_argument("--held-rotations", choices=("none", "base", "both"), default="none",
                   help="faces whose nodal rotations are held: none (default), base, or both (base and loaded face)")
    p.add_argument("--max-strain", type=nonzero(), default=0.63,
                   help="maximum strain (default 0.63; negative: compression)")
    p.add_argument("--record-every", type=positive(), default=0.025, help="strain between records (default 0.025)")
    p.add_argument("--probes", type=positive(int, allow_zero=True), default=14,
                   help="number of probe nodes near the centre (default 14; 0: none)")
    p.add_argument("--probe-nodes", help="explicit probe nodes, comma separated (network node indices)")
    p.add_argument("--probe-method", default="tangent",
                   help="comma-separated probe methods: tangent, force, displacement (default tangent)")
    p.add_argument("--probe-displacement", type=positive(), default=0.2,
                   help="amplitude of the displacement probe in um (default 0.2, as the paper)")
    p.add_argument("--probe-linearity-tolerance", type=positive(), default=0.1, metavar="TOL",
                   help="a force or displacement probe row counts as linear (linear = 1 in probes.csv, kept in "
                   "the summaries) if it needed no descent, |k/k_tangent - 1| <= TOL and the energy it "
                   "released is <= TOL times its work (default 0.1)")
    p.add_argument("--no-fields", action="store_true", help="do not write VTU fields")
    add_model_options(p)
    p.add_argument("-o", "--out", required=True, help="output folder")
    p.add_argument("--resume", action="store_true", help="continue a killed run from its checkpoint")
    add_force_option(p)
    p.add_argument("--checkpoint-every", type=positive(float, allow_zero=True), default=600.0, metavar="SECONDS",
                   help="also checkpoint between records after this much wall time (default 600 s; 0: every step)")
    p.set_defaults(func=_stretch)


def _stretch(args: argparse.Namespace) -> int:
    from fenics_fibers.io.meshio_io import read_network
    from fenics_fibers.scenes.probes import ProbeOptions
    from fenics_fibers.scenes.tensile import TensileOptions, TensileTest

    newton, continuation, descent = solver_from_args(args)  # checked before any file is read
    net = read_network(args.network)
    nodes = None
    if args.probe_nodes is not None:
        try:
            nodes = [int(v) for v in args.probe_nodes.split(",") if v.strip()]
        except ValueError:
            raise InputError("probe nodes must be integers", field="--probe-nodes", value=args.probe_nodes) from None
    methods = tuple(m.strip() for m in args.probe_method.split(",") if m.strip())
    probes = ProbeOptions(count=args.probes if nodes is None else len(nodes), nodes=nodes, methods=methods,
                          displacement=args.probe_displacement, linearity_tolerance=args.probe_linearity_tolerance)
    opts = TensileOptions(axis=args.axis, grips=args.grips, held_rotations=args.held_rotations,
                          max_strain=args.max_strain, record_every=args.record_every, model=args.model,
                          element=args.element, E=args.E, nu=args.nu, radius=radius_from_args(args), probes=probes,
                          fields=not args.no_fields, check_stability=continuation.check_stability,
                          newton=newton, continuation=continuation, descent=descent)
    from fenics_fibers.io.outdir import claim_output

    test = TensileTest(net, opts, source=args.network)
    try:
        with claim_output(args.out, resume=args.resume, force=args.force, inputs=[args.network]), \
                Progress(abs(test.strains[-1]), "stretch", enabled=not (args.no_progress or args.quiet)) as bar:
            rows = test.run(args.out, resume=args.resume, checkpoint_every=args.checkpoint_every,
                            progress=lambda lam, c: bar.update(abs(lam), f"strain {lam:.4f}  steps {c['steps']}  "
                                                               f"newton {c['newton_iterations']}  "
                                                               f"fallbacks {c['fallbacks']}"))
    finally:
        test.close()
    from fenics_fibers.analysis.curves import critical_strain

    eps = critical_strain(rows)
    last = rows[-1]
    status(f"done: strain {last['strain']:.3f}, stress {last['stress_MPa']:.4g} MPa, modulus {last['modulus_MPa']:.4g} "
         f"MPa, Us/Ub {last['Us_over_Ub']:.3g}, eps_cr {'none' if eps is None else f'{eps:.4f}'}; "
         f"results in {args.out}")
    return 0


def _contract_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("contract", help="a contracting spherical cell in a network (radial pull, far faces held)",
                       description="Cut the fibers at a sphere (the cell), remove what lies inside, hold the six "
                       "faces and move the surface nodes radially inwards by contraction * R; record the "
                       "contraction force, energies and work (global.csv) and shell profiles of radial "
                       "displacement, energy density and radial fiber order (profiles.csv).",
)
    p.add_argument("network", help="network file (.msh, or any importable line mesh)")
    add_radius_options(p)
    p.add_argument("--cell-radius", type=positive(), default=5.0, metavar="R", help="cell radius in um (default 5)")
    p.add_argument("--centre", metavar="X,Y,Z", help="cell centre in um (default: the centre of the box)")
    p.add_argument("--max-contraction", type=positive(), default=0.3,
                   help="largest contraction, a fraction of the radius in (0, 1) (default 0.3)")
    p.add_argument("--record-every", type=positive(), default=0.05, help="contraction between records (default 0.05)")
    p.add_argument("--attachment", choices=("hinged", "clamped"), default="hinged",
                   help="surface nodes free to rotate (hinged, default) or clamped")
    p.add_argument("--bins", type=positive(int), default=8, help="distance shells of profiles.csv (default 8)")
    p.add_argument("--probes-per-shell", type=positive(int, allow_zero=True), default=3, metavar="N",
                   help="crosslinks per shell probed along and across the radial direction (default 3; 0: none)")
    p.add_argument("--no-fields", action="store_true", help="do not write VTU/XDMF fields")
    add_model_options(p)
    p.add_argument("-o", "--out", required=True, help="output folder")
    p.add_argument("--resume", action="store_true", help="continue a killed run from its checkpoint")
    add_force_option(p)
    p.set_defaults(func=_contract)


def _contract(args: argparse.Namespace) -> int:
    from fenics_fibers.io.meshio_io import read_network
    from fenics_fibers.io.outdir import claim_output
    from fenics_fibers.scenes.contraction import CellContraction, ContractionOptions

    newton, continuation, descent = solver_from_args(args)  # checked before any file is read
    centre = None
    if args.centre is not None:
        try:
            centre = tuple(float(v) for v in args.centre.split(","))
        except ValueError:
            centre = ()
        if len(centre) != 3:
            raise InputError("expected three numbers x,y,z (um)", field="--centre", value=args.centre)
    opts = ContractionOptions(radius=args.cell_radius, centre=centre, max_contraction=args.max_contraction,
                              record_every=args.record_every, attachment=args.attachment, bins=args.bins,
                              probes_per_shell=args.probes_per_shell,
                              model=args.model, element=args.element, E=args.E, nu=args.nu,
                              fiber_radius=radius_from_args(args), fields=not args.no_fields, newton=newton,
                              continuation=continuation, descent=descent)
    net = read_network(args.network)
    test = CellContraction(net, opts, source=args.network)
    try:
        with claim_output(args.out, resume=args.resume, force=args.force, inputs=[args.network]), \
                Progress(test.records[-1], "contract", enabled=not (args.no_progress or args.quiet)) as bar:
            rows = test.run(args.out, resume=args.resume,
                            progress=lambda lam, c: bar.update(lam, f"contraction {lam:.3f}  steps {c['steps']}  "
                                                               f"fallbacks {c['fallbacks']}"))
    finally:
        test.close()
    last = rows[-1]
    status(f"done: contraction {last['contraction']:.3f}, force {last['contraction_force_uN']:.4g} uN, "
           f"U {last['U_total']:.4g} uN um, Us/Ub {last['Us_over_Ub']:.3g}; results in {args.out}")
    return 0


def _solve_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("solve", help="solve a scene file (any beam structure, TOML)",
                       description="Solve the static problem of a TOML scene file through its load steps; "
                       "writes nodes.csv, reactions.csv, energies.csv, fields and a step log.")
    p.add_argument("scene", help="scene file (.toml)")
    p.add_argument("-o", "--out", required=True, help="output folder")
    add_force_option(p)
    p.set_defaults(func=_solve)


def _solve(args: argparse.Namespace) -> int:
    from fenics_fibers.scenes.scene import load_scene, run_scene

    from fenics_fibers.io.outdir import claim_output

    scene = load_scene(args.scene)
    with claim_output(args.out, force=args.force, inputs=[args.scene, scene.mesh]):
        rows = run_scene(scene, args.out)
    status(f"done: {len(rows)} steps, final energy {rows[-1]['U_total']:.6g} uN um; results in {args.out}")
    return 0


def _study_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("study", help="run a parameter study (z x diameter x seeds), resumable",
                       description="Run every (z, diameter, seed) tensile test of a study file, spread over the "
                       "MPI ranks (one rank per run, or with fewer runs left than ranks a group of ranks "
                       "per run); completed runs are skipped and interrupted ones resume. Then write summary "
                       "tables and figures.")
    p.add_argument("study", help="study file (.toml)")
    p.add_argument("-o", "--out", required=True, help="output folder")
    add_force_option(p)
    p.add_argument("--no-figures", action="store_true", help="tables only")
    p.add_argument("--report-only", action="store_true",
                   help="run nothing: write the tables and figures of the runs already complete in --out "
                   "(for example while other runs of the grid are still going)")
    p.set_defaults(func=_study)


def _study(args: argparse.Namespace) -> int:
    from fenics_fibers.scenes.study import load_study, run_study

    study = load_study(args.study)
    if args.report_only:
        from fenics_fibers.analysis.study import collect_runs, summarize_study

        outcome = []
        if not (Path(args.out) / "runs").is_dir():
            raise InputError("no runs in this output folder (run the study first)", file=args.out,
                             field="--report-only")
        if is_root():
            summarize_study(study, args.out)
            done = {r["run"] for r in collect_runs(study, Path(args.out))}
            outcome = [{"run": r.name, "status": "complete" if r.name in done else "not complete (left out)"}
                      for r in study.runs()]
    else:
        from fenics_fibers.io.outdir import claim_output

        with claim_output(args.out, force=args.force, study=True, inputs=[args.study]):
            outcome = run_study(study, args.out, quiet=args.quiet)
    if is_root():
        if not args.no_figures:
            try:
                from fenics_fibers.plotting.study import plot_study
            except ModuleNotFoundError:
                plot_study = None
            if plot_study is not None:
                plot_study(args.out)
        for s in outcome:
            status(f"{s['run']}: {s['status']}")
    return 0


def _plot_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plot", help="plot the results of a stretch (matplotlib PNGs)",
                       description="Draw the curves of a finished (or running) stretch: stress and modulus "
                       "against strain, the energies and Us/Ub, and the probes' fold changes and anisotropy "
                       "(PNG files in the run folder).")
    p.add_argument("folder", help="output folder of fenics-fibers stretch")
    p.add_argument("--format", default="png", metavar="FMT",
                   help="figure formats, comma separated: png, svg, pdf (default png)")
    p.set_defaults(func=_plot)


def _plot(args: argparse.Namespace) -> int:
    from fenics_fibers.plotting.curves import plot_stretch

    formats = tuple(f.strip().lower() for f in args.format.split(",") if f.strip())
    files = plot_stretch(args.folder, formats) if is_root() else []
    status("wrote " + ", ".join(str(f) for f in files))
    return 0


#: Example command lines per command (shown under ``--help``).
EXAMPLES = {
    "stretch": ["fenics-fibers stretch net.msh --out run",
                "fenics-fibers stretch net.msh --max-strain 0.4 --probes 6 --probe-method tangent,force --out run",
                "fenics-fibers stretch net.msh --out run --resume   # continue a killed run",
                "mpiexec -n 2 fenics-fibers stretch net.msh --rtol 1e-8 --descent qn --out run"],
    "contract": ["fenics-fibers contract net.msh --cell-radius 5 --max-contraction 0.3 --out cell",
                 "fenics-fibers contract net.msh --centre 20,20,20 --attachment clamped --probes-per-shell 5 --out cell"],
    "solve": ["fenics-fibers solve rollup.toml --out out   # scene files: README, 'Scene files'"],
    "study": ["fenics-fibers study benchmarks/study_paper.toml --out study",
              "mpiexec -n 24 fenics-fibers study benchmarks/study_paper.toml --out study",
              "fenics-fibers study benchmarks/study_paper.toml --out study --report-only"],
    "plot": ["fenics-fibers plot run", "fenics-fibers plot run --format png,pdf   # vector figures for a paper"],
}

#: The commands of this module, in help order.
COMMANDS = (_stretch_command, _contract_command, _solve_command, _study_command, _plot_command)
