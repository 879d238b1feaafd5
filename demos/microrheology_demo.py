# ---
# jupyter:
#   jupytext:
#     formats: py:percent
# ---

# %% [markdown]
# # Optical-tweezers microrheology of a stretched gel (paper Eq. 1)
#
# In the paper's experiment (Koren et al., Methods 2.1.2) a bead of radius $a$ embedded in a
# fibrin gel is held in an optical trap of stiffness $\kappa$. The trap is oscillated for
# 5 s at $f = 2$ Hz with an amplitude of 1 um, along the stretch axis $y$ and along the
# perpendicular axis $x$, at gel strains from 0 to 33 %. The local modulus follows from the
# amplitudes and the phase lag of the bead,
#
# $$ G = \mathrm{Re}\left\{\frac{\kappa}{6\pi a}\left(\frac{A_\mathrm{trap}}{A_\mathrm{bead}}
#    e^{i\Delta\phi} - 1\right)\right\}. \qquad (1) $$
#
# This demo synthesises such a data set, writes it in the tidy CSV format of
# `fenics-fibers microrheology`, analyses it and compares with the moduli it was made from.
#
# **Where Eq. 1 comes from.** With phasors $x(t) = \mathrm{Re}\{X e^{i\omega t}\}$,
# $\omega = 2\pi f$, the trap pulls the bead with $\kappa (X_\mathrm{trap} - X_\mathrm{bead})$
# and a medium of complex shear modulus $G^* = G' + iG''$ holds it back with
# $6\pi a G^* X_\mathrm{bead}$ (the elastic analogue of Stokes' law). Balancing the two,
#
# $$ X_\mathrm{bead} = \frac{\kappa\, X_\mathrm{trap}}{\kappa + 6\pi a G^*}
#    \quad\Longleftrightarrow\quad
#    G^* = \frac{\kappa}{6\pi a}\left(\frac{X_\mathrm{trap}}{X_\mathrm{bead}} - 1\right), $$
#
# and $X_\mathrm{trap}/X_\mathrm{bead} = (A_\mathrm{trap}/A_\mathrm{bead})\, e^{i\Delta\phi}$
# with $\Delta\phi = \phi_\mathrm{trap} - \phi_\mathrm{bead}$: Eq. 1 is $G'$. A dissipative
# medium ($G'' > 0$) makes the bead lag the trap, so $\Delta\phi > 0$.
#
# Units: $\kappa$ in uN/um, $a$ in um, so $\kappa / (6\pi a)$ is in uN/um$^2$ = MPa; we
# report Pa. Run: `python demos/microrheology_demo.py --out demo-output` (`--quick`: a
# small data set).

# %%
import argparse
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from fenics_fibers.analysis.microrheology import (
    MeasurementKey,
    Trace,
    analyse_measurement,
    run_microrheology,
    write_traces,
)

parser = argparse.ArgumentParser(description="Synthetic optical-tweezers microrheology of a stretched gel")
parser.add_argument("--out", default="demo-output")
parser.add_argument("--quick", action="store_true", help="a small data set (for tests)")
args, _ = parser.parse_known_args()
out = Path(args.out)
out.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## The experiment
# Trap stiffness $\kappa = 2\times10^{-4}$ uN/um (0.2 pN/nm), beads of 3.5 um diameter
# ($a = 1.75$ um), $f = 2$ Hz for 5 s, trap amplitude 1 um, positions tracked by the camera
# at 30 Hz (15 samples per period). Three gels with 15 beads each, strains 0-33 % in
# 5.5 % steps, as in the paper's Fig. 1.

# %%
kappa = 2e-4  # uN/um
a = 1.75  # um
f = 2.0  # Hz
duration, rate = 5.0, 30.0  # s, Hz
trap_amplitude = 1.0  # um
n_samples, n_beads = (2, 4) if args.quick else (3, 15)
strains = np.array([0.0, 0.11, 0.22]) if args.quick else np.round(np.arange(0.0, 0.331, 0.055), 3)
rng = np.random.default_rng(2024)

