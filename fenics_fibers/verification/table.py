"""The verification table: every case as a refinement series with a reference and a pass rule.

Each :class:`Series` runs one case of :mod:`fenics_fibers.verification.cases` for one
element at several numbers of elements N, and says what its row reports (the computed
value and its reference), how the error is measured and which error passes
(:class:`Tolerance`). :func:`run_table` runs a list of series and returns one
:class:`Row` per (series, N). ``benchmarks/verify.py`` writes the whole table with
timings; ``fenics-fibers verify`` runs the quick subset (:data:`QUICK`: one N per series
marked for it) or, with ``--full``, the whole table, and prints PASS/FAIL per row.

Tolerances are set from the measured errors (docs/verification.md) with a margin of about
1.5, scaled with the expected order of convergence where the error converges; rows whose
element is known to lock pass when the error is *large* (``above=True``), so that a
change in the locking behaviour is seen too. Units: um, uN, MPa.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fenics_fibers._mpi import MPI
from fenics_fibers.physics.beam import Discretisation
from fenics_fibers.verification import cases as C
from fenics_fibers.verification.beams import LENGTH, observed_orders

__all__ = ["DISCS", "RUNNERS", "Tolerance", "Series", "Row", "SERIES", "QUICK", "select", "run_table"]

#: The elements of the table: ``PaPb-qN`` = Lagrange degree a for u, b for theta, N Gauss points.
def _discretisations() -> dict[str, Discretisation]:
    """The elements of the table, without the locking warning: two of them lock on purpose
    (their rows expect it)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return {"P1P1-q1": Discretisation(1, 1, 1), "P1P1-q2": Discretisation(1, 1, 2),
                "P2P1-q2": Discretisation(2, 1, 2), "P2P1-q3": Discretisation(2, 1, 3)}


DISCS = _discretisations()

Runner = Callable[[int, Discretisation, Any], dict]

#: Named case runs ``(N, discretisation, comm) -> result``; series sharing a runner share its result.
RUNNERS: dict[str, Runner] = {
    "cantilever": lambda N, d, comm: C.cantilever(N, d, r=LENGTH / 100, comm=comm),
    "cantilever L/r=300": lambda N, d, comm: C.cantilever(N, d, r=LENGTH / 300, comm=comm),
    "rollup": lambda N, d, comm: C.rollup(N, d, comm=comm),
    "rollup incremental": lambda N, d, comm: C.rollup(N, d, rotation_update="incremental", comm=comm),
    "rollup two turns": lambda N, d, comm: C.rollup(N, d, turns=2, rotation_update="incremental", comm=comm),
    "elastica": lambda N, d, comm: C.elastica(N, d, comm=comm),
    "critical clamped-free": lambda N, d, comm: C.critical_load(N, d, "clamped-free", comm=comm),
    "critical pinned-pinned": lambda N, d, comm: C.critical_load(N, d, "pinned-pinned", comm=comm),
    "postbuckling": lambda N, d, comm: C.postbuckling(N, d, comm=comm),
    "offaxis": lambda N, d, comm: C.offaxis_pull(N, d, comm=comm),
    "offaxis fixed grip": lambda N, d, comm: C.offaxis_pull(N, d, comm=comm, grip="fixed", stretch=0.1, records=10),
}


@dataclass(frozen=True)
class Tolerance:
    """Pass rule for the error of a row.

    Args:
        value: The bound at ``n_ref`` elements (relative error unless the series says otherwise).
        order: Expected order of convergence: the bound at N elements is
            ``value * (n_ref / N) ** order`` (0: the same bound for every N).
        n_ref: The number of elements at which ``value`` applies.
        above: True for an element known to lock: the row passes when the error is at
            least the bound (the locking is still there), not at most.
    """

    value: float
    order: float = 0.0
    n_ref: int = 1
    above: bool = False

    def bound(self, N: int) -> float:
        """The bound on the error at N elements."""
        return self.value * (self.n_ref / N) ** self.order

    def passes(self, error: float, N: int) -> bool:
        """Whether ``error`` passes at N elements (a NaN error never does)."""
        if not math.isfinite(error):
            return False
        return error >= self.bound(N) if self.above else error <= self.bound(N)

    def describe(self, N: int) -> str:
        """The rule as printed in the table, e.g. ``<= 1.5e-03``."""
        return f"{'>=' if self.above else '<='} {self.bound(N):.1e}"


