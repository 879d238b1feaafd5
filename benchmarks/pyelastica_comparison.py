"""fenics-fibers against PyElastica on the elastica k = 3, at matched tip error (issue 5, benchmark 4).

The same physical problem in both codes: a straight cantilever of length L = 10 um and radius
r = L / 100 (targets 1e-2 and 1e-3; also L / r = 300, target 1e-2 only; ``--slenderness`` picks one), E = 10 MPa,
nu = 0.3 (G = E / (2 (1 + nu)) given to PyElastica explicitly), clamped at s = 0, under a dead
transverse tip force P = k EI / L^2 with k = 3 (reference tip deflection w / L = 0.60325,
beam-benchmarks.md table 3). Units: um, uN, MPa.

* fenics-fibers: static solve of the Reissner beam with the continuation engine
  (:func:`fenics_fibers.verification.beams.converged_continuation`: load 0 -> k in adaptive steps, polish, stability check),
  P1P1 with reduced integration (``Discretisation(1, 1, 1)``) and P2P1 (``Discretisation(2, 1, 2)``),
  N elements on the oblique axis of :mod:`fenics_fibers.verification.beams`.
* PyElastica (``pip install pyelastica``; a benchmark-only dependency, not in pyproject.toml):
  a ``CosseratRod.straight_rod`` of n elements, ``OneEndFixedBC`` (node 0 and the director of
  element 0), ``EndpointForces`` at the last node (applied in the first step), uniform
  ``AnalyticalLinearDamper`` (gamma = 2 omega_1, critical for the first linear bending mode),
  time-marched with ``PositionVerlet`` until the tip deflection changes by less than ``tol`` L per
  T_1 / 20 and the largest nodal speed is below ``tol`` omega_1 L. Time step: the docs' heuristic
  dt = 0.01 dx (the density is chosen so that sqrt(E / rho) is that of E = 1 MPa, rho = 1000 kg/m^3,
  the regime the heuristic is stated for; the static state does not depend on the mass), capped at
  half the stability limit of the shear-rotation mode, dt <= 1 / omega_sr, which binds only for
  dx > ~2.5 r. Two clamp placements: ``standard`` (the rod starts at the clamp, as in PyElastica's
  examples) and ``centred`` (the rod starts half an element behind the clamp, so that the clamped
  element's centre, where PyElastica's directors live, is at s = 0; the flexible part is [0, L]).

Tip errors are relative errors of w / L against a shooting solution of each code's own continuum
model (extensible, shearable Reissner beam; shear coefficient 6 (1 + nu) / (7 + 6 nu) for
fenics-fibers, 27/28 for PyElastica), and against the 5-digit table. For each target each code is
refined along a fixed sequence of element counts until its error is below the target; the time of
that run (build + solve, median of ``--repeats`` runs; JIT compilation before timing) is the time
to reach the target. PyElastica is first swept with a tight stopping tolerance (to know the error of
the static state of each n), then the selected n is re-run with ``tol`` = 0.02 x target and timed.

Writes ``benchmarks/results/pyelastica.csv`` and ``pyelastica.md``. Run:
``.venv/bin/python benchmarks/pyelastica_comparison.py`` (``--quick``: 1e-2 only, L/r = 100).
A PyElastica run's time grows ~n^2 (steps ~n, cost per step ~n): at L/r = 100 the standard
clamp's sweep to n = 512 took 42 min on a loaded machine (2026-12-17); to 2048, the end of the
sequence, it would take about ten hours more (extrapolated). ``--max-elements`` caps it.
``--cache FILE`` appends every PyElastica run to FILE as it finishes and reads FILE on a restart,
so an interrupted run resumes. ``--save-raw FILE`` keeps the raw results; ``--render FILE``
rewrites the outputs from them.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
import platform
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from fenics_fibers.verification import beams as _beams, cases as _cases

HERE = Path(__file__).resolve().parent
#: beam build, continuation and references of the verification cases
V = SimpleNamespace(**{k: getattr(m, k) for m in (_beams, _cases) for k in dir(m) if not k.startswith("__")})

__all__ = ["fe_solve", "pe_solve", "reference", "run", "render_markdown", "render_csv", "main"]

K = 3.0
LENGTH = V.LENGTH  # um
E, NU = 10.0, 0.3  # MPa
G = E / (2 * (1 + NU))
RHO = E / 1000.0  # arbitrary mass unit: sqrt(E/rho) = 31.6 um per time unit (see the docstring)
ALPHA_PE = 27.0 / 28.0  # PyElastica's shear coefficient (rod/factory_function.py)
TABLE_W = V.ELASTICA_TABLE[3][0]
FE_DISCS = {"P1P1-q1": (1, 1, 1), "P2P1-q2": (2, 1, 2)}
FE_SEQ = (2, 3, 4, 6, 8, 11, 16, 23, 32, 45, 64)
PE_SEQ = (4, 6, 8, 11, 16, 23, 32, 45, 64, 90, 128, 181, 256, 362, 512, 724, 1024, 1448, 2048)
PE_VARIANTS = ("standard", "centred")
SWEEP_TOL = 1e-6  # PyElastica stopping tolerance of the accuracy sweep
TIMED_TOL_FRACTION = 0.02  # stopping tolerance of the timed runs, as a fraction of the target


@dataclass(frozen=True)
class PESection(V.Section):
    """PyElastica's section: shear coefficient 27/28 instead of 6 (1 + nu) / (7 + 6 nu)."""

    @property
    def ks(self) -> float:
        return ALPHA_PE