# %% [markdown]
# ## The gel we pretend to measure
# Each bead sits in its own local environment: an unstretched modulus
# $G_0 \sim 20$ Pa (log-normal, 40 % spread, a little stiffer along $y$ for some beads),
# and an exponential stiffening $G'(\varepsilon) = G_0\, e^{s\varepsilon}$ with per-bead rates
# around $s_y = 7$ and $s_x = 3.4$: fold changes of about 4.7 ($y$) and 2.1 ($x$) at 22 %
# strain, anisotropies of about 2.3 at 22 % and 3.5 at 33 %, the range of the paper's Fig. 1D-E.
# The loss tangent is $G''/G' = 0.15$.

# %%
rate_mean = {"x": 3.4, "y": 7.0}
loss_tangent = 0.15


def true_modulus_pa(g0: float, s: float, strain: float) -> complex:
    """G* = G0 exp(s strain) (1 + i tan delta), in Pa."""
    g = g0 * math.exp(s * strain)
    return complex(g, loss_tangent * g)


beads = {}
for sample in range(n_samples):
    for bead in range(n_beads):
        g0 = 20.0 * math.exp(0.4 * rng.standard_normal())
        beads[(f"gel{sample + 1}", f"b{bead + 1:02d}")] = {
            d: (g0 * math.exp(0.1 * rng.standard_normal()),  # G0 in Pa
                rate_mean[d] * math.exp(0.2 * rng.standard_normal()))  # stiffening rate s
            for d in ("x", "y")}

# %% [markdown]
# ## Synthetic traces
# For every bead, direction and strain the trap moves as
# $x_\mathrm{trap}(t) = \mathrm{Re}\{X_\mathrm{trap} e^{i\omega t}\}$ with $|X_\mathrm{trap}| = 1$ um
# and the bead as $X_\mathrm{bead} = \kappa X_\mathrm{trap} / (\kappa + 6\pi a G^*)$, plus what
# a real recording has: a random offset and a slow linear drift of the bead (stage drift,
# up to 20 nm/s), 2 nm noise on the trap readout and 5 nm tracking noise on the bead, and
# a recording that is not an integer number of periods long.

# %%
omega = 2 * math.pi * f
traces = []
for (sample, bead), dirs in beads.items():
    for d, (g0, s) in dirs.items():
        for strain in strains:
            g_star = true_modulus_pa(g0, s, strain) * 1e-6  # MPa
            t = np.arange(0.0, duration + rng.uniform(0.0, 0.4), 1.0 / rate)
            x_trap_phasor = trap_amplitude * np.exp(1j * rng.uniform(-math.pi, math.pi))
            x_bead_phasor = kappa * x_trap_phasor / (kappa + 6 * math.pi * a * g_star)
            x_trap = (x_trap_phasor * np.exp(1j * omega * t)).real + 0.002 * rng.standard_normal(t.size)
            x_bead = ((x_bead_phasor * np.exp(1j * omega * t)).real + rng.uniform(-0.5, 0.5)
                      + rng.uniform(-0.02, 0.02) * t + 0.005 * rng.standard_normal(t.size))
            traces.append(Trace(MeasurementKey(sample, bead, d, float(strain)), t, x_trap, x_bead))
data = write_traces(out / "microrheology_traces.csv", traces)
print(f"wrote {data}: {len(traces)} measurements, {sum(tr.time_s.size for tr in traces)} rows")

# %% [markdown]
# ## Amplitude and phase by linear least squares
# Each trace is fitted with
# $x(t) = a\cos\omega(t - t_0) + b\sin\omega(t - t_0) + \sum_{k \le d} c_k P_k(\tau)$
# (Legendre polynomials of the time rescaled to $[-1, 1]$; drift degree $d = 1$), so
# $X = a - ib$, $A = |X|$ and $\phi = \arg X$. Unlike an FFT bin, this needs neither an integer
# number of periods nor a drift-free signal. One measurement, with its fit:

