"""Figures of a parameter study (analogues of the paper's Fig. 3-6 and S2, S3, S5, S13).

:func:`plot_study` reads the tidy tables of ``DIR/summary/`` (written by
:mod:`fenics_fibers.analysis.study`), the networks ``DIR/networks/*.msh`` and the VTU
fields of one run, and writes into ``DIR/figures/`` one PNG per figure and, beside each
PNG, a CSV (same stem) holding exactly the numbers drawn:

=====================================  ===================================================
``fig3_global.png``                    (A) stress, (B) differential modulus K, (C) K
                                       against stress, (D) Us/Ub (line at 1), all mean
                                       +- s.e. over seeds; (E) eps_cr against diameter
``fig4_local_z<z>.png``                fold change y (A), x (B), Y/X anisotropy (C), mean
                                       +- s.e. over probe nodes pooled across seeds
``fig4d_anisotropy_z<z>.png``          per-node anisotropy before and after eps_cr
``fig5_connectivity.png``              per diameter, both z: fold changes, anisotropy
``fig6_local_global.png``              local fold change y and global K(eps)/K(0)
``figS2_networks.png``                 connectivity and fiber length histograms per z
``figS3_energies.png``                 Us, Ub, Ut, Ush per (z, diameter)
``figS5_nematic.png``                  nematic order S per (z, diameter)
``figS13_anisotropy_z<z>.png``         per-node anisotropy of the high-z networks
``render_<run>_eps<percent>.png``      the deformed network of one run, coloured by the
                                       total elastic energy per element (log scale)
=====================================  ===================================================

Curve CSVs are long-format with the columns of :data:`CURVE_COLUMNS`: one row per point
drawn, ``x``/``y`` in the units of the axes (named by ``x_name``/``y_name``, e.g.
``strain_percent``, ``stress_Pa``), ``strain`` the strain (fraction) of the source
tables, ``n`` the number of values averaged and ``*_se`` their standard error (NaN if
``n < 2`` or not applicable). Points that a log axis cannot show (non-positive or NaN)
are neither drawn nor written. Distribution CSVs (Fig. 4D, S13) have one row per probe
node (:data:`DISTRIBUTION_COLUMNS`).

Choices:

* means over seeds (Fig. 3, 6 global, S3, S5) are arithmetic means over the completed
  runs at each recorded strain; local values come from ``local_stiffening.csv`` (probe
  nodes of all seeds pooled), with the ``tangent`` probe method when there are several;
* Fig. 4 is drawn for z = 3.7 (else the lowest z), Fig. S13 for z = 5.0 (else the
  highest z, if different);
* Fig. 4D / S13 strains, per diameter (:func:`distribution_strains`): the paper's pair
  (35/45 % for z = 3.7, 25/35 % for z = 5.0) when both were recorded and they bracket
  the mean eps_cr; otherwise the recorded strains on either side of eps_cr nearest to
  eps_cr -+ 5 %. If eps_cr is unknown the paper's pair is used (labelled lower/higher
  strain, not before/after) or the diameter is left out. The rule is in the title;
* pictures: the run z = 3.7, D = 0.3 um (else the first run), lowest seed, at the
  recorded strains nearest 0, 30 and 60 % (each drawn once), all in one frame (the
  reference box grown to hold every deformed state drawn).

Missing data never crash and are never replaced by something else: a panel without data
shows a note, a figure without any data is not written (and a stale file of that name is
removed), and every such decision is listed in ``DIR/figures/notes.txt`` and logged.
Units: strain in %, stress and moduli in Pa, energies in uN um, diameters in nm.
"""

from __future__ import annotations

import json
import logging
import os
import re
import xml.etree.ElementTree as ET
from collections import defaultdict
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fenics_fibers.analysis.curves import is_nonlinear_probe
from fenics_fibers.analysis.statistics import mean_se, node_anisotropies
from fenics_fibers.io.atomic import ensure_dir, write_text
from fenics_fibers.io.results import ResultFolder, read_csv, read_pvd
from fenics_fibers.plotting.curves import save_figure

__all__ = ["plot_study", "CURVE_COLUMNS", "DISTRIBUTION_COLUMNS", "HISTOGRAM_COLUMNS", "RENDER_COLUMNS",
           "distribution_strains", "z_colour"]

log = logging.getLogger(__name__)

CURVE_COLUMNS = ["panel", "z", "diameter_um", "strain", "x_name", "x", "x_se", "y_name", "y", "y_se", "n"]
DISTRIBUTION_COLUMNS = ["panel", "z", "diameter_um", "method", "group", "strain", "strain_rule", "eps_cr",
                        "run", "seed", "node", "anisotropy_yx"]
HISTOGRAM_COLUMNS = ["panel", "z", "networks", "x_name", "bin_left", "bin_right", "count", "fraction"]
RENDER_COLUMNS = ["run", "strain", "element", "node_a", "node_b", "energy_stretch", "energy_bending",
                  "energy_torsion", "energy_shear", "energy_total_uN_um", "colour_scale", "colour_value"]

