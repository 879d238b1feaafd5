# ---
# jupyter:
#   jupytext:
#     formats: py:percent
# ---

# %% [markdown]
# # A cell contracting in a fiber network
#
# Cells pull on the matrix they live in; how far that pull reaches, and how it aligns the
# fibers around the cell, is what a cell's neighbours feel. Here one spherical cell of
# radius $R$ sits in a diluted FCC network of geometrically exact beams (the network of
# Koren et al., Methods 2.2). The fibers are cut where they cross the cell surface, what lies
# inside is removed, and the surface nodes are pulled radially inwards,
#
# $$ u_i = -\lambda R\, n_i, \qquad n_i = \frac{x_i - c}{|x_i - c|}, $$
#
# while the six faces of the box are held. The contraction $\lambda$ is the load parameter;
# the work of the surface reactions equals the stored energy as long as no fiber snaps.

# %%
import argparse
from pathlib import Path

import numpy as np

from fenics_fibers._mpi import MPI
from fenics_fibers.io.results import read_csv
from fenics_fibers.network import LatticeParameters, generate_network
from fenics_fibers.scenes.contraction import CellContraction, ContractionOptions

parser = argparse.ArgumentParser()
parser.add_argument("--out", default="demo-output/contraction")
parser.add_argument("--quick", action="store_true", help="a small network and a short contraction (for tests)")
args, _ = parser.parse_known_args()
comm = MPI.COMM_WORLD
out = Path(args.out)

# %% [markdown]
# ## The network and the cell
# A box of $6^3$ FCC cells of 9.5 um (57 um) with fibers of 300 nm diameter, and a cell of
# radius 5 um at its centre (a rounded fibroblast); the quick variant uses $4^3$ cells.

# %%
cells = 4 if args.quick else 6
net = generate_network(LatticeParameters(cells=cells, cell_size=9.5, z=3.7, jitter=4.0, min_fiber_length=1.0,
                                         seed=1, radius=0.15))
options = ContractionOptions(radius=5.0, max_contraction=0.2 if args.quick else 0.4, record_every=0.05 if args.quick
                             else 0.1, bins=8, fields=not args.quick)
test = CellContraction(net, options, comm=comm)
if comm.rank == 0:
    print(f"{len(test.surface)} fibers end on the cell; {test.network.num_nodes} nodes")

# %% [markdown]
# ## Contract
# Each record is an equilibrium with a positive definite tangent; `global.csv` holds the
# contraction force $P/R$ (the total inward pull, uN), the energies and the work, and
# `profiles.csv` the shells around the cell. Work - U is the error of the work quadrature (the
# parabola through the last three converged points: third order in the step, 2e-6 of U at
# steps of 0.0025 on the test network) until a fiber snaps; then it is the energy the snaps
# released.

# %%
try:
    rows = test.run(out)
finally:
    test.close()
if comm.rank == 0:
    for r in rows:
        print(f"lambda {r['contraction']:.2f}: force {r['contraction_force_uN']:.4g} uN, U {r['U_total']:.4g} uN um, "
              f"work - U {r['work_uN_um'] - r['U_total']:+.2e} uN um, Us/Ub {r['Us_over_Ub']:.3g}")

# %% [markdown]
# ## How far the pull reaches, and what a neighbour would feel
# Per shell of reference distance $r$: the mean radial displacement relative to the cell
# surface's ($u_r / \lambda R$, 1 at the surface), the fiber energy density, and the radial
# order $S_r = \langle (3 (t\cdot n)^2 - 1)/2 \rangle$ of the deformed fibers (0: random,
# 1: all pointing at the cell), and, from the probed crosslinks of each shell, the
# radial/tangential anisotropy of the local stiffness (fold change along $n$ over fold change
# across it; mean +- s.e. over the shell's probes).

# %%
if comm.rank == 0:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    prof = read_csv(out / "profiles.csv")
    summary = read_csv(out / "probe_summary.csv")
    fig, axes = plt.subplots(1, 4, figsize=(14, 3.4), constrained_layout=True)
    for lam in sorted({float(p["contraction"]) for p in prof if float(p["contraction"]) > 0}):
        sel = [p for p in prof if float(p["contraction"]) == lam]
        r = np.array([0.5 * (float(p["r_inner_um"]) + float(p["r_outer_um"])) for p in sel]) / options.radius
        axes[0].plot(r, [-float(p["u_radial_um"]) / (lam * options.radius) for p in sel], "o-", label=f"λ = {lam:.2f}")
        axes[1].semilogy(r, [float(p["energy_density_MPa"]) for p in sel], "o-")
        axes[2].plot(r, [float(p["radial_order"]) for p in sel], "o-")
        ani = [p for p in summary if float(p["contraction"]) == lam and p["quantity"] == "anisotropy_rt"]
        ra = np.array([0.5 * (float(p["r_inner_um"]) + float(p["r_outer_um"])) for p in ani]) / options.radius
        axes[3].errorbar(ra, [float(p["mean"]) for p in ani], yerr=[float(p["se"]) for p in ani], fmt="o-",
                         capsize=2)
    axes[0].set_ylabel("radial displacement / (λR) (–)")
    axes[1].set_ylabel("energy density (MPa)")
    axes[2].set_ylabel("radial order S_r (–)")
    axes[2].axhline(0.0, color="0.6", lw=0.8)
    axes[3].set_ylabel("radial / tangential anisotropy (–)")
    axes[3].axhline(1.0, color="0.6", lw=0.8)
    for ax in axes:
        ax.set_xlabel("distance from the cell centre r / R (–)")
    axes[0].legend(fontsize=8)
    fig.savefig(out / "profiles.png", dpi=130)
    print(f"wrote {out / 'profiles.png'}")
