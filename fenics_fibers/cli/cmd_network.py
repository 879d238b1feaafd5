"""Commands on network files: ``network`` (generate), ``info`` and ``render``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from fenics_fibers.cli.common import add_radius_options, echo, positive, radius_from_args, rank, status
from fenics_fibers.errors import InputError

__all__ = ["COMMANDS"]


def _network_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("network", help="generate a diluted FCC fiber network (.msh)",
                       description="Generate a random fiber network: FCC lattice, bond dilution to a "
                       "target mean connectivity after pruning, node jitter (paper Methods 2.2.1).")
    p.add_argument("--preset", default="paper", help="parameter preset: paper, small, lattice19, tiny "
                   "(default: paper); options below override it")
    p.add_argument("--cells", type=int, help="FCC cells per axis (>= 2)")
    p.add_argument("--cell-size", type=float, metavar="A", help="cubic cell edge in um")
    p.add_argument("--z", type=float, default=3.7, help="target mean connectivity after pruning (default 3.7)")
    p.add_argument("--jitter", type=float, metavar="R", help="node jitter ball radius in um")
    add_radius_options(p)
    p.add_argument("--elements-per-fiber", type=int, metavar="M", help="elements per fiber (default 2)")
    p.add_argument("--min-fiber-length", type=float, metavar="L", help="re-draw fibers shorter than L um")
    p.add_argument("--seed", type=positive(int, allow_zero=True), default=0, help="random seed (>= 0, default 0)")
    p.add_argument("--picture", metavar="PNG", help="also render a picture of the network")
    p.add_argument("--export", metavar="FILE", help="also write VTU/XDMF for ParaView")
    p.add_argument("-o", "--out", "--output", dest="output", required=True, metavar="FILE.msh",
                   help="output network file")
    p.set_defaults(func=_network)


def _network(args: argparse.Namespace) -> int:
    from fenics_fibers.io.meshio_io import export_network
    from fenics_fibers.io.msh import write_msh
    from fenics_fibers.network import LatticeParameters, generate_network, network_statistics, preset

    params = preset(args.preset)
    for key, value in (("cells", args.cells), ("cell_size", args.cell_size), ("jitter", args.jitter),
                       ("elements_per_fiber", args.elements_per_fiber),
                       ("min_fiber_length", args.min_fiber_length), ("radius", radius_from_args(args))):
        if value is not None:
            params[key] = value
    out = Path(args.output)
    if out.suffix.lower() != ".msh":
        raise InputError("the network file must end in .msh", file=out, field="--out")
    net = generate_network(LatticeParameters(z=args.z, seed=args.seed, **params))
    stats = network_statistics(net)
    if rank() == 0:
        write_msh(net, out)
        if args.export:
            export_network(net, args.export)
        if args.picture:
            from fenics_fibers.plotting.render import render_network

            render_network(net, args.picture, field=net.fiber_length[net.element_fiber],
                           title="fiber length (um)")
    keys = ("nodes", "crosslinks", "fibers", "elements", "mean_z", "nop")
    status(f"wrote {out}: " + ", ".join(f"{k} {stats[k]:.4g}" if isinstance(stats[k], float) else f"{k} {stats[k]}"
                                      for k in keys)
         + f", fiber length {stats['fiber_length']['min']:.2f}-{stats['fiber_length']['max']:.2f} um "
         f"(mean {stats['fiber_length']['mean']:.2f})")
    return 0


def _info_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("info", help="print network statistics as JSON",
                       description="Read a network file (.msh, .inp, .vtu, ...) and print its statistics.")
    p.add_argument("file", help="network file")
    add_radius_options(p)
    p.set_defaults(func=_info)


def _info(args: argparse.Namespace) -> int:
    from fenics_fibers.io.meshio_io import read_network
    from fenics_fibers.network import network_statistics

    net = read_network(args.file, radius=radius_from_args(args))
    echo(json.dumps(network_statistics(net), indent=2))
    return 0


def _render_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("render", help="draw a network to a PNG (pyvista, off-screen)",
                       description="Render a network file off-screen to a PNG, its elements coloured by fiber "
                       "radius, fiber id or fiber length (needs the render extra: pip install "
                       "fenics-fibers[render]).")
    p.add_argument("file", help="network file")
    p.add_argument("-o", "--out", "--output", dest="output", required=True, metavar="PNG", help="output picture")
    p.add_argument("--field", default="radius", choices=["radius", "fiber_id", "length"],
                   help="colour by this per-element field (default radius)")
    add_radius_options(p)
    p.set_defaults(func=_render)


def _render(args: argparse.Namespace) -> int:
    from fenics_fibers.io.meshio_io import read_network
    from fenics_fibers.plotting.render import render_network

    net = read_network(args.file, radius=radius_from_args(args))
    if rank() == 0:
        if args.field == "length":
            render_network(net, args.output, field=net.fiber_length[net.element_fiber], title="fiber length (um)")
        else:
            render_network(net, args.output, field=args.field)
    status(f"wrote {args.output}")
    return 0


#: Example command lines per command (shown under ``--help``).
EXAMPLES = {
    "network": ["fenics-fibers network --preset paper --z 3.7 --diameter 0.3 --seed 1 -o net.msh",
                "fenics-fibers network --preset small --cells 4 --z 5.0 --elements-per-fiber 4 -o small.msh"],
    "info": ["fenics-fibers info net.msh", "fenics-fibers info network.inp --radius 0.15"],
    "render": ["fenics-fibers render net.msh -o net.png --field length"],
}

#: The commands of this module, in help order.
COMMANDS = (_network_command, _info_command, _render_command)
