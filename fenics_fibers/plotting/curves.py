"""Matplotlib figures of a tensile run (the analogues of the paper's Fig. 3, 4, S3, S5)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from fenics_fibers.errors import InputError
from fenics_fibers.io.atomic import atomic_path
from fenics_fibers.io.results import read_csv

__all__ = ["plot_stretch", "save_figure", "FIGURE_FORMATS"]

#: Formats :func:`plot_stretch` can write (matplotlib backends; png at 130 dpi).
FIGURE_FORMATS = ("png", "svg", "pdf")


def save_figure(fig, path: str | os.PathLike, close: bool = True) -> Path:  # noqa: ANN001
    """Save a matplotlib figure atomically (format from the suffix; png at 130 dpi), then close it
    unless ``close`` is False."""
    import matplotlib.pyplot as plt

    path = Path(path)
    with atomic_path(path, suffix=path.suffix) as tmp:
        fig.savefig(tmp, dpi=130, bbox_inches="tight", format=path.suffix.lstrip(".") or "png")
    if close:
        plt.close(fig)
    return path


def _save_all(fig, stem: Path, formats: tuple[str, ...]) -> list[Path]:  # noqa: ANN001
    """Save one figure in every format, then close it."""
    return [save_figure(fig, stem.with_suffix(f".{fmt}"), close=i == len(formats) - 1)
            for i, fmt in enumerate(formats)]


def _readable_log_ticks(axis) -> None:  # noqa: ANN001
    """Label a log axis at 1, 2 and 5 times the powers of ten in plain numbers, minor ticks
    unlabelled (matplotlib's default labels every minor tick on a short log axis, and the
    labels run into each other)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(NullFormatter())


def _col(rows: list[dict], key: str) -> np.ndarray:
    return np.array([float(r[key]) if r.get(key) not in (None, "") else np.nan for r in rows])


def plot_stretch(folder: str | os.PathLike, formats: tuple[str, ...] = ("png",)) -> list[Path]:
    """Draw the curves of a ``fenics-fibers stretch`` output folder.

    Writes ``stress.png`` (stress and modulus against strain, modulus against stress),
    ``energies.png`` (Us, Ub, Ut, Ush and Us/Ub), ``nematic.png`` and, if there are probes,
    ``probes.png`` (fold change in x and y and Y/X anisotropy, mean +- s.e. over nodes).

    Args:
        folder: The run's output folder.
        formats: File formats among :data:`FIGURE_FORMATS` (each figure in each).

    Returns:
        The files written.
    """
    bad = [f for f in formats if f not in FIGURE_FORMATS]
    if bad or not formats:
        raise InputError(f"figure format must be one of {', '.join(FIGURE_FORMATS)}", field="--format",
                         value=",".join(bad) if bad else "")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder)
    gpath = folder / "global.csv"
    if not gpath.exists():
        raise InputError("no global.csv: not a stretch output folder", file=folder)
    rows = read_csv(gpath)
    if not rows:
        raise InputError("global.csv has no rows yet", file=gpath)
    eps = _col(rows, "strain")
    out = []

    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8), layout="constrained")
    ax[0].plot(eps, _col(rows, "stress_MPa") * 1e6, "o-")
    ax[0].set(xlabel="strain", ylabel="nominal stress (Pa)", title="stress")
    ax[1].semilogy(eps, _col(rows, "modulus_MPa") * 1e6, "o-", label="tangent")
    ax[1].semilogy(eps, np.abs(_col(rows, "modulus_fd_MPa")) * 1e6, "x--", label="finite differences (absolute value)")
    ax[1].set(xlabel="strain", ylabel="differential modulus K (Pa)", title="K = d(stress)/d(strain)")
    ax[1].legend()
    s = _col(rows, "stress_MPa") * 1e6
    ok = s > 0
    ax[2].loglog(s[ok], _col(rows, "modulus_MPa")[ok] * 1e6, "o-")
    ax[2].set(xlabel="stress (Pa)", ylabel="K (Pa)", title="K against stress")
    for axis in (ax[1].yaxis, ax[2].xaxis, ax[2].yaxis):
        _readable_log_ticks(axis)
    out += _save_all(fig, folder / "stress", formats)

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    for key, label in (("U_stretch", "stretching Us"), ("U_bend", "bending Ub"), ("U_torsion", "torsion Ut"),
                       ("U_shear", "shear Ush")):
        v = _col(rows, key)
        ax[0].semilogy(eps[v > 0], v[v > 0], "o-", label=label)
    ax[0].set(xlabel="strain", ylabel="energy (uN um)", title="energies")
    ax[0].legend()
    ratio = _col(rows, "Us_over_Ub")
    ax[1].semilogy(eps, ratio, "o-")
    ax[1].axhline(1.0, color="r", label="Us = Ub")
    ax[1].legend()
    ax[1].set(xlabel="strain", ylabel="Us / Ub", title="bending to stretching")
    out += _save_all(fig, folder / "energies", formats)

    fig, ax = plt.subplots(figsize=(5, 3.8))
    ax.plot(eps, _col(rows, "nop"), "o-")
    ax.set(xlabel="strain", ylabel="nematic order S", title="fiber alignment with y")
    out += _save_all(fig, folder / "nematic", formats)

    spath = folder / "probe_summary.csv"
    if spath.exists():
        summ = read_csv(spath)
        methods = sorted({r["method"] for r in summ})
        fig, ax = plt.subplots(1, 3, figsize=(13, 3.8), layout="constrained")
        for m in methods:
            for i, q in enumerate(("fold_change_y", "fold_change_x", "anisotropy_yx")):
                sel = [r for r in summ if r["method"] == m and r["quantity"] == q]
                if not sel:
                    continue
                x = _col(sel, "strain")
                ax[i].errorbar(x, _col(sel, "mean"), yerr=np.nan_to_num(_col(sel, "se")), marker="o", capsize=3,
                               label=m)
        n = max((int(float(r["n"])) for r in summ if r.get("n")), default=0)
        for a, t, y in zip(ax, ("fold change, y (stretch)", "fold change, x", "Y/X anisotropy"),
                           ("k_y / k_y(0)", "k_x / k_x(0)", "k_y / k_x")):
            a.set(xlabel="strain", ylabel=f"{y}, mean +- s.e. (n = {n} nodes)", title=t)
            a.set_yscale("log")
            _readable_log_ticks(a.yaxis)
            a.legend(title="probe method")
        out += _save_all(fig, folder / "probes", formats)
    return out
