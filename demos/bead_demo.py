# ---
# jupyter:
#   jupytext:
#     formats: py:percent
# ---

# %% [markdown]
# # Virtual beads and optical tweezers on one axis
#
# The paper measures local stiffness with 3.5 um beads in optical traps and simulates it
# with single-node displacements. Here both sides meet:
#
# 1. **Simulation.** Rigid beads of radius $a = 1.75$ um sit in a network that is
#    stretched along $y$. At each strain the bead stiffness along $e$ is
#    $k = 1/(K_q^{-1})_{ee}$, from the $6\times 6$ stiffness $K_q$ of the bead's rigid
#    motions (the bead free to rotate and to move sideways, as in a trap), and the
#    single-node probe gives $k_{node} = 1/(K^{-1})_{ii}$ at central crosslinks.
#    A bead in an elastic continuum has $k = 6\pi a G$, so $G_{eff} = k/(6\pi a)$.
# 2. **Measurement.** For each simulated bead, strain and direction we synthesise what
#    the tweezers would record: the trap oscillates at $f = 2$ Hz with 1 um amplitude and
#    the bead follows $X_{bead} = \kappa X_{trap}/(\kappa + 6\pi a G^*)$ with
#    $G^* = G_{eff}(1 + 0.2 i)$, plus noise and drift. Eq. 1 of the paper,
#    $G = \mathrm{Re}\{\kappa/(6\pi a)\,(A_{trap}/A_{bead}\, e^{i\Delta\phi} - 1)\}$, recovers $G$.
#
# One plot then shows the fold change $G(\varepsilon)/G(0)$ in $x$ and $y$ from the beads
# (simulated), from the single nodes (simulated) and from the tweezers analysis.

# %%
import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from fenics_fibers._mpi import MPI
from fenics_fibers.analysis.statistics import mean_se
from fenics_fibers.analysis.microrheology import MeasurementKey, Trace, analyse_traces, bead_table
from fenics_fibers.network import LatticeParameters, generate_network
from fenics_fibers.plotting.curves import save_figure
from fenics_fibers.scenes.beads import BeadOptions
from fenics_fibers.scenes.probes import ProbeOptions
from fenics_fibers.scenes.tensile import TensileOptions, TensileTest

parser = argparse.ArgumentParser()
parser.add_argument("--out", default="demo-output/beads")
parser.add_argument("--quick", action="store_true")
args, _ = parser.parse_known_args()
comm = MPI.COMM_WORLD
out = Path(args.out)

# %% [markdown]
# ## The stretched network with beads

# %%
cells = 5 if args.quick else 8
network = generate_network(LatticeParameters(cells=cells, cell_size=5.0, z=3.7, jitter=2.0, seed=1, radius=0.1))
a = 1.75
options = TensileOptions(max_strain=0.1 if args.quick else 0.3, record_every=0.05, fields=False,
                         probes=ProbeOptions(count=4 if args.quick else 10),
                         beads=BeadOptions(count=2 if args.quick else 6, radius=a, seed=2))
test = TensileTest(network, options, comm=comm)
test.run(out / "stretch")
beads = [r for r in test.bead_rows if r["method"] == "tangent"]

# %% [markdown]
# ## Synthetic tweezers measurements of the simulated beads
# Trap stiffness $\kappa = 10^{-4}$ uN/um (0.1 pN/nm), 5 s at 2 Hz sampled at 200 Hz,
# 5 nm noise on both signals and a slow drift of the bead.

# %%
rng = np.random.default_rng(0)
kappa, f = 1e-4, 2.0
t = np.arange(0, 5.0, 1 / 200)
traces = []
for r in beads:
    G = r["k_uN_per_um"] / (6 * np.pi * a) * (1 + 0.2j)  # MPa, with some loss
    xt = np.exp(2j * np.pi * f * t)
    xb = kappa * xt / (kappa + 6 * np.pi * a * G)
    trap = np.real(xt) + 0.005 * rng.standard_normal(len(t))
    bead = np.real(xb) + 0.005 * rng.standard_normal(len(t)) + 0.01 * t / 5
    key = MeasurementKey(sample="sim", bead_id=str(r["bead"]), direction=r["direction"], strain=float(r["strain"]))
    traces.append(Trace(key, t, trap, bead))
measured = bead_table(analyse_traces(traces, trap_stiffness=kappa, bead_radius=a, frequency=f))

# %% [markdown]
# ## One plot
# Mean $\pm$ s.e. over beads (or nodes) of the fold change, against strain.

# %%
if comm.rank == 0:
    strains = sorted({float(r["strain"]) for r in beads})
    fig, ax = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for i, d in enumerate(("x", "y")):
        for label, rows, key, style in (
                ("beads, simulated (k / 6 pi a)", beads, "fold_change", "o-"),
                ("single nodes, simulated", [r for r in test.probe_rows if r["method"] == "tangent"],
                 "fold_change", "s--"),
                ("beads, tweezers analysis (Eq. 1)", measured, f"fold_change_{d}", "^:")):
            m, e = [], []
            for s in strains:
                if key.startswith("fold_change_"):
                    vals = [float(r[key]) for r in rows if abs(float(r["strain"]) - s) < 1e-9]
                else:
                    vals = [r[key] for r in rows if r["direction"] == d and abs(r["strain"] - s) < 1e-9]
                mu, se, _ = mean_se(vals)
                m.append(mu)
                e.append(0.0 if not np.isfinite(se) else se)
            ax[i].errorbar(np.array(strains) * 100, m, yerr=e, fmt=style, capsize=3, label=label)
        ax[i].set(xlabel="strain (%)", title=f"{d} ({'stretch axis' if d == 'y' else 'perpendicular'})")
    ax[0].set_ylabel("fold change of local stiffness")
    ax[1].legend(fontsize=8)
    out.mkdir(parents=True, exist_ok=True)
    save_figure(fig, out / "beads_vs_nodes_vs_tweezers.png")
    g = [r["G_eff_Pa"] for r in beads if r["strain"] == 0.0]
    print(f"bead G_eff at 0 % strain: {np.mean(g):.1f} Pa (mean over {len(g)}); wrote",
          out / "beads_vs_nodes_vs_tweezers.png")