def reference(r: float, code: str) -> float:
    """Tip deflection w/L of the extensible, shearable model of ``code`` by shooting.

    Args:
        r: Radius in um.
        code: ``fenics-fibers`` or ``PyElastica`` (selects the shear coefficient).

    Returns:
        w / L at k = 3.
    """
    sec = V.Section(r, E, NU) if code == "fenics-fibers" else PESection(r, E, NU)
    return float(V.elastica_reference(K, sec)[0])


# ----------------------------------------------------------------------- fenics-fibers
def fe_solve(N: int, disc: str, r: float) -> dict:
    """Static elastica k = 3 with the continuation engine (build + solve).

    Args:
        N: Number of elements.
        disc: Key of :data:`FE_DISCS`.
        r: Radius in um.

    Returns:
        ``w`` (tip deflection / L), ``steps`` (continuation steps), ``newton`` (Newton iterations).
    """
    from fenics_fibers.physics.beam import Discretisation
    from fenics_fibers.problem import Constraint, NodalLoad, StaticProblem

    sec = V.Section(r, E, NU)
    P1 = sec.EI / LENGTH**2
    net, system = V.build(N, r, Discretisation(*FE_DISCS[disc]))
    problem = StaticProblem(system, [Constraint("root", range(6))],
                            [NodalLoad("tip", force=lambda lam: lam * P1 * V.NORMAL)])
    out: dict = {}

    def rec(lam: float) -> None:
        tip = system.nodal_values(net.groups["tip"])[0]
        out["w"] = float(tip[:3] @ V.NORMAL / LENGTH)

    cont = V.converged_continuation(problem, [K], rec, initial_step=0.5)
    return {"w": out["w"], "steps": cont.counters["steps"], "newton": cont.counters["newton_iterations"]}


# -------------------------------------------------------------------------- PyElastica
def _pe_constants(r: float) -> dict:
    A, I = math.pi * r**2, math.pi * r**4 / 4
    w1 = 1.8751040687**2 * math.sqrt(E * I / (RHO * A * LENGTH**4))  # first bending mode
    w_sr = math.sqrt(ALPHA_PE * G * A / (RHO * I))  # shear-rotation mode of one element
    return {"A": A, "I": I, "P": K * E * I / LENGTH**2, "w1": w1, "T1": 2 * math.pi / w1, "w_sr": w_sr}


def pe_solve(n: int, r: float, variant: str = "standard", dt_factor: float = 0.01, gamma_factor: float = 2.0,
             tol: float = 1e-6, max_periods: float = 60.0) -> dict:
    """PyElastica cantilever, damped and time-marched to its static state (build + solve).

    Args:
        n: Number of elements (``centred``: including the half element behind the clamp).
        r: Radius in um.
        variant: ``standard`` (rod starts at the clamp) or ``centred`` (clamped element centred on s = 0).
        dt_factor: dt = dt_factor * dx (time units per um), capped at 1 / omega_sr.
        gamma_factor: Damping constant (1/time) in units of omega_1.
        tol: Stop when |delta w| / L per T1/20 and max |v| / (omega_1 L) are both below it.
        max_periods: Give up after this many periods T1 of the first bending mode.

    Returns:
        ``w`` (tip deflection / L), ``steps``, ``dt``, ``converged``, ``stable``.
    """
    import elastica as ea

    class Cantilever(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping):
        pass

    c = _pe_constants(r)
    if variant == "standard":
        length, x0 = LENGTH, 0.0
    elif variant == "centred":
        length = LENGTH / (1 - 0.5 / n)
        x0 = -0.5 * length / n
    else:
        raise ValueError(f"unknown variant {variant!r}")
    sim = Cantilever()
    rod = ea.CosseratRod.straight_rod(n, np.array([x0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]),
                                      np.array([0.0, 0.0, 1.0]), length, r, RHO, youngs_modulus=E,
                                      shear_modulus=G)
    sim.append(rod)
    dx = length / n
    dt = min(dt_factor * dx, 1.0 / c["w_sr"])
    sim.dampen(rod).using(ea.AnalyticalLinearDamper, uniform_damping_constant=gamma_factor * c["w1"], time_step=dt)
    sim.constrain(rod).using(ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,))
    sim.add_forcing_to(rod).using(ea.EndpointForces, np.zeros(3), np.array([0.0, c["P"], 0.0]), ramp_up_time=dt)
    sim.finalize()
    stepper = ea.PositionVerlet()
    every = max(1, int(round(c["T1"] / 20 / dt)))
    max_steps = int(max_periods * c["T1"] / dt)
    t = np.float64(0.0)
    steps, prev, w = 0, None, float("nan")
    converged, stable = False, True
    vscale = c["w1"] * LENGTH
    while steps < max_steps:
        for _ in range(every):
            t = stepper.step(sim, t, dt)
        steps += every
        w = float(rod.position_collection[1, -1]) / LENGTH
        if not math.isfinite(w) or abs(w) > 2.0:
            stable = False
            break
        vmax = float(np.abs(rod.velocity_collection).max()) / vscale
        if prev is not None and abs(w - prev) < tol and vmax < tol:
            converged = True
            break
        prev = w
    return {"w": w, "steps": steps, "dt": dt, "converged": converged, "stable": stable}


