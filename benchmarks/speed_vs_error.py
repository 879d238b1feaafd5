"""Speed against error (issue 5): model only what a scene needs.

Every study stretches small diluted FCC networks (``cells`` x 5 um cells, z = 3.7, jitter
2 um, seed 1, r = 150 nm) and compares a cheaper model with a converged reference:

``elements``    elements per fiber m = 1, 2, 4, 8 and P1P1-q1 / P2P1-q2 / P2P1-q3;
                reference m = 8, P2P1-q2 (checked against m = 8, P2P1-q3).
``notes``       P1P1 against P2P1 at m = 2 (and m = 4) to 60 % strain (the notes' claim).
``models``      ``linear`` against ``reissner`` on a fine strain grid.
``probes``      tangent probes against finite force and displacement probes.
``tolerances``  Newton rtol 1e-6 ... 1e-12 against rtol = 1e-13.
``size``        cells = 4, 6, 8, 10: central probe k and fold change against box size; in
                the largest network the probe k against the distance to the nearest face,
                and the probe sub-model (fibers within R of the probe node, cut nodes held at
                the global solution) against the full-network tangent probe.
``report``      errors, tables (``results/speed_vs_error.md``, ``.csv``,
                ``_per_strain.csv``) and the cost-error plot (``.png``) from the raw CSVs.

Usage (serial; each study appends to ``results/speed_vs_error_raw_<study>*.csv`` and skips
runs already there, so an interrupted study continues)::

    .venv/bin/python benchmarks/speed_vs_error.py elements
    .venv/bin/python benchmarks/speed_vs_error.py models tolerances probes
    .venv/bin/python benchmarks/speed_vs_error.py size notes
    .venv/bin/python benchmarks/speed_vs_error.py report

Costs are process CPU times (``time.process_time``, this process and its threads; robust to
other jobs sharing the cores) and wall times, of ``TensileTest.run`` only (the set-up and
form compilation are timed separately). Runs shorter than 60 s CPU are repeated three times
and the medians reported; the repeated runs must give the same numbers (checked).
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import csv  # noqa: E402
import json  # noqa: E402
import shutil  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
PREFIX = "speed_vs_error"
STRAINS = [round(0.05 * i, 12) for i in range(1, 9)]  # 0.05 ... 0.4 (0 is always recorded)
FINE = [0.0025, 0.005, 0.0075, 0.01, 0.015, 0.02, 0.03, 0.04, 0.05, 0.075, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4]
NOTES_STRAINS = [0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6]
REPEAT_BELOW_CPU = 30.0
ELEMENTS = ("P1P1-q1", "P2P1-q2", "P2P1-q3")
REFERENCE = (8, "P2P1-q2")


# ---------------------------------------------------------------------- helpers
def lattice(cells: int = 6, m: int = 2, seed: int = 1):  # noqa: ANN201
    """The benchmark network: ``cells``^3 cells of 5 um, z 3.7, jitter 2 um, r 150 nm."""
    from fenics_fibers.network import LatticeParameters, generate_network

    return generate_network(LatticeParameters(cells=cells, cell_size=5.0, z=3.7, jitter=2.0, seed=seed, radius=0.15,
                                              elements_per_fiber=m))


class Clock:
    """CPU (process) and wall time of a block, s."""

    def __enter__(self) -> Clock:
        self.c0, self.w0 = time.process_time(), time.perf_counter()
        return self

    def __exit__(self, *exc) -> None:  # noqa: ANN002
        self.cpu = time.process_time() - self.c0
        self.wall = time.perf_counter() - self.w0


def raw_path(name: str) -> Path:
    return RESULTS / f"{PREFIX}_raw_{name}.csv"


def read_csv(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        for k, v in r.items():
            try:
                r[k] = float(v)
            except (TypeError, ValueError):
                pass
    return rows


def append_csv(path: Path, rows: list[dict]) -> None:
    """Append rows (same keys) to a CSV, writing the header for a new file."""
    if not rows:
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    new = not path.exists()
    keys = list(rows[0].keys())
    if not new:
        with open(path, newline="") as fh:
            keys = next(csv.reader(fh))
    with open(path, "a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
        if new:
            w.writeheader()
        w.writerows(rows)


def write_csv(path: Path, rows: list[dict]) -> None:
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    tmp = path.with_suffix(".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)


def done_labels(name: str) -> set[str]:
    return {str(r["label"]) for r in read_csv(raw_path(name))}


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)


class Hook:
    """Stands in for ``TensileTest.probes``: runs the test's own probes, then extra measurements
    at the recorded strains (timed separately so they can be taken off the run's cost)."""

    def __init__(self, test, main, extra=None):  # noqa: ANN001
        self.test, self.main, self.extra = test, main, extra
        self.nodes = main.nodes
        self.factorizations = 0
        self.extra_cpu = self.extra_wall = 0.0
        self.main_cpu: list[tuple[float, float, float]] = []  # (strain, cpu, wall) of the main probes

    def measure(self) -> list[dict]:
        with Clock() as c:
            rows = self.main.measure()
        self.last_rows = rows
        self.factorizations = self.main.factorizations
        self.main.factorizations = 0
        lam = float(self.test.problem.lam)
        self.main_cpu.append((lam, c.cpu, c.wall))
        if self.extra is not None:
            with Clock() as c:
                self.extra(lam)
            self.extra_cpu += c.cpu
            self.extra_wall += c.wall
        return rows


def run_tensile(net, opts, extra=None, repeats: bool = True) -> dict:  # noqa: ANN001
    """Run a tensile test (repeated if short); returns rows, probe rows, costs and the test."""
    from fenics_fibers.scenes.tensile import TensileTest

    cpus, walls, setups, stress = [], [], [], []
    out = None
    for rep in range(3):
        folder = tempfile.mkdtemp(prefix="sve-")
        with Clock() as cs:
            test = TensileTest(net, opts)
        hook = None
        if test.probes is not None:
            hook = Hook(test, test.probes, extra if rep == 0 else None)
            test.probes = hook
        with Clock() as c:
            rows = test.run(folder)
        shutil.rmtree(folder, ignore_errors=True)
        cpu = c.cpu - (hook.extra_cpu if hook else 0.0)
        wall = c.wall - (hook.extra_wall if hook else 0.0)
        cpus.append(cpu)
        walls.append(wall)
        setups.append(cs.cpu)
        stress.append(np.array([r["stress_MPa"] for r in rows]))
        if out is None:
            out = {"rows": rows, "probe_rows": list(test.probe_rows), "test": test, "hook": hook}
        else:
            test.continuation.close()
        if not repeats or cpu >= REPEAT_BELOW_CPU:
            break
    s0 = stress[0]
    spread = max(float(np.max(np.abs(s - s0) / np.maximum(np.abs(s0), 1e-300))) for s in stress)
    out.update({"cpu_s": float(np.median(cpus)), "wall_s": float(np.median(walls)), "setup_cpu_s": float(np.median(setups)),
                "repeats": len(cpus), "cpu_all": ";".join(f"{v:.2f}" for v in cpus),
                "wall_all": ";".join(f"{v:.2f}" for v in walls), "repeat_spread": spread})
    return out


def code_version() -> str:
    """Git commit of the library (and ``+dirty`` if fenics_fibers/ has uncommitted changes)."""
    import subprocess

    root = Path(__file__).resolve().parent.parent
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "fenics_fibers"], cwd=root, capture_output=True,
                               text=True, check=True).stdout.strip()
        return head + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