@dataclass(frozen=True)
class Series:
    """One case and element run at several N.

    Args:
        case: Row label (the number is the case group of docs/verification.md).
        element: A key of :data:`DISCS`.
        Ns: Numbers of elements of the full table.
        runner: A key of :data:`RUNNERS`.
        value: The reported result from the runner's output.
        error: The error from the runner's output (relative to ``reference`` unless the
            reference is a distance of zero, etc.: docs/verification.md says per row).
        reference: The reference value from the runner's output (None: no single number,
            e.g. a consistency check whose reference is zero).
        tolerance: The pass rule (None: a row reported for information only).
        quick: N of the quick subset (None: not in it).
        quick_Ns: Ns for ``benchmarks/verify.py --quick`` (None: ``Ns``).
        note: A note from the runner's output.
        orders: Whether observed orders are computed between consecutive N.
        max_repeats: Cap on the timed repeats of ``benchmarks/verify.py`` (slow cases).
    """

    case: str
    element: str
    Ns: tuple[int, ...]
    runner: str
    value: Callable[[dict], float]
    error: Callable[[dict], float]
    reference: Callable[[dict], float] | None = None
    tolerance: Tolerance | None = None
    quick: int | None = None
    quick_Ns: tuple[int, ...] | None = None
    note: Callable[[dict], str] | None = None
    orders: bool = True
    max_repeats: int | None = None


@dataclass
class Row:
    """One row of the table: a series at one N.

    Args:
        case: Row label.
        element: Element name.
        N: Number of elements.
        quadrature: Gauss points per element.
        value: The computed result.
        error: Its error against the reference (NaN when the run failed).
        reference: The reference value (None: see the case).
        tolerance: The rule the error was judged by ("" when none).
        passed: True/False, or None for a row without a rule.
        order: Observed order against the previous N (None for the first).
        time: Median wall time of the run in s (build + solve).
        ranks: MPI ranks.
        note: Extra information, or the error message of a failed run.
    """

    case: str
    element: str
    N: int
    quadrature: int
    value: float
    error: float
    reference: float | None = None
    tolerance: str = ""
    passed: bool | None = None
    order: float | None = None
    time: float = 0.0
    ranks: int = 1
    note: str = ""
    extra: dict = field(default_factory=dict)


def _tip_distance(o: dict, f: float) -> float:
    return float(np.linalg.norm(o["tip"][f]) / LENGTH)


