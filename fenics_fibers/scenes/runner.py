"""The scene runner: a network loaded through recorded values, with checkpoints and outputs.

A scene on a network (the tensile test, the cell contraction) is the chain network ->
distributed mesh -> beam system -> static problem -> continuation, followed through a list
of recorded load values; at each record it writes a row of ``global.csv``, optional
measurements (probes), fields (VTU/PVD and XDMF) and a checkpoint from which
``run(resume=True)`` continues exactly; a failure keeps the last converged state. The
:class:`RecordedRun` here does all of that; a scene subclass says only what is specific:
its supports and prescribed motion (:meth:`RecordedRun.build`), the generalised force
whose work it integrates (:meth:`RecordedRun.driving_force`), what a record row holds
(:meth:`RecordedRun._record`) and, optionally, measurements, tables and metadata.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from fenics_fibers._mpi import MPI
from fenics_fibers.errors import FibersError, InputError
from fenics_fibers.io.results import ResultFolder, package_versions, rank_agreement
from fenics_fibers.mesh import create_network_mesh
from fenics_fibers.network.model import Network
from fenics_fibers.network.stats import network_statistics
from fenics_fibers.physics.beam import BeamSystem, Discretisation
from fenics_fibers.physics.material import Material
from fenics_fibers.problem import Constraint, NodalLoad, StaticProblem
from fenics_fibers.solver.continuation import Continuation, SnapEvent
from fenics_fibers.solver.newton import petsc_garbage_cleanup
from fenics_fibers.solver.state import gather_dof_vector, gather_state, scatter_dof_vector, scatter_state

__all__ = ["RecordedRun", "save_failure", "write_record_fields"]


def _trim_step_log(path: Path, strain: float, lines: int | None = None) -> None:
    """Drop the solver attempts logged after the checkpoint at ``strain`` (a run killed
    between checkpoints logs steps that its resume redoes).

    Args:
        path: The run's ``steps.jsonl``.
        strain: Strain of the checkpoint's last record (negative in compression). Steps
            never pass a record, so every attempt made before it ends at most this far
            from 0.
        lines: Lines the log had when the checkpoint was written (checkpoints since
            2026-12-17; needed for one written between records, where attempts past
            its strain were made before it); keeps exactly those.
    """
    if not path.exists():
        return
    text = path.read_text().splitlines(keepends=True)
    if lines is not None:
        keep = [line for line in text[:lines] if line.endswith("\n")]
        if keep != text:
            path.write_text("".join(keep))
        return
    sign = 1.0 if strain >= 0 else -1.0

    def before(line: str) -> bool:
        try:
            return sign * float(json.loads(line)["lam_to"]) <= abs(strain) + 1e-12
        except (ValueError, KeyError, TypeError):  # a line torn by a kill while it was written
            return False

    keep = [line if line.endswith("\n") else line + "\n" for line in text if before(line)]
    if keep != text:
        path.write_text("".join(keep))


def save_failure(out: ResultFolder, problem: StaticProblem, meta: dict, exc: Exception) -> None:
    """Keep the last converged state (``last_converged.npz``) and mark the run as failed."""
    out.save_npz("last_converged.npz", gather_state(problem))
    out.write_json("meta.json", {**meta, "status": "failed", "error": str(exc),
                                 "last_converged_load": problem.lam})


def write_record_fields(out: ResultFolder, system: BeamSystem, network: Network, stem: str, index: int,
                        value: float, fields: list[tuple[float, str]]) -> list[tuple[float, str]]:
    """Fields of one record: VTU (network numbering, reference points + displacement, total
    rotation, per-element energies) with its PVD index, and the DOLFINx XDMF pair.

    Args:
        out: The run's folder.
        system: The beam system at the recorded state.
        network: Its network.
        stem: File stem (``fields/<stem>_<index>.vtu``, ``<stem>.pvd``).
        index: Record index.
        value: The load parameter of the record.
        fields: The PVD entries so far.

    Returns:
        The PVD entries with this record's.
    """
    from fenics_fibers.io.fields import write_xdmf_fields

    point = {"rotation": system.total_rotation()} if system.has_rotations else {}
    cell = {f"energy_{k}": v for k, v in system.element_energies().items()}
    fields = out.write_fields(stem, index, value, network, system.nodal_values()[:, :3], point, cell, fields)
    write_xdmf_fields(system, out.path / "fields", f"{stem}_{index:04d}", value)
    return fields


class RecordedRun:
    """Base of a scene on a network that is loaded through recorded values.

    A subclass sets ``options`` (with ``model``, ``element``, ``E``, ``nu``,
    ``rotation_update``, ``rotation_interpolation``, ``newton``, ``continuation``,
    ``descent``, ``fields`` and ``as_dict()``), ``records`` (the recorded load values,
    from 0) and ``source``, calls :meth:`build` with its network and constraints, and
    implements :meth:`driving_force` and :meth:`_record`.

    Attributes:
        field_stem: Stem of the field files (``fields/<stem>_<index>.vtu``).
        load_column: The column of ``global.csv`` that holds the load parameter.
        schedule_key: The option in ``meta.json`` that holds the end of the schedule.
        load_timer: Name of the timing of the loading steps in ``meta.json``.
        work_scale: Factor from the load parameter to the displacement conjugate to
            :meth:`driving_force` (um per unit load parameter); the work is in uN um.
    """

    field_stem = "run"
    load_column = "load"
    schedule_key = "max_load"
    load_timer = "load"
    work_scale = 1.0

    def build(self, network: Network, constraints: Sequence[Constraint], comm: MPI.Comm,
              loads: Sequence[NodalLoad] = (), energy=None) -> None:  # noqa: ANN001
        """Build the chain on ``network``: mesh, beam system, problem and continuation.

        Args:
            network: The (prepared) network.
            constraints: Every support and prescribed motion.
            comm: Communicator.
            loads: Dead nodal loads.
            energy: Optional energy density law of the beam system.
        """
        o = self.options
        self.network = network
        self.comm = comm
        from fenics_fibers.budget import check_network_size

        check_network_size(network.num_nodes, o.element, file=self.source)
        self.nm = create_network_mesh(network, comm)
        extra = {} if energy is None else {"energy": energy}
        self.system = BeamSystem(self.nm, model=o.model, material=Material(o.E, o.nu),
                                 discretisation=Discretisation.parse(o.element), rotation_update=o.rotation_update,
                                 rotation_interpolation=o.rotation_interpolation, **extra)
        self.problem = StaticProblem(self.system, constraints, loads)
        self.continuation = Continuation(self.problem, o.newton, o.continuation, descent=o.descent,
                                         work_of=lambda: self.driving_force() * self.work_scale)
        self.rows: list[dict] = []
        self._work = 0.0
        self._last_force = 0.0
        self._last_lam = 0.0
        self._work_points: list[tuple[float, float]] = [(0.0, 0.0)]
        self.timings = {self.load_timer: 0.0, "probes": 0.0, "records": 0.0}

    # ------------------------------------------------------------------ hooks
    def driving_force(self) -> float:
        """The generalised reaction conjugate to the load parameter (uN), at the last residual."""
        raise NotImplementedError

    def _record(self, lam: float, t_start: float, counts0: dict) -> dict:
        """The row of ``global.csv`` at a record (the state is converged and certified);
        :meth:`_state_columns` gives the columns every scene shares, and the run loop adds
        ``wall_time_s``."""
        raise NotImplementedError

    def _state_columns(self, counts0: dict) -> dict:
        """The columns every scene's record row has: energies (uN um) and their ratio Us/Ub,
        the work so far, the largest total rotation (rad), and the solver's counts over the
        record interval (``counts0``: the counters at its start), residual and stability."""
        s, p = self.system, self.problem
        e = s.energies()
        c = self.continuation.counters
        fn, mn = p.residual_norms(p.b)
        return {
            "U_stretch": e["stretch"], "U_bend": e["bending"], "U_torsion": e["torsion"], "U_shear": e["shear"],
            "U_total": e["total"], "Us_over_Ub": e["stretch"] / e["bending"] if e["bending"] > 0 else float("nan"),
            "work_uN_um": self._work,
            "max_rotation_rad": float(np.max(np.linalg.norm(s.total_rotation(), axis=1))) if s.has_rotations else 0.0,
            "newton_iterations": c["newton_iterations"] - counts0["newton_iterations"],
            "steps": c["steps"] - counts0["steps"], "fallbacks": c["fallbacks"] - counts0["fallbacks"],
            "factorizations": c["factorizations"] - counts0["factorizations"],
            "residual": max(fn, mn), "converged": True,
            "negative_eigenvalues": self.continuation.last_negative_eigenvalues,
        }

    def _measure(self, lam: float, row: dict) -> None:
        """Measurements at a record (probes), after its row is made; their factorisations
        are added to ``row["factorizations"]``."""

    def _after_record(self) -> None:
        """Derived columns once a record's row is appended (e.g. a finite-difference modulus)."""

    def _extra_tables(self) -> dict[str, list]:
        """Further row lists kept in the checkpoint, by name."""
        return {}

    def _restore_tables(self, meta: dict) -> None:
        """Take the row lists of :meth:`_extra_tables` back from a checkpoint's metadata."""

    def _write_tables(self, out: ResultFolder) -> None:
        """Write the tables (``global.csv`` and any others) as they stand."""
        raise NotImplementedError

    def _meta(self) -> dict:
        """Scene-specific entries of ``meta.json``."""
        return {}

    def _fingerprint(self, options: Any = None, schedule: bool = True) -> str:
        """Hash of the network and the options (see the subclass)."""
        raise NotImplementedError

    def _compatible(self, meta: dict, previous: float | None = None) -> bool:
        """Whether a checkpoint belongs to this run: the same fingerprint, or the same physics
        (``_fingerprint(schedule=False)``) with the records done so far at the start of this
        run's schedule (a run may be extended, or resumed with other solver options)."""
        if meta["fingerprint"] == self._fingerprint():
            return True
        done = [float(r[self.load_column]) for r in meta["rows"]]
        if not np.allclose(self.records[: len(done)], done, rtol=0, atol=1e-12) or len(done) > len(self.records):
            return False
        return meta.get("fingerprint2") == self._fingerprint(schedule=False)

    # ------------------------------------------------------------------ work

    # ----------------------------------------------------------------- record
    def _on_step(self, lam: float) -> None:
        """Accumulate the work of the driving reaction over converged steps.

        The generalised force (:meth:`driving_force`) is integrated over each step with
        the parabola through the last three converged points (the trapezoid on the first
        step), so the work is accurate to third order in the step size. Across a
        snap-through the released energy is not in U: work - U is then the energy
        dissipated by the snaps.
        """
        f = self.driving_force()
        pts = self._work_points + [(lam, f)]
        if len(pts) >= 3:
            (a, fa), (b, fb), (c, fc) = pts[-3:]
            coef = np.polyfit([a - b, 0.0, c - b], [fa, fb, fc], 2)
            prim = np.polyint(coef)
            inc = np.polyval(prim, c - b) - np.polyval(prim, 0.0)
        else:
            inc = 0.5 * (f + self._last_force) * (lam - self._last_lam)
        self._work += inc * self.work_scale
        self._work_points = pts[-2:]
        self._last_force, self._last_lam = f, lam

    # ------------------------------------------------------------- checkpoint

    def _save(self, out: ResultFolder, next_index: int, partial: dict | None = None) -> None:
        """Write checkpoint.npz: the state, the continuation's state and the tables so far.

        Args:
            out: The run's folder.
            next_index: Index of the next record to make.
            partial: For a checkpoint between records: ``{"lam", "elapsed", "counts0"}``
                (the state's strain, the wall time (s) spent on the record interval so
                far, the counters at its start); None at a record.
        """
        state = gather_state(self.problem)
        cstate = self.continuation.get_state()
        arrays = {f"state_{k}": v for k, v in state.items()}
        for name in ("last_increment", "rate"):
            vec = cstate.pop(name)
            if vec is not None:
                arrays.update({f"{name}_{k}": v for k, v in gather_dof_vector(self.system, vec).items()})
        meta = {"next_index": next_index, "fingerprint": self._fingerprint(),
                "fingerprint2": self._fingerprint(schedule=False), "continuation": cstate,
                "work": self._work, "last_force": self._last_force, "last_lam": self._last_lam,
                "work_points": self._work_points,
                "rows": self.rows, **self._extra_tables(),
                "timings": self.timings,
                "fields": self._fields, "snaps": [asdict(sn) for sn in self.continuation.snaps],
                "partial": partial, "log_lines": self._log_lines(out)}
        arrays["meta"] = np.array(json.dumps(meta, default=float))
        out.save_npz("checkpoint.npz", arrays)

    def _log_lines(self, out: ResultFolder) -> int | None:
        """Complete lines of steps.jsonl now (the same on every rank)."""
        n = None
        if out.root:
            path = out.file("steps.jsonl")
            n = sum(1 for line in path.read_text().splitlines(keepends=True) if line.endswith("\n")) \
                if path.exists() else 0
        return self.comm.bcast(n, root=0)

    def _load(self, out: ResultFolder) -> int:
        data = out.load_npz("checkpoint.npz")
        meta = json.loads(str(data["meta"]))
        try:
            previous = out.read_json("meta.json").get("options", {}).get(self.schedule_key)
        except (OSError, ValueError):
            previous = None
        if not self._compatible(meta, previous):
            raise InputError("the checkpoint was written for another network or other options; "
                             "run without --resume into a new folder", file=out.file("checkpoint.npz"),
                             field="fingerprint", value=meta["fingerprint"])
        scatter_state(self.problem, {k[6:]: v for k, v in data.items() if k.startswith("state_")},
                      source=out.file("checkpoint.npz"))
        cstate = meta["continuation"]
        for name in ("last_increment", "rate"):
            vec = {k[len(name) + 1:]: v for k, v in data.items() if k.startswith(name + "_")}
            cstate[name] = scatter_dof_vector(self.system, vec) if vec else None
        self.continuation.set_state(cstate)
        self._work, self._last_force, self._last_lam = meta["work"], meta["last_force"], meta["last_lam"]
        self._work_points = [tuple(p) for p in meta["work_points"]]
        self.rows = meta["rows"]
        self._restore_tables(meta)
        self.timings = meta["timings"]
        self._fields = [tuple(f) for f in meta["fields"]]
        self.continuation.snaps = [SnapEvent(**sn) for sn in meta["snaps"]]
        self._partial = meta.get("partial")
        start = int(meta["next_index"])
        if out.root and (start > 0 or self._partial):
            # the step log is part of the state: drop the attempts made after the checkpoint
            _trim_step_log(out.file("steps.jsonl"), self.records[start - 1] if start > 0 else 0.0,
                           lines=meta.get("log_lines"))
        if "fingerprint2" not in meta:
            # upgrade an older checkpoint at once: a later resume must not depend on the
            # old schedule, which meta.json stops recording as soon as this run rewrites it
            self._save(out, start)
        return start


    # -------------------------------------------------------------------- run
    def run(self, out_dir: str | Path, resume: bool = False,
            progress: Callable[[float, dict], None] | None = None,
            checkpoint_every: float | None = None) -> list[dict]:
        """Load to the last recorded value, writing results as each record completes.

        Args:
            out_dir: Output folder.
            resume: Continue from the folder's checkpoint.
            progress: Optional callback ``progress(load, counters)`` after each step.
            checkpoint_every: Also write the checkpoint after an accepted step once this
                much wall time (s) has passed since the last one (None: at records only).
                A record interval in a snap cascade can take hours; a resume then
                continues from the last such state, not from the last record.

        Returns:
            The global rows.
        """
        out = ResultFolder(out_dir, self.comm)
        self._fields: list[tuple[float, str]] = []
        self._partial = None
        start = self._load(out) if resume else 0  # (a resume also trims the step log)
        self.continuation.log_file = out.file("steps.jsonl")
        if not resume and out.root and out.file("steps.jsonl").exists():
            out.file("steps.jsonl").unlink()
        self._write_meta(out, status="running")
        last_save = time.perf_counter()
        for index in range(start, len(self.records)):
            value = self.records[index]
            t0 = time.perf_counter()
            counts0 = dict(self.continuation.counters)
            if self._partial is not None:  # resumed between records: the interval goes on
                t0 -= float(self._partial["elapsed"])
                counts0 = dict(self._partial["counts0"])
                self._partial = None

            def on_step(lam: float, index: int = index, t0: float = t0, counts0: dict = counts0) -> None:
                nonlocal last_save
                self._on_step(lam)
                now = time.perf_counter()
                # rank 0's clock decides: the checkpoint is collective
                if checkpoint_every is not None and self.comm.bcast(now - last_save >= checkpoint_every, root=0):
                    self._save(out, index, partial={"lam": lam, "elapsed": now - t0, "counts0": counts0})
                    last_save = time.perf_counter()
                if progress is not None:
                    progress(lam, self.continuation.counters)

            try:
                self.continuation.advance_to(value, on_step=on_step)
            except FibersError as exc:
                save_failure(out, self.problem, {"network": self.source, "options": self.options.as_dict()}, exc)
                raise
            t1 = time.perf_counter()
            self.timings[self.load_timer] += t1 - t0
            row = self._record(value, t0, counts0)
            self._measure(value, row)
            t2 = time.perf_counter()
            self.timings["probes"] += t2 - t1
            row["wall_time_s"] = t2 - t0
            self.rows.append(row)
            self._after_record()
            if self.options.fields:
                self._write_fields(out, index, value)
            self._save(out, index + 1)
            last_save = time.perf_counter()
            self._write_tables(out)
            # a collective point: free what Python dropped on this communicator
            petsc_garbage_cleanup(self.comm)
            self.timings["records"] += time.perf_counter() - t2
        self._write_meta(out, status="complete")
        return self.rows

    def close(self) -> None:
        """Free the solver's PETSc objects (collective on the test's communicator).

        Call it when the test is done (results stay readable); a test that is only
        dropped is freed at the next collective cleanup, never from the garbage collector
        (see :meth:`fenics_fibers.solver.newton.NewtonSolver.destroy`).
        """
        self.continuation.close()
        petsc_garbage_cleanup(self.comm)

    def _write_fields(self, out: ResultFolder, index: int, value: float) -> None:
        self._fields = write_record_fields(out, self.system, self.network, self.field_stem, index, value, self._fields)

    def _write_meta(self, out: ResultFolder, status: str) -> None:
        meta = {
            "status": status, "network": self.source, "network_statistics": network_statistics(self.network),
            "options": self.options.as_dict(), **self._meta(),
            "ranks": self.comm.size,
            "rank_agreement": rank_agreement(min((sn.lam_to for sn in self.continuation.snaps), default=None)),
            "dofs": self.system.V.dofmap.index_map.size_global * self.system.V.dofmap.index_map_bs,
            "timings_s": self.timings, "counters": self.continuation.counters,
            "snaps": [asdict(sn) for sn in self.continuation.snaps], "versions": package_versions(),
        }
        out.write_json("meta.json", meta)