_Z_COLOURS = {3.7: "tab:green", 5.0: "tab:blue"}
_EXTRA_COLOURS = ["tab:orange", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan"]
_STYLES = ["-", "--", ":", "-."]
_MARKERS = ["o", "s", "^", "D", "v", "P", "X"]
_TOL = 1e-9
#: Seed's strains before/after eps_cr: Fig. 4D (z = 3.7) and Fig. S13 (z = 5.0).
_SEED_STRAINS = {3.7: (0.35, 0.45), 5.0: (0.25, 0.35)}
_RENDER_STRAINS = (0.0, 0.3, 0.6)
_SP = "strain_percent"


# --------------------------------------------------------------------------- helpers
def _num(v: Any) -> float:
    if v is None or v == "":
        return float("nan")
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def _key(v: float) -> float:
    """Grouping key of a float read from a table (strain, z, diameter)."""
    return round(float(v), 9)


def _same(a: float, b: float) -> bool:
    return abs(float(a) - float(b)) <= _TOL


def z_colour(z: float) -> str:
    """Colour of a connectivity: the paper's green for 3.7 and blue for 5.0, others cycled.

    Args:
        z: Mean connectivity (dimensionless).
    """
    for k, c in _Z_COLOURS.items():
        if _same(z, k):
            return c
    return _EXTRA_COLOURS[int(round(z * 10)) % len(_EXTRA_COLOURS)]


def _pct(s: float) -> str:
    return f"{100 * s:.3g} %"


def _zlab(z: float) -> str:
    return f"<z> = {z:g}"


def _dlab(d: float) -> str:
    return f"D = {1000 * d:.0f} nm"


def _int(v: float) -> int:
    return int(v) if np.isfinite(v) else 0


def _finite_pos(*vals: float) -> bool:
    return all(np.isfinite(v) and v > 0 for v in vals)


class _Ctx:
    """Everything the figure builders share: folders, tables, styles and notes."""

    def __init__(self, out: Path):
        self.out = out
        self.figs = out / "figures"
        self.folder = ResultFolder(self.figs)
        self.notes: list[str] = []
        self.written: list[Path] = []
        self.tables: dict[str, list[dict]] = {}
        for name in ("global", "probes", "eps_cr", "eps_cr_mean", "global_stiffening", "local_stiffening",
                     "networks"):
            path = out / "summary" / f"{name}.csv"
            rows: list[dict] = []
            if path.exists():
                try:
                    rows = read_csv(path)
                except (OSError, UnicodeDecodeError) as exc:  # pragma: no cover - unreadable file
                    self.note("tables", f"cannot read {path} ({exc})")
            else:
                self.note("tables", f"no {path.relative_to(out)}")
            self.tables[name] = [self._convert(r) for r in rows]
        self.incomplete: list[str] = []
        for meta in sorted((out / "runs").glob("*/meta.json")) if (out / "runs").is_dir() else []:
            try:
                status = json.loads(meta.read_text()).get("status")
            except (OSError, ValueError):
                status = "unreadable meta.json"
            if status != "complete":
                self.incomplete.append(f"{meta.parent.name} ({status})")
        if self.incomplete:
            self.note("runs", "not complete, left out of every figure: " + ", ".join(self.incomplete))
        keys = [r for t in ("global", "local_stiffening", "eps_cr_mean") for r in self.tables[t]]
        self.zs = sorted({_key(r["z"]) for r in keys if np.isfinite(r.get("z", np.nan))})
        self.ds = sorted({_key(r["diameter_um"]) for r in keys if np.isfinite(r.get("diameter_um", np.nan))})

    @staticmethod
    def _convert(row: dict) -> dict:
        out = {}
        for k, v in row.items():
            if k in ("run", "method", "direction", "quantity", "network", "converged"):
                out[k] = v
            else:
                out[k] = _num(v)
                if k in ("seed", "node") and np.isfinite(out[k]) and out[k] == round(out[k]):
                    out[k] = int(out[k])
        return out

    def note(self, figure: str, msg: str) -> None:
        """Record why something was not drawn."""
        self.notes.append(f"{figure}: {msg}")
        log.warning("plot_study %s: %s", figure, msg)

    def colour(self, z: float, d: float | None = None) -> tuple[float, float, float]:
        """The z colour, lighter for thin and darker for thick fibers."""
        from matplotlib.colors import to_rgb

        base = np.array(to_rgb(z_colour(z)))
        if d is None or len(self.ds) < 2 or _key(d) not in self.ds:
            return tuple(base)
        t = self.ds.index(_key(d)) / (len(self.ds) - 1)
        c = base + (1 - base) * 0.45 * (1 - t) if t < 0.5 else base * (1 - 0.4 * (t - 0.5))
        return tuple(np.clip(c, 0, 1))

    def style(self, d: float) -> str:
        return _STYLES[self.ds.index(_key(d)) % len(_STYLES)] if _key(d) in self.ds else "-"

    def marker(self, d: float) -> str:
        return _MARKERS[self.ds.index(_key(d)) % len(_MARKERS)] if _key(d) in self.ds else "o"

    def stem(self, name: str) -> tuple[Path, Path]:
        return self.figs / f"{name}.png", self.figs / f"{name}.csv"

    def save(self, fig, name: str, rows: list[dict], columns: Sequence[str]) -> Path:  # noqa: ANN001
        """Write the CSV of the plotted data, then the PNG (both atomically)."""
        self.folder.write_csv(f"{name}.csv", rows, columns)
        png = save_figure(fig, self.figs / f"{name}.png")
        self.written.append(png)
        return png

    def skip(self, name: str, msg: str, stale: str | None = None) -> None:
        """Do not write figure ``name``; remove its (or ``stale``-matching) files of an earlier call."""
        self.note(name, msg + " (figure not written)")
        paths = list(self.stem(name))
        if stale is not None:
            paths += [p for p in self.figs.glob(stale) if p.suffix in (".png", ".csv")]
        for p in paths:
            if p.exists():
                p.unlink()


def _no_data(ax, msg: str) -> None:  # noqa: ANN001
    ax.text(0.5, 0.5, msg, transform=ax.transAxes, ha="center", va="center", fontsize=9, color="0.35",
            wrap=True, bbox={"boxstyle": "round", "fc": "0.96", "ec": "0.7"})


def _crow(panel: str, z: float, d: float | None, strain: float, x_name: str, x: float, x_se: float,
          y_name: str, y: float, y_se: float, n: int) -> dict:
    return {"panel": panel, "z": z, "diameter_um": d, "strain": strain, "x_name": x_name, "x": x,
            "x_se": x_se, "y_name": y_name, "y": y, "y_se": y_se, "n": n}


def _over_seeds(rows: list[dict], key: str, scale: float = 1.0) -> list[tuple[float, float, float, int]]:
    """(strain, mean, s.e., n) over the runs of ``rows`` at every recorded strain."""
    by = defaultdict(list)
    for r in rows:
        by[_key(r["strain"])].append(r.get(key, np.nan) * scale)
    return [(s, *mean_se(v)) for s, v in sorted(by.items())]


def _select(rows: list[dict], z: float | None = None, d: float | None = None, **eq: Any) -> list[dict]:
    out = []
    for r in rows:
        if z is not None and not _same(r["z"], z):
            continue
        if d is not None and not _same(r["diameter_um"], d):
            continue
        if any(r.get(k) != v for k, v in eq.items()):
            continue
        out.append(r)
    return out


def _draw(ctx: _Ctx, ax, rows: list[dict], kind: str = "band",  # noqa: ANN001
          label: Callable[[float, float, str], str] | None = None,
          style: Callable[[float, float, str], dict] | None = None) -> bool:
    """Draw curve rows grouped by (z, diameter, y_name); returns True if anything was drawn."""
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in rows:
        groups[(r["z"], r["diameter_um"], r["y_name"])].append(r)
    for (z, d, yn), g in groups.items():
        g = sorted(g, key=lambda r: r["x"])
        x = np.array([r["x"] for r in g])
        y = np.array([r["y"] for r in g])
        se = np.array([r["y_se"] for r in g])
        kw = {"color": ctx.colour(z, d), "ls": ctx.style(d) if d is not None else "-",
              "marker": ctx.marker(d) if d is not None else "o", "ms": 4}
        if style is not None:
            kw.update(style(z, d, yn))
        lab = label(z, d, yn) if label is not None else None
        if kind == "errorbar":
            ax.errorbar(x, y, yerr=np.where(np.isfinite(se), se, 0.0), capsize=2.5, label=lab, **kw)
        else:
            ax.plot(x, y, label=lab, **kw)
            ok = np.isfinite(se)
            if ok.any():
                ax.fill_between(x, np.where(ok, y - se, y), np.where(ok, y + se, y), color=kw["color"],
                                alpha=0.2, lw=0)
    return bool(groups)


def _legend_axis(ctx: _Ctx, ax, zs: Sequence[float], ds: Sequence[float],  # noqa: ANN001
                 extra: Sequence[str] = ()) -> None:
    """Use an axis for the z (colour) and diameter (line style, marker) legend."""
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=z_colour(z), lw=6, label=_zlab(z)) for z in zs]
    handles += [Line2D([], [], color="0.3", ls=ctx.style(d), marker=ctx.marker(d), label=_dlab(d))
                for d in ds]
    ax.axis("off")
    if handles:
        ax.legend(handles=handles, loc="upper left", frameon=False, title="colour: <z>; style: diameter")
    if extra:
        ax.text(0.0, 0.02, "\n".join(extra), transform=ax.transAxes, va="bottom", fontsize=8, color="0.3",
                wrap=True)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


