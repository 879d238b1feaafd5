"""The aggregations every table and figure shares: mean +- s.e., fold change, Y/X anisotropy.

The paper's local quantities (Koren et al., Methods 2.2.4 and Fig. 1-3) are ratios of one
probe's or bead's stiffness: the fold change ``k(strain) / k(0)`` per direction, and the
Y/X anisotropy ``fold_change_y / fold_change_x`` of the same node or bead (y is the
stretch axis). Means over nodes, beads, samples or seeds are reported with the standard
error of the mean. Every module that reports these (run summaries, study tables, study
figures, microrheology) calls the functions here.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Iterable, Mapping
from typing import NamedTuple

import numpy as np

__all__ = ["MeanSE", "mean_se", "fold_change", "anisotropy", "node_anisotropies"]


class MeanSE(NamedTuple):
    """Mean, standard error of the mean (ddof = 1) and count of the finite values.

    ``mean`` is NaN for ``n = 0`` and ``se`` is NaN for ``n < 2``; both in the unit of the
    values.
    """

    mean: float
    se: float
    n: int


def mean_se(values: Iterable[float | None]) -> MeanSE:
    """Mean +- s.e. of the finite values (None and NaN are left out).

    Args:
        values: Numbers (any unit).

    Returns:
        :class:`MeanSE` ``(mean, se, n)``.
    """
    v = np.asarray([x for x in values if x is not None], dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    if v.size == 0:
        return MeanSE(math.nan, math.nan, 0)
    se = float(np.std(v, ddof=1) / np.sqrt(v.size)) if v.size > 1 else math.nan
    return MeanSE(float(np.mean(v)), se, int(v.size))


def fold_change(value: float, reference: float) -> float:
    """``value / reference`` (dimensionless), NaN without a positive, finite reference."""
    if reference is None or value is None or not (math.isfinite(reference) and reference > 0):
        return math.nan
    return float(value) / float(reference)


def anisotropy(fold_y: float, fold_x: float) -> float:
    """Y/X anisotropy ``fold_y / fold_x`` of one node or bead (dimensionless).

    NaN when either fold change is missing or ``fold_x`` is not positive.
    """
    if fold_x is None or fold_y is None or not (math.isfinite(fold_x) and fold_x > 0) or math.isnan(fold_y):
        return math.nan
    return float(fold_y) / float(fold_x)


def node_anisotropies(fold_changes: Mapping[tuple[Hashable, str], float]) -> dict[Hashable, float]:
    """Y/X anisotropy of every node (or bead) that has both an x and a y fold change.

    Args:
        fold_changes: ``{(node, direction): fold change}`` with directions ``x`` and ``y``.

    Returns:
        ``{node: anisotropy}`` (finite values only), in node order.
    """
    nodes = sorted({n for n, d in fold_changes if (n, "x") in fold_changes and (n, "y") in fold_changes})
    out = {n: anisotropy(fold_changes[(n, "y")], fold_changes[(n, "x")]) for n in nodes}
    return {n: a for n, a in out.items() if math.isfinite(a)}