def _series() -> list[Series]:
    from fenics_fibers.verification.beams import AXIS

    def rollup_ref(f: float) -> Callable[[dict], float]:
        return lambda o: float(np.linalg.norm(C.rollup_exact(f) - LENGTH * AXIS) / LENGTH)

    s: list[Series] = []
    Nc, Ncq = (4, 8, 16, 32, 64), (4, 8, 16, 32)
    defl = dict(value=lambda o: o["deflection"], error=lambda o: o["err_deflection"],
                reference=lambda o: o["exact"]["deflection"])
    conv = Tolerance(1.5e-3, 2, 16)  # measured 9.8e-4 at N = 16, order 2.00
    # --- 1. linear cantilever (oblique axis, L/r = 100 and 300)
    for runner, label, lock in (("cantilever", "", 0.1), ("cantilever L/r=300", " L/r=300", 0.5)):
        for el in DISCS:
            s.append(Series(f"1 cantilever deflection{label}", el, Nc, runner, quick_Ns=Ncq,
                            tolerance=Tolerance(lock, above=True) if el == "P1P1-q2" else conv,
                            quick=16 if (el == "P1P1-q1" and not label) else None,
                            note=(lambda o: "full integration locks") if el == "P1P1-q2" else None, **defl))
        if not label:
            s.append(Series("1 cantilever vs P L^3/(12EIN^2)", "P1P1-q1", Nc, "cantilever", quick_Ns=Ncq,
                            value=lambda o: o["deflection"], error=lambda o: o["err_deflection_p1"],
                            reference=lambda o: o["exact"]["deflection_p1"], tolerance=Tolerance(1e-10),
                            quick=16))
    s.append(Series("1 cantilever twist", "P1P1-q1", (4, 32), "cantilever", value=lambda o: o["twist"],
                    error=lambda o: o["err_twist"], reference=lambda o: o["exact"]["twist"],
                    tolerance=Tolerance(1e-12), quick=16))
    s.append(Series("1 cantilever elongation", "P1P1-q1", (4, 32), "cantilever", value=lambda o: o["elongation"],
                    error=lambda o: o["err_elongation"], reference=lambda o: o["exact"]["elongation"],
                    tolerance=Tolerance(1e-12), quick=16))
    # --- 2. roll-up: value |u_tip| / L at f = 0.75 (error: max over the fractions, in L) and at full turns
    pos_tol = {"P1P1-q1": Tolerance(1e-3, 2, 20), "P2P1-q2": Tolerance(5e-7, 4, 20),
               "P2P1-q3": Tolerance(2.5e-2, 4, 20)}  # q3 over-constrains: large error, order 4
    for el, tol in pos_tol.items():
        s.append(Series("2 roll-up position f<1", el, (10, 20, 40, 80), "rollup", quick_Ns=(10, 20, 40),
                        value=lambda o: _tip_distance(o, 0.75), reference=rollup_ref(0.75),
                        error=lambda o: o["position"], tolerance=tol, quick=20 if el == "P1P1-q1" else None,
                        note=lambda o: f"closure {o['closure'][1]:.1e} L"))
    closure = dict(reference=lambda o: 1.0, tolerance=Tolerance(1e-10))
    s.append(Series("2 roll-up closure 2pi (total)", "P1P1-q1", (20,), "rollup", value=lambda o: _tip_distance(o, 1.0),
                    error=lambda o: o["closure"][1], quick=20, **closure))
    s.append(Series("2 roll-up closure 2pi (incr.)", "P1P1-q1", (20,), "rollup incremental",
                    value=lambda o: _tip_distance(o, 1.0), error=lambda o: o["closure"][1], quick=20, **closure))
    s.append(Series("2 roll-up closure 4pi (incr.)", "P1P1-q1", (20, 40), "rollup two turns",
                    value=lambda o: _tip_distance(o, 2.0), error=lambda o: o["closure"][2],
                    note=lambda o: f"position at f=1.5: {o['position']:.1e} L", **closure))
    # --- 3. elastica (L/r = 300): w/L at k = 10; error: max over the 18 numbers
    el_tol = {"P1P1-q1": Tolerance(3e-3, 2, 16), "P1P1-q2": Tolerance(0.5, above=True),
              "P2P1-q2": Tolerance(2e-3, 2, 16), "P2P1-q3": Tolerance(6e-3, 4, 32)}
    for el, tol in el_tol.items():
        s.append(Series("3 elastica vs table", el, (4, 8, 16, 32), "elastica", value=lambda o: o["k"][10]["fe"][0],
                        reference=lambda o: o["k"][10]["table"][0], error=lambda o: o["err_table"], tolerance=tol,
                        quick=16 if el == "P2P1-q2" else None,
                        note=lambda o: f"vs model (shooting): {o['err_model']:.1e}"))
    for el, tol in (("P1P1-q1", Tolerance(3e-3, 2, 16)), ("P2P1-q2", Tolerance(2e-3, 2, 16))):
        s.append(Series("3 elastica vs model (shooting)", el, (4, 8, 16, 32), "elastica",
                        value=lambda o: o["k"][10]["fe"][0], reference=lambda o: o["k"][10]["model"][0],
                        error=lambda o: o["err_model"], tolerance=tol, quick=16 if el == "P2P1-q2" else None))
    # --- 4. buckling
    pcr_tol = {("clamped-free", "P1P1-q1"): Tolerance(2.5e-3, 2, 16),
               ("clamped-free", "P2P1-q2"): Tolerance(1.2e-3, 2, 16),
               ("pinned-pinned", "P1P1-q1"): Tolerance(9e-3, 2, 16),
               ("pinned-pinned", "P2P1-q2"): Tolerance(4.5e-3, 2, 16)}
    for (sup, el), tol in pcr_tol.items():
        s.append(Series(f"4 P_cr {sup}", el, (4, 8, 16, 32), f"critical {sup}", value=lambda o: o["P_cr"],
                        reference=lambda o: o["P_euler"], error=lambda o: o["error"], tolerance=tol,
                        quick=16 if (sup, el) == ("clamped-free", "P1P1-q1") else None))
    for el, tol in (("P1P1-q1", Tolerance(2.6e-3, 2, 16)), ("P2P1-q2", Tolerance(2e-3, 2, 16))):
        s.append(Series("4 post-buckling alpha", el, (8, 16, 32), "postbuckling",
                        value=lambda o: o["ratio"][3.0]["alpha"], reference=lambda o: o["ratio"][3.0]["exact"],
                        error=lambda o: o["error"], tolerance=tol, quick=16 if el == "P1P1-q1" else None,
                        max_repeats=1,
                        note=lambda o: "P/Pcr " + ", ".join(f"{k:g}: {v['error']:.1e}" for k, v in o["ratio"].items())))
    # --- 5. off-axis pull: error |crossing - (1 - cos a)| / (1 - cos a), the travel at which an
    # inextensible fiber aligns with the pull (qualitative: within 5 %)
    align = 1 - math.cos(math.radians(45.0))
    for el in ("P1P1-q1", "P2P1-q2"):
        s.append(Series("5 off-axis pull: Us/Ub=1 stretch", el, (8, 16, 32), "offaxis",
                        value=lambda o: o["crossing"]["lam"] if o["crossing"] else float("nan"),
                        reference=lambda o: align,
                        error=lambda o: abs(o["crossing"]["lam"] - align) / align if o["crossing"] else float("nan"),
                        tolerance=Tolerance(0.05), quick=16 if el == "P2P1-q2" else None, orders=False, max_repeats=1,
                        note=lambda o: (f"Us/Ub {o['first_ratio']:.1e} at stretch 0.01 L; =1 at misalignment "
                                        f"{o['crossing']['misalign_deg']:.2f} deg; {o['ratio'][-1]:.0f} at 0.4 L"
                                        if o["crossing"] else "no crossing")))
    s.append(Series("5 off-axis pull, fixed grip", "P1P1-q1", (16,), "offaxis fixed grip",
                    value=lambda o: o["first_ratio"], error=lambda o: float("nan"), max_repeats=1,
                    note=lambda o: f"Us/Ub {o['first_ratio']:.0f} at stretch 0.01 L: stretch dominated at once"))
    # --- 6. reactions / energy = work / parts (reference: the work; the others compare with zero)
    checks = [
        ("6 reactions (cantilever)", "cantilever", "P2P1-q2", 16, "balance", "deflection", None, 1e-10),
        ("6 energy=work/2 (cantilever)", "cantilever", "P2P1-q2", 16, "energy_work_error", "deflection",
         "half_work", 1e-10),
        ("6 reactions (elastica path)", "elastica", "P2P1-q2", 16, "balance", "energy", None, 1e-8),
        ("6 energy=work (elastica)", "elastica", "P2P1-q2", 16, "energy_work_error", "energy", "work", 2e-3),
        ("6 energy=work (roll-up)", "rollup", "P1P1-q1", 20, "energy_work_error", "energy", "work", 1e-9),
        ("6 energy=work (off-axis pull)", "offaxis", "P2P1-q2", 16, "energy_work_error", "energy", "work", 5e-3),
        ("6 parts sum = energy form", "elastica", "P2P1-q2", 16, "energy_parts_error", "energy", None, 1e-12),
    ]
    for name, runner, el, N, key, vkey, rkey, tol in checks:
        s.append(Series(name, el, (N,), runner, value=lambda o, vkey=vkey: o[vkey], error=lambda o, key=key: o[key],
                        reference=(lambda o, rkey=rkey: o[rkey]) if rkey else None, tolerance=Tolerance(tol),
                        quick=N, max_repeats=1))
    return s