# --------------------------------------------------------------------------- Fig. 3
def _fig3(ctx: _Ctx) -> None:
    name = "fig3_global"
    g = ctx.tables["global"]
    if not g:
        ctx.skip(name, "no completed runs (summary/global.csv missing or empty)")
        return
    plt = _plt()
    rows: list[dict] = []
    notes: list[str] = []
    no_eps: list[str] = []
    for z in ctx.zs:
        for d in ctx.ds:
            sel = _select(g, z, d)
            if not sel:
                notes.append(f"no completed run for {_zlab(z)}, {_dlab(d)}")
                continue
            stress = _over_seeds(sel, "stress_MPa", 1e6)
            modulus = _over_seeds(sel, "modulus_MPa", 1e6)
            ratio = _over_seeds(sel, "Us_over_Ub")
            for s, m, se, n in stress:
                if np.isfinite(m):
                    rows.append(_crow("A", z, d, s, _SP, 100 * s, np.nan, "stress_Pa", m, se, n))
            for s, m, se, n in modulus:
                if _finite_pos(m):
                    rows.append(_crow("B", z, d, s, _SP, 100 * s, np.nan, "modulus_Pa", m, se, n))
            for (s, sm, sse, sn), (_, km, kse, kn) in zip(stress, modulus):
                if _finite_pos(sm, km):
                    rows.append(_crow("C", z, d, s, "stress_Pa", sm, sse, "modulus_Pa", km, kse, min(sn, kn)))
            for s, m, se, n in ratio:
                if _finite_pos(m):
                    rows.append(_crow("D", z, d, s, _SP, 100 * s, np.nan, "Us_over_Ub", m, se, n))
    ecr = ctx.tables["eps_cr_mean"]
    for r in ecr:
        if r.get("n", 0) >= 1 and np.isfinite(r["mean"]):
            rows.append(_crow("E", r["z"], r["diameter_um"], np.nan, "diameter_nm", 1000 * r["diameter_um"],
                              np.nan, "eps_cr_percent", 100 * r["mean"], 100 * r["se"], _int(r["n"])))
        else:
            no_eps.append(f"{_zlab(r['z'])}, {_dlab(r['diameter_um'])}")
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.6))
    ax = axes.ravel()
    spec = [("A", "strain ε (%)", "nominal stress σ (Pa)", "linear", "(A) stress"),
            ("B", "strain ε (%)", "differential modulus K (Pa)", "logy", "(B) K = dσ/dε"),
            ("C", "nominal stress σ (Pa)", "differential modulus K (Pa)", "loglog", "(C) K against stress"),
            ("D", "strain ε (%)", "Us / Ub (–)", "logy", "(D) stretching / bending energy")]
    for i, (p, xl, yl, scale, title) in enumerate(spec):
        pr = [r for r in rows if r["panel"] == p]
        if not _draw(ctx, ax[i], pr, "band"):
            _no_data(ax[i], "no data for this panel")
        if scale in ("logy", "loglog") and pr:
            ax[i].set_yscale("log")
        if scale == "loglog" and pr:
            ax[i].set_xscale("log")
        ax[i].set(xlabel=xl, ylabel=yl, title=title)
    ax[3].axhline(1.0, color="red", lw=1.2, label="Us/Ub = 1")
    ax[3].legend(loc="lower right", fontsize=8)
    pe = [r for r in rows if r["panel"] == "E"]
    for z in ctx.zs:
        er = sorted([r for r in pe if _same(r["z"], z)], key=lambda r: r["x"])
        if er:
            ax[4].errorbar([r["x"] for r in er], [r["y"] for r in er],
                           yerr=[r["y_se"] if np.isfinite(r["y_se"]) else 0.0 for r in er], color=z_colour(z),
                           marker="o", capsize=3, label=_zlab(z))
            for r in er:
                ax[4].annotate(f"n = {r['n']}", (r["x"], r["y"]), textcoords="offset points", xytext=(4, 4),
                               fontsize=7)
    if pe:
        ax[4].legend(fontsize=8)
    else:
        _no_data(ax[4], "no ε_cr: Us/Ub did not cross 1\nwithin the recorded strains")
    ax[4].set(xlabel="fiber diameter D_f (nm)", ylabel="critical strain ε_cr (%)",
              title="(E) ε_cr (Us/Ub = 1), mean ± s.e. over seeds")
    extra = ["bands: mean ± s.e. over seeds (completed runs only)"]
    if ctx.incomplete:
        extra.append("runs not complete (left out):\n  " + "\n  ".join(ctx.incomplete))
    extra += notes[:6]  # missing (z, diameter) combinations
    if no_eps:
        extra.append("no ε_cr (Us/Ub did not cross 1 from below\nin the recorded strains):\n  "
                     + "\n  ".join(no_eps))
        notes.append("no eps_cr (Us/Ub did not cross 1 from below in the recorded strains) for "
                     + "; ".join(no_eps))
    _legend_axis(ctx, ax[5], ctx.zs, ctx.ds, extra)
    fig.suptitle("Global stiffening and bending-to-stretching transition")
    fig.tight_layout()
    for m in notes:
        ctx.note(name, m)
    ctx.save(fig, name, rows, CURVE_COLUMNS)