def _pe_warmup() -> None:
    """Compile PyElastica's numba kernels (not timed)."""
    pe_solve(8, LENGTH / 100, tol=1.0, max_periods=0.2)


# ------------------------------------------------------------------------------ driver
def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def _timed(fn, repeats: int):  # noqa: ANN001, ANN202
    """Wall and CPU (process) times of ``repeats`` calls; returns (last result, (wall, cpu))."""
    times, cpu, out = [], [], None
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return out, (times, cpu)


#: PyElastica runs already done (``--cache FILE``, one JSON line per run): an interrupted run
#: resumes from them instead of re-running hours of explicit time stepping
_CACHE: dict[str, dict] = {}
_CACHE_FILE: list[Path] = []
_CACHE_USE = {"read": 0, "run": 0}  # PyElastica runs of this invocation: from the cache, measured now


def _load_cache(path: Path) -> None:
    """Read the runs of an earlier, interrupted invocation; later runs are appended to ``path``."""
    _CACHE_FILE[:] = [path]
    if path.exists():
        for line in path.read_text().splitlines():
            if line.strip():
                entry = json.loads(line)
                _CACHE[entry["key"]] = entry


def _pe_timed(repeats: int, n: int, r: float, variant: str = "standard", **kw):  # noqa: ANN003, ANN202
    """:func:`_timed` of :func:`pe_solve` through the cache (same arguments, same repeats: same run)."""
    key = json.dumps({"n": n, "r": r, "variant": variant, "repeats": repeats, **kw}, sort_keys=True)
    if key in _CACHE:
        entry = _CACHE[key]
        _CACHE_USE["read"] += 1
        return entry["out"], (entry["wall"], entry["cpu"])
    _CACHE_USE["run"] += 1
    out, (wall, cpu) = _timed(lambda: pe_solve(n, r, variant, **kw), repeats)
    out = {k: (v.item() if hasattr(v, "item") else v) for k, v in out.items()}
    _CACHE[key] = entry = {"key": key, "out": out, "wall": wall, "cpu": cpu}
    if _CACHE_FILE:
        with _CACHE_FILE[0].open("a") as f:
            f.write(json.dumps(entry) + "\n")
    return out, (wall, cpu)


def _row(**kw) -> dict:  # noqa: ANN003
    kw["times"], kw["cpu_times"] = kw["times"]
    kw["time"] = float(statistics.median(kw["times"]))
    kw["cpu"] = float(statistics.median(kw["cpu_times"]))
    return kw


def _fe_rows(r: float, Lr: int, targets, repeats: int, log) -> list[dict]:  # noqa: ANN001
    ref = reference(r, "fenics-fibers")
    rows = []
    for disc in FE_DISCS:
        fe_solve(4, disc, r)  # JIT compilation of the forms (not timed)
        for N in FE_SEQ:
            out, times = _timed(lambda N=N: fe_solve(N, disc, r), repeats)
            err = abs(out["w"] - ref) / ref
            rows.append(_row(code="fenics-fibers", variant=disc, Lr=Lr, stage="sweep", elements=N, w=out["w"],
                             err_model=err, err_table=abs(out["w"] - TABLE_W) / TABLE_W, times=times,
                             steps=out["steps"], newton=out["newton"], converged=True))
            log(f"  fenics-fibers {disc} L/r={Lr} N={N:3d} err={err:.2e} time={rows[-1]['time']:.3f}s "
                f"({out['steps']} steps, {out['newton']} Newton its)")
            if err < min(targets):
                break
    return rows


def _pe_sweep(r: float, Lr: int, variant: str, stop_below: float, seq, log) -> list[dict]:  # noqa: ANN001
    ref = reference(r, "PyElastica")
    rows = []
    for n in seq:
        out, times = _pe_timed(1, n, r, variant, tol=SWEEP_TOL)
        err = abs(out["w"] - ref) / ref
        rows.append(_row(code="PyElastica", variant=variant, Lr=Lr, stage="sweep", elements=n, w=out["w"],
                         err_model=err, err_table=abs(out["w"] - TABLE_W) / TABLE_W, times=times,
                         steps=out["steps"], dt=out["dt"], dt_factor=0.01, gamma_factor=2.0, tol=SWEEP_TOL,
                         converged=out["converged"], stable=out["stable"]))
        log(f"  PyElastica {variant} L/r={Lr} n={n:4d} err={err:.2e} steps={out['steps']} "
            f"time={times[0][0]:.1f}s converged={out['converged']} stable={out['stable']}")
        if out["converged"] and err < stop_below:
            break
    return rows