#: The whole table, in the order of docs/verification.md.
SERIES: list[Series] = _series()

#: The quick subset: the series with a ``quick`` N (one row each).
QUICK: list[Series] = [s for s in SERIES if s.quick is not None]


def select(series: Sequence[Series], only: Sequence[str] = ()) -> list[Series]:
    """The series whose case or runner contains one of ``only`` (case-insensitive; all when empty)."""
    if not only:
        return list(series)
    keys = [k.lower() for k in only]
    return [s for s in series if any(k in s.case.lower() or k in s.runner.lower() for k in keys)]


def _timed(fn: Callable[[], dict], repeats: int, comm: Any) -> tuple[dict, float]:
    """Run ``fn`` once untimed (JIT, warm-up), then ``repeats`` timed: (last output, median time in s)."""
    fn()
    times = []
    out: dict = {}
    for _ in range(repeats):
        comm.Barrier()
        t = time.perf_counter()
        out = fn()
        comm.Barrier()
        times.append(comm.allreduce(time.perf_counter() - t, op=MPI.MAX))
    return out, float(np.median(times))


def run_table(series: Sequence[Series], comm: Any = MPI.COMM_WORLD, subset: bool = False, quick: bool = False,
              repeats: int = 0, log: Callable[[str], None] | None = None) -> list[Row]:
    """Run ``series`` and judge every row.

    Args:
        series: The series to run (e.g. :data:`SERIES`, :data:`QUICK` or a :func:`select`-ion).
        comm: MPI communicator of the runs.
        subset: Run only each series' ``quick`` N (the quick subset of ``fenics-fibers verify``).
        quick: Use each series' ``quick_Ns`` (the shorter refinement of ``benchmarks/verify.py --quick``).
        repeats: 0: run each (runner, element, N) once and share the result between series
            (time: that one run, including JIT compilation); n > 0: one untimed run, then
            n timed runs per row, the median reported (capped by ``max_repeats``).
        log: Called with a one-line progress message per row (None: silent).

    Returns:
        One :class:`Row` per series and N. A run that raises gives a failed row with the
        message as its note (NaN value and error); the other rows still run.
    """
    rows: list[Row] = []
    cache: dict[tuple[str, str, int], tuple[dict | None, float, str]] = {}
    for s in series:
        disc = DISCS[s.element]
        Ns = (s.quick,) if subset and s.quick is not None else (s.quick_Ns or s.Ns) if quick else s.Ns
        srows: list[Row] = []
        for N in Ns:
            key = (s.runner, s.element, N)
            if repeats > 0 or key not in cache:
                fn = lambda N=N: RUNNERS[s.runner](N, disc, comm)  # noqa: E731
                t0 = time.perf_counter()
                try:
                    if repeats > 0:
                        out, t = _timed(fn, min(repeats, s.max_repeats or repeats), comm)
                    else:
                        out, t = fn(), time.perf_counter() - t0
                    cache[key] = (out, t, "")
                except Exception as exc:  # a failed run is a failed row, reported with its message
                    cache[key] = (None, time.perf_counter() - t0, f"{type(exc).__name__}: {exc}")
            out, t, failure = cache[key]
            row = _row(s, N, disc, out, t, failure, comm.size)
            srows.append(row)
            if log:
                status = {True: "PASS", False: "FAIL", None: "-"}[row.passed]
                log(f"  {s.case:34s} {s.element:8s} N={N:4d} error={row.error:.3e} {status} ({t:.2f} s)")
        if s.orders:
            ps = observed_orders([1.0 / r.N for r in srows], [r.error for r in srows])
            for r, p in zip(srows, ps):
                r.order = p
        rows.extend(srows)
    return rows


def _row(s: Series, N: int, disc: Discretisation, out: dict | None, t: float, failure: str, ranks: int) -> Row:
    """Evaluate series ``s`` on a runner output (None: the run failed with ``failure``)."""
    tol = s.tolerance.describe(N) if s.tolerance else ""
    if out is None:
        return Row(s.case, s.element, N, disc.quadrature_points, float("nan"), float("nan"), None, tol,
                   False if s.tolerance else None, time=t, ranks=ranks, note=failure)
    try:
        value, error = float(s.value(out)), float(s.error(out))
        ref = float(s.reference(out)) if s.reference else None
        note = s.note(out) if s.note else ""
    except Exception as exc:  # a result that lacks what the row reports (e.g. no crossing)
        return Row(s.case, s.element, N, disc.quadrature_points, float("nan"), float("nan"), None, tol,
                   False if s.tolerance else None, time=t, ranks=ranks, note=f"{type(exc).__name__}: {exc}")
    passed = s.tolerance.passes(error, N) if s.tolerance else None
    return Row(s.case, s.element, N, disc.quadrature_points, value, error, ref, tol, passed, time=t, ranks=ranks,
               note=note)