# --------------------------------------------------------------------------- local stiffening
def _method(ctx: _Ctx) -> str | None:
    ms = sorted({r["method"] for r in ctx.tables["local_stiffening"]})
    if not ms:
        return None
    return "tangent" if "tangent" in ms else ms[0]


def _local_rows(ctx: _Ctx, panel: str, z: float, d: float, quantity: str, method: str) -> list[dict]:
    sel = _select(ctx.tables["local_stiffening"], z, d, method=method, quantity=quantity)
    return [_crow(panel, z, d, r["strain"], _SP, 100 * r["strain"], np.nan, quantity, r["mean"], r["se"],
                  _int(r["n"])) for r in sorted(sel, key=lambda r: r["strain"]) if np.isfinite(r["mean"])]


def _fig4_z(ctx: _Ctx) -> float | None:
    zl = sorted({_key(r["z"]) for r in ctx.tables["local_stiffening"]})
    if not zl:
        return None
    return next((z for z in zl if _same(z, 3.7)), zl[0])


def _s13_z(ctx: _Ctx) -> float | None:
    zl = sorted({_key(r["z"]) for r in ctx.tables["local_stiffening"]})
    z4 = _fig4_z(ctx)
    z = next((z for z in zl if _same(z, 5.0)), zl[-1] if zl else None)
    return None if z is None or (z4 is not None and _same(z, z4)) else z


def _fig4(ctx: _Ctx) -> None:
    method = _method(ctx)
    z = _fig4_z(ctx)
    if method is None or z is None:
        ctx.skip("fig4_local", "no probe data (summary/local_stiffening.csv missing or empty)",
                 stale="fig4_local_z*")
        return
    name = f"fig4_local_z{z:g}"
    plt = _plt()
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.3))
    rows: list[dict] = []
    spec = [("A", "fold_change_y", "fold change k_y / k_y(0) (–)", "(A) local stiffening along y (stretch)"),
            ("B", "fold_change_x", "fold change k_x / k_x(0) (–)", "(B) local stiffening along x"),
            ("C", "anisotropy_yx", "Y/X anisotropy (–)", "(C) Y/X anisotropy")]
    for i, (p, q, yl, title) in enumerate(spec):
        pr = []
        for d in ctx.ds:
            pr += _local_rows(ctx, p, z, d, q, method)
        if not _draw(ctx, ax[i], pr, "errorbar", label=lambda z_, d_, yn: _dlab(d_)):
            _no_data(ax[i], f"no {q} for {_zlab(z)}")
            ctx.note(name, f"panel {p}: no {q} for {_zlab(z)}")
        else:
            ax[i].legend(fontsize=8)
        ax[i].axhline(1.0, color="0.6", lw=0.8, zorder=0)
        ax[i].set(xlabel="strain ε (%)", ylabel=yl, title=title)
        rows += pr
    fig.suptitle(f"Local stiffening, {_zlab(z)} (mean ± s.e. over probe nodes of all seeds; method {method})")
    fig.tight_layout()
    ctx.save(fig, name, rows, CURVE_COLUMNS)


def distribution_strains(available: Sequence[float], eps_cr: float | None,
                         fixed: tuple[float, float] | None = None, offset: float = 0.05
                         ) -> tuple[float | None, float | None, str]:
    """Two recorded strains to compare distributions before and after eps_cr.

    The paper's fixed pair when both were recorded and they bracket eps_cr (or eps_cr is
    unknown); otherwise the recorded strain below eps_cr nearest to ``eps_cr - offset``
    and the one above it nearest to ``eps_cr + offset``. With a known eps_cr the pair
    returned always satisfies ``lower < eps_cr < higher``.

    Args:
        available: Recorded strains with data (fractions).
        eps_cr: Mean critical strain (fraction), or None/NaN if unknown.
        fixed: The paper's (before, after) strains (fractions), or None.
        offset: Distance from eps_cr aimed at (strain, fraction; 0.05 = 5 %).

    Returns:
        ``(lower, higher, rule)``; ``lower``/``higher`` are None when no valid pair exists,
        and ``rule`` then says why.
    """
    avail = sorted({_key(s) for s in available if np.isfinite(s)})
    known = eps_cr is not None and bool(np.isfinite(eps_cr))
    hit = [None, None]
    if fixed is not None:
        hit = [next((s for s in avail if _same(s, f)), None) for f in fixed]
        if hit[0] is not None and hit[1] is not None:
            seed_rule = f"paper's strains {_pct(fixed[0])} / {_pct(fixed[1])}"
            if not known:
                return hit[0], hit[1], seed_rule + " (ε_cr unknown)"
            if hit[0] < eps_cr - _TOL and hit[1] > eps_cr + _TOL:
                return hit[0], hit[1], seed_rule
    if not known:
        why = "ε_cr unknown (Us/Ub did not cross 1 from below in the recorded strains)"
        if fixed is not None:
            why += f" and {_pct(fixed[0])} / {_pct(fixed[1])} not both recorded"
        return None, None, why
    below = [s for s in avail if s < eps_cr - _TOL]
    above = [s for s in avail if s > eps_cr + _TOL]
    if not below or not above:
        return None, None, f"no recorded strain {'below' if not below else 'above'} ε_cr = {_pct(eps_cr)}"
    lower = min(below, key=lambda s: (abs(s - (eps_cr - offset)), -s))
    higher = min(above, key=lambda s: (abs(s - (eps_cr + offset)), s))
    rule = f"nearest to ε_cr ∓ {_pct(offset)}"
    if hit[0] is not None and hit[1] is not None:
        rule += f" (paper's {_pct(fixed[0])} / {_pct(fixed[1])} do not bracket ε_cr)"
    return lower, higher, rule


def _node_anisotropy(ctx: _Ctx, z: float, d: float, method: str) -> dict[float, list[dict]]:
    """Per-node Y/X anisotropy (fold change y / fold change x) at every strain."""
    per: dict[tuple, dict] = defaultdict(dict)
    for r in _select(ctx.tables["probes"], z, d, method=method):
        if is_nonlinear_probe(r):  # a finite probe that left the linear range
            continue
        per[(r["run"], r["seed"], _key(r["strain"]))][(int(r["node"]), r["direction"])] = r["fold_change"]
    out: dict[float, list[dict]] = defaultdict(list)
    for (run, seed, s), vals in sorted(per.items()):
        for n, a in node_anisotropies(vals).items():
            out[s].append({"run": run, "seed": seed, "node": n, "anisotropy_yx": a})
    return out


