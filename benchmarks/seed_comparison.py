"""Our study's numbers beside the seed's statements (the table of docs/results.md).

    python benchmarks/seed_comparison.py STUDY_DIR [--out docs/results_table.md]

Reads the summary tables of a finished (or partly finished) ``fenics-fibers study`` and
writes one markdown table: each seed statement, our value(s), and whether they agree.
Only completed runs count; missing data are reported as such, never guessed.
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import numpy as np

from fenics_fibers.io.results import read_csv


def _f(v: str) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def _verdict(checks: list[bool]) -> str:
    """'yes' if every available check holds, 'no' if one fails, 'no data' if none."""
    return "no data" if not checks else ("yes" if all(checks) else "no")


def _nearest(rows: list[dict], strain: float, tol: float = 1e-6) -> list[dict]:
    return [r for r in rows if abs(_f(r["strain"]) - strain) < tol]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("study")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    summ = Path(args.study) / "summary"
    eps = read_csv(summ / "eps_cr_mean.csv")
    local = read_csv(summ / "local_stiffening.csv") if (summ / "local_stiffening.csv").exists() else []
    glob = read_csv(summ / "global_stiffening.csv") if (summ / "global_stiffening.csv").exists() else []
    lines = ["| seed statement | ours | agreement |", "|---|---|---|"]

    def fmt_eps(z: float) -> str:
        parts = []
        for r in eps:
            if abs(_f(r["z"]) - z) < 1e-9:
                m = _f(r["mean"])
                txt = "not reached" if not np.isfinite(m) else f"{100 * m:.1f} %"
                if np.isfinite(_f(r["se"])):
                    txt += f" +- {100 * _f(r['se']):.1f}"
                parts.append(f"D {1000 * _f(r['diameter_um']):.0f} nm: {txt} (n = {r['n']}/{r['runs']})")
        return "; ".join(parts) or "no completed runs"

    def eps_vals(z: float) -> dict[float, float]:
        return {_f(r["diameter_um"]): _f(r["mean"]) for r in eps if abs(_f(r["z"]) - z) < 1e-9}

    for z, band in ((3.7, (0.35, 0.40)), (5.0, (0.25, 0.30))):
        vals = [v for v in eps_vals(z).values() if np.isfinite(v)]
        ok = "yes" if vals and all(band[0] - 0.025 <= v <= band[1] + 0.025 for v in vals) else \
            ("no data" if not vals else "no")
        lines.append(f"| eps_cr {100 * band[0]:.0f}-{100 * band[1]:.0f} % for z = {z} | {fmt_eps(z)} | {ok} |")
    for z in (3.7, 5.0):
        ev = {d: v for d, v in eps_vals(z).items() if np.isfinite(v)}
        if len(ev) >= 2:
            ds = sorted(ev)
            pairs = list(zip(ds, ds[1:]))
            if all(ev[a] > ev[b] for a, b in pairs):
                trend = "earlier for thicker"
            elif all(ev[a] < ev[b] for a, b in pairs):
                trend = "later for thicker"
            else:
                trend = "not monotonic"
            shown = ", ".join(f"D {1000 * d:.0f} nm {100 * ev[d]:.1f} %" for d in ds)
            lines.append(f"| eps_cr earlier for thicker fibers (z = {z}) | {trend} ({shown}) | "
                         f"{'yes' if trend.startswith('earlier') else 'no'} |")

    def local_value(z: float, d: float, strain: float, q: str) -> tuple[float, float, int]:
        for r in local:
            if (abs(_f(r["z"]) - z) < 1e-9 and abs(_f(r["diameter_um"]) - d) < 1e-9 and r["method"] == "tangent"
                    and abs(_f(r["strain"]) - strain) < 1e-6 and r["quantity"] == q):
                return _f(r["mean"]), _f(r["se"]), int(r["n"])
        return float("nan"), float("nan"), 0

    diam = sorted({_f(r["diameter_um"]) for r in local}) if local else []
    if diam:
        thin = diam[0]
        m, se, n = local_value(3.7, thin, 0.45, "fold_change_y")
        lines.append(f"| local y stiffening > 10x at 45 % for the thinnest fibers (z = 3.7) | "
                     f"{m:.2f} +- {se:.2f} (D {1000 * thin:.0f} nm, n = {n}) | {'yes' if m > 10 else 'no'} |")
        xs = [local_value(3.7, d, s, "fold_change_x")[0] for d in diam for s in np.arange(0, 0.61, 0.025)]
        xs = [v for v in xs if np.isfinite(v)]
        xmax = max(xs) if xs else float("nan")
        lines.append(f"| local x stiffening moderate, up to about 4x (z = 3.7) | max {xmax:.2f} | "
                     f"{'yes' if 2 <= xmax <= 6 else 'no'} |")
        a30 = [local_value(3.7, d, 0.30, "anisotropy_yx")[0] for d in diam]
        lines.append("| Y/X anisotropy below 4 up to 30 % (z = 3.7) | " + ", ".join(
            f"D {1000 * d:.0f} nm: {a:.2f}" for d, a in zip(diam, a30)) + f" | "
                     f"{_verdict([a < 4 for a in a30 if np.isfinite(a)])} |")
        a45, se45, n45 = local_value(3.7, thin, 0.45, "anisotropy_yx")
        lines.append(f"| anisotropy > 10 at 45 % for the thinnest fibers (z = 3.7) | {a45:.2f} +- {se45:.2f} "
                     f"(n = {n45}) | {'yes' if a45 > 10 else 'no'} |")
        for d in diam:
            y37 = [local_value(3.7, d, s, "fold_change_y")[0] for s in (0.2, 0.3, 0.4)]
            y50 = [local_value(5.0, d, s, "fold_change_y")[0] for s in (0.2, 0.3, 0.4)]
            pairs = [(a, b) for a, b in zip(y37, y50) if np.isfinite(a) and np.isfinite(b)]
            verdict = "no data" if not pairs else ("yes" if all(b > a for a, b in pairs) else "no")
            lines.append(f"| z = 5.0 stiffens locally more than z = 3.7 (D {1000 * d:.0f} nm; fold change y at "
                         f"20/30/40 %) | 3.7: {', '.join(f'{v:.2f}' for v in y37)}; 5.0: "
                         f"{', '.join(f'{v:.2f}' for v in y50)} | {verdict} |")
    # local against global stiffening in y
    gvals = defaultdict(dict)
    for r in glob:
        gvals[(_f(r["z"]), _f(r["diameter_um"]))][round(_f(r["strain"]), 6)] = _f(r["mean"])
    for z, expect in ((3.7, "global above local"), (5.0, "local above global")):
        parts, votes = [], []
        for d in diam:
            for s in (0.2, 0.3, 0.4):
                loc = local_value(z, d, s, "fold_change_y")[0]
                gl = gvals.get((z, d), {}).get(round(s, 6), float("nan"))
                if np.isfinite(loc) and np.isfinite(gl):
                    votes.append(loc > gl)
                    parts.append(f"D {1000 * d:.0f} nm {100 * s:.0f} %: local {loc:.2f} / global {gl:.2f}")
        if votes:
            frac = np.mean(votes)
            ok = (frac < 0.5) if z == 3.7 else (frac > 0.5)
            lines.append(f"| {expect} (z = {z}) | {'; '.join(parts)} | {'yes' if ok else 'no'} "
                         f"({100 * frac:.0f} % of points local > global) |")
        else:
            lines.append(f"| {expect} (z = {z}) | no completed runs with probes | no data |")
    text = "\n".join(lines) + "\n"
    if args.out:
        Path(args.out).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
