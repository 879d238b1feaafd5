"""The paper's parameter study: networks x fiber diameters x seeds, each a tensile test.

A study file (TOML) gives the grid; every run is an independent ``stretch`` into
``DIR/runs/<name>/``. The runs still to do are spread over the MPI ranks: with more runs
than ranks each rank does its share alone (the costliest runs, thin fibers, spread first;
:func:`assign_runs`); with fewer runs than ranks the ranks are split into one group per
run (sizes differing by at most one), and each run is solved in parallel on its group.
Runs already complete are skipped and interrupted ones resume from their checkpoints (a
checkpoint resumes on any number of ranks), so ``fenics-fibers study STUDY.toml --out DIR``
can simply be started again after a crash. When every run is done, rank 0 gathers the tidy tables of
:mod:`fenics_fibers.analysis.study` into ``DIR/summary/``.

Example (the paper's grid, see ``benchmarks/study_paper.toml``)::

    [study]
    preset = "paper"
    z = [3.7, 5.0]
    diameter = [0.1, 0.3, 0.5]    # um
    seeds = [1, 2]
    probes = [14, 10]             # per z
    max_strain = 0.6
    record_every = 0.025
    checkpoint_every = 600        # s of wall time between checkpoints inside a record interval
    grips = "sliding"             # or fixed-base, clamped (fenics_fibers.scenes.tensile)
    held_rotations = "none"       # or base, both: faces whose nodal rotations are held

    [solver]                      # optional: any key of fenics_fibers.solver.options.SOLVER_OPTIONS
    descent = "inertia"           # inertia (default), lm or qn (docs/solver.md)
    descent_iterations = 400      # limit of an inertia (then: LM hand-over) or lm descent
    handover_iterations = 400     # of the LM hand-over
    shift_memory = false          # inertia shift ladder with a memory (opt-in; docs/solver.md)
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fenics_fibers.errors import SceneError
from fenics_fibers.scenes.schema import Checker, read_toml, solver_from_table
from fenics_fibers.solver.options import option_types

__all__ = ["StudyRun", "Study", "load_study", "parse_study", "rank_groups", "estimated_cost", "assign_runs",
           "run_study"]


@dataclass
class StudyRun:
    """One run of a study: a network (z, seed) stretched with one fiber diameter."""

    z: float
    diameter: float
    seed: int
    probes: int

    @property
    def name(self) -> str:
        """Folder name, e.g. ``z3.7_d0.3_s1``."""
        return f"z{self.z:g}_d{self.diameter:g}_s{self.seed}"

    @property
    def network_name(self) -> str:
        """Network file name, shared by the diameters."""
        return f"z{self.z:g}_s{self.seed}.msh"


@dataclass
class Study:
    """A parameter study (see the module docstring)."""

    preset: str = "paper"
    z: list[float] = field(default_factory=lambda: [3.7, 5.0])
    diameter: list[float] = field(default_factory=lambda: [0.1, 0.3, 0.5])
    seeds: list[int] = field(default_factory=lambda: [1, 2])
    probes: list[int] = field(default_factory=lambda: [14, 10])
    max_strain: float = 0.6
    record_every: float = 0.025
    model: str = "reissner"
    element: str = "P1P1"
    probe_method: list[str] = field(default_factory=lambda: ["tangent"])
    fields: bool = True
    checkpoint_every: float = 600.0
    grips: str = "sliding"
    held_rotations: str = "none"
    network: dict[str, Any] = field(default_factory=dict)
    solver: dict[str, Any] = field(default_factory=dict)
    source: str | None = None

    def runs(self) -> list[StudyRun]:
        """Every run of the grid, in a fixed order (z, seed, diameter)."""
        return [StudyRun(z, d, s, p) for z, p in zip(self.z, self.probes) for s in self.seeds for d in self.diameter]


_STUDY_KEYS = {"preset": str, "z": list, "diameter": list, "seeds": list, "probes": list, "max_strain": float,
               "record_every": float, "model": str, "element": str, "probe_method": list, "fields": bool,
               "checkpoint_every": float, "grips": str, "held_rotations": str}
_NETWORK_KEYS = {"cells": int, "cell_size": float, "jitter": float, "min_fiber_length": float,
                 "elements_per_fiber": int}
#: The keys of a study's ``[solver]`` table (types and limits: fenics_fibers.solver.options).
_SOLVER_KEYS = option_types()


def parse_study(data: dict[str, Any], source: object = None) -> Study:
    """A :class:`Study` from parsed TOML; errors name the key."""
    file = None if source is None else str(source)
    ck = Checker(file)
    ck.table(data, "", {"study": dict, "network": dict, "solver": dict})
    st = ck.table(data.get("study", {}), "study", _STUDY_KEYS)
    net = ck.table(data.get("network", {}), "network", _NETWORK_KEYS)
    sol = ck.table(data.get("solver", {}), "solver", _SOLVER_KEYS)
    solver_from_table(sol, file)  # checked now, not hours into a run
    study = Study(**st, network=net, solver=sol, source=file)
    for name in ("z", "diameter"):
        vals = getattr(study, name)
        if not vals or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0 for v in vals):
            raise SceneError("expected a non-empty list of positive numbers", file=file, field=f"study.{name}",
                             value=vals)
    if not study.seeds or not all(isinstance(s, int) and not isinstance(s, bool) for s in study.seeds):
        raise SceneError("expected a list of integer seeds", file=file, field="study.seeds", value=study.seeds)
    if study.checkpoint_every < 0:
        raise SceneError("expected seconds >= 0 (0: after every accepted step)", file=file,
                         field="study.checkpoint_every", value=study.checkpoint_every)
    from fenics_fibers.scenes.tensile import GRIPS, HELD_ROTATIONS

    if study.grips not in GRIPS:
        raise SceneError(f"expected one of {', '.join(GRIPS)}", file=file, field="study.grips", value=study.grips)
    if study.held_rotations not in HELD_ROTATIONS:
        raise SceneError(f"expected one of {', '.join(HELD_ROTATIONS)}", file=file, field="study.held_rotations",
                         value=study.held_rotations)
    if len(study.probes) == 1:
        study.probes = study.probes * len(study.z)
    if len(study.probes) != len(study.z):
        raise SceneError("give one probe count, or one per z", file=file, field="study.probes", value=study.probes)
    from fenics_fibers.network.presets import PRESETS
    from fenics_fibers.scenes.tensile import record_strains

    if study.preset not in PRESETS:
        raise SceneError(f"unknown preset (use {', '.join(PRESETS)})", file=file, field="study.preset",
                         value=study.preset)
    from fenics_fibers.errors import InputError

    try:
        record_strains(study.max_strain, study.record_every)
    except InputError as exc:
        raise SceneError(exc.message, file=file, field=f"study.{exc.field}", value=exc.value) from None
    _check_runs(study, file)
    return study


def _check_runs(study: Study, file: object) -> None:
    """Check now what each run would only find at run time: the network parameters of every
    (z, seed), the model, element and probe options, and that no two runs share a folder.

    Raises:
        SceneError: Naming the study file and the key.
    """
    from fenics_fibers.errors import InputError
    from fenics_fibers.network import LatticeParameters, preset
    from fenics_fibers.physics.models import MODELS

    if study.model not in MODELS:
        raise SceneError(f"unknown model (use {', '.join(MODELS)})", file=file, field="study.model",
                         value=study.model)
    from fenics_fibers.physics.beam import Discretisation

    try:
        Discretisation.parse(study.element)
    except Exception:
        raise SceneError("expected P1P1, P2P1, P2P2 or e.g. P2P1-q2", file=file, field="study.element",
                         value=study.element) from None
    from fenics_fibers.scenes.probes import PROBE_METHODS

    for m in study.probe_method:
        if m not in PROBE_METHODS:
            raise SceneError(f"unknown probe method (use {', '.join(PROBE_METHODS)})", file=file,
                             field="study.probe_method", value=m)
    for p in study.probes:
        if isinstance(p, bool) or not isinstance(p, int) or p < 0:
            raise SceneError("expected integer probe counts >= 0", file=file, field="study.probes", value=p)
    where = {"z": "study.z", "seed": "study.seeds", "radius": "study.diameter"}
    params = {**preset(study.preset), **study.network}
    for z in dict.fromkeys(study.z):
        for seed in dict.fromkeys(study.seeds):
            for d in dict.fromkeys(study.diameter):
                try:
                    LatticeParameters(z=z, seed=seed, **{**params, "radius": d / 2}).validate()
                except InputError as exc:
                    key = where.get(exc.field) or (f"network.{exc.field}" if exc.field in study.network
                                                   else f"study.preset ({exc.field})")
                    raise SceneError(exc.message, file=file, field=key, value=exc.value) from None
    for key in ("z", "diameter", "seeds"):
        vals = getattr(study, key)
        twice = next((v for i, v in enumerate(vals) if v in vals[:i]), None)
        if twice is not None:
            raise SceneError(f"{twice!r} is listed twice", file=file, field=f"study.{key}", value=vals)
    seen: dict[str, StudyRun] = {}
    for run in study.runs():
        other = seen.setdefault(run.name, run)
        if other is not run:
            k = next(k for k in ("z", "diameter", "seed") if getattr(other, k) != getattr(run, k))
            key = "seeds" if k == "seed" else k
            raise SceneError(f"{getattr(other, k)!r} and {getattr(run, k)!r} map to the same run folder "
                             f"{run.name}", file=file, field=f"study.{key}", value=getattr(study, key))


def _run_error(study: Study, run: StudyRun, exc: Exception) -> Exception:
    """An input error found while running ``run``, naming the study file when the error
    names no file itself (one that names the run's network file is kept as it is)."""
    from fenics_fibers.errors import InputError

    if isinstance(exc, InputError) and exc.file is None:
        return SceneError(f"run {run.name}: {exc.message}", file=study.source, field=exc.field, value=exc.value)
    return exc


def load_study(path: str | os.PathLike) -> Study:
    """Read and check a study file."""
    return parse_study(read_toml(path), path)


def _is_complete(out: Path, run: StudyRun) -> bool:
    """Whether the run's folder holds a completed run (its meta.json says so)."""
    import json

    meta_path = out / "runs" / run.name / "meta.json"
    try:
        return json.loads(meta_path.read_text()).get("status") == "complete"
    except (FileNotFoundError, json.JSONDecodeError):
        return False


def _network(study: Study, run: StudyRun, out: Path, comm: Any):  # noqa: ANN202
    """The run's network: read from ``DIR/networks/`` or generated there (by the group's first
    rank; the others read it after a barrier, so every rank holds the same bytes)."""
    from fenics_fibers.io.msh import read_msh, write_msh
    from fenics_fibers.network import LatticeParameters, generate_network, preset

    netfile = out / "networks" / run.network_name
    if comm.rank == 0 and not netfile.exists():
        params = {**preset(study.preset), **study.network}
        net = generate_network(LatticeParameters(z=run.z, seed=run.seed, **params))
        (out / "networks").mkdir(parents=True, exist_ok=True)
        write_msh(net, netfile)
    comm.Barrier()
    return read_msh(netfile), netfile


def _run_one(study: Study, run: StudyRun, out: Path, log, comm: Any) -> dict:  # noqa: ANN001
    """Generate (or reuse) the network and stretch it on ``comm`` (the run's group of ranks);
    returns a status dict. Completed runs are filtered out before, by :func:`run_study`."""
    from fenics_fibers.scenes.probes import ProbeOptions
    from fenics_fibers.scenes.tensile import TensileOptions, TensileTest

    folder = out / "runs" / run.name
    net, netfile = _network(study, run, out, comm)
    newton, cont, descent = solver_from_table(study.solver, study.source)
    opts = TensileOptions(grips=study.grips, held_rotations=study.held_rotations,
                          max_strain=study.max_strain, record_every=study.record_every, model=study.model,
                          element=study.element, radius=run.diameter / 2,
                          probes=ProbeOptions(count=run.probes, methods=tuple(study.probe_method)),
                          fields=study.fields, newton=newton, continuation=cont, descent=descent)
    resume = comm.bcast((folder / "checkpoint.npz").exists() if comm.rank == 0 else None, root=0)
    t0 = time.perf_counter()
    test = TensileTest(net, opts, comm=comm, source=str(netfile))
    last = [0.0, time.perf_counter()]

    def progress(lam: float, counters: dict) -> None:
        # every 5 % of strain, and every 10 min (a record interval in a snap cascade takes hours)
        now = time.perf_counter()
        if lam - last[0] >= 0.05 or lam >= study.max_strain - 1e-12 or now - last[1] >= 600.0:
            last[0], last[1] = lam, now
            log(f"{run.name}: strain {lam:.4f}, steps {counters['steps']}, fallbacks {counters['fallbacks']}, "
                f"{now - t0:.0f} s")  # rank 0 of the group only (log is silent elsewhere)

    try:
        test.run(folder, resume=resume, progress=progress, checkpoint_every=study.checkpoint_every)
    finally:
        test.close()
    return {"run": run.name, "status": "complete" + (" (resumed)" if resume else ""),
            "time": time.perf_counter() - t0}


def rank_groups(n_runs: int, size: int, rank: int) -> tuple[int, int]:
    """How a study spreads ``n_runs`` runs over ``size`` ranks.

    Args:
        n_runs: Runs still to do.
        size: Ranks of the study's communicator.
        rank: This rank.

    Returns:
        ``(groups, color)``: the number of rank groups, ``min(size, n_runs)`` (at least 1),
        and this rank's group (``rank mod groups``); :func:`assign_runs` gives each group
        its runs, each solved on all of the group's ranks.
    """
    groups = max(1, min(size, n_runs))
    return groups, rank % groups


def estimated_cost(run: StudyRun) -> float:
    """A rough relative cost of a run, for spreading runs over rank groups: thin fibers and
    high connectivity cost the most (their snap cascades; BENCHMARKS.md section 1 measured
    0-60 % stretches from ~900 s for z 3.7, D 500 nm to tens of hours for z 5.0, D 100 nm).

    Returns:
        ``(0.1 um / D)^1.5 (z / 3.7)^4`` (dimensionless; only the order matters much).
    """
    return (0.1 / run.diameter) ** 1.5 * (run.z / 3.7) ** 4


def assign_runs(runs: list[StudyRun], groups: int) -> list[list[StudyRun]]:
    """Spread runs over ``groups`` rank groups: the costliest first, each to the group with
    the least estimated work so far (longest processing time first; ties to the lower
    group), so that the thin-fiber runs do not queue on one group. Deterministic: every
    rank computes the same assignment.

    Args:
        runs: Runs still to do.
        groups: Number of rank groups (>= 1).

    Returns:
        One list of runs per group, each in the order it is run.
    """
    order = sorted(range(len(runs)), key=lambda i: (-estimated_cost(runs[i]), i))
    load = [0.0] * groups
    out: list[list[StudyRun]] = [[] for _ in range(groups)]
    for i in order:
        g = min(range(groups), key=lambda k: (load[k], k))
        out[g].append(runs[i])
        load[g] += estimated_cost(runs[i])
    return out


def run_study(study: Study, out_dir: str | os.PathLike, comm: Any = None, quiet: bool = False) -> list[dict]:
    """Run every run of a study (spread over the ranks, see :func:`rank_groups`), then write
    the summary.

    Returns:
        Status rows of the runs done by this rank's group (all runs on rank 0 after
        gathering; completed runs are skipped and reported so).
    """
    from fenics_fibers._mpi import MPI
    from fenics_fibers.io.atomic import ensure_dir

    # PETSc's initialisation and its event log start collectively on COMM_WORLD: every rank
    # imports the solver before the groups part (a rank that first did it inside a run would
    # wait for ranks that never do)
    import fenics_fibers.solver.newton  # noqa: F401

    comm = comm or MPI.COMM_WORLD
    out = Path(out_dir)
    if comm.rank == 0:
        ensure_dir(out, field="--out")
    comm.Barrier()
    runs = study.runs()
    # rank 0 decides what is left to do, so that every rank agrees on the groups
    done = comm.bcast([_is_complete(out, r) for r in runs] if comm.rank == 0 else None, root=0)
    todo = [r for r, d in zip(runs, done) if not d]
    groups, color = rank_groups(len(todo), comm.size, comm.rank)
    group = comm.Split(color, comm.rank)
    mine = assign_runs(todo, groups)[color]

    members = group.allgather(comm.rank)  # this group's ranks, as the split made it
    label = f"rank {comm.rank}" if len(members) == 1 else "ranks " + ",".join(map(str, members))

    def log(msg: str) -> None:  # every group's first rank reports (stderr, the package logger)
        if not quiet and group.rank == 0:
            logging.getLogger("fenics_fibers").info(f"[{label}] {msg}")

    status = [{"run": r.name, "status": "complete (skipped)", "time": 0.0}
              for r, d in zip(runs, done) if d and comm.rank == 0]
    error = None
    for run in mine:
        try:
            status.append(_run_one(study, run, out, log, group))
            log(f"{run.name}: {status[-1]['status']} ({status[-1]['time']:.0f} s)")
        except Exception as exc:  # keep the other runs going; report at the end
            exc = _run_error(study, run, exc)
            status.append({"run": run.name, "status": f"failed: {exc}", "time": 0.0})
            log(f"{run.name}: FAILED: {exc}")
            error = error or exc
    if group.rank != 0:
        status = []  # one status row per run: the group's first rank reports it
    group.Free()
    all_status = comm.gather(status, root=0)
    errors = comm.allgather(error is not None)
    if comm.rank == 0:
        status = [s for part in all_status for s in part]
        from fenics_fibers.analysis.study import summarize_study

        summarize_study(study, out)
    if any(errors):
        from fenics_fibers.errors import ConvergenceError

        if error is not None:
            raise error
        raise ConvergenceError("a run of the study failed on another rank (see its folder)")
    return status