def _distributions(ctx: _Ctx, name: str, z: float | None, label: str) -> None:
    method = _method(ctx)
    stale = name.split("_z")[0] + "_z*"
    if z is None or method is None:
        ctx.skip(name, f"no probe data for {label}", stale)
        return
    if not ctx.tables["probes"]:
        ctx.skip(name, "no summary/probes.csv (per-node values needed)", stale)
        return
    fixed = next((v for k, v in _SEED_STRAINS.items() if _same(k, z)), None)
    plt = _plt()
    from matplotlib.patches import Patch

    rows: list[dict] = []
    data, pos, ticks, cols, alphas = [], [], [], [], []
    rules: dict[str, list[str]] = defaultdict(list)
    missing: list[str] = []
    for i, d in enumerate(ctx.ds):
        ani = _node_anisotropy(ctx, z, d, method)
        if not ani:
            missing.append(f"{_dlab(d)}: no probe data")
            continue
        er = _select(ctx.tables["eps_cr_mean"], z, d)
        eps = er[0]["mean"] if er else float("nan")
        before, after, rule = distribution_strains(list(ani), eps, fixed)
        if before is None:
            missing.append(f"{_dlab(d)}: {rule}")
            continue
        rules[rule].append(f"{1000 * d:.0f} nm")
        known = bool(np.isfinite(eps))
        groups = (("before", before), ("after", after)) if known else (("lower", before), ("higher", after))
        for j, (grp, s) in enumerate(groups):
            vals = ani[s]
            for v in vals:
                rows.append({"panel": "D" if label == "Fig. 4D" else "S13", "z": z, "diameter_um": d,
                             "method": method, "group": grp, "strain": s, "strain_rule": rule, "eps_cr": eps,
                             **v})
            data.append([v["anisotropy_yx"] for v in vals])
            pos.append(3 * i + j)
            ticks.append(f"{1000 * d:.0f} nm, ε = {_pct(s)}\n"
                         + (f"{grp} ε_cr = {_pct(eps)}" if known else f"{grp} strain\n(ε_cr unknown)"))
            cols.append(ctx.colour(z, d))
            alphas.append(0.3 if j == 0 else 0.75)
    if not data:
        ctx.skip(name, f"{_zlab(z)}: " + "; ".join(missing), stale)
        return
    fig, ax = plt.subplots(figsize=(max(6.0, 2.2 * len(ctx.ds) + 2), 4.8))
    bp = ax.boxplot(data, positions=pos, widths=0.7, showfliers=False, patch_artist=True)
    for patch, c, a in zip(bp["boxes"], cols, alphas):
        patch.set_facecolor((*c, a))
        patch.set_edgecolor(c)
    for m in bp["medians"]:
        m.set_color("black")
    rng = np.random.default_rng(0)  # jitter only; the values are in the CSV
    for p, vals, c in zip(pos, data, cols):
        ax.scatter(p + rng.uniform(-0.18, 0.18, len(vals)), vals, s=12, color=c, edgecolor="black", lw=0.4,
                   zorder=3)
    ax.set_xticks(pos, ticks, fontsize=8)
    ax.axhline(1.0, color="0.6", lw=0.8, zorder=0)
    ax.set(xlabel="fiber diameter, strain ε (%), position relative to ε_cr",
           ylabel="Y/X anisotropy per node (–)")
    rule_text = "; ".join(rule if len(rules) == 1 else f"{', '.join(ds)}: {rule}"
                          for rule, ds in rules.items())
    ax.set_title(f"{label}: per-node Y/X anisotropy, {_zlab(z)} (method {method})\nstrains: {rule_text}",
                 fontsize=10)
    ax.legend(handles=[Patch(fc=(0.5, 0.5, 0.5, 0.3), ec="0.3", label="before ε_cr (lower strain)"),
                       Patch(fc=(0.5, 0.5, 0.5, 0.75), ec="0.3", label="after ε_cr (higher strain)")],
              fontsize=8)
    if missing:
        ax.text(0.01, 0.98, "\n".join(missing), transform=ax.transAxes, va="top", fontsize=7, color="0.35")
        for m in missing:
            ctx.note(name, m)
    fig.tight_layout()
    ctx.save(fig, name, rows, DISTRIBUTION_COLUMNS)


def _fig4d(ctx: _Ctx) -> None:
    z = _fig4_z(ctx)
    _distributions(ctx, f"fig4d_anisotropy_z{z:g}" if z is not None else "fig4d_anisotropy", z, "Fig. 4D")


def _s13(ctx: _Ctx) -> None:
    z = _s13_z(ctx)
    if z is None:
        ctx.skip("figS13_anisotropy", "no probe data for a second (higher) connectivity",
                 "figS13_anisotropy_z*")
        return
    _distributions(ctx, f"figS13_anisotropy_z{z:g}", z, "Fig. S13")


def _fig5(ctx: _Ctx) -> None:
    name = "fig5_connectivity"
    method = _method(ctx)
    if method is None:
        ctx.skip(name, "no probe data (summary/local_stiffening.csv missing or empty)")
        return
    zl = sorted({_key(r["z"]) for r in ctx.tables["local_stiffening"]})
    plt = _plt()
    nd = len(ctx.ds)
    fig, axes = plt.subplots(2, nd, figsize=(4.8 * nd + 0.5, 7.6), squeeze=False)
    rows: list[dict] = []
    letters = "ABCDEFGHIJKLMNOP"
    dir_style = {"fold_change_y": {"ls": "-", "marker": "o"}, "fold_change_x": {"ls": "--", "marker": "s"},
                 "anisotropy_yx": {"ls": "-", "marker": "D"}}
    for j, d in enumerate(ctx.ds):
        for i, qs in enumerate((("fold_change_y", "fold_change_x"), ("anisotropy_yx",))):
            p = letters[i * nd + j]
            pr = [r for z in zl for q in qs for r in _local_rows(ctx, p, z, d, q, method)]
            ax = axes[i, j]
            ok = _draw(ctx, ax, pr, "errorbar",
                       label=lambda z_, d_, yn: f"{_zlab(z_)}, {yn.replace('fold_change_', '')}"
                       if yn.startswith("fold") else _zlab(z_),
                       style=lambda z_, d_, yn: {"color": z_colour(z_), **dir_style[yn]})
            if ok:
                ax.legend(fontsize=8)
            else:
                _no_data(ax, f"no probe data for {_dlab(d)}")
                ctx.note(name, f"panel {p}: no probe data for {_dlab(d)}")
            ax.axhline(1.0, color="0.6", lw=0.8, zorder=0)
            ax.set(xlabel="strain ε (%)",
                   ylabel="fold change k / k(0) (–)" if i == 0 else "Y/X anisotropy (–)",
                   title=f"({p}) {'fold change (y solid, x dashed)' if i == 0 else 'Y/X anisotropy'}, "
                         f"{_dlab(d)}")
            rows += pr
    if len(zl) < 2:
        ctx.note(name, f"only {_zlab(zl[0])} has probe data: nothing to compare")
    fig.suptitle("Connectivity and local stiffening "
                 f"(mean ± s.e. over probe nodes of all seeds; method {method})")
    fig.tight_layout()
    ctx.save(fig, name, rows, CURVE_COLUMNS)