def _pe_matched(r: float, Lr: int, variant: str, target: float, sweep: list[dict], dt_factors, repeats: int,
                seq, log) -> list[dict]:  # noqa: ANN001
    """Time the coarsest n whose static state meets ``target`` (next n if the timed run misses it)."""
    ref = reference(r, "PyElastica")
    ok = [s["elements"] for s in sweep if s["converged"] and s["err_model"] < target]
    if not ok:
        log(f"  PyElastica {variant} L/r={Lr}: no n in the sweep reaches {target:g}")
        return []
    tol = TIMED_TOL_FRACTION * target
    rows = []
    for dtf in dt_factors:
        for n in seq[seq.index(ok[0]):]:
            if dtf != dt_factors[0] and min(dtf * LENGTH / n, 1 / _pe_constants(r)["w_sr"]) == \
                    min(dt_factors[0] * LENGTH / n, 1 / _pe_constants(r)["w_sr"]):
                break  # the stability cap binds: same dt as the first factor
            out, times = _pe_timed(repeats, n, r, variant, dt_factor=dtf, tol=tol)
            err = abs(out["w"] - ref) / ref
            rows.append(_row(code="PyElastica", variant=variant, Lr=Lr, stage="matched", target=target, elements=n,
                             w=out["w"], err_model=err, err_table=abs(out["w"] - TABLE_W) / TABLE_W, times=times,
                             steps=out["steps"], dt=out["dt"], dt_factor=dtf, gamma_factor=2.0, tol=tol,
                             converged=out["converged"], stable=out["stable"]))
            log(f"  PyElastica {variant} L/r={Lr} target={target:g} dt={dtf}dx n={n} err={err:.2e} "
                f"steps={out['steps']} time={rows[-1]['time']:.1f}s {['%.1f' % t for t in times[0]]}")
            if out["converged"] and err < target:
                break
    return rows


def _fe_matched(fe_rows: list[dict], r: float, Lr: int, target: float, repeats: int, log) -> list[dict]:  # noqa: ANN001
    """Re-time the coarsest N of each fenics-fibers sweep below ``target`` (next to the PyElastica runs)."""
    ref = reference(r, "fenics-fibers")
    rows = []
    for disc in FE_DISCS:
        hit = [x for x in fe_rows if x["variant"] == disc and x["Lr"] == Lr and x["err_model"] < target]
        if not hit:
            continue
        N = hit[0]["elements"]
        out, times = _timed(lambda N=N, disc=disc: fe_solve(N, disc, r), repeats)
        rows.append(_row(code="fenics-fibers", variant=disc, Lr=Lr, stage="matched", target=target, elements=N,
                         w=out["w"], err_model=abs(out["w"] - ref) / ref,
                         err_table=abs(out["w"] - TABLE_W) / TABLE_W, times=times, steps=out["steps"],
                         newton=out["newton"], converged=True))
        log(f"  fenics-fibers {disc} L/r={Lr} target={target:g} N={N} time={rows[-1]['time']:.3f}s")
    return rows


def _damping_scan(r: float, Lr: int, n: int, tol: float, log) -> list[dict]:  # noqa: ANN001
    ref = reference(r, "PyElastica")
    rows = []
    for gf in (0.5, 1.0, 2.0, 4.0):
        out, times = _pe_timed(1, n, r, "standard", gamma_factor=gf, tol=tol)
        rows.append(_row(code="PyElastica", variant="standard", Lr=Lr, stage="damping", elements=n, w=out["w"],
                         err_model=abs(out["w"] - ref) / ref, err_table=abs(out["w"] - TABLE_W) / TABLE_W,
                         times=times, steps=out["steps"], dt=out["dt"], dt_factor=0.01, gamma_factor=gf, tol=tol,
                         converged=out["converged"], stable=out["stable"]))
        log(f"  damping gamma={gf} omega1: steps={out['steps']} time={times[0][0]:.1f}s")
    return rows


