"""Tidy tables of a parameter study, gathered from its runs (``DIR/summary/*.csv``).

Every table is long-format CSV (one observation per row), the form pandas and plotting
code want:

* ``global.csv``: every recorded row of every run, with ``run, z, diameter_um, seed``;
* ``probes.csv``: every probe measurement, with the same keys;
* ``eps_cr.csv``: critical strain per run; ``eps_cr_mean.csv``: mean +- s.e. over seeds;
* ``global_stiffening.csv``: K(eps)/K(0) per (z, diameter, strain), mean +- s.e. over seeds;
* ``local_stiffening.csv``: fold change per direction and Y/X anisotropy per node, mean +-
  s.e. over all probe nodes of all seeds, per (z, diameter, strain, method);
* ``networks.csv``: statistics of every network.
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from fenics_fibers.analysis.curves import critical_strain, is_nonlinear_probe
from fenics_fibers.analysis.statistics import fold_change, mean_se, node_anisotropies
from fenics_fibers.io.results import ResultFolder, read_csv

__all__ = ["summarize_study", "collect_runs"]


def collect_runs(study: Any, out: Path) -> list[dict]:
    """The completed runs of a study: ``{run, z, diameter, seed, global, probes, meta}``."""
    done = []
    for run in study.runs():
        folder = out / "runs" / run.name
        meta_path = folder / "meta.json"
        if not meta_path.exists():
            continue
        meta = json.loads(meta_path.read_text())
        if meta.get("status") != "complete":
            continue
        probes = read_csv(folder / "probes.csv") if (folder / "probes.csv").exists() else []
        done.append({"run": run.name, "z": run.z, "diameter": run.diameter, "seed": run.seed,
                     "global": read_csv(folder / "global.csv"), "probes": probes, "meta": meta})
    return done


def _f(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def summarize_study(study: Any, out: str | Path) -> dict[str, int]:
    """Write the summary tables of the completed runs; returns row counts per table."""
    out = Path(out)
    runs = collect_runs(study, out)
    if not runs:  # no complete run: write no (empty) tables
        return {}
    folder = ResultFolder(out / "summary")
    keys = lambda r: {"run": r["run"], "z": r["z"], "diameter_um": r["diameter"], "seed": r["seed"]}  # noqa: E731
    g_rows = [{**keys(r), **row} for r in runs for row in r["global"]]
    p_rows = [{**keys(r), **row} for r in runs for row in r["probes"]]
    counts = {}
    if g_rows:
        folder.write_csv("global.csv", g_rows)
        counts["global"] = len(g_rows)
    if p_rows:
        folder.write_csv("probes.csv", p_rows)
        counts["probes"] = len(p_rows)
    # critical strain
    eps_rows = []
    for r in runs:
        rows = [{"strain": _f(x["strain"]), "Us_over_Ub": _f(x["Us_over_Ub"])} for x in r["global"]]
        eps_rows.append({**keys(r), "eps_cr": critical_strain(rows)})
    folder.write_csv("eps_cr.csv", eps_rows, ["run", "z", "diameter_um", "seed", "eps_cr"])
    by = defaultdict(list)
    for e in eps_rows:
        by[(e["z"], e["diameter_um"])].append(np.nan if e["eps_cr"] is None else e["eps_cr"])
    folder.write_csv("eps_cr_mean.csv", [
        {"z": z, "diameter_um": d, **mean_se(v)._asdict(), "runs": len(v)} for (z, d), v in sorted(by.items())])
    # global stiffening K(eps)/K(0)
    gs = defaultdict(list)
    for r in runs:
        k0 = _f(r["global"][0]["modulus_MPa"]) if r["global"] else float("nan")
        for row in r["global"]:
            gs[(r["z"], r["diameter"], _f(row["strain"]))].append(fold_change(_f(row["modulus_MPa"]), k0))
    folder.write_csv("global_stiffening.csv", [
        {"z": z, "diameter_um": d, "strain": s, **mean_se(v)._asdict()} for (z, d, s), v in sorted(gs.items())])
    # local stiffening: pool the probe nodes of all seeds
    fc = defaultdict(list)
    ani = defaultdict(list)
    for r in runs:
        per = defaultdict(dict)
        for row in r["probes"]:
            if is_nonlinear_probe(row):  # a finite probe that left the linear range
                continue
            key = (r["z"], r["diameter"], _f(row["strain"]), row["method"])
            fc[key + (row["direction"],)].append(_f(row["fold_change"]))
            per[key][(row["node"], row["direction"])] = _f(row["fold_change"])
        for key, vals in per.items():
            ani[key] += node_anisotropies(vals).values()
    local = []
    for (z, d, s, m, direction), v in sorted(fc.items()):
        mu, se, n = mean_se(v)
        local.append({"z": z, "diameter_um": d, "strain": s, "method": m, "quantity": f"fold_change_{direction}",
                      "mean": mu, "se": se, "n": n, "median": float(np.nanmedian(v)) if v else float("nan")})
    for (z, d, s, m), v in sorted(ani.items()):
        mu, se, n = mean_se(v)
        local.append({"z": z, "diameter_um": d, "strain": s, "method": m, "quantity": "anisotropy_yx",
                      "mean": mu, "se": se, "n": n, "median": float(np.nanmedian(v)) if v else float("nan")})
    if local:
        folder.write_csv("local_stiffening.csv", local)
    nets = []
    seen = set()
    for r in runs:
        st = r["meta"].get("network_statistics", {})
        name = Path(r["meta"].get("network") or r["run"]).name
        if name in seen:
            continue
        seen.add(name)
        nets.append({"network": name, "z_target": r["z"], "seed": r["seed"], "nodes": st.get("nodes"),
                     "crosslinks": st.get("crosslinks"), "fibers": st.get("fibers"), "elements": st.get("elements"),
                     "mean_z": st.get("mean_z"), "fiber_length_mean": st.get("fiber_length", {}).get("mean"),
                     "fiber_length_min": st.get("fiber_length", {}).get("min"),
                     "fiber_length_max": st.get("fiber_length", {}).get("max"), "nop": st.get("nop")})
    if nets:
        folder.write_csv("networks.csv", nets)
    counts["runs"] = len(runs)
    return counts