def _fig6(ctx: _Ctx) -> None:
    name = "fig6_local_global"
    gs = ctx.tables["global_stiffening"]
    method = _method(ctx)
    if not gs and method is None:
        ctx.skip(name, "no global_stiffening.csv and no probe data")
        return
    plt = _plt()
    nz, nd = max(len(ctx.zs), 1), max(len(ctx.ds), 1)
    fig, axes = plt.subplots(nz, nd, figsize=(4.6 * nd + 0.5, 3.8 * nz), squeeze=False)
    rows: list[dict] = []
    letters = "ABCDEFGHIJKLMNOP"
    for i, z in enumerate(ctx.zs):
        for j, d in enumerate(ctx.ds):
            p = letters[(i * nd + j) % len(letters)]
            ax = axes[i, j]
            loc = _local_rows(ctx, p, z, d, "fold_change_y", method) if method else []
            for r in loc:
                r["y_name"] = "local_fold_change_y"
            glob = [_crow(p, z, d, r["strain"], _SP, 100 * r["strain"], np.nan, "global_K_over_K0",
                          r["mean"], r["se"], _int(r["n"]))
                    for r in sorted(_select(gs, z, d), key=lambda r: r["strain"]) if np.isfinite(r["mean"])]
            _draw(ctx, ax, loc + glob, "errorbar",
                  label=lambda z_, d_, yn: "local k_y/k_y(0)" if yn.startswith("local") else "global K/K(0)",
                  style=lambda z_, d_, yn: {"color": z_colour(z_), "ls": "-", "marker": "o"}
                  if yn.startswith("local") else {"color": "0.25", "ls": "--", "marker": "s"})
            missing = [w for w, v in (("local (no probe data)", loc), ("global", glob)) if not v]
            if missing:
                ctx.note(name, f"panel {p} ({_zlab(z)}, {_dlab(d)}): no {' and no '.join(missing)}")
            if loc or glob:
                ax.legend(fontsize=8)
                if missing:
                    ax.text(0.02, 0.97, "missing: " + ", ".join(missing), transform=ax.transAxes, va="top",
                            fontsize=7, color="0.35")
            else:
                _no_data(ax, "no data")
            ax.axhline(1.0, color="0.6", lw=0.8, zorder=0)
            ax.set(xlabel="strain ε (%)", ylabel="stiffness fold change along y (–)",
                   title=f"({p}) {_zlab(z)}, {_dlab(d)}")
            rows += loc + glob
    fig.suptitle("Local against global stiffening along y "
                 "(mean ± s.e.: local over probe nodes, global over seeds)")
    fig.tight_layout()
    ctx.save(fig, name, rows, CURVE_COLUMNS)


# --------------------------------------------------------------------------- supplementary
def _network_files(ctx: _Ctx) -> dict[float, list[Path]]:
    folder = ctx.out / "networks"
    zmap = {r["network"]: r["z_target"] for r in ctx.tables["networks"] if "network" in r}
    by: dict[float, list[Path]] = defaultdict(list)
    for path in sorted(folder.glob("*.msh")) if folder.is_dir() else []:
        z = zmap.get(path.name)
        if z is None or not np.isfinite(z):
            m = re.match(r"^z([0-9.]+)_s-?\d+\.msh$", path.name)
            if not m:
                ctx.note("figS2_networks", f"cannot tell the connectivity of {path.name}; left out")
                continue
            z = float(m.group(1))
        by[_key(z)].append(path)
    return by


def _s2(ctx: _Ctx) -> None:
    name = "figS2_networks"
    from fenics_fibers.errors import FibersError
    from fenics_fibers.io.msh import read_msh
    from fenics_fibers.network import network_statistics

    files = _network_files(ctx)
    if not files:
        ctx.skip(name, "no network files in networks/")
        return
    degrees: dict[float, dict[int, int]] = {}
    lengths: dict[float, list[np.ndarray]] = {}
    count: dict[float, int] = {}
    for z, paths in sorted(files.items()):
        for path in paths:
            try:
                try:
                    net = read_msh(path)
                except FibersError:  # no radius view: the radius does not matter here
                    net = read_msh(path, radius=0.1)
            except FibersError as exc:
                ctx.note(name, f"cannot read {path.name} ({exc}); left out")
                continue
            st = network_statistics(net)
            h = degrees.setdefault(z, defaultdict(int))
            for k, c in st["connectivity_histogram"].items():
                h[int(k)] += int(c)
            lengths.setdefault(z, []).append(np.asarray(net.fiber_length))
            count[z] = count.get(z, 0) + 1
    if not degrees:
        ctx.skip(name, "no readable network file")
        return
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.2))
    rows: list[dict] = []
    zs = sorted(degrees)
    w = 0.8 / len(zs)
    for i, z in enumerate(zs):
        h = degrees[z]
        tot = sum(h.values())
        ks = sorted(h)
        fr = [h[k] / tot for k in ks]
        ax[0].bar(np.array(ks) + (i - (len(zs) - 1) / 2) * w, fr, width=w, color=z_colour(z),
                  label=f"{_zlab(z)} ({count[z]} network{'s' if count[z] > 1 else ''})")
        rows += [{"panel": "B", "z": z, "networks": count[z], "x_name": "connectivity", "bin_left": k - 0.5,
                  "bin_right": k + 0.5, "count": h[k], "fraction": f} for k, f in zip(ks, fr)]
    ax[0].set(xlabel="node connectivity (fibers per node, –)", ylabel="fraction of nodes (–)",
              title="(B) connectivity distribution")
    ax[0].legend(fontsize=8)
    allv = np.concatenate([v for z in zs for v in lengths[z]])
    edges = np.histogram_bin_edges(allv, bins=min(30, max(8, int(np.sqrt(len(allv))))))
    for z in zs:
        v = np.concatenate(lengths[z])
        c, _ = np.histogram(v, bins=edges)
        fr = c / len(v)
        ax[1].stairs(fr, edges, color=z_colour(z), lw=1.8, label=f"{_zlab(z)}, mean {v.mean():.3g} um")
        rows += [{"panel": "C", "z": z, "networks": count[z], "x_name": "fiber_length_um", "bin_left": a,
                  "bin_right": b, "count": int(n), "fraction": f}
                 for a, b, n, f in zip(edges, edges[1:], c, fr)]
    ax[1].set(xlabel="fiber length (um)", ylabel="fraction of fibers (–)",
              title="(C) fiber length distribution")
    ax[1].legend(fontsize=8)
    fig.suptitle("Network geometry (all networks of each connectivity pooled)")
    fig.tight_layout()
    ctx.save(fig, name, rows, HISTOGRAM_COLUMNS)


