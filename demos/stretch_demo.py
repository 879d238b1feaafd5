# ---
# jupyter:
#   jupytext:
#     formats: py:percent
# ---

# %% [markdown]
# # Stretching a fiber network, and probing it locally
#
# This demo is the paper's study in miniature (Koren et al., Methods 2.2): a diluted FCC
# network of welded, geometrically exact beams is stretched along $y$, and at every
# recorded strain a few central crosslinks are probed to measure the local stiffness a
# cell would feel.
#
# ## The model
# Every node carries a displacement $u$ and a rotation vector $\theta$. On a straight
# element with unit tangent $t_0$ the rotation $R = \exp(\operatorname{skew}\theta)$ gives
# the material strains of the Simo-Reissner beam
#
# $$ \Gamma = R^T (t_0 + u') - t_0, \qquad K = \operatorname{axial}(R^T R'), $$
#
# and a round fiber of radius $r$ ($A = \pi r^2$, $I = \pi r^4/4$, $J = 2I$) stores
#
# $$ W = \tfrac12 EA\,\Gamma_t^2 + \tfrac12 EI\,|K_\perp|^2 + \tfrac12 GJ\,K_t^2
#       + \tfrac12 k_s GA\,|\Gamma_\perp|^2 $$
#
# per unit length: stretching $U_s$, bending $U_b$, torsion $U_t$ and shear $U_{sh}$.
# We write that law here in UFL, one line per term, and hand it to the beam system.

# %%
import argparse
from pathlib import Path

import ufl

from fenics_fibers._mpi import MPI
from fenics_fibers.analysis.curves import critical_strain
from fenics_fibers.network import LatticeParameters, generate_network, network_statistics
from fenics_fibers.plotting.curves import plot_stretch
from fenics_fibers.scenes.probes import ProbeOptions
from fenics_fibers.scenes.tensile import TensileOptions, TensileTest

parser = argparse.ArgumentParser()
parser.add_argument("--out", default="demo-output/stretch")
parser.add_argument("--quick", action="store_true", help="a tiny network and a short stretch (for tests)")
args, _ = parser.parse_known_args()
comm = MPI.COMM_WORLD


def energy_density(strains, t0, EA, GAs, GJ, EI):
    G_t = ufl.dot(strains.Gamma, t0)  # axial strain  Gamma_t
    G_perp = strains.Gamma - G_t * t0  # shear strain  Gamma_perp
    K_t = ufl.dot(strains.K, t0)  # twist         K_t
    K_perp = strains.K - K_t * t0  # curvature     K_perp
    return {
        "stretch": 0.5 * EA * G_t**2,  # 1/2 EA Gamma_t^2
        "bending": 0.5 * EI * ufl.dot(K_perp, K_perp),  # 1/2 EI |K_perp|^2
        "torsion": 0.5 * GJ * K_t**2,  # 1/2 GJ K_t^2
        "shear": 0.5 * GAs * ufl.dot(G_perp, G_perp),  # 1/2 ks GA |Gamma_perp|^2
    }


# %% [markdown]
# ## The network
# An $n^3$ FCC lattice of 5 um cells, diluted to $\langle z \rangle = 3.7$ after pruning,
# nodes jittered by up to 2 um, fibers of radius $r = 150$ nm in two elements each.

# %%
cells = 3 if args.quick else 6
network = generate_network(LatticeParameters(cells=cells, cell_size=5.0, z=3.7, jitter=2.0, seed=1, radius=0.15))
stats = network_statistics(network)
if comm.rank == 0:
    print(f"{stats['nodes']} nodes, {stats['crosslinks']} crosslinks, {stats['fibers']} fibers, "
          f"<z> = {stats['mean_z']:.3f}, box {network.size[1]:.0f} um")

# %% [markdown]
# ## Boundary conditions and the stretch
# Bottom face $u_y = 0$, top face $u_y = \varepsilon L$, lateral faces free, rotations
# free; two pins on the bottom remove the rigid motions left (see
# `fenics_fibers.scenes.tensile`). The solver chooses its steps; where a fiber snaps
# through and Newton cycles, a descent on the energy takes over (Newton on the energy
# with a shift chosen from the inertia of the tangent, and Levenberg-Marquardt where that
# stalls; every accepted step lowers the energy).
#
# At every recorded strain the nominal stress $\sigma = F_y / (L_x L_z)$, the differential
# modulus $K = d\sigma/d\varepsilon$ (from the tangent, one linear solve), the energies, and
# the nematic order $S = \frac12\langle 3\cos^2\theta - 1\rangle$ are written, and the
# probes give $k = 1/(K^{-1})_{ii}$ along $x$ and $y$ at central crosslinks.

# %%
options = TensileOptions(max_strain=0.1 if args.quick else 0.45, record_every=0.05,
                         probes=ProbeOptions(count=3 if args.quick else 8, methods=("tangent",)))
test = TensileTest(network, options, comm=comm, energy=energy_density)
rows = test.run(args.out)

# %% [markdown]
# ## Results
# `global.csv` holds one row per recorded strain, `probes.csv` one row per node,
# direction and strain; `fenics-fibers plot` draws them.

# %%
if comm.rank == 0:
    for r in rows:
        print(f"strain {r['strain']:.3f}  stress {r['stress_MPa'] * 1e6:9.3f} Pa  K {r['modulus_MPa'] * 1e6:9.2f} Pa  "
              f"Us/Ub {r['Us_over_Ub']:.3f}  S {r['nop']:.3f}")
    eps = critical_strain(rows)
    print("critical strain (Us = Ub):", "not reached" if eps is None else f"{eps:.3f}")
    for f in plot_stretch(args.out):
        print("wrote", f)
