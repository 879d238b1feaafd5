"""Declarative scenes: any beam structure, its supports, loads and load steps, in TOML.

A scene file (see README, "Scene files") names a mesh file, the material and sections,
the model and discretisation, supports (any subset of the six components per vertex
group, fixed or prescribed as a function of the load parameter ``t``), nodal forces and
moments per vertex group, the recorded load steps, solver options and outputs. The same
scene can be built in Python with :class:`Scene` and run with :func:`run_scene`.

Every key is checked: unknown keys, wrong types and out-of-range values raise
:class:`~fenics_fibers.errors.SceneError` naming the file and the key.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fenics_fibers.budget import check_count, check_network_size
from fenics_fibers.errors import FibersError, InputError, SceneError
from fenics_fibers.network.model import Network
from fenics_fibers.problem import COMPONENTS, Constraint, NodalLoad
from fenics_fibers.scenes.expressions import check_expressions, compile_expression, visited_loads
from fenics_fibers.scenes.runner import save_failure, write_record_fields
from fenics_fibers.scenes.schema import Checker, read_toml, solver_from_table
from fenics_fibers.solver.options import option_types

__all__ = ["Scene", "SupportSpec", "LoadSpec", "load_scene", "parse_scene", "parse_steps", "run_scene"]

_COMPONENT_SETS = {"all": list(COMPONENTS), "displacements": ["ux", "uy", "uz"], "rotations": ["rx", "ry", "rz"]}


@dataclass
class SupportSpec:
    """Prescribed components on a vertex group; ``value`` is a function of t (um or rad)."""

    group: str
    components: list[str]
    value: Callable[[float], float] = field(default=lambda t: 0.0)
    text: str = "0"


@dataclass
class LoadSpec:
    """Force (uN) and moment (uN um) per node of a vertex group, functions of t."""

    group: str
    force: list[Callable[[float], float]]
    moment: list[Callable[[float], float]]


@dataclass
class Scene:
    """A complete static problem.

    Attributes:
        mesh: Network file.
        radius: Fiber radius override (um) or None.
        sections: ``[(fiber ids, radius um or None, E MPa or None)]`` overrides.
        E, nu: Material (MPa, -).
        model, element, rotation_update, rotation_interpolation: Beam model and
            discretisation (:class:`~fenics_fibers.physics.beam.BeamSystem`).
        supports, loads: Boundary conditions.
        steps: Recorded values of the load parameter t (increasing from 0); empty when
            ``arclength`` is given.
        arclength: Options of arc-length continuation (keys of
            :class:`~fenics_fibers.solver.arclength.ArcLengthOptions`), or None for load
            control through ``steps``. Every converged arc-length step is a record.
        solver: Solver options (keys of
            :data:`~fenics_fibers.solver.options.SOLVER_OPTIONS`).
        fields: Write VTU fields per step.
        groups: Vertex groups to report (default: all).
        source: The scene file, for messages.
    """

    mesh: Path
    steps: list[float]
    supports: list[SupportSpec] = field(default_factory=list)
    loads: list[LoadSpec] = field(default_factory=list)
    radius: float | None = None
    sections: list[tuple[list[int] | None, float | None, float | None]] = field(default_factory=list)
    E: float = 10.0
    nu: float = 0.3
    model: str = "reissner"
    element: str = "P1P1"
    rotation_update: str = "auto"
    rotation_interpolation: str | None = None
    solver: dict[str, Any] = field(default_factory=dict)
    arclength: dict[str, Any] | None = None
    fields: bool = True
    groups: list[str] | None = None
    source: str | None = None


#: The keys of a scene's ``[solver]`` table (types and limits: fenics_fibers.solver.options).
_SOLVER_KEYS = option_types()


def _arclength_keys() -> dict[str, type]:
    """Scene-file types of the :class:`~fenics_fibers.solver.arclength.ArcLengthOptions` fields."""
    from dataclasses import fields as dc_fields

    from fenics_fibers.solver.arclength import ArcLengthOptions

    ints = {"easy_iterations", "max_cuts", "max_iterations", "max_steps"}
    out: dict[str, type] = {}
    for f in dc_fields(ArcLengthOptions):
        d = f.default
        out[f.name] = int if f.name in ints else bool if isinstance(d, bool) else str if isinstance(d, str) else float
    return out


#: The keys of a scene's ``[arclength]`` table and their types.
_ARCLENGTH_KEYS = _arclength_keys()


def parse_arclength(table: dict[str, Any], file: object = None) -> dict[str, Any]:
    """The options of a checked ``[arclength]`` table, validated by building them.

    Args:
        table: The table (keys and types already checked).
        file: The file named in the messages.

    Returns:
        The table as given.

    Raises:
        SceneError: A value :class:`~fenics_fibers.solver.arclength.ArcLengthOptions`
            refuses (the run always stops: ``max_steps`` defaults to 500).
    """
    from fenics_fibers.errors import InputError
    from fenics_fibers.solver.arclength import ArcLengthOptions

    for k, v in table.items():
        if isinstance(v, float) and not np.isfinite(v):
            raise SceneError("expected a finite number", file=file, field=f"arclength.{k}", value=v)
    try:
        ArcLengthOptions(**table)
    except InputError as exc:
        raise SceneError(exc.message, file=file, field=f"arclength.{exc.field}", value=exc.value) from None
    except TypeError as exc:  # a value of the right TOML type the dataclass cannot take
        raise SceneError(str(exc), file=file, field="arclength") from None
    if "max_steps" in table:
        check_count(table["max_steps"], "load steps", file=file, field="arclength.max_steps")
    return dict(table)


def parse_steps(steps_t: dict[str, Any], file: object = None) -> list[float]:
    """The recorded load values of a checked ``[steps]`` table.

    Args:
        steps_t: The table: ``values = [...]``, or ``end`` (and ``count``, default 10).
        file: The file named in the messages.

    Returns:
        The load values (dimensionless load parameter t), finite and increasing from 0.

    Raises:
        SceneError: Both forms given, an empty list, a non-number, a non-finite or
            non-increasing value, ``count`` without ``end``, ``count`` < 1.
    """
    if "values" in steps_t:
        extra = [k for k in ("end", "count") if k in steps_t]
        if extra:
            raise SceneError("give steps.values or steps.end (and steps.count), not both", file=file,
                             field=f"steps.{extra[0]}", value=steps_t[extra[0]])
        if not steps_t["values"]:
            raise SceneError("need at least one load step", file=file, field="steps.values", value=[])
        check_count(len(steps_t["values"]), "load steps", file=file, field="steps.values",
                    value=f"{len(steps_t['values'])} values")
        for v in steps_t["values"]:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise SceneError("load steps must be numbers", file=file, field="steps.values", value=v)
        steps = [float(v) for v in steps_t["values"]]
    elif "end" in steps_t:
        n = int(steps_t.get("count", 10))
        if n < 1:
            raise SceneError("need at least one step", file=file, field="steps.count", value=n)
        check_count(n, "load steps", file=file, field="steps.count",
                    detail="the solver takes at least one step per recorded value")
        end = float(steps_t["end"])
        if not (np.isfinite(end) and end > 0):
            raise SceneError("the last load value must be a finite number > 0", file=file, field="steps.end",
                             value=end)
        steps = [float(v) for v in np.linspace(0.0, end, n + 1)[1:]]
    elif "count" in steps_t:
        raise SceneError("steps.count needs steps.end (the last load value)", file=file, field="steps.count",
                         value=steps_t["count"])
    else:
        raise SceneError("give steps.values = [...] or steps.end (and steps.count)", file=file, field="steps")
    prev = 0.0
    for v in steps:
        if not np.isfinite(v):
            raise SceneError("load steps must be finite", file=file, field="steps.values", value=v)
        if not v > prev:
            raise SceneError("load steps must increase from 0", file=file, field="steps.values", value=v)
        prev = v
    return steps


def parse_scene(data: dict[str, Any], source: str | os.PathLike | None = None) -> Scene:
    """Build a :class:`Scene` from the parsed TOML tables.

    Raises:
        SceneError: Unknown keys, wrong types or bad values (the message names the key).
    """
    file = None if source is None else str(source)
    base = Path(source).parent if source is not None else Path(".")
    ck = Checker(file)
    ck.table(data, "", {"mesh": dict, "material": dict, "section": list, "model": dict, "support": list,
                        "load": list, "steps": dict, "arclength": dict, "solver": dict, "output": dict},
             required=("mesh",))
    if ("steps" in data) == ("arclength" in data):
        raise SceneError("give [steps] (load control) or [arclength] (path following), one of them", file=file,
                         field="arclength" if "steps" in data else "steps")
    mesh = ck.table(data["mesh"], "mesh", {"file": str, "radius": float, "diameter": float}, required=("file",))
    if "radius" in mesh and "diameter" in mesh:
        raise SceneError("give radius or diameter, not both", file=file, field="mesh.diameter")
    from fenics_fibers.units import check_length

    radius = check_length(ck.positive(mesh["radius"], "mesh.radius"), "fiber radius", file=file,
                          field="mesh.radius") if "radius" in mesh else \
        (0.5 * check_length(ck.positive(mesh["diameter"], "mesh.diameter"), "fiber diameter", file=file,
                            field="mesh.diameter") if "diameter" in mesh else None)
    mat = ck.table(data.get("material", {}), "material", {"E": float, "nu": float})
    E = ck.positive(mat.get("E", 10.0), "material.E")
    nu = float(mat.get("nu", 0.3))
    if not -1.0 < nu < 0.5:
        raise SceneError("Poisson ratio must be in (-1, 0.5)", file=file, field="material.nu", value=nu)
    sections = []
    for i, sec in enumerate(data.get("section", [])):
        where = f"section[{i}]"
        ck.table(sec, where, {"fibers": list, "radius": float, "E": float})
        fibers = sec.get("fibers")
        if fibers is not None and not all(isinstance(f, int) and not isinstance(f, bool) and f >= 0 for f in fibers):
            raise SceneError("fiber ids must be non-negative integers", file=file, field=f"{where}.fibers",
                             value=fibers)
        if "radius" in sec:
            check_length(ck.positive(sec["radius"], f"{where}.radius"), "fiber radius", file=file,
                         field=f"{where}.radius")
        sections.append((fibers, ck.positive(sec["radius"], f"{where}.radius") if "radius" in sec else None,
                         ck.positive(sec["E"], f"{where}.E") if "E" in sec else None))
    model = ck.table(data.get("model", {}), "model", {"name": str, "element": str, "rotation_update": str,
                                                      "rotation_interpolation": str})
    from fenics_fibers.physics.beam import ROTATION_UPDATES, Discretisation, check_rotation_interpolation
    from fenics_fibers.physics.models import MODELS

    name = model.get("name", "reissner")
    if name not in MODELS:
        raise SceneError(f"unknown model (use {', '.join(MODELS)})", file=file, field="model.name", value=name)
    element = model.get("element", "P1P1")
    try:
        Discretisation.parse(element)
    except Exception:
        raise SceneError("expected P1P1, P2P1, P2P2 or e.g. P2P1-q2", file=file, field="model.element",
                         value=element) from None
    rot = model.get("rotation_update", "auto")
    if rot not in ROTATION_UPDATES:
        raise SceneError(f"use {', '.join(ROTATION_UPDATES)}", file=file, field="model.rotation_update", value=rot)
    interp = model.get("rotation_interpolation")
    try:
        check_rotation_interpolation(interp, Discretisation.parse(element))
    except InputError as exc:
        raise SceneError(exc.message, file=file, field="model.rotation_interpolation", value=interp) from None
    supports = []
    for i, sup in enumerate(data.get("support", [])):
        where = f"support[{i}]"
        ck.table(sup, where, {"group": str, "components": list, "value": object}, required=("group", "components"))
        comps = []
        for c in sup["components"]:
            if isinstance(c, str) and c in _COMPONENT_SETS:
                comps += _COMPONENT_SETS[c]
            elif isinstance(c, str) and c in COMPONENTS:
                comps.append(c)
            else:
                raise SceneError(f"unknown component (use {', '.join(COMPONENTS)}, all, displacements, rotations)",
                                 file=file, field=f"{where}.components", value=c)
        value = sup.get("value", 0.0)
        supports.append(SupportSpec(sup["group"], comps, compile_expression(value, f"{where}.value", file), str(value)))
    loads = []
    for i, ld in enumerate(data.get("load", [])):
        where = f"load[{i}]"
        ck.table(ld, where, {"group": str, "force": list, "moment": list}, required=("group",))
        vecs = []
        for key in ("force", "moment"):
            v = ld.get(key, [0, 0, 0])
            if len(v) != 3:
                raise SceneError("expected 3 components", file=file, field=f"{where}.{key}", value=v)
            vecs.append([compile_expression(c, f"{where}.{key}[{j}]", file) for j, c in enumerate(v)])
        loads.append(LoadSpec(ld["group"], vecs[0], vecs[1]))
    arclength = None
    if "arclength" in data and "solver" in data:  # [solver] drives load control only: it would be ignored
        raise SceneError("[solver] applies to load control ([steps]); give the arc-length solver's options "
                         "(rtol, atol, max_iterations, linear_solver, ...) in [arclength]", file=file, field="solver")
    if "arclength" in data:
        arclength = parse_arclength(ck.table(data["arclength"], "arclength", _ARCLENGTH_KEYS), file)
        steps: list[float] = []
        # the path may go anywhere up to the target (or the load the first steps suggest)
        reach = abs(arclength.get("target_load") or 1.0)
        probe_loads = visited_loads([reach * k / 8 for k in range(1, 9)])
    else:
        steps = parse_steps(ck.table(data["steps"], "steps", {"values": list, "end": float, "count": int}), file)
        probe_loads = visited_loads(steps)
    # every expression at every load value the run will visit, before any work starts
    check_expressions([s.value for s in supports] + [f for ld in loads for f in ld.force + ld.moment],
                      probe_loads)
    solver = ck.table(data.get("solver", {}), "solver", _SOLVER_KEYS)
    solver_from_table(solver, file, span=max(abs(v) for v in steps) if steps else None)  # now, not at the first snap
    out = ck.table(data.get("output", {}), "output", {"fields": bool, "groups": list})
    mesh_path = Path(mesh["file"])
    if not mesh_path.is_absolute():
        mesh_path = base / mesh_path
    return Scene(mesh=mesh_path, steps=steps, supports=supports, loads=loads, radius=radius, sections=sections,
                 E=E, nu=nu, model=name, element=element, rotation_update=rot, rotation_interpolation=interp,
                 solver=dict(solver), arclength=arclength,
                 fields=out.get("fields", True), groups=out.get("groups"), source=file)


def load_scene(path: str | os.PathLike) -> Scene:
    """Read and check a TOML scene file.

    Raises:
        SceneError: Missing file, TOML syntax error, unknown keys, wrong types.
    """
    return parse_scene(read_toml(path), path)


def _apply_sections(network: Network, scene: Scene) -> tuple[Network, np.ndarray | None]:
    net = network.with_radius(scene.radius) if scene.radius is not None else network
    E = None
    if scene.sections:
        r = net.fiber_radius.copy()
        Ef = np.full(net.num_fibers, scene.E)
        for i, (fibers, radius, e) in enumerate(scene.sections):
            sel = np.arange(net.num_fibers) if fibers is None else np.asarray(fibers, dtype=np.int64)
            if len(sel) and sel.max() >= net.num_fibers:
                raise SceneError(f"fiber id out of range (the network has {net.num_fibers} fibers)",
                                 file=scene.source, field=f"section[{i}].fibers", value=int(sel.max()))
            if radius is not None:
                r[sel] = radius
            if e is not None:
                Ef[sel] = e
        net = net.with_radius(r)
        E = Ef[net.element_fiber]
    return net, E


def run_scene(scene: Scene, out_dir: str | os.PathLike, comm: Any = None) -> list[dict]:
    """Solve a scene through its load steps, writing results per step.

    Writes ``nodes.csv`` (load, group, node, ux..uz um, rx..rz rad), ``reactions.csv``
    (load, group, Fx..Fz uN, Mx..Mz uN um), ``energies.csv`` (energies in uN um, solver
    counts and ``negative_eigenvalues`` of the constrained tangent at the step: 0 is a
    stable equilibrium, -1 not checked), ``steps.jsonl``, ``meta.json`` and VTU fields with
    a PVD index.

    Args:
        scene: The scene (structure, material, supports, loads, load steps).
        out_dir: Output folder (created if missing).
        comm: MPI communicator (default: COMM_WORLD).

    Returns:
        The energy rows, one per step.
    """
    from fenics_fibers._mpi import MPI
    from fenics_fibers.io.meshio_io import read_network
    from fenics_fibers.io.results import ResultFolder, package_versions
    from fenics_fibers.mesh import create_network_mesh
    from fenics_fibers.physics.beam import BeamSystem, Discretisation
    from fenics_fibers.physics.material import Material
    from fenics_fibers.problem import StaticProblem
    from fenics_fibers.solver.continuation import Continuation

    comm = comm or MPI.COMM_WORLD
    net = read_network(scene.mesh, radius=scene.radius)
    net, element_E = _apply_sections(net, scene)
    check_network_size(net.num_nodes, scene.element, file=scene.mesh)
    for spec in list(scene.supports) + list(scene.loads):
        if spec.group not in net.groups:
            raise SceneError(f"no such vertex group in the mesh (have: {', '.join(sorted(net.groups)) or 'none'})",
                             file=scene.source, field="group", value=spec.group)
    groups = scene.groups if scene.groups is not None else sorted(net.groups)
    for g in groups:
        if g not in net.groups:
            raise SceneError("no such vertex group", file=scene.source, field="output.groups", value=g)
    nm = create_network_mesh(net, comm)
    system = BeamSystem(nm, model=scene.model, material=Material(scene.E, scene.nu),
                        discretisation=Discretisation.parse(scene.element), rotation_update=scene.rotation_update,
                        rotation_interpolation=scene.rotation_interpolation, element_E=element_E)
    constraints = [Constraint(s.group, s.components, s.value) for s in scene.supports]
    loads = [NodalLoad(ld.group, force=lambda t, f=ld.force: [c(t) for c in f],
                       moment=lambda t, m=ld.moment: [c(t) for c in m]) for ld in scene.loads]
    problem = StaticProblem(system, constraints, loads)
    newton, cont_opts, descent = solver_from_table(scene.solver, scene.source)
    out = ResultFolder(out_dir, comm)
    path = None
    if scene.arclength is not None:
        from fenics_fibers.solver.arclength import ArcLength, ArcLengthOptions

        path = ArcLength(problem, ArcLengthOptions(**scene.arclength), log_file=out.file("steps.jsonl"))
        cont = path
    else:
        cont = Continuation(problem, newton, cont_opts, descent=descent, log_file=out.file("steps.jsonl"))
    if out.root and out.file("steps.jsonl").exists():
        out.file("steps.jsonl").unlink()
    node_rows: list[dict] = []
    reaction_rows: list[dict] = []
    energy_rows: list[dict] = []
    fields: list[tuple[float, str]] = []
    supported = sorted({s.group for s in scene.supports})

    def record(t: float) -> None:
        index = len(energy_rows)
        vals = system.nodal_values()
        if system.has_rotations:  # report the total nodal rotation, not the increment
            vals[:, 3:] = system.total_rotation()
        for g in groups:
            for n in net.groups[g]:
                v = vals[n]
                node_rows.append({"load": t, "group": g, "node": int(n), **{c: float(v[i])
                                                                           for i, c in enumerate(COMPONENTS)}})
        for g in supported:
            r = problem.reactions(g)
            reaction_rows.append({"load": t, "group": g, "Fx": r[0], "Fy": r[1], "Fz": r[2], "Mx": r[3],
                                  "My": r[4], "Mz": r[5]})
        e = system.energies()
        c = cont.counters
        if path is None:  # load control: the stability check of the record (-1: check_stability = false)
            neg, extra = cont.last_negative_eigenvalues, {}
        else:  # arc length follows unstable branches too: count at every record
            from fenics_fibers.solver.minimize import negative_eigenvalue_count

            rec = path.records[-1]
            neg = negative_eigenvalue_count(problem)
            extra = {"arc_length": rec.arc_length, "dlam": rec.dlam}
        energy_rows.append({"load": t, **extra, "U_stretch": e["stretch"], "U_bend": e["bending"],
                            "U_torsion": e["torsion"], "U_shear": e["shear"], "U_total": e["total"],
                            "load_potential": problem.external_work_potential(),
                            "steps": c["steps"], "newton_iterations": c.get("newton_iterations", c.get("iterations", 0)),
                            "fallbacks": c.get("fallbacks", 0), "converged": True, "negative_eigenvalues": neg})
        out.write_csv("nodes.csv", node_rows)
        if reaction_rows:
            out.write_csv("reactions.csv", reaction_rows)
        out.write_csv("energies.csv", energy_rows)
        if scene.fields:
            nonlocal fields
            fields = write_record_fields(out, system, net, "scene", index, t, fields)

    def _text(v: object) -> object:  # an expression's source, or the number
        return getattr(v, "text", v)

    meta = {"scene": scene.source, "mesh": str(scene.mesh), "model": scene.model, "element": scene.element,
            "rotation_update": scene.rotation_update, "rotation_interpolation": scene.rotation_interpolation,
            "material": {"E_MPa": scene.E, "nu": scene.nu}, "radius_um": scene.radius,
            "supports": [{"group": sp.group, "components": list(sp.components), "value": sp.text}
                         for sp in scene.supports],
            "loads": [{"group": ld.group, "force": [_text(c) for c in ld.force],
                       "moment": [_text(c) for c in ld.moment]} for ld in scene.loads],
            "solver": dict(scene.solver), "steps": scene.steps, "arclength": scene.arclength,
            # the input itself, as Abaqus echoes its input file
            "scene_text": Path(scene.source).read_text() if scene.source and Path(scene.source).is_file() else None,
            "versions": package_versions(), "ranks": comm.size}
    out.write_json("meta.json", {**meta, "status": "running"})
    from fenics_fibers.solver.state import restore, snapshot

    last_good = [snapshot(problem)]  # the last accepted step: what a failure keeps

    def accepted(lam: float) -> None:
        last_good[0] = snapshot(problem)

    def each_arc_step(rec) -> bool:  # noqa: ANN001
        accepted(rec.lam)
        record(rec.lam)
        return False

    try:
        if path is None:
            cont.run(scene.steps, on_record=record, on_step=accepted)
        else:
            path.run(stop=each_arc_step)
            last = path.records[-1] if path.records else None
            # a landing on target_load (or the first point past it) ends the run without a callback
            if last is not None and last.kind != "start" and (not energy_rows or energy_rows[-1]["load"] != last.lam):
                accepted(last.lam)
                record(last.lam)
    except FibersError as exc:
        # an expression failing mid-solve can leave a predicted, unconverged state behind
        restore(problem, last_good[0])
        save_failure(out, problem, meta, exc)
        raise
    from fenics_fibers.io.results import rank_agreement

    snaps = getattr(cont, "snaps", [])
    done = {"counters": cont.counters, "snaps": [s.__dict__ for s in snaps],
            "rank_agreement": rank_agreement(min((s.lam_to for s in snaps), default=None), "load parameter t")}
    if path is not None:
        done["arclength"] = {"options": dict(scene.arclength), "stop_reason": path.stop_reason}
        path.close()
    out.write_json("meta.json", {**meta, "status": "complete", **done})
    return energy_rows