def _grid_over_seeds(ctx: _Ctx, name: str, keys: Sequence[tuple[str, str, str]], ylabel: str, title: str,
                     log_y: bool) -> None:
    g = ctx.tables["global"]
    if not g:
        ctx.skip(name, "no completed runs (summary/global.csv missing or empty)")
        return
    plt = _plt()
    nz, nd = len(ctx.zs), len(ctx.ds)
    fig, axes = plt.subplots(nz, nd, figsize=(4.6 * nd + 0.5, 3.7 * nz), squeeze=False)
    rows: list[dict] = []
    letters = "ABCDEFGHIJKLMNOP"
    colours = ["tab:red", "tab:purple", "tab:orange", "tab:gray"]
    labels = {yn: lab for _, yn, lab in keys}
    cmap = {yn: colours[k % len(colours)] for k, (_, yn, _) in enumerate(keys)}
    for i, z in enumerate(ctx.zs):
        for j, d in enumerate(ctx.ds):
            p = letters[(i * nd + j) % len(letters)]
            ax = axes[i, j]
            sel = _select(g, z, d)
            pr = []
            for key, yname, _ in keys:
                for s, m, se, n in _over_seeds(sel, key):
                    if _finite_pos(m) if log_y else np.isfinite(m):
                        pr.append(_crow(p, z, d, s, _SP, 100 * s, np.nan, yname, m, se, n))
            if _draw(ctx, ax, pr, "band", label=lambda z_, d_, yn: labels[yn],
                     style=lambda z_, d_, yn: {"color": cmap[yn]}):
                if log_y:
                    ax.set_yscale("log")
                ax.legend(fontsize=8)
            else:
                _no_data(ax, "no completed run")
                ctx.note(name, f"panel {p}: no completed run for {_zlab(z)}, {_dlab(d)}")
            n_runs = len({r["run"] for r in sel})
            ax.set(xlabel="strain ε (%)", ylabel=ylabel,
                   title=f"({p}) {_zlab(z)}, {_dlab(d)} (seeds: {n_runs})")
            rows += pr
    fig.suptitle(title)
    fig.tight_layout()
    ctx.save(fig, name, rows, CURVE_COLUMNS)


def _s3(ctx: _Ctx) -> None:
    _grid_over_seeds(ctx, "figS3_energies", [("U_stretch", "U_stretch_uN_um", "stretching Us"),
                                             ("U_bend", "U_bend_uN_um", "bending Ub"),
                                             ("U_torsion", "U_torsion_uN_um", "torsion Ut"),
                                             ("U_shear", "U_shear_uN_um", "shear Ush")],
                     "elastic energy (uN um)", "Energies of the tensile tests (mean ± s.e. over seeds)", True)


def _s5(ctx: _Ctx) -> None:
    name = "figS5_nematic"
    g = ctx.tables["global"]
    if not g:
        ctx.skip(name, "no completed runs (summary/global.csv missing or empty)")
        return
    plt = _plt()
    rows: list[dict] = []
    for z in ctx.zs:
        for d in ctx.ds:
            for s, m, se, n in _over_seeds(_select(g, z, d), "nop"):
                if np.isfinite(m):
                    rows.append(_crow("S5", z, d, s, _SP, 100 * s, np.nan, "nematic_order_S", m, se, n))
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    if _draw(ctx, ax, rows, "band", label=lambda z_, d_, yn: f"{_zlab(z_)}, {_dlab(d_)}"):
        ax.legend(fontsize=8)
    else:
        _no_data(ax, "no nematic order recorded")
    ax.set(xlabel="strain ε (%)", ylabel="nematic order S = <3cos²θ − 1>/2 (–)",
           title="Fiber alignment with the stretch axis y (mean ± s.e. over seeds)")
    fig.tight_layout()
    ctx.save(fig, name, rows, CURVE_COLUMNS)


# --------------------------------------------------------------------------- pictures
def _render_run(ctx: _Ctx) -> dict | None:
    g = ctx.tables["global"]
    runs = []
    for r in g:
        if r["run"] not in [x["run"] for x in runs]:
            runs.append(r)
    if not runs:
        return None
    pick = [r for r in runs if _same(r["z"], 3.7) and _same(r["diameter_um"], 0.3)]
    if not pick:
        first = runs[0]
        pick = [r for r in runs
                if _same(r["z"], first["z"]) and _same(r["diameter_um"], first["diameter_um"])]
    return min(pick, key=lambda r: r["seed"])