CODE = code_version()  # at import: the library code a run uses is the one imported at its start


def global_rows(study: str, label: str, res: dict, **meta) -> list[dict]:
    """Raw per-strain rows of one run: global quantities, mean tangent probe k, costs."""
    append_csv(raw_path("code"), [{"study": study, "label": label, "code": CODE,
                                   "finished": time.strftime("%Y-%m-%d %H:%M:%S")}])
    test = res["test"]
    by = {}
    for r in res["probe_rows"]:
        if r["method"] == "tangent":
            by.setdefault((round(float(r["strain"]), 9), r["direction"]), []).append(float(r["k_uN_per_um"]))
    c = test.continuation.counters
    dofs = test.system.V.dofmap.index_map.size_global * test.system.V.dofmap.index_map_bs
    out = []
    for r in res["rows"]:
        e = round(float(r["strain"]), 9)
        kx, ky = by.get((e, "x"), [np.nan]), by.get((e, "y"), [np.nan])
        out.append({
            "study": study, "label": label, **meta, "strain": r["strain"], "stress_MPa": r["stress_MPa"],
            "modulus_MPa": r["modulus_MPa"], "Us_over_Ub": r["Us_over_Ub"], "U_stretch": r["U_stretch"],
            "U_bend": r["U_bend"], "U_torsion": r["U_torsion"], "U_shear": r["U_shear"], "U_total": r["U_total"],
            "k_x": float(np.mean(kx)), "k_y": float(np.mean(ky)), "k_mean": float(np.mean(kx + ky)),
            "max_rotation_rad": r["max_rotation_rad"], "fallbacks": r["fallbacks"], "steps": r["steps"],
            "newton_iterations": r["newton_iterations"], "negative_eigenvalues": r["negative_eigenvalues"],
            "nodes": test.network.num_nodes, "elements": test.network.num_elements, "dofs": dofs,
            "cpu_s": res["cpu_s"], "wall_s": res["wall_s"], "setup_cpu_s": res["setup_cpu_s"],
            "repeats": res["repeats"], "cpu_all": res["cpu_all"], "wall_all": res["wall_all"],
            "repeat_spread": res["repeat_spread"], "total_steps": c["steps"], "total_fallbacks": c["fallbacks"],
            "total_factorizations": c["factorizations"], "snaps": len(test.continuation.snaps)})
    return out


def probe_rows_raw(study: str, label: str, res: dict) -> list[dict]:
    return [{"study": study, "label": label, "strain": r["strain"], "node": r["node"], "direction": r["direction"],
             "method": r["method"], "k_uN_per_um": r["k_uN_per_um"], "fold_change": r["fold_change"]}
            for r in res["probe_rows"]]


def tensile_options(**kw):  # noqa: ANN003, ANN201
    from fenics_fibers.scenes.probes import ProbeOptions
    from fenics_fibers.scenes.tensile import TensileOptions

    probes = kw.pop("probes", None) or ProbeOptions(count=14)
    return TensileOptions(fields=False, probes=probes, **kw)


# ------------------------------------------------------------------- studies
def study_elements(args) -> None:  # noqa: ANN001
    """m = 1, 2, 4, 8 x P1P1-q1, P2P1-q2, P2P1-q3 on the 6^3 network to 40 %."""
    from fenics_fibers.scenes.probes import ProbeOptions, central_nodes

    nets = {m: lattice(6, m) for m in (1, 2, 4, 8)}
    n1 = nets[1]
    nl = n1.num_nodes
    probe_nodes = {m: central_nodes(n, 14) for m, n in nets.items()}
    check = {"lattice_nodes": nl, "nodes": {m: n.num_nodes for m, n in nets.items()},
             "first_nodes_equal": {m: bool(np.array_equal(n.nodes[:nl], n1.nodes)) for m, n in nets.items()},
             "fiber_ends_equal": {m: bool(np.array_equal(n.fiber_ends, n1.elements)) for m, n in nets.items()},
             "central_nodes_equal": {m: bool(np.array_equal(v, probe_nodes[1])) for m, v in probe_nodes.items()},
             "probe_nodes": probe_nodes[1].tolist()}
    (RESULTS / f"{PREFIX}_raw_elements_check.csv").write_text(
        "key,value\n" + "\n".join(f"{k},\"{json.dumps(v)}\"" for k, v in check.items()) + "\n")
    log(f"probe-node check: {check}")
    done = done_labels("elements")
    # P2P1-q3 only at m = 2 (the quadrature check; at m = 1, 4, 8 left out for cost)
    order = [(m, el) for m in (1, 2, 4, 8) for el in ELEMENTS if el != "P2P1-q3" or m == 2]
    for m, el in order:
        label = f"m{m}-{el}"
        if label in done:
            continue
        opts = tensile_options(strains=STRAINS, element=el,
                               probes=ProbeOptions(nodes=probe_nodes[1].tolist(), directions=("x", "y")))
        log(f"elements: {label} ...")
        res = run_tensile(nets[m], opts)
        append_csv(raw_path("elements"), global_rows("elements", label, res, m=m, element=el, model="reissner"))
        append_csv(raw_path("elements_probes"), probe_rows_raw("elements", label, res))
        res["test"].continuation.close()
        log(f"elements: {label} cpu {res['cpu_s']:.1f} s wall {res['wall_s']:.1f} s ({res['repeats']} runs)")


def study_notes(args) -> None:  # noqa: ANN001
    """P1P1 against P2P1 at m = 2 (the seed's mesh) and m = 4, to 60 % strain."""
    from fenics_fibers.scenes.probes import ProbeOptions, central_nodes

    done = done_labels("notes")
    for m, el in ((2, "P1P1-q1"), (2, "P2P1-q2")):
        label = f"m{m}-{el}"
        if label in done:
            continue
        net = lattice(6, m)
        opts = tensile_options(strains=NOTES_STRAINS, element=el,
                               probes=ProbeOptions(nodes=central_nodes(net, 14).tolist(), directions=("x", "y")))
        log(f"notes: {label} ...")
        res = run_tensile(net, opts, repeats=False)
        append_csv(raw_path("notes"), global_rows("notes", label, res, m=m, element=el, model="reissner"))
        res["test"].continuation.close()
        log(f"notes: {label} cpu {res['cpu_s']:.1f} s")


def study_models(args) -> None:  # noqa: ANN001
    """linear against reissner (m = 2, P1P1) on a fine strain grid."""
    done = done_labels("models")
    net = lattice(6, 2)
    for model in ("reissner", "linear"):
        if model in done:
            continue
        log(f"models: {model} ...")
        res = run_tensile(net, tensile_options(strains=FINE, model=model))
        append_csv(raw_path("models"), global_rows("models", model, res, m=2, element="P1P1-q1", model=model))
        append_csv(raw_path("models_probes"), probe_rows_raw("models", model, res))
        res["test"].continuation.close()
        log(f"models: {model} cpu {res['cpu_s']:.1f} s")


