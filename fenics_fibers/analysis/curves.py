"""Post-processing of tensile curves and probe tables.

* :func:`critical_strain`: the strain where :math:`U_s/U_b` crosses 1 (seed's
  :math:`\\varepsilon_{cr}`), interpolated linearly in :math:`\\log(U_s/U_b)`.
* :func:`finite_difference_modulus`: :math:`d\\sigma/d\\varepsilon` from the recorded
  stress curve (central differences; one-sided at the ends), to check the tangent modulus.
* :func:`probe_summary`: fold change per direction and Y/X anisotropy per node (linear rows
  only, :func:`is_nonlinear_probe`), with mean
  and standard error over nodes (paper Fig. 4-5).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence

import numpy as np

from fenics_fibers.analysis.statistics import mean_se, node_anisotropies

__all__ = ["critical_strain", "finite_difference_modulus", "probe_summary", "is_nonlinear_probe"]


def critical_strain(rows: Sequence[dict], key: str = "Us_over_Ub") -> float | None:
    """First strain where ``key`` (Us/Ub) crosses 1 from below, or None.

    Args:
        rows: Global rows with ``strain`` and ``key``, in increasing strain.

    Returns:
        The interpolated strain (linear in log of the ratio), or None if it never crosses.
    """
    pts = [(float(r["strain"]), float(r[key])) for r in rows
           if r.get(key) is not None and np.isfinite(float(r[key])) and float(r[key]) > 0]
    for (e0, r0), (e1, r1) in zip(pts, pts[1:]):
        if r0 < 1.0 <= r1:
            l0, l1 = np.log(r0), np.log(r1)
            return float(e0 + (e1 - e0) * (0.0 - l0) / (l1 - l0))
    return None


def finite_difference_modulus(rows: list[dict]) -> None:
    """Fill ``modulus_fd_MPa`` (MPa) of every row from the stress curve, in place."""
    if len(rows) < 2:
        for r in rows:
            r["modulus_fd_MPa"] = float("nan")
        return
    e = np.array([float(r["strain"]) for r in rows])
    s = np.array([float(r["stress_MPa"]) for r in rows])
    k = np.gradient(s, e, edge_order=2 if len(rows) > 2 else 1)
    for r, v in zip(rows, k):
        r["modulus_fd_MPa"] = float(v)


def is_nonlinear_probe(row: dict) -> bool:
    """Whether a probe row is a finite probe flagged ``linear = 0`` (tangent rows and files
    written before the flag existed have none and count as linear).

    Args:
        row: A probe row (values as numbers or as CSV strings).

    Returns:
        True if the row must be left out of the summaries.
    """
    try:
        flag = float(row.get("linear", ""))
    except (TypeError, ValueError):  # no flag ("" in a CSV, None)
        return False
    return flag == 0.0  # NaN (no flag, as a number) is not 0


def probe_summary(probe_rows: Sequence[dict]) -> list[dict]:
    """Mean +- s.e. over nodes of the fold change (per direction) and of the Y/X anisotropy.

    Finite-probe rows whose response was not linear (``linear = 0``, see
    :mod:`fenics_fibers.scenes.probes`) are left out and counted in ``excluded``.

    Args:
        probe_rows: Rows with ``strain, node, direction, method, k_uN_per_um, fold_change``
            (and optionally ``linear``).

    Returns:
        Rows ``{strain, method, quantity, mean, se, n, excluded}`` with quantity
        ``fold_change_x``, ``fold_change_y``, ``k_x``, ``k_y`` (uN/um) and ``anisotropy_yx``
        (fold change y / fold change x of each node, as in the paper); ``excluded`` is the
        number of non-linear rows left out at that strain and method (per direction for the
        per-direction quantities).
    """
    by = defaultdict(dict)
    dropped = defaultdict(set)
    for r in probe_rows:
        key = (float(r["strain"]), r["method"])
        by.setdefault(key, {})
        if is_nonlinear_probe(r):
            dropped[key].add((int(r["node"]), r["direction"]))
            continue
        by[key][(int(r["node"]), r["direction"])] = (float(r["k_uN_per_um"]), float(r["fold_change"]))
    out = []
    for (strain, method), vals in sorted(by.items()):
        gone = dropped[(strain, method)]
        dirs = sorted({d for _, d in vals} | {d for _, d in gone})
        for d in dirs:
            n_out = sum(1 for _, dd in gone if dd == d)
            for q, idx in ((f"fold_change_{d}", 1), (f"k_{d}", 0)):
                m, se, n = mean_se([v[idx] for (node, dd), v in vals.items() if dd == d])
                out.append({"strain": strain, "method": method, "quantity": q, "mean": m, "se": se, "n": n,
                            "excluded": n_out})
        if "x" in dirs and "y" in dirs:
            ani = node_anisotropies({key: v[1] for key, v in vals.items()})
            m, se, n = mean_se(ani.values())
            out.append({"strain": strain, "method": method, "quantity": "anisotropy_yx", "mean": m, "se": se, "n": n,
                        "excluded": len({node for node, _ in gone})})
    return out