def _renders(ctx: _Ctx) -> None:
    import dataclasses

    import meshio

    from fenics_fibers.errors import FibersError
    from fenics_fibers.io.msh import read_msh
    from fenics_fibers.plotting.render import render_network

    tag = "render"
    run = _render_run(ctx)
    if run is None:
        ctx.note(tag, "no completed run to draw")
        return
    folder = ctx.out / "runs" / run["run"]
    pvd = folder / "stretch.pvd"
    if not pvd.exists():
        ctx.note(tag, f"{run['run']}: no stretch.pvd (fields not written)")
        return
    try:
        meta = json.loads((folder / "meta.json").read_text())
        entries = read_pvd(pvd)
    except (OSError, ValueError, ET.ParseError) as exc:
        ctx.note(tag, f"{run['run']}: cannot read meta.json or stretch.pvd ({exc})")
        return
    net_name = Path(str(meta.get("network") or "")).name
    candidates = [ctx.out / "networks" / net_name] if net_name else []
    if meta.get("network") and Path(meta["network"]).is_absolute():
        candidates.append(Path(meta["network"]))
    net_path = next((p for p in candidates if p.is_file()), None)
    if net_path is None:
        ctx.note(tag, f"{run['run']}: network file {net_name or '?'} not found")
        return
    try:
        net = read_msh(net_path, radius=run["diameter_um"] / 2)
    except FibersError as exc:
        ctx.note(tag, f"{run['run']}: cannot read {net_path.name} ({exc})")
        return
    chosen: list[tuple[float, Path]] = []
    for target in _RENDER_STRAINS:
        if not entries:
            ctx.note(tag, f"{run['run']}: stretch.pvd lists no fields")
            break
        e = min(entries, key=lambda e: (abs(e[0] - target), e[0]))
        if abs(e[0] - target) > 0.05 + _TOL:
            ctx.note(tag, f"{run['run']}: strain {_pct(target)} not recorded "
                     f"(largest {_pct(entries[-1][0])}); "
                     + (f"drawing {_pct(e[0])} instead" if e not in chosen
                        else f"{_pct(e[0])} already drawn"))
        if e not in chosen:
            chosen.append(e)
    size = float(np.max(net.size))
    states = []
    for strain, vtu in chosen:
        try:
            mesh = meshio.read(vtu)
        except Exception as exc:  # noqa: BLE001 - any unreadable file
            ctx.note(tag, f"{vtu}: unreadable ({exc})")
            continue
        disp = mesh.point_data.get("displacement")
        cells = [c.data for c in mesh.cells if c.type == "line"]
        en = {k: np.asarray(mesh.cell_data[f"energy_{k}"][0], dtype=np.float64)
              for k in ("stretch", "bending", "torsion", "shear") if f"energy_{k}" in mesh.cell_data}
        problem = None
        if disp is None or disp.shape != (net.num_nodes, 3):
            problem = "no nodal displacement of the network's size"
        elif len(en) != 4 or any(v.shape != (net.num_elements,) for v in en.values()):
            problem = "not the four per-element energies of the network's size"
        elif len(cells) != 1 or not np.array_equal(cells[0], net.elements):
            problem = "its elements differ from the network file's"
        elif not (np.allclose(mesh.points, net.nodes, atol=1e-6 * size)  # reference points (current files)
                  or np.allclose(mesh.points, net.nodes + disp, atol=1e-6 * size)):  # deformed (older runs)
            problem = "its points are neither the network nodes nor the nodes plus the displacement"
        if problem:
            ctx.note(tag, f"{vtu.name}: {problem}; not drawn")
            continue
        states.append((strain, np.asarray(disp, dtype=np.float64), en))
    if not states:
        return
    # one frame for all pictures: the reference box grown to hold every deformed state
    lo = np.min([net.box[0]] + [(net.nodes + d).min(axis=0) for _, d, _ in states], axis=0)
    hi = np.max([net.box[1]] + [(net.nodes + d).max(axis=0) for _, d, _ in states], axis=0)
    framed = dataclasses.replace(net, box=np.stack([lo, hi]))
    old = {p for p in ctx.figs.glob("render_*") if p.suffix in (".png", ".csv")}
    for strain, disp, en in states:
        stem = f"render_{run['run']}_eps" + f"{100 * strain:.4g}".replace(".", "p")
        total = en["stretch"] + en["bending"] + en["torsion"] + en["shear"]
        vmax = float(np.max(total))
        log_scale = vmax > 0
        colour = np.log10(np.maximum(total, vmax * 1e-12)) if log_scale else total
        title = (f"{'log10 ' if log_scale else ''}elastic energy per element (uN um), {_zlab(run['z'])}, "
                 f"{_dlab(run['diameter_um'])}, seed {run['seed']:g}, strain {_pct(strain)}")
        rows = [{"run": run["run"], "strain": strain, "element": i, "node_a": int(a), "node_b": int(b),
                 **{f"energy_{k}": float(v[i]) for k, v in en.items()}, "energy_total_uN_um": float(total[i]),
                 "colour_scale": "log10" if log_scale else "linear", "colour_value": float(colour[i])}
                for i, (a, b) in enumerate(net.elements)]
        if not log_scale:
            ctx.note(tag, f"{stem}: the energy is zero everywhere (reference state); linear colour scale")
        try:
            ctx.folder.write_csv(f"{stem}.csv", rows, RENDER_COLUMNS)
            png = render_network(framed, ctx.figs / f"{stem}.png", field=total, displacement=disp,
                                 title=title, window_size=(1100, 1000), log_scale=log_scale,
                                 cmap="inferno" if log_scale else "cool")
        except Exception as exc:  # noqa: BLE001 - rendering back ends fail in many ways
            ctx.note(tag, f"{stem}: rendering failed ({type(exc).__name__}: {exc})")
            for p in ctx.stem(stem):
                if p.exists():
                    p.unlink()
            continue
        ctx.written.append(png)
        old -= set(ctx.stem(stem))
    for p in old:  # pictures of an earlier call that this one did not redraw
        p.unlink()


# --------------------------------------------------------------------------- entry point
def plot_study(out_dir: str | os.PathLike) -> list[Path]:
    """Draw the figures of a study output folder into ``DIR/figures/``.

    Each PNG gets a CSV with the same stem holding exactly the data drawn (see the
    module docstring for the figures and the columns). Missing data (runs not finished,
    strains not reached, no probes, no fields) leave panels with a note or figures out,
    listed in ``DIR/figures/notes.txt``; nothing here raises for missing data.

    Args:
        out_dir: The study output folder (``--out`` of ``fenics-fibers study``).

    Returns:
        The PNG files written.
    """
    out = Path(out_dir)
    ensure_dir(out / "figures", field="out_dir")
    ctx = _Ctx(out)
    for builder in (_fig3, _fig4, _fig4d, _fig5, _fig6, _s2, _s3, _s5, _s13, _renders):
        try:
            builder(ctx)
        except Exception as exc:  # noqa: BLE001 - one broken figure must not lose the others
            ctx.note(builder.__name__.lstrip("_"), f"failed ({type(exc).__name__}: {exc})")
            log.exception("plot_study: %s failed", builder.__name__)
    write_text(out / "figures" / "notes.txt",
               "\n".join(ctx.notes) + "\n" if ctx.notes else "all figures complete\n")
    return ctx.written