def _meta() -> dict:
    import importlib.metadata as md

    vers = {}
    for p in ("fenics-fibers", "dolfinx-solver-real", "numpy", "scipy", "pyelastica", "numba", "llvmlite"):
        try:
            vers[p] = md.version(p)
        except md.PackageNotFoundError:
            vers[p] = "not installed"
    try:
        import fenics_fibers._mpi  # noqa: F401
        import dolfinx
        import petsc4py

        vers["dolfinx"] = dolfinx.__version__
        vers["petsc4py"] = petsc4py.__version__
    except ImportError:
        pass
    cpu = "unknown"
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next(line.split(":", 1)[1].strip() for line in fh if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {"python": platform.python_version(), "platform": platform.platform(), "cpu": cpu,
            "cores": os.cpu_count(), "versions": vers, "date": time.strftime("%Y-%m-%d %H:%M %Z")}


def run(cases, repeats: int = 3, dt_factors=(0.01, 0.02), damping_scan: bool = True, log=print,  # noqa: ANN001
        max_elements: int = PE_SEQ[-1]) -> dict:
    """Every measurement; ``cases`` is a list of (L/r, targets); PyElastica's refinement stops at
    ``max_elements``. Returns the raw results."""
    seq = tuple(n for n in PE_SEQ if n <= max_elements)
    raw = {"meta": _meta(), "params": {"k": K, "L": LENGTH, "E": E, "nu": NU, "G": G, "rho": RHO,
                                       "alpha_pe": ALPHA_PE, "sweep_tol": SWEEP_TOL,
                                       "timed_tol_fraction": TIMED_TOL_FRACTION, "repeats": repeats,
                                       "dt_factors": list(dt_factors), "pe_max_elements": seq[-1], "cases": [[lr, list(t)] for lr, t in cases]},
           "refs": {}, "rows": [], "load": {"start": _load()}}
    fe_all: list[dict] = []
    for Lr, targets in cases:
        r = LENGTH / Lr
        raw["refs"][str(Lr)] = {"fenics-fibers": reference(r, "fenics-fibers"), "PyElastica": reference(r, "PyElastica"),
                                "inextensible": float(V.elastica_reference(K)[0]), "table": TABLE_W}
        log(f"L/r = {Lr}: references {raw['refs'][str(Lr)]}")
        fe_all += _fe_rows(r, Lr, targets, repeats, log)
    raw["rows"] += fe_all
    raw["load"]["after fenics-fibers sweeps"] = _load()
    _pe_warmup()
    for Lr, targets in cases:
        r = LENGTH / Lr
        sweeps = {}
        for variant in PE_VARIANTS:
            sweeps[variant] = _pe_sweep(r, Lr, variant, min(targets), seq, log)
            raw["rows"] += sweeps[variant]
            raw["load"][f"after PyElastica sweep {variant} L/r={Lr}"] = _load()
        for target in targets:
            for variant in PE_VARIANTS:
                raw["rows"] += _pe_matched(r, Lr, variant, target, sweeps[variant], dt_factors, repeats, seq, log)
            raw["rows"] += _fe_matched(fe_all, r, Lr, target, repeats, log)
            raw["load"][f"after timed runs L/r={Lr} target={target:g}"] = _load()
    if damping_scan:
        Lr = cases[0][0]
        raw["rows"] += _damping_scan(LENGTH / Lr, Lr, 80, 1e-5, log)
    raw["load"]["end"] = _load()
    raw["cache"] = {"file": str(_CACHE_FILE[0]) if _CACHE_FILE else None, **_CACHE_USE}
    return raw


# ----------------------------------------------------------------------------- output
CSV_FIELDS = ["stage", "code", "variant", "Lr", "target", "elements", "w_over_L", "err_model", "err_table",
              "time_median_s", "times_s", "cpu_median_s", "cpu_times_s", "steps", "newton_iterations", "dt", "dt_factor", "gamma_factor", "tol",
              "converged", "stable"]


def render_csv(raw: dict) -> str:
    """All rows as CSV (one per run configuration)."""
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(CSV_FIELDS)
    for x in raw["rows"]:
        w.writerow([x["stage"], x["code"], x["variant"], x["Lr"], x.get("target", ""), x["elements"], repr(x["w"]),
                    f"{x['err_model']:.6e}", f"{x['err_table']:.6e}", f"{x['time']:.4f}",
                    ";".join(f"{t:.4f}" for t in x["times"]), f"{x['cpu']:.4f}",
                    ";".join(f"{t:.4f}" for t in x["cpu_times"]), x["steps"], x.get("newton", ""),
                    f"{x['dt']:.6e}" if "dt" in x else "", x.get("dt_factor", ""), x.get("gamma_factor", ""),
                    x.get("tol", ""), x.get("converged", ""), x.get("stable", "")])
    return buf.getvalue()


def _label(x: dict) -> str:
    if x["code"] == "fenics-fibers":
        return f"{x['variant']} (continuation)"
    return f"Cosserat rod, {x['variant']} clamp, dt = {x['dt_factor']:g} dx" + \
        (" (capped)" if x["dt"] < x["dt_factor"] * LENGTH / x["elements"] * 0.999 else "")


def _steps(x: dict) -> str:
    if x["code"] == "fenics-fibers":
        return f"{x['steps']} load steps, {x['newton']} Newton its"
    return f"{x['steps']:,} time steps ({1e6 * x['time'] / x['steps']:.0f} us/step)" + \
        ("" if x["converged"] else " (NOT converged)")


def _relax(x: dict, rows: list[dict], raw: dict) -> str:
    """|w(timed run) - w(static state of the sweep)| / w_ref for a PyElastica run."""
    if x["code"] != "PyElastica":
        return "-"
    st = [s for s in rows if s["stage"] == "sweep" and s["code"] == x["code"] and s["variant"] == x["variant"]
          and s["Lr"] == x["Lr"] and s["elements"] == x["elements"]]
    if not st:
        return "?"
    return f"{abs(x['w'] - st[0]['w']) / raw['refs'][str(x['Lr'])]['PyElastica']:.1e}"


def render_markdown(raw: dict) -> str:  # noqa: C901
    """The results page (tables, ratios, machine, versions, caveats)."""
    p, m, rows = raw["params"], raw["meta"], raw["rows"]
    L = []
    a = L.append
    a("# fenics-fibers vs PyElastica: elastica k = 3 at matched tip error")
    a("")
    a("Generated by `benchmarks/pyelastica_comparison.py` (issue 5, benchmark 4); raw rows in `pyelastica.csv`.")
    a("")
    a(f"Problem: cantilever L = {p['L']:g} um, solid circular section, E = {p['E']:g} MPa, nu = {p['nu']}, "
      f"clamped at s = 0, dead transverse tip force P = k EI/L^2, k = {p['k']:g}. Quantity: tip deflection w/L "
      f"(table: {TABLE_W}). Error: relative, against a shooting solution of each code's own continuum model "
      "(extensible, shearable; fenics-fibers shear coefficient 6(1+nu)/(7+6nu), PyElastica 27/28); the error "
      "against the 5-digit table is in the CSV.")
    a("")
    a("| L/r | reference w/L, fenics-fibers model | PyElastica model | inextensible | table |")
    a("|---|---|---|---|---|")
    for lr, ref in raw["refs"].items():
        a(f"| {lr} | {ref['fenics-fibers']:.7f} | {ref['PyElastica']:.7f} | {ref['inextensible']:.7f} | "
          f"{ref['table']} |")
    a("")
    # ---- matched error
    a("## Time to reach a tip error target")
    a("")
    a("Coarsest discretisation of a fixed refinement sequence whose tip error is below the target "
      f"(fenics-fibers N in {list(FE_SEQ)}, PyElastica n in "
      f"{[n for n in PE_SEQ if n <= p.get('pe_max_elements', PE_SEQ[-1])]}); wall time of that run "
      f"(build + solve, JIT before timing), median of {p['repeats']} runs. PyElastica runs stop at "
      f"tol = {p['timed_tol_fraction']:g} x target (see below).")
    a("")
    cases = p["cases"]
    for lr, targets in cases:
        for target in targets:
            sel = [x for x in rows if x["stage"] == "matched" and x["Lr"] == lr and x.get("target") == target]
            sel.sort(key=lambda x: x["code"] != "fenics-fibers")
            if not sel:
                continue
            a(f"### L/r = {lr}, target {target:g}")
            a("")
            a("| code | discretisation | elements | tip error (model) | of which relaxation | tip error (table) | "
              f"wall time (s) | wall, {p['repeats']} runs (s) | CPU time (s) | steps / iterations |")
            a("|---|---|---|---|---|---|---|---|---|---|")
            for x in sel:
                a(f"| {x['code']} | {_label(x)} | {x['elements']} | {x['err_model']:.2e} | {_relax(x, rows, raw)} | "
                  f"{x['err_table']:.2e} | "
                  f"**{x['time']:.3g}** | {', '.join(f'{t:.3g}' for t in x['times'])} | {x['cpu']:.3g} | "
                  f"{_steps(x)} |")
            a("")
            fes = {x["variant"]: x for x in sel if x["code"] == "fenics-fibers"}
            pes = [x for x in sel if x["code"] == "PyElastica" and x["converged"] and x["err_model"] < target]
            if fes and pes:
                a("Time ratio PyElastica / fenics-fibers at this target (wall-time medians; CPU-time ratio in "
                  "brackets):")
                a("")
                a("| PyElastica run | " + " | ".join(f"vs {d}" for d in fes) + " |")
                a("|---|" + "---|" * len(fes))
                for x in pes:
                    a(f"| {x['variant']} clamp, n = {x['elements']}, dt = {x['dt_factor']:g} dx | "
                      + " | ".join(f"**{x['time'] / f['time']:.0f}x** ({x['cpu'] / f['cpu']:.0f}x)"
                                   for f in fes.values()) + " |")
                a("")
            missing = [v for v in PE_VARIANTS if not any(x["variant"] == v for x in pes)]
            for v in missing:
                a(f"PyElastica ({v} clamp) did not reach {target:g} within n <= "
                  f"{p.get('pe_max_elements', PE_SEQ[-1])} in this run.")
                finest = [x for x in rows if x["stage"] == "sweep" and x["code"] == "PyElastica"
                          and x["variant"] == v and x["Lr"] == lr]
                if finest:
                    x = max(finest, key=lambda x: x["elements"])
                    a(f"Its finest sweep run, n = {x['elements']}, has a tip error of {x['err_model']:.2e} and took "
                      f"{x['time']:.3g} s ({x['steps']:,} time steps, stopping tolerance {x['tol']:g}).")
                a("")
    # ---- sweeps
    a("## Refinement sweeps")
    a("")
    a(f"fenics-fibers: median of {p['repeats']} runs per N. PyElastica: one run per n, stopping tolerance "
      f"{p['sweep_tol']:g} (so the error is that of the static state), dt = 0.01 dx (capped at 1/omega_sr), "
      "damping 2 omega_1. The sweep stops at the first element count below the smallest target.")
    a("")
    a("| code | discretisation | L/r | elements | w/L | tip error (model) | wall time (s) | steps / iterations |")
    a("|---|---|---|---|---|---|---|---|")
    for x in rows:
        if x["stage"] == "sweep":
            lab = x["variant"] if x["code"] == "fenics-fibers" else f"{x['variant']} clamp"
            a(f"| {x['code']} | {lab} | {x['Lr']} | {x['elements']} | {x['w']:.6f} | {x['err_model']:.2e} | "
              f"{x['time']:.3g} | {_steps(x)}{'' if x.get('stable', True) else ' UNSTABLE'} |")
    a("")
    # observed orders and continuum limit of PyElastica
    a("Observed order (errors of the two finest sweep points of each series) and Richardson extrapolation "
      "with the nearest integer order:")
    a("")
    a("| code | discretisation | L/r | n1 -> n2 | observed order | extrapolated w/L | minus model reference |")
    a("|---|---|---|---|---|---|---|")
    series: dict = {}
    for x in rows:
        if x["stage"] == "sweep" and x.get("converged", True) and x.get("stable", True):
            series.setdefault((x["code"], x["variant"], x["Lr"]), []).append(x)
    for (code, var, lr), xs in series.items():
        if len(xs) < 3:
            continue
        x1, x2 = xs[-2:]
        ref = raw["refs"][str(lr)][code]
        n1, n2 = x1["elements"], x2["elements"]
        if var == "centred":  # h is the flexible element length L / (n - 1/2)
            n1, n2 = n1 - 0.5, n2 - 0.5
        e1, e2 = abs(x1["w"] - ref), abs(x2["w"] - ref)
        order = math.log(e1 / e2) / math.log(n2 / n1) if e1 > 0 and e2 > 0 else float("nan")
        q = max(1, round(order)) if math.isfinite(order) else 1
        ext = (n2**q * x2["w"] - n1**q * x1["w"]) / (n2**q - n1**q)
        a(f"| {code} | {var} | {lr} | {x1['elements']} -> {x2['elements']} | {order:.2f} | {ext:.6f} | "
          f"{(ext - ref) / ref:+.1e} (rel.) |")
    a("")
    # ---- damping
    damp = [x for x in rows if x["stage"] == "damping"]
    if damp:
        a("## PyElastica damping constant")
        a("")
        a(f"Standard clamp, L/r = {damp[0]['Lr']}, n = {damp[0]['elements']}, dt = 0.01 dx, stopping tolerance "
          f"{damp[0]['tol']:g}; uniform AnalyticalLinearDamper constant gamma in units of omega_1 (first "
          "linear bending frequency; gamma = 2 omega_1 damps that mode critically). One run each.")
        a("")
        a("| gamma / omega_1 | time steps | wall time (s) | tip error (model) |")
        a("|---|---|---|---|")
        for x in damp:
            a(f"| {x['gamma_factor']:g} | {x['steps']:,} | {x['time']:.3g} | {x['err_model']:.2e} |")
        a("")
    # ---- machine
    a("## Machine and versions")
    a("")
    a(f"- {m['cpu']}, {m['cores']} cores, {m['platform']}, Python {m['python']}; run {m['date']}.")
    a("- The machine was shared with other jobs (other developers' runs) during the measurement: wall times are "
      "noisy, and both codes ran single-threaded, serially, in one process. Load average (1, 5, 15 min): "
      + "; ".join(f"{k}: {v}" for k, v in raw["load"].items()) + ".")
    cache = raw.get("cache") or {}
    if cache.get("read"):
        a(f"- {cache['read']} of the {cache['read'] + cache['run']} PyElastica runs were read from the cache "
          f"`{cache['file']}`, written by an earlier, interrupted or concurrent invocation: their times were "
          "measured then, under that invocation's load; the fenics-fibers times were measured in this one.")
    a("- " + ", ".join(f"{k} {v}" for k, v in m["versions"].items()) + ".")
    a("- PyElastica is a benchmark-only dependency (`.venv/bin/pip install pyelastica`; not in pyproject.toml). "
      "Installed into the project venv: the dry run showed it adds numba, llvmlite, tqdm and cma and keeps "
      "the venv's numpy, so no separate venv was needed.")
    a("")
    return "\n".join(L) + "\n"


def _write(raw: dict, out: Path, caveats: str) -> None:
    from fenics_fibers.io.atomic import write_text

    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "pyelastica.csv", render_csv(raw))
    write_text(out / "pyelastica.md", render_markdown(raw) + caveats)


