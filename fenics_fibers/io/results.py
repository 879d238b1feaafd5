"""Result files of a run: tidy CSV tables, JSON metadata, VTU/PVD fields, checkpoints.

Everything is written by rank 0 only, atomically (temporary file then rename), and from
data in network numbering, so files do not depend on the number of ranks. CSV files are
plain comma-separated tables with a header row (``pandas.read_csv`` reads them as they
are); numbers are written with ``repr`` precision.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from fenics_fibers.errors import InputError
from fenics_fibers.io.atomic import atomic_path, ensure_dir, write_text

__all__ = ["ResultFolder", "read_csv", "read_pvd", "package_versions", "machine_description", "rank_agreement"]


def _fmt(v: Any) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (float, np.floating)):
        return "nan" if math.isnan(v) else repr(float(v))
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return "" if v is None else str(v)


def read_pvd(path: str | os.PathLike) -> list[tuple[float, Path]]:
    """The (time, file) entries of a PVD index, in time order (the inverse of :meth:`ResultFolder.write_fields`).

    Args:
        path: ``<stem>.pvd`` of a run folder.

    Returns:
        ``(load parameter, VTU path)`` pairs; the paths are resolved against the PVD's folder.

    Raises:
        OSError, xml.etree.ElementTree.ParseError: The file is missing or not XML.
    """
    import xml.etree.ElementTree as ET

    path = Path(path)
    out = []
    for ds in ET.parse(path).getroot().iter("DataSet"):
        t, f = ds.get("timestep"), ds.get("file")
        if t is not None and f is not None:
            out.append((float(t), path.parent / f))
    return sorted(out, key=lambda e: e[0])


def read_csv(path: str | os.PathLike) -> list[dict[str, str]]:
    """Rows of a CSV file as dicts of strings."""
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def machine_description() -> str:
    """One line describing this machine: CPU model, core count, OS and kernel release."""
    import platform

    cpu = "unknown cpu"
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}"


def rank_agreement(first_snap: float | None, parameter: str = "strain") -> str:
    """What a run's results share with the same run on another number of ranks (for meta.json).

    Args:
        first_snap: Load parameter of the run's first snap-through (energy descent), or None.
        parameter: Name of the load parameter in the message.

    Returns:
        One sentence: identical to round-off where no snap has happened; past the first
        snap the branch a descent lands on can depend on the rank count.
    """
    if first_snap is None:
        return "identical to round-off on any number of ranks (no snap-through in this run)"
    return (f"identical to round-off on any number of ranks up to the first snap-through ({parameter} "
            f"{first_snap:.6g}); past it the descents can land on other branches on another number of ranks "
            "(measured on a 4^3 network: stress up to 0.6 %, probe k up to 29 % apart; docs/solver.md)")


def package_versions() -> dict[str, str]:
    """Versions of the packages that matter for a result."""
    from importlib import metadata

    out = {}
    for name in ("fenics-fibers", "dolfinx-solver-real", "fenics-dolfinx", "fenics-basix", "fenics-ufl",
                 "fenics-ffcx", "petsc4py", "mpi4py", "numpy", "scipy", "gmsh", "meshio"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    try:
        import dolfinx

        out["dolfinx"] = dolfinx.__version__
    except Exception:  # pragma: no cover
        pass
    return out


class ResultFolder:
    """An output folder written by rank 0.

    Args:
        path: The folder (created if needed).
        comm: Communicator (files are written on its rank 0).
    """

    def __init__(self, path: str | os.PathLike, comm: Any = None):
        self.path = Path(path)
        self.rank = 0 if comm is None else comm.rank
        self.comm = comm
        if self.rank == 0:
            ensure_dir(self.path, field="--out")
        if comm is not None:
            comm.Barrier()

    @property
    def root(self) -> bool:
        """True on the writing rank."""
        return self.rank == 0

    def file(self, name: str) -> Path:
        """Path of a file in the folder."""
        return self.path / name

    def write_csv(self, name: str, rows: Sequence[dict[str, Any]], columns: Sequence[str] | None = None) -> None:
        """Write a table (list of dicts) atomically; columns default to the first row's keys."""
        if not self.root:
            return
        cols = list(columns) if columns is not None else (list(rows[0]) if rows else [])
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(cols)
        for r in rows:
            w.writerow([_fmt(r.get(c)) for c in cols])
        write_text(self.file(name), buf.getvalue())

    def write_json(self, name: str, data: dict[str, Any]) -> None:
        """Write JSON atomically (numpy values converted)."""
        if not self.root:
            return

        def conv(o: Any) -> Any:
            if isinstance(o, np.ndarray):
                return o.tolist()
            if isinstance(o, (np.floating,)):
                return float(o)
            if isinstance(o, (np.integer,)):
                return int(o)
            if isinstance(o, Path):
                return str(o)
            raise TypeError(type(o))

        write_text(self.file(name), json.dumps(data, indent=2, default=conv, allow_nan=True) + "\n")

    def read_json(self, name: str) -> dict[str, Any]:
        """Read a JSON file of the folder (on every rank)."""
        path = self.file(name)
        try:
            return json.loads(path.read_text())
        except FileNotFoundError:
            raise InputError("missing file in the output folder (nothing to resume?)", file=path) from None
        except json.JSONDecodeError as exc:
            raise InputError(f"corrupt JSON ({exc.msg})", file=path) from None

    def save_npz(self, name: str, arrays: dict[str, npt.ArrayLike]) -> None:
        """Write a numpy archive atomically."""
        if not self.root:
            return
        with atomic_path(self.file(name), suffix=".npz") as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, **{k: np.asarray(v) for k, v in arrays.items()})

    def load_npz(self, name: str) -> dict[str, np.ndarray]:
        """Read a numpy archive of the folder (on every rank)."""
        path = self.file(name)
        try:
            with np.load(path, allow_pickle=False) as data:
                return {k: data[k] for k in data.files}
        except FileNotFoundError:
            raise InputError("no checkpoint in the output folder: nothing to resume", file=path) from None
        except Exception as exc:  # corrupt archive
            raise InputError(f"unreadable checkpoint ({exc})", file=path) from None

    def write_fields(self, stem: str, index: int, time_value: float, network: Any, displacement: npt.ArrayLike,
                     point_data: dict[str, npt.ArrayLike], cell_data: dict[str, npt.ArrayLike],
                     history: list[tuple[float, str]]) -> list[tuple[float, str]]:
        """Write one record as VTU (reference coordinates, ``displacement`` and the fields)
        and refresh the PVD index.

        Args:
            stem: Base name (``fields/<stem>_<index>.vtu``, ``<stem>.pvd``).
            index: Record index.
            time_value: Value of the load parameter (the PVD "timestep").
            network: The network.
            displacement: Nodal displacement (N, 3), um.
            point_data: Extra nodal fields.
            cell_data: Per-element fields (energies, ...).
            history: (time, file) entries already written; the new one is appended.

        Returns:
            The updated history.
        """
        from fenics_fibers.io.meshio_io import export_network

        rel = f"fields/{stem}_{index:04d}.vtu"
        history = [h for h in history if h[1] != rel] + [(float(time_value), rel)]
        if not self.root:
            return history
        if not self.path.is_dir():  # do not recreate a run folder deleted mid-run (half a result)
            raise InputError("the output folder was deleted while the run was writing it", file=self.path,
                             field="--out")
        ensure_dir(self.path / "fields")
        export_network(network, self.path / rel, point_data=point_data, cell_data=cell_data,
                       displacement=displacement)
        entries = "\n".join(f'    <DataSet timestep="{t!r}" part="0" file="{f}"/>' for t, f in history)
        write_text(self.file(f"{stem}.pvd"),
                   '<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n  <Collection>\n'
                   f"{entries}\n  </Collection>\n</VTKFile>\n")
        return history