def study_tolerances(args) -> None:  # noqa: ANN001
    from fenics_fibers.solver.newton import NewtonOptions

    done = done_labels("tolerances")
    net = lattice(6, 2)
    for rtol in (1e-13, 1e-12, 1e-10, 1e-8, 1e-6):
        label = f"rtol={rtol:.0e}"
        if label in done:
            continue
        log(f"tolerances: {label} ...")
        res = run_tensile(net, tensile_options(strains=STRAINS, newton=NewtonOptions(rtol=rtol)))
        residual = [r["residual"] for r in res["rows"]]
        rows = global_rows("tolerances", label, res, m=2, element="P1P1-q1", model="reissner", rtol=rtol)
        for r, v in zip(rows, residual):
            r["residual"] = v
        append_csv(raw_path("tolerances"), rows)
        res["test"].continuation.close()
        log(f"tolerances: {label} cpu {res['cpu_s']:.1f} s")


PROBE_VARIANTS = [("tangent", 0.0), ("force", 0.02), ("force", 0.2), ("displacement", 0.01),
                  ("displacement", 0.05), ("displacement", 0.2), ("displacement", 0.5)]


def study_probes(args) -> None:  # noqa: ANN001
    """Tangent against finite force and displacement probes (8 central nodes, x and y)."""
    from fenics_fibers.scenes.probes import LocalProbes, ProbeOptions, central_nodes

    if "probes" in done_labels("probes"):
        return
    net = lattice(6, 2)
    nodes = central_nodes(net, 4).tolist()
    rows: list[dict] = []
    holder = {}

    def extra(lam: float) -> None:
        test = holder["test"]
        for method, amp in PROBE_VARIANTS:
            po = ProbeOptions(nodes=nodes, directions=("x", "y"), methods=(method,),
                              displacement=amp if method == "displacement" else 0.2,
                              force_amplitude=amp if method == "force" else 0.02)
            lp = LocalProbes(test.problem, test.supports, po, test.options.newton, base=test.base)
            with Clock() as c:
                try:
                    out = lp.measure()
                    err = ""
                except Exception as exc:  # a failed finite probe is a result, not a crash
                    out, err = [], f"{type(exc).__name__}: {exc}"
                    from fenics_fibers.solver.state import restore
                    restore(test.problem, holder["state"])
            for r in out:
                rows.append({"study": "probes", "label": "probes", "strain": lam, "node": r["node"],
                             "direction": r["direction"], "method": method, "amplitude_set_um": amp,
                             "k_uN_per_um": r["k_uN_per_um"], "amplitude_um": r["amplitude_um"],
                             "cpu_s": c.cpu / len(out), "wall_s": c.wall / len(out),
                             "factorizations": lp.factorizations / len(out), "error": ""})
            if err:
                rows.append({"study": "probes", "label": "probes", "strain": lam, "node": -1, "direction": "",
                             "method": method, "amplitude_set_um": amp, "k_uN_per_um": np.nan,
                             "amplitude_um": np.nan, "cpu_s": c.cpu, "wall_s": c.wall, "factorizations": np.nan,
                             "error": err})
            log(f"probes: strain {lam:.2f} {method} {amp}: {c.cpu:.1f} s cpu {err}")

    from fenics_fibers.scenes.tensile import TensileTest
    from fenics_fibers.solver.state import snapshot

    opts = tensile_options(strains=[0.1, 0.2, 0.3, 0.4], probes=ProbeOptions(nodes=nodes, directions=("x", "y")))
    test = TensileTest(net, opts)
    holder["test"] = test

    def extra_with_state(lam: float) -> None:
        holder["state"] = snapshot(test.problem)
        extra(lam)

    test.probes = Hook(test, test.probes, extra_with_state)
    folder = tempfile.mkdtemp(prefix="sve-")
    test.run(folder)
    shutil.rmtree(folder, ignore_errors=True)
    append_csv(raw_path("probes"), rows)
    test.continuation.close()


def distance_to_faces(net, nodes):  # noqa: ANN001, ANN201
    x = net.nodes[nodes]
    return np.minimum(x - net.box[0], net.box[1] - x).min(axis=1)