# %%
tr = traces[-1]
res = analyse_measurement(tr.time_s, tr.trap_um, tr.bead_um, trap_stiffness=kappa, bead_radius=a, frequency=f,
                          key=tr.key)
fig, ax = plt.subplots(figsize=(8, 3.2))
tt = np.linspace(tr.time_s[0], tr.time_s[-1], 1000)
for fit, x, label, colour in ((res.trap, tr.trap_um, "trap", "tab:grey"),
                              (res.bead, tr.bead_um, "bead", "tab:red")):
    drift = np.polynomial.legendre.legval((tt - tt.mean()) / (0.5 * (tt[-1] - tt[0])), fit.drift)
    model = (fit.phasor * np.exp(1j * omega * (tt - fit.t0_s))).real + drift
    scale = 1.0 if label == "trap" else 10.0
    ax.plot(tr.time_s, scale * x, ".", color=colour, ms=3)
    ax.plot(tt, scale * model, "-", color=colour, lw=1,
            label=f"{label}{' x10' if scale != 1 else ''}: A = {fit.amplitude_um * 1e3:.0f} nm")
ax.set(xlabel="time (s)", ylabel="position (um)",
       title=f"{tr.key.label()}: dphi = {res.dphi_rad:.2f} rad, G = {res.G_Pa:.0f} +- "
       f"{res.storage_se_MPa * 1e6:.0f} Pa")
ax.legend(frameon=False, fontsize=8, loc="center left", bbox_to_anchor=(1.0, 0.5))
fig.tight_layout()
fig.savefig(out / "microrheology_trace.png", dpi=120)
plt.close(fig)

# %% [markdown]
# ## The whole data set
# `run_microrheology` is what `fenics-fibers microrheology DATA.csv --trap-stiffness 2e-4
# --bead-radius 1.75 --frequency 2 --out DIR` runs. Per bead and direction the fold change is
# $G'(\varepsilon) / G'(0)$, the Y/X anisotropy is $\mathrm{FC}_y / \mathrm{FC}_x$ of the
# same bead, and, as in the paper's Fig. 1D-E, the points are the mean over samples of the bead
# means of each sample, with the standard error over samples.

# %%
result = run_microrheology(data, out, trap_stiffness=kappa, bead_radius=a, frequency=f)
for name, path in result["files"].items():
    print(f"{name:>12}: {path}")

# %% [markdown]
# ## Recovered versus true moduli
# The relative error of $G'$ should be a few per cent at most at these noise levels, and
# the reported standard errors should cover it.

# %%
err, z = [], []
for row in result["measurements"]:
    g0, s = beads[(row["sample"], row["bead_id"])][row["direction"]]
    g_true = true_modulus_pa(g0, s, row["strain"]).real
    err.append(row["G_Pa"] / g_true - 1)
    z.append((row["G_Pa"] - g_true) / row["G_se_Pa"])
err, z = np.array(err), np.array(z)
print(f"G' relative error: median |e| {np.median(np.abs(err)):.2%}, max |e| {np.max(np.abs(err)):.2%}; "
      f"(G - G_true) / se: mean {z.mean():+.2f}, sd {z.std():.2f} (1 if the s.e. is right)")

summary = {(r["strain"], r["quantity"]): r for r in result["summary"] if r["level"] == "samples"}
print(f"{'strain':>7} {'fold x':>16} {'fold y':>16} {'Y/X':>16}   true fold x, y")
for strain in strains:
    cells = [f"{summary[(strain, q)]['mean']:.2f} +- {summary[(strain, q)]['sem']:.2f}".rjust(16)
             for q in ("fold_change_x", "fold_change_y", "anisotropy_yx")]
    true_fx = np.mean([math.exp(v["x"][1] * strain) for v in beads.values()])
    true_fy = np.mean([math.exp(v["y"][1] * strain) for v in beads.values()])
    print(f"{100 * strain:6.1f}% " + " ".join(cells) + f"   {true_fx:.2f}, {true_fy:.2f}")
