# ---
# jupyter:
#   jupytext:
#     formats: py:percent
# ---

# %% [markdown]
# # A reduced parameter study: connectivity and fiber thickness
#
# The paper asks how the mean connectivity $\langle z \rangle$ and the fiber diameter $D_f$
# change global and local stiffening. A study is a grid of tensile tests; each run
# records, at every strain $\varepsilon$,
#
# * the global differential modulus $K(\varepsilon) = d\sigma/d\varepsilon$ and its fold
#   change $K(\varepsilon)/K(0)$,
# * the stretching-to-bending ratio $U_s/U_b$, whose crossing of 1 defines the critical
#   strain $\varepsilon_{cr}$,
# * the local stiffness $k = 1/(K^{-1})_{ii}$ at central crosslinks along $x$ and $y$, its
#   fold change $k(\varepsilon)/k(0)$ and the anisotropy
#   $A = [k_y(\varepsilon)/k_y(0)] / [k_x(\varepsilon)/k_x(0)]$ per node.
#
# Here: two connectivities, two diameters, one seed, small networks, so that it runs in a
# few minutes; `benchmarks/study_paper.toml` is the full grid of the paper.

# %%
import argparse
from pathlib import Path

from fenics_fibers._mpi import MPI
from fenics_fibers.io.results import read_csv
from fenics_fibers.scenes.study import Study, run_study

parser = argparse.ArgumentParser()
parser.add_argument("--out", default="demo-output/study")
parser.add_argument("--quick", action="store_true", help="tiny networks, 10 % strain (for tests)")
args, _ = parser.parse_known_args()
comm = MPI.COMM_WORLD

# %% [markdown]
# The study object is what a study file (TOML) describes; runs are spread over the MPI
# ranks and each writes a complete `stretch` folder under `runs/`.

# %%
study = Study(preset="tiny" if args.quick else "small", z=[3.7, 5.0], diameter=[0.2, 0.3], seeds=[1],
              probes=[3, 3], max_strain=0.1 if args.quick else 0.4, record_every=0.05, fields=not args.quick)
status = run_study(study, args.out, comm=comm, quiet=True)

# %% [markdown]
# ## Summary tables
# `summary/eps_cr_mean.csv` holds $\varepsilon_{cr}$ per $(z, D_f)$;
# `summary/local_stiffening.csv` the mean $\pm$ s.e. over probe nodes of the fold changes
# and of the anisotropy.

# %%
if comm.rank == 0:
    out = Path(args.out)
    for s in status:
        print(s["run"], s["status"])
    for r in read_csv(out / "summary" / "eps_cr_mean.csv"):
        print(f"z = {r['z']}, D = {float(r['diameter_um']) * 1000:.0f} nm: eps_cr = {r['mean']}")
    last = max(float(r["strain"]) for r in read_csv(out / "summary" / "local_stiffening.csv"))
    for r in read_csv(out / "summary" / "local_stiffening.csv"):
        if float(r["strain"]) == last and r["quantity"] == "anisotropy_yx":
            print(f"z = {r['z']}, D = {float(r['diameter_um']) * 1000:.0f} nm, strain {last:.2f}: "
                  f"Y/X anisotropy {float(r['mean']):.3f} +- {float(r['se']):.3f} (n = {r['n']})")
    from fenics_fibers.plotting.study import plot_study

    for f in plot_study(out):
        print("wrote", f)