def caveats(raw: dict) -> str:
    """Fixed caveats (method) appended to the generated page."""
    p = raw["params"]
    us = [1e6 * x["time"] / x["steps"] for x in raw["rows"] if x["code"] == "PyElastica"]
    per_step = f"{min(us):.0f}-{max(us):.0f} us per step" if us else "a fixed cost per step"
    return f"""## Method and caveats

- **What is timed.** One solve at the selected resolution (build + solve), after JIT compilation (DOLFINx
  forms; numba kernels), median of {p['repeats']} runs. The refinement sweep that finds the resolution is
  not included for either code. fenics-fibers times are dominated by fixed costs (mesh, forms, PETSc
  objects), so they hardly grow with N; PyElastica time is (number of steps) x ({per_step} measured here,
  nearly independent of n at these sizes, as its docs say), and the number of steps grows like
  n (L/r): dt ~ dx / sqrt(E/rho) while the time to damp out the first bending mode is ~ T_1 ~ L^2 / (r sqrt(E/rho)).
- **Relaxation error.** "of which relaxation" is |w(timed run) - w(static state of the same n from the
  sweep)| / w_ref: the part of the timed run's error due to stopping the time march early.
- **Explicit dynamics for a static problem.** PyElastica has no static solver: the static state is reached
  by damped time marching, which needs O(10^5-10^6) steps here. The damping (uniform
  `AnalyticalLinearDamper`, gamma = 2 omega_1) is the fastest of the values scanned; an adaptive or
  mass-scaled dynamic relaxation (not in PyElastica's API) could be faster. The load is applied as a
  step in the first time step; a ramp would only add steps. Stopping rule: |delta w| < tol L over T_1/20
  and max nodal speed < tol omega_1 L, tol = {p['timed_tol_fraction']:g} x target for timed runs,
  {p['sweep_tol']:g} for the sweep; the timed run's own error is what is reported.
- **Time step.** dt = 0.01 dx is the heuristic of PyElastica's documentation (Discretization guide),
  stated in s/m for rods of E ~ MPa and rho ~ 10^3 kg/m^3; the density here is chosen to reproduce that
  regime (Courant number sqrt(E/rho) dt/dx = 0.32). dt is capped at 1/omega_sr (half the Verlet limit
  of the shear-rotation mode, omega_sr = sqrt(alpha G A / (rho I)) = 2 sqrt(alpha G / rho) / r), which
  binds only for coarse rods (dx > ~2.5 r): without the cap n = 20 at L/r = 100 is unstable. dt = 0.02 dx
  is still stable here (rows marked dt = 0.02 dx; half the steps); 0.03 dx is not.
- **PyElastica's clamp is first order.** `OneEndFixedBC` fixes node 0 and the director of element 0,
  so the first half element is rigid and the rod is effectively clamped half an element too far out:
  the tip error is ~ 0.9/n (first order), and 10^-3 needs n ~ 10^3. Placing the rod so that the
  clamped element is centred on s = 0 (`centred` rows; the flexible part is exactly [0, L]) removes the
  first-order term (error ~ n^-2), and PyElastica then reaches the targets with tens of elements. That
  placement is ours, not a documented PyElastica recipe; both are reported.
- **Models.** PyElastica's constitutive law differs from fenics-fibers' Reissner law at the order of the
  axial strain (its stiffnesses follow the cross-section under stretch, e.g. the couple is B kappa / e^3),
  ~ P / (EA) = k (r/L)^2 / 4 (1e-4 at L/r = 100, 1e-5 at L/r = 300); the "extrapolated w/L minus model
  reference" column shows how close the continuum limit of each code is to the reference used for it,
  i.e. how much of the error is not discretisation error. The references differ from the inextensible
  table by ~2e-4 at L/r = 100.
- **Same problem, different geometry.** fenics-fibers solves on the oblique axis of `fenics_fibers.verification`
  (a 3D problem); PyElastica's rod lies along x (also a 3D code). Both are single-threaded here;
  fenics-fibers could use MPI ranks, PyElastica is serial.
- **Noise.** The machine was shared; single runs of PyElastica in the sweep were not repeated.
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per selected configuration (median)")
    ap.add_argument("--quick", action="store_true", help="target 1e-2 at L/r = 100 only, no damping scan")
    ap.add_argument("--out", default=str(HERE / "results"))
    ap.add_argument("--save-raw", default=None, help="also write the raw results (JSON) here")
    ap.add_argument("--render", default=None, help="only rewrite the outputs from this raw JSON file")
    ap.add_argument("--cache", default=None,
                    help="JSON-lines file of PyElastica runs: appended to as runs finish, read on a restart "
                         "(an interrupted run resumes)")
    ap.add_argument("--slenderness", type=int, choices=(100, 300), default=None,
                    help="only this L/r (with its targets); default: both")
    ap.add_argument("--max-elements", type=int, default=PE_SEQ[-1],
                    help=f"largest PyElastica n of the refinement (default {PE_SEQ[-1]}; a run's time grows ~n^2)")
    args = ap.parse_args(argv)
    if args.render:
        raw = json.loads(Path(args.render).read_text())
    else:
        try:
            import elastica  # noqa: F401
        except ImportError:
            print("PyElastica is missing: .venv/bin/pip install pyelastica (benchmark-only dependency)")
            return 2
        cases = [(100, (1e-2,))] if args.quick else [(100, (1e-2, 1e-3)), (300, (1e-2,))]
        if args.slenderness is not None:
            cases = [c for c in cases if c[0] == args.slenderness]
            if not cases:
                print(f"--slenderness {args.slenderness}: not a case of this run (--quick: 100 only)")
                return 2
        if args.cache:
            _load_cache(Path(args.cache))
        t = time.perf_counter()
        raw = run(cases, repeats=args.repeats, damping_scan=not args.quick,
                  log=lambda s: print(s, flush=True), max_elements=args.max_elements)
        raw["total_time"] = time.perf_counter() - t
        if args.save_raw:
            Path(args.save_raw).write_text(json.dumps(raw, indent=1))
    _write(raw, Path(args.out), caveats(raw))
    print(f"wrote {args.out}/pyelastica.md and pyelastica.csv")
    return 0


if __name__ == "__main__":
    sys.exit(main())