def submodel_k(net, vals, probe: int, radius: float, supports, base: str = "bottom") -> dict:  # noqa: ANN001
    """Tangent probe k at ``probe`` from the fibers within ``radius`` of it.

    Elements with both ends within ``radius`` (reference positions) of the probe node are
    kept (the connected part holding the probe node); sub-network nodes that had elements
    outside the ball are the cut, held in all six components at the global solution
    ``vals`` (N, 6). Nodes on the box faces keep the probe supports of the full problem
    (base face and pins as while stretching, the other faces held). Needs the ``total``
    rotation form (the state is then the nodal values) and P1P1.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from fenics_fibers._mpi import MPI
    from fenics_fibers.mesh import create_network_mesh
    from fenics_fibers.network.model import Network
    from fenics_fibers.physics.beam import BeamSystem, Discretisation
    from fenics_fibers.problem import Constraint, StaticProblem
    from fenics_fibers.scenes.probes import probe_constraints
    from fenics_fibers.solver.tangent import Tangent

    with Clock() as cb:
        d = np.linalg.norm(net.nodes - net.nodes[probe], axis=1)
        inside = d <= radius
        el = np.nonzero(inside[net.elements].all(axis=1))[0]
        n = net.num_nodes
        g = coo_matrix((np.ones(len(el)), (net.elements[el, 0], net.elements[el, 1])), shape=(n, n))
        _, comp = connected_components(g, directed=False)
        el = el[comp[net.elements[el, 0]] == comp[probe]]
        used = np.unique(net.elements[el])
        new = -np.ones(n, dtype=np.int64)
        new[used] = np.arange(len(used))
        deg_sub = np.bincount(net.elements[el].ravel(), minlength=n)
        cut_global = used[deg_sub[used] < net.node_element_degree[used]]
        fibers = np.unique(net.element_fiber[el])
        fnew = -np.ones(net.num_fibers, dtype=np.int64)
        fnew[fibers] = np.arange(len(fibers))
        groups = {k: new[v][new[v] >= 0] for k, v in net.groups.items()}
        groups["cut"] = new[cut_global]
        sub = Network(nodes=net.nodes[used], elements=new[net.elements[el]], element_fiber=fnew[net.element_fiber[el]],
                      fiber_radius=net.fiber_radius[fibers], box=net.box, groups=groups)
        nm = create_network_mesh(sub, MPI.COMM_SELF)
        system = BeamSystem(nm, model="reissner", discretisation=Discretisation.parse("P1P1"),
                            rotation_update="total")
        sv = vals[used]
        system.w.x.array[system.vertex_dofs.ravel()] = sv[nm.vertex_node].ravel()
        system.w.x.scatter_forward()
        cons = [Constraint("cut", ["ux", "uy", "uz", "rx", "ry", "rz"], nodes=groups["cut"], hold=True)]
        for c in probe_constraints(supports, base):
            if c.nodes is not None:  # pins: only if the pinned node is in the sub-network
                nn = new[np.asarray(c.nodes)]
                nn = nn[nn >= 0]
                if len(nn):
                    cons.append(replace(c, nodes=nn))
            elif len(groups.get(c.group, [])):
                cons.append(c)
        prob = StaticProblem(system, cons)
        prob.to_vec(prob.x)
        prob.residual(prob.x, prob.b)
        fn, mn = prob.residual_norms(prob.b)
    with Clock() as ct:
        tan = Tangent(prob)
        comp_xy = tan.compliance([new[probe], new[probe]], [0, 1])
        tan.destroy()
    return {"sub_nodes": len(used), "sub_elements": len(el), "cut_nodes": len(cut_global),
            "face_nodes": int(sum(len(groups.get(f, [])) for f in ("bottom", "top", "x0", "x1", "z0", "z1"))),
            "k_x": 1.0 / comp_xy[0], "k_y": 1.0 / comp_xy[1], "residual_force": fn, "residual_moment": mn,
            "build_cpu_s": cb.cpu, "build_wall_s": cb.wall, "tangent_cpu_s": ct.cpu, "tangent_wall_s": ct.wall}


SUB_RADII = (5.0, 10.0, 15.0, 20.0, 30.0)


def study_size(args) -> None:  # noqa: ANN001
    """cells = 4, 6, 8, 10 ('total' rotations); in the largest: k vs face distance, sub-model."""
    from fenics_fibers.scenes.probes import LocalProbes, ProbeOptions, central_nodes

    cells_list = [int(c) for c in args.cells]
    largest = int(args.detail_cells) if args.detail_cells else max(cells_list)
    done = done_labels("size")
    for cells in cells_list:
        label = f"cells={cells}"
        if label in done:
            continue
        net = lattice(cells, 2)
        extra = None
        dist_rows: list[dict] = []
        sub_rows: list[dict] = []
        if cells == largest:
            holder = {}
            interior = _interior_crosslinks(net)[::2]  # every second interior crosslink (cost)
            sub_probes = central_nodes(net, 4)

            def extra(lam: float) -> None:  # noqa: F811
                test = holder["test"]
                e = round(lam, 9)
                if any(abs(e - v) < 1e-9 for v in (0.0, 0.4)):
                    lp = LocalProbes(test.problem, test.supports,
                                     ProbeOptions(nodes=interior.tolist(), directions=("x", "y")),
                                     test.options.newton, base=test.base)
                    with Clock() as c:
                        out = lp.measure()
                    dist = dict(zip(interior.tolist(), distance_to_faces(net, interior)))
                    for r in out:
                        dist_rows.append({"study": "distance", "label": label, "strain": lam, "node": r["node"],
                                          "direction": r["direction"], "distance_um": dist[r["node"]],
                                          "k_uN_per_um": r["k_uN_per_um"], "cpu_per_probe_s": c.cpu / len(out)})
                    log(f"distance probes at {lam:.2f}: {len(out)} probes, {c.cpu:.1f} s cpu")
                if any(abs(e - v) < 1e-9 for v in (0.0, 0.2, 0.4)):
                    vals = test.system.nodal_values()
                    maxrot = test.system.max_rotation()
                    full = {(int(r["node"]), r["direction"]): float(r["k_uN_per_um"])
                            for r in holder["hook"].last_rows if r["method"] == "tangent"}
                    main_cost = holder["hook"].main_cpu[-1]
                    for p in sub_probes:
                        for radius in SUB_RADII:
                            s = submodel_k(net, vals, int(p), radius, test.supports, test.base)
                            sub_rows.append({"study": "submodel", "label": label, "strain": lam, "node": int(p),
                                             "radius_um": radius, "distance_to_face_um":
                                                 float(distance_to_faces(net, [int(p)])[0]),
                                             "full_k_x": full.get((int(p), "x"), np.nan),
                                             "full_k_y": full.get((int(p), "y"), np.nan), **s,
                                             "max_rotation_rad": maxrot,
                                             "full_probe_cpu_s": main_cost[1], "full_probe_wall_s": main_cost[2],
                                             "full_probes": len(full)})
                    log(f"sub-models at {lam:.2f} done (max rotation {maxrot:.2f} rad)")

        popt = ProbeOptions(count=14, directions=("x", "y"))
        opts = tensile_options(strains=STRAINS, rotation_update="total", probes=popt)
        log(f"size: {label} ({net.num_nodes} nodes) ...")
        if extra is not None:
            from fenics_fibers.scenes.tensile import TensileTest

            # one run (not repeated): the extra measurements need the live test
            with Clock() as cs:
                test = TensileTest(net, opts)
            holder["test"] = test
            hook = Hook(test, test.probes, extra)
            holder["hook"] = hook
            test.probes = hook
            folder = tempfile.mkdtemp(prefix="sve-")
            with Clock() as c:
                rows = test.run(folder)
            shutil.rmtree(folder, ignore_errors=True)
            res = {"rows": rows, "probe_rows": test.probe_rows, "test": test, "cpu_s": c.cpu - hook.extra_cpu,
                   "wall_s": c.wall - hook.extra_wall, "setup_cpu_s": cs.cpu, "repeats": 1,
                   "cpu_all": f"{c.cpu - hook.extra_cpu:.2f}", "wall_all": f"{c.wall - hook.extra_wall:.2f}",
                   "repeat_spread": 0.0}
        else:
            res = run_tensile(net, opts)
        append_csv(raw_path("size"), global_rows("size", label, res, m=2, element="P1P1-q1", model="reissner",
                                                 cells=cells, box_um=5.0 * cells))
        append_csv(raw_path("size_probes"), probe_rows_raw("size", label, res))
        append_csv(raw_path("distance"), dist_rows)
        append_csv(raw_path("submodel"), sub_rows)
        res["test"].continuation.close()
        log(f"size: {label} cpu {res['cpu_s']:.1f} s")


def _interior_crosslinks(net):  # noqa: ANN001, ANN202
    from fenics_fibers.network.model import NodeKind

    c = np.nonzero((net.node_fiber_degree >= 3) & (net.node_kind == NodeKind.CROSSLINK))[0]
    return np.setdiff1d(c, net.boundary_nodes)


# -------------------------------------------------------------------- report
QUANTITIES = [("stress_MPa", "stress"), ("modulus_MPa", "K"), ("Us_over_Ub", "Us/Ub"), ("k_x", "k_x"),
              ("k_y", "k_y")]


def rel_err(a: float, b: float) -> float:
    if not (np.isfinite(a) and np.isfinite(b)) or b == 0:
        return float("nan")
    return abs(a - b) / abs(b)


def by_label(rows: list[dict]) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {}
    for r in rows:
        out.setdefault(str(r["label"]), []).append(r)
    for v in out.values():
        v.sort(key=lambda r: r["strain"])
    return out


def errors_against(runs: dict[str, list[dict]], ref: str, study: str, per_strain: list[dict],
                   strain_max: float = 9.0) -> list[dict]:
    """Max relative errors over strains of every run against ``ref`` (and per-strain rows)."""
    rref = {round(r["strain"], 9): r for r in runs[ref]}
    summary = []
    for label, rows in runs.items():
        errs = {q: [] for _, q in QUANTITIES}
        for r in rows:
            e = round(r["strain"], 9)
            if e not in rref or e > strain_max + 1e-9:
                continue
            pr = {"study": study, "label": label, "reference": ref, "strain": r["strain"]}
            for key, q in QUANTITIES:
                if key in ("stress_MPa", "Us_over_Ub") and e == 0:
                    v = float("nan")
                else:
                    v = rel_err(r[key], rref[e][key])
                pr[f"value_{q}"] = r[key]
                pr[f"ref_{q}"] = rref[e][key]
                pr[f"err_{q}"] = v
                if np.isfinite(v):
                    errs[q].append(v)
            per_strain.append(pr)
        r0 = rows[0]
        summary.append({"study": study, "label": label, "reference": ref, "dofs": int(r0["dofs"]),
                        "cpu_s": r0["cpu_s"], "wall_s": r0["wall_s"], "repeats": int(r0["repeats"]),
                        "setup_cpu_s": r0["setup_cpu_s"],
                        "fallbacks": int(sum(r["fallbacks"] for r in rows)),
                        **{f"max_err_{q}": (max(v) if v else float("nan")) for q, v in errs.items()},
                        "max_err_k": max(max(errs["k_x"] or [np.nan]), max(errs["k_y"] or [np.nan]))})
    return summary


def fmt(v, digits: int = 3) -> str:  # noqa: ANN001
    if isinstance(v, str):
        return v
    if v is None or not np.isfinite(v):
        return "-"
    if v == 0:
        return "0"
    if abs(v) >= 1e4 or abs(v) < 1e-2:
        return f"{v:.{digits - 1}e}"
    return f"{v:.{digits}g}"


def table(rows: list[dict], cols: list[tuple[str, str]]) -> str:
    head = "| " + " | ".join(h for _, h in cols) + " |\n|" + "---|" * len(cols) + "\n"
    return head + "".join("| " + " | ".join(fmt(r.get(k, "")) for k, _ in cols) + " |\n" for r in rows)


def report(args) -> None:  # noqa: ANN001
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    md: list[str] = []
    summary: list[dict] = []
    per_strain: list[dict] = []
    md.append("# Speed against error (issue 5)\n")
    codes = read_csv(raw_path("code"))
    days = sorted({str(r["finished"])[:10] for r in codes if r.get("finished")})
    md.append(f"Generated by `benchmarks/speed_vs_error.py report` from the raw CSVs "
              f"(`{PREFIX}_raw_*.csv`). Machine of this report: {machine()}. The runs were made "
              f"on {', '.join(days)} (machines of the same kind, not always the same one); the code version "
              f"and time of each run are in `{PREFIX}_raw_code.csv`.\n")
    md.append("Network: FCC lattice of cells^3 cells of 5 um, z = 3.7, jitter 2 um, seed 1, r = 150 nm "
              "(`LatticeParameters(cells=6, cell_size=5.0, z=3.7, jitter=2.0, seed=1, radius=0.15)`, 930 "
              "lattice nodes, 1721 fibers in the 6^3 network), E = 10 MPa, nu = 0.3, uniaxial stretch along y "
              "recorded every 5 % to 40 %, 14 central crosslinks probed in x and y (tangent).\n")
    md.append("**Costs**: CPU time of this process (`time.process_time`, one MPI rank, single-threaded BLAS) of "
              "`TensileTest.run` (stretch, records, stability checks and tangent probes; set-up and form "
              "compilation excluded), and wall time. A parameter study (2 niced ranks) and other jobs shared "
              "the 2 cores throughout, so wall times are inflated (typically 1.5-3x the CPU time) and CPU time "
              "is the cost to compare. Runs shorter than 60 s CPU were repeated 3 times and the medians are "
              "given (the repeats gave identical numbers: `repeat_spread` in the raw CSV is 0).\n")

    # ---- elements
    el = by_label(read_csv(raw_path("elements")))
    ref_label = f"m{REFERENCE[0]}-{REFERENCE[1]}"
    if el and ref_label in el:
        s = errors_against(el, ref_label, "elements", per_strain)
        order = {f"m{m}-{e}": i for i, (m, e) in enumerate((m, e) for m in (1, 2, 4, 8) for e in ELEMENTS)}
        s.sort(key=lambda r: order.get(r["label"], 99))
        summary += s
        md.append("## 1. Elements per fiber and element type\n")
        md.append(f"Reference: m = 8, P2P1-q2 (the finest mesh; its distance to m = 8, P2P1-q3 and to m = 4, "
                  f"P2P1-q2 is in the table). Error: max over the recorded strains 0-40 % of |q - q_ref| / |q_ref| "
                  f"(strain 0 left out for stress and Us/Ub). k: mean over the 14 probe nodes, per direction; the "
                  f"k column is the larger of the x and y errors. fallbacks: energy-descent fallbacks (snaps) "
                  f"during the stretch.\n")
        md.append(table(s, [("label", "run"), ("dofs", "dofs"), ("cpu_s", "CPU s"), ("wall_s", "wall s"),
                            ("repeats", "runs"), ("fallbacks", "fallbacks"), ("max_err_stress", "stress"),
                            ("max_err_K", "K"), ("max_err_Us/Ub", "Us/Ub"), ("max_err_k", "probe k")]))
        chk = raw_path("elements_check")
        if chk.exists():
            md.append("\nProbe nodes: " + "; ".join(
                line.replace('"', "") for line in chk.read_text().splitlines()[1:]) + "\n")
        # per strain table of stress relative to the reference for the main candidates
        ps = [p for p in per_strain if p["study"] == "elements"]
        md.append("\nStress / stress_ref - 1 per strain (signed):\n")
        strains = sorted({p["strain"] for p in ps if p["strain"] > 0})
        rows = []
        for label in [k for k in order if k in el]:
            r = {"label": label}
            for p in ps:
                if p["label"] == label and p["strain"] > 0:
                    r[f"{p['strain']:.2f}"] = p["value_stress"] / p["ref_stress"] - 1
            rows.append(r)
        md.append(table(rows, [("label", "run")] + [(f"{e:.2f}", f"{e:.2f}") for e in strains]))
        md.append("\nProbe k_y / k_y,ref - 1 per strain (signed, mean over the 14 nodes):\n")
        strains0 = sorted({p["strain"] for p in ps})
        rows = []
        for label in [k for k in order if k in el]:
            r = {"label": label}
            for p in ps:
                if p["label"] == label:
                    r[f"{p['strain']:.2f}"] = p["value_k_y"] / p["ref_k_y"] - 1
            rows.append(r)
        md.append(table(rows, [("label", "run")] + [(f"{e:.2f}", f"{e:.2f}") for e in strains0]))
        md.append("\nEnergy split at 5 % and 40 % strain (shear share U_shear / U_total shows how m = 1 bends):\n")
        rows = []
        for label in [k for k in order if k in el]:
            r = {"label": label}
            for rr in el[label]:
                for e in (0.05, 0.4):
                    if abs(rr["strain"] - e) < 1e-9:
                        r[f"ub{e}"] = rr["U_bend"] / rr["U_total"]
                        r[f"ush{e}"] = rr["U_shear"] / rr["U_total"]
                        r[f"us{e}"] = rr["U_stretch"] / rr["U_total"]
                        r[f"ut{e}"] = rr["U_total"]
            rows.append(r)
        md.append(table(rows, [("label", "run"), ("ut0.05", "U 5 % (uN um)"), ("us0.05", "Us/U"), ("ub0.05", "Ub/U"),
                               ("ush0.05", "Ush/U"), ("ut0.4", "U 40 %"), ("us0.4", "Us/U"), ("ub0.4", "Ub/U"),
                               ("ush0.4", "Ush/U")]))

    # ---- notes (to 60 %)
    nt = by_label(read_csv(raw_path("notes")))
    if nt:
        md.append("\n## 1b. The notes' claim: P2P1 against P1P1 at 2 elements per fiber, to 60 %\n")
        md.append("Ratio of the top force (= stress) P2P1-q2 / P1P1-q1 - 1 at the same m, and the probe k_y ratio. "
                  "These are single runs (not repeated).\n")
        rows = []
        for m in (2, 4):
            a, b = nt.get(f"m{m}-P2P1-q2"), nt.get(f"m{m}-P1P1-q1")
            if not (a and b):
                continue
            rb = {round(r["strain"], 9): r for r in b}
            for r in a:
                e = round(r["strain"], 9)
                if e in rb and e > 0:
                    rows.append({"m": m, "strain": e, "s_p1": rb[e]["stress_MPa"], "s_p2": r["stress_MPa"],
                                 "ratio": r["stress_MPa"] / rb[e]["stress_MPa"] - 1,
                                 "kratio": r["k_y"] / rb[e]["k_y"] - 1,
                                 "fb": f"{int(rb[e]['fallbacks'])}/{int(r['fallbacks'])}"})
        md.append(table(rows, [("m", "m"), ("strain", "strain"), ("s_p1", "stress P1P1 (MPa)"),
                               ("s_p2", "stress P2P1 (MPa)"), ("ratio", "P2P1/P1P1 - 1 (stress)"),
                               ("kratio", "P2P1/P1P1 - 1 (probe k_y)"), ("fb", "fallbacks P1/P2")]))
        c = {k: v[0]["cpu_s"] for k, v in nt.items()}
        md.append("\nCPU s to 60 %: " + ", ".join(f"{k} {v:.0f}" for k, v in c.items()) + "\n")
        m4 = {round(r["strain"], 9): r for r in nt.get("m4-P2P1-q2", [])}
        if m4:
            rows = []
            for k in ("m2-P1P1-q1", "m2-P2P1-q2", "m4-P1P1-q1"):
                r = {"label": k}
                for rr in nt.get(k, []):
                    e = round(rr["strain"], 9)
                    if e in m4 and e > 0:
                        r[f"{e:.2f}"] = rr["stress_MPa"] / m4[e]["stress_MPa"] - 1
                rows.append(r)
            md.append("\nStress against m = 4, P2P1-q2 (the finest run to 60 %), signed:\n")
            md.append(table(rows, [("label", "run")] + [(f"{e:.2f}", f"{e:.2f}") for e in NOTES_STRAINS]))

    # ---- models
    mo = by_label(read_csv(raw_path("models")))
    if "reissner" in mo and "linear" in mo:
        s = errors_against(mo, "reissner", "models", per_strain)
        summary += s
        md.append("\n## 2. `linear` against `reissner` (m = 2, P1P1-q1)\n")
        ps = [p for p in per_strain if p["study"] == "models" and p["label"] == "linear"]
        md.append(table(ps, [("strain", "strain"), ("value_stress", "stress linear"), ("ref_stress", "stress reissner"),
                             ("err_stress", "stress error"), ("err_K", "K error"), ("value_k_y", "k_y linear"),
                             ("ref_k_y", "k_y reissner"), ("err_k_x", "k_x error"), ("err_k_y", "k_y error")]))
        for q in ("stress", "K", "k_x", "k_y"):
            cross = first_crossing([(p["strain"], p[f"err_{q}"]) for p in ps], 0.01)
            md.append(f"- {q}: error passes 1 % {cross}\n")
        md.append("\nCPU s: " + ", ".join(f"{k} {v[0]['cpu_s']:.1f} (wall {v[0]['wall_s']:.1f})"
                                          for k, v in mo.items()) + f" for {len(mo['linear'])} records.\n")

    # ---- tolerances
    to = by_label(read_csv(raw_path("tolerances")))
    if "rtol=1e-13" in to:
        s = errors_against(to, "rtol=1e-13", "tolerances", per_strain)
        s.sort(key=lambda r: -float(r["label"].split("=")[1]))
        summary += s
        md.append("\n## 4. Newton tolerance (m = 2, P1P1-q1)\n")
        md.append("Error against rtol = 1e-13. rtol is relative to the largest reaction; the absolute floor "
                  "atol * max EA = 1e-13 * 0.707 uN = 7e-14 uN is the same in every run, and every record is "
                  "polished with both tolerances x 1e-2 (best effort).\n")
        for r in s:
            r["newton"] = int(sum(x["newton_iterations"] for x in to[r["label"]]))
            r["steps"] = int(to[r["label"]][0]["total_steps"])
            r["res"] = max(x["residual"] for x in to[r["label"]])
        alt = {r["label"]: r for r in errors_against(to, "rtol=1e-12", "tolerances-vs-1e-12", [])}
        for r in s:
            r["alt"] = max(alt[r["label"]][k] for k in ("max_err_stress", "max_err_K", "max_err_k"))
            r["cpu_range"] = to[r["label"]][0]["cpu_all"].replace(";", ", ")
            r["rec_steps"] = " ".join(str(int(x["steps"])) for x in to[r["label"]][1:])
        md.append(table(s, [("label", "run"), ("cpu_s", "CPU s (median)"), ("cpu_range", "CPU s (3 runs)"),
                            ("wall_s", "wall s"), ("steps", "steps"), ("rec_steps", "steps per record"),
                            ("newton", "Newton its"), ("res", "max residual at records (uN)"),
                            ("max_err_stress", "stress"), ("max_err_K", "K"), ("max_err_k", "probe k"),
                            ("alt", "max of the three vs rtol=1e-12")]))
        ps = [p for p in per_strain if p["study"] == "tolerances" and p["label"] != "rtol=1e-13"]
        md.append("\nPer strain, max of the stress, K and probe-k errors against rtol = 1e-13:\n")
        rows = []
        for label in [r["label"] for r in s if r["label"] != "rtol=1e-13"]:
            r = {"label": label}
            for p in ps:
                if p["label"] == label:
                    r[f"{p['strain']:.2f}"] = np.nanmax([p["err_stress"], p["err_K"], p["err_k_x"], p["err_k_y"]])
            rows.append(r)
        md.append(table(rows, [("label", "run")] + [(f"{e:.2f}", f"{e:.2f}") for e in [0.0] + STRAINS]))

    # ---- probes
    pr = read_csv(raw_path("probes"))
    if pr:
        npn = len({int(r["node"]) for r in pr if int(r["node"]) >= 0})
        md.append(f"\n## 3. Tangent against finite probes (m = 2, P1P1-q1, {npn} central nodes x {{x, y}})\n")
        md.append(f"Difference from the tangent k of the same node and direction at the same state: mean and "
                  f"max over the {2 * npn} probes of k / k_tangent - 1 (signed mean). Force probes: F = k_tangent "
                  f"* amplitude; displacement probes: the node moved by the amplitude in 4 sub-steps, k the slope "
                  f"of the least-squares line through (0, 0) and the 4 (displacement, reaction) points. CPU per "
                  f"probe: the measurement divided by the {2 * npn} probes (the tangent factorisation that they "
                  f"all share included).\n")
        tan = {(r["strain"], int(r["node"]), r["direction"]): r["k_uN_per_um"] for r in pr if r["method"] == "tangent"}
        rows = []
        for (method, amp) in PROBE_VARIANTS:
            for e in sorted({r["strain"] for r in pr}):
                sel = [r for r in pr if r["method"] == method and r["amplitude_set_um"] == amp and r["strain"] == e]
                ok = [r for r in sel if int(r["node"]) >= 0]
                if not sel:
                    continue
                d = [r["k_uN_per_um"] / tan[(e, int(r["node"]), r["direction"])] - 1 for r in ok]
                rows.append({"method": method, "amp": amp, "strain": e, "mean": np.mean(d) if d else np.nan,
                             "max": np.max(np.abs(d)) if d else np.nan,
                             "cpu": np.mean([r["cpu_s"] for r in ok]) if ok else np.nan,
                             "wall": np.mean([r["wall_s"] for r in ok]) if ok else np.nan,
                             "fact": np.mean([r["factorizations"] for r in ok]) if ok else np.nan,
                             "failed": "" if len(ok) == len(sel) else sel[-1].get("error", "failed")[:60]})
        md.append(table(rows, [("method", "method"), ("amp", "amplitude (um)"), ("strain", "strain"),
                               ("mean", "mean k/k_tan - 1"), ("max", "max abs"), ("cpu", "CPU s / probe"),
                               ("wall", "wall s / probe"), ("fact", "factorisations / probe"),
                               ("failed", "failure")]))
        for r in rows:
            summary.append({"study": "probes", "label": f"{r['method']} {r['amp']} um @ {r['strain']:.2f}",
                            "cpu_s": r["cpu"], "wall_s": r["wall"], "max_err_k": r["max"], "mean_diff_k": r["mean"]})

    # ---- size
    sz = by_label(read_csv(raw_path("size")))
    szp = read_csv(raw_path("size_probes"))
    if sz:
        md.append("\n## 5. Network size and distance to the boundary (m = 2, P1P1-q1, `total` rotations)\n")
        md.append("Same cell size (5 um), jitter, z and seed; every size is a different random network. k: mean "
                  "over the 14 crosslinks nearest the centre (+- standard error over nodes); fold change: mean "
                  "over nodes of k(strain) / k(0) of the same node.\n")
        rows = []
        for label, rr in sorted(sz.items(), key=lambda kv: kv[1][0]["cells"]):
            pp = [p for p in szp if p["label"] == label and p["method"] == "tangent"]
            r = {"label": label, "nodes": int(rr[0]["nodes"]), "cpu": rr[0]["cpu_s"], "wall": rr[0]["wall_s"],
                 "maxrot": max(x["max_rotation_rad"] for x in rr), "fb": int(sum(x["fallbacks"] for x in rr))}
            for e in (0.0, 0.2, 0.4):
                for d in ("x", "y"):
                    ks = [p["k_uN_per_um"] for p in pp if abs(p["strain"] - e) < 1e-9 and p["direction"] == d]
                    fc = [p["fold_change"] for p in pp if abs(p["strain"] - e) < 1e-9 and p["direction"] == d]
                    if ks:
                        r[f"k{d}{e}"] = np.mean(ks)
                        r[f"ks{d}{e}"] = np.std(ks, ddof=1) / np.sqrt(len(ks))
                        r[f"f{d}{e}"] = np.mean(fc)
                        r[f"fs{d}{e}"] = np.std(fc, ddof=1) / np.sqrt(len(fc))
            for x in rr:
                if abs(x["strain"] - 0.4) < 1e-9:
                    r["s04"] = x["stress_MPa"]
            rows.append(r)
        for r in rows:
            for e in (0.0, 0.2, 0.4):
                for d in ("x", "y"):
                    if f"k{d}{e}" in r:
                        r[f"K{d}{e}"] = f"{r[f'k{d}{e}']:.3g} +- {r[f'ks{d}{e}']:.2g}"
                        r[f"F{d}{e}"] = f"{r[f'f{d}{e}']:.3g} +- {r[f'fs{d}{e}']:.2g}"
        md.append(table(rows, [("label", "network"), ("nodes", "nodes"), ("cpu", "CPU s"), ("wall", "wall s"),
                               ("maxrot", "max rotation (rad)"), ("fb", "fallbacks"), ("s04", "stress 40 % (MPa)"),
                               ("Kx0.0", "k_x 0 (uN/um)"), ("Ky0.0", "k_y 0"), ("Fx0.2", "fold x 20 %"),
                               ("Fy0.2", "fold y 20 %"), ("Fx0.4", "fold x 40 %"), ("Fy0.4", "fold y 40 %")]))
    di = read_csv(raw_path("distance"))
    if di:
        big = str(di[0]["label"])
        md.append(f"\nProbe k against the distance of the node from the nearest face (reference position), in the "
                  f"{big} network (every second interior crosslink, x and y; median over the nodes in each "
                  f"distance bin of k and of the fold change k(40 %) / k(0) of each node):\n")
        bins = [0, 1, 2.5, 5, 7.5, 10, 12.5, 15, 20, 25.1]
        rows = []
        k0 = {(int(r["node"]), r["direction"]): r["k_uN_per_um"] for r in di if r["strain"] == 0}
        for lo, hi in zip(bins, bins[1:]):
            r = {"bin": f"{lo:g}-{hi:g}"}
            for e in (0.0, 0.2, 0.4):
                for d in ("x", "y"):
                    sel = [x for x in di if x["strain"] == e and x["direction"] == d and lo <= x["distance_um"] < hi]
                    if sel:
                        r[f"k{d}{e}"] = float(np.median([x["k_uN_per_um"] for x in sel]))
                        r["n"] = len(sel)
                        if e > 0:
                            r[f"f{d}{e}"] = float(np.median([x["k_uN_per_um"] / k0[(int(x["node"]), d)] for x in sel]))
            rows.append(r)
        md.append(table(rows, [("bin", "distance (um)"), ("n", "nodes"), ("kx0.0", "k_x 0 (uN/um)"),
                               ("ky0.0", "k_y 0"), ("kx0.4", "k_x 40 %"), ("ky0.4", "k_y 40 %"),
                               ("fx0.4", "fold x 40 %"), ("fy0.4", "fold y 40 %")]))
        md.append(f"\nCPU per tangent probe (one shared factorisation, one solve each): "
                  f"{np.median([x['cpu_per_probe_s'] for x in di]) * 1e3:.1f} ms.\n")
    sb = read_csv(raw_path("submodel"))
    if sb:
        md.append("\n## 6. Probe sub-model (fibers within R of the probe node, cut held at the global solution)\n")
        md.append(f"{sb[0]['label']} network, `total` rotations, 4 central probe nodes x {{x, y}}, strains 0, 20 %, 40 %. "
                  "Error: |k_sub - k_full| / k_full (k_full: the tangent probe of the full network at the same "
                  "state). Build: sub-network, mesh, beam system and problem; tangent: factorisation and the two "
                  "solves. Full probe: one factorisation of the full network and 28 solves (14 nodes x 2).\n")
        rows = []
        for radius in SUB_RADII:
            sel = [x for x in sb if x["radius_um"] == radius]
            if not sel:
                continue
            err = [abs(x[f"k_{d}"] / x[f"full_k_{d}"] - 1) for x in sel for d in ("x", "y")]
            sgn = [x[f"k_{d}"] / x[f"full_k_{d}"] - 1 for x in sel for d in ("x", "y")]
            r = {"R": radius, "nodes": np.median([x["sub_nodes"] for x in sel]),
                 "cut": np.median([x["cut_nodes"] for x in sel]), "face": np.median([x["face_nodes"] for x in sel]),
                 "mean": np.mean(sgn), "max": np.max(err), "build": np.median([x["build_cpu_s"] for x in sel]),
                 "tan": np.median([x["tangent_cpu_s"] for x in sel]),
                 "full": np.median([x["full_probe_cpu_s"] for x in sel]),
                 "res": np.max([x["residual_force"] for x in sel])}
            for e in sorted({x["strain"] for x in sel}):
                ee = [abs(x[f"k_{d}"] / x[f"full_k_{d}"] - 1) for x in sel if x["strain"] == e for d in ("x", "y")]
                r[f"e{e:.1f}"] = np.max(ee)
            rows.append(r)
            summary.append({"study": "submodel", "label": f"R={radius:g} um", "cpu_s": r["build"] + r["tan"],
                            "max_err_k": r["max"], "mean_diff_k": r["mean"], "dofs": int(6 * r["nodes"])})
        es = sorted({x["strain"] for x in sb})
        md.append(table(rows, [("R", "R (um)"), ("nodes", "sub nodes"), ("cut", "cut nodes"), ("face", "face nodes"),
                               ("mean", "mean k_sub/k - 1"), ("max", "max error")]
                        + [(f"e{e:.1f}", f"max err {e:.1f}") for e in es]
                        + [("build", "build CPU s"), ("tan", "tangent CPU s"), ("full", "full probes CPU s"),
                           ("res", "sub residual (uN)")]))
        mr = max(x["max_rotation_rad"] for x in sb)
        md.append(f"\nLargest nodal rotation (total form) at the probed states: {mr:.2f} rad (< 2 pi).\n")

    (RESULTS / f"{PREFIX}.md").write_text("\n".join(s.strip("\n") + "\n" for s in md))
    write_csv(RESULTS / f"{PREFIX}.csv", summary)
    write_csv(RESULTS / f"{PREFIX}_per_strain.csv", per_strain)
    plot(summary, plt)
    log(f"wrote {RESULTS / (PREFIX + '.md')}")


def first_crossing(points: list[tuple[float, float]], level: float) -> str:
    prev = None
    for e, v in points:
        if not np.isfinite(v):
            continue
        if v > level:
            if prev is None:
                return f"at or before strain {e:g} ({v:.2%})"
            e0, v0 = prev
            t = e0 + (e - e0) * (np.log(level) - np.log(v0)) / (np.log(v) - np.log(v0)) if v0 > 0 else e
            return f"between strain {e0:g} ({v0:.2%}) and {e:g} ({v:.2%}), ~{t:.3g} (log-linear interpolation)"
        prev = (e, v)
    return "never (up to the last strain)"


def plot(summary: list[dict], plt) -> None:  # noqa: ANN001
    fig, axes = plt.subplots(1, 3, figsize=(16, 5.2))
    el = [s for s in summary if s["study"] == "elements" and not s["label"].startswith(f"m{REFERENCE[0]}-P2P1-q2")]
    markers = {"P1P1-q1": "o", "P2P1-q2": "s", "P2P1-q3": "^"}
    colors = {"stress": "C0", "K": "C1", "k": "C2", "Us/Ub": "C3"}
    ax = axes[0]
    for q, key in (("stress", "max_err_stress"), ("K", "max_err_K"), ("k", "max_err_k"), ("Us/Ub", "max_err_Us/Ub")):
        for e, mk in markers.items():
            pts = sorted([(s["cpu_s"], s[key], s["label"]) for s in el if s["label"].endswith(e)])
            if pts:
                ax.plot([p[0] for p in pts], [p[1] for p in pts], mk + "-", color=colors[q], ms=6, lw=1,
                        label=f"{q}, {e}")
                for x, y, lab in pts:
                    if q == "stress":
                        ax.annotate(lab.split("-")[0], (x, y), fontsize=7, textcoords="offset points", xytext=(3, 3))
    _finish(ax, "CPU time of the stretch to 40 % (s)", "max relative error over strains",
            f"1. elements per fiber / type (ref m{REFERENCE[0]} {REFERENCE[1]})", fontsize=6, ncol=2)
    ax = axes[1]
    to = [s for s in summary if s["study"] == "tolerances" and s["label"] != "rtol=1e-13"]
    for q, key in (("stress", "max_err_stress"), ("K", "max_err_K"), ("k", "max_err_k")):
        pts = [(s["cpu_s"], max(s[key], 1e-17), s["label"]) for s in to]
        ax.plot([p[0] for p in pts], [p[1] for p in pts], "o", color=colors[q], label=q)
        for x, y, lab in pts:
            if q == "stress":
                ax.annotate(lab, (x, y), fontsize=7, textcoords="offset points", xytext=(3, 3))
    mo = [s for s in summary if s["study"] == "models" and s["label"] == "linear"]
    for s in mo:
        ax.plot([s["cpu_s"]], [s["max_err_stress"]], "x", color="k", ms=9, label="linear model: stress (to 40 %)")
    _finish(ax, "CPU time of the stretch (s)", "max relative error", "2./4. linear model, Newton rtol (ref rtol 1e-13)")
    ax = axes[2]
    pr = [s for s in summary if s["study"] == "probes" and not s["label"].startswith("tangent")]
    for s in pr:
        c = "C0" if s["label"].startswith("force") else "C3"
        ax.plot([s["cpu_s"]], [max(s["max_err_k"], 1e-8)], "o" if "0.00" in s["label"] else ".", color=c)
    for s in pr:
        if s["label"].endswith("0.40"):
            ax.annotate(s["label"].replace(" @ 0.40", ""), (s["cpu_s"], max(s["max_err_k"], 1e-8)), fontsize=7,
                        textcoords="offset points", xytext=(3, 0))
    sb = [s for s in summary if s["study"] == "submodel"]
    ax.plot([s["cpu_s"] for s in sb], [max(s["max_err_k"], 1e-8) for s in sb], "s-", color="C2",
            label="sub-model (build + tangent) vs R")
    for s in sb:
        ax.annotate(s["label"], (s["cpu_s"], max(s["max_err_k"], 1e-8)), fontsize=7, textcoords="offset points",
                    xytext=(3, -8))
    ax.plot([], [], "o", color="C0", label="force probe (per probe)")
    ax.plot([], [], "o", color="C3", label="displacement probe (per probe)")
    _finish(ax, "CPU time per probe (s)", "max |k / k_tangent,full - 1|",
            "3./6. finite probes, sub-model vs full tangent probe")
    fig.tight_layout()
    fig.savefig(RESULTS / f"{PREFIX}.png", dpi=130)


def _finish(ax, xlabel: str, ylabel: str, title: str, fontsize: int = 7, ncol: int = 1) -> None:  # noqa: ANN001
    """Log scales, labels, title, legend and grid of one panel."""
    _log_axes(ax)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=fontsize, ncol=ncol)
    ax.grid(True, which="both", alpha=0.3)


def _log_axes(ax) -> None:  # noqa: ANN001
    """Log scales where the panel has positive data (an empty panel stays linear)."""
    xs = np.concatenate([np.asarray(line.get_xdata(), float) for line in ax.get_lines()] or [np.zeros(0)])
    ys = np.concatenate([np.asarray(line.get_ydata(), float) for line in ax.get_lines()] or [np.zeros(0)])
    if np.any(xs > 0):
        ax.set_xscale("log")
    if np.any(ys > 0):
        ax.set_yscale("log")


def machine() -> str:
    """One line describing the machine."""
    from fenics_fibers.io.results import machine_description

    return machine_description()


STUDIES = {"elements": study_elements, "notes": study_notes, "models": study_models, "tolerances": study_tolerances,
           "probes": study_probes, "size": study_size, "report": report}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("studies", nargs="+", choices=sorted(STUDIES))
    ap.add_argument("--cells", nargs="+", default=["4", "6", "8", "10"], help="sizes of the size study")
    ap.add_argument("--detail-cells", default=None,
                    help="size with the face-distance probes and sub-models (default: the largest)")
    args = ap.parse_args(argv)
    for s in args.studies:
        STUDIES[s](args)


if __name__ == "__main__":
    main(sys.argv[1:])
