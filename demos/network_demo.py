# ---
# jupyter:
#   jupytext:
#     formats: py:percent
# ---

# %% [markdown]
# # A fiber network, from generation to picture
#
# This demo builds the network of the paper's study (Koren et al., Methods 2.2.1):
#
# 1. an FCC lattice of $n^3$ cubic cells of edge $a$ (here $n = 10$, $a = 9.5$ um, a
#    95 um box), each interior site bonded to its 12 nearest neighbours;
# 2. random bond dilution until the *pruned* network (no node of degree $\le 1$, only
#    clusters touching both the bottom $y = 0$ and the top $y = L$) has mean
#    connectivity $\langle z \rangle = 3.7$;
# 3. a random displacement of every node inside a ball of radius $R$ (in the face plane
#    for nodes on a face), which gives a spread of fiber lengths and orientations;
# 4. every fiber split into two straight beam elements.
#
# It prints the statistics of the paper's Fig. S2 and the initial nematic order parameter
# $S = \frac12 \langle 3 \cos^2\theta - 1 \rangle$ (paper Eq. 8, $\theta$ the angle to
# the stretch axis $y$), and writes the network file, a picture and the histograms.
#
# Run: `python demos/network_demo.py --out demo-output` (add `--quick` for a small one).

# %%
import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from fenics_fibers.io.msh import write_msh
from fenics_fibers.network import LatticeParameters, generate_network, network_statistics, preset
from fenics_fibers.plotting.render import render_network

parser = argparse.ArgumentParser(description=__doc__)
parser.add_argument("--out", default="demo-output")
parser.add_argument("--quick", action="store_true", help="a small network (for tests)")
args, _ = parser.parse_known_args()
out = Path(args.out)
out.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## Generation
# The `paper` preset fixes $n$, $a$, $R = 4$ um and a minimum fiber length of 1 um;
# the fiber radius is $r = 150$ nm (diameter 300 nm).

# %%
params = preset("tiny" if args.quick else "paper")
network = generate_network(LatticeParameters(z=3.7, seed=1, **params))
stats = network_statistics(network)
print(json.dumps({k: stats[k] for k in ("nodes", "crosslinks", "joints", "fibers", "elements",
                                        "mean_z", "max_degree", "nop")}, indent=2))
print("fiber length (um):", {k: round(v, 2) for k, v in stats["fiber_length"].items()})

# %% [markdown]
# ## Files and pictures
# The canonical file is gmsh `.msh` 4.1 with vertex groups for the six faces and
# per-element `fiber_id` and `radius`.

# %%
write_msh(network, out / "network.msh")
render_network(network, out / "network.png", field=network.fiber_length[network.element_fiber],
               title="fiber length (um)")

# %% [markdown]
# Connectivity histogram (paper Fig. S2B) and fiber length histogram (Fig. S2C).

# %%
fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.5))
hist = stats["connectivity_histogram"]
degrees = np.array(sorted(hist))
a1.bar(degrees, [hist[d] / sum(hist.values()) for d in degrees])
a1.set(xlabel="connectivity z of a node", ylabel="probability", title=f"<z> = {stats['mean_z']:.2f}")
a2.hist(network.fiber_length, bins=30, density=True)
a2.set(xlabel="fiber length (um)", ylabel="probability density")
fig.tight_layout()
fig.savefig(out / "network_histograms.png", dpi=120)
print(f"wrote {out / 'network.msh'}, {out / 'network.png'}, {out / 'network_histograms.png'}")
