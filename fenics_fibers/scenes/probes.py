r"""Local stiffness probes at single nodes of a stretched network (paper Fig. 2C, S6).

At a stored (stretched, converged) state the top and side faces are held at their
current positions and the bottom keeps its stretching supports. A probe node is pushed
along a direction :math:`e` and the local stiffness is measured three ways:

``tangent``
    :math:`k = 1 / (K^{-1})_{ii}` from the factorised constrained tangent: the exact
    small-amplitude limit, all probes from one factorisation.
``force``
    a point force :math:`F e` (with :math:`F = k_{tangent}\, a_F`, amplitude
    :math:`a_F`), solved nonlinearly; :math:`k = F / u_e`.
``displacement``
    the paper's method: the node is displaced by :math:`\delta` (0.2 um) along :math:`e`
    in sub-steps, the other components of the node free; :math:`k` is the slope of a
    least-squares line through the reaction force against :math:`\delta` (with the
    origin).

A finite probe (``force``, ``displacement``) can leave the linear range: near an
instability of the stretched state the push itself snaps something. Every finite row
therefore says whether its response was linear: ``k_tangent_uN_per_um`` and
``secant_to_tangent`` (its k over the tangent k of the same node and direction),
``work_uN_um`` (work of the probe, trapezoid rule over the sub-steps) and
``energy_released_uN_um`` (work minus the change of the internal energy: zero along an
elastic path up to the quadrature error, positive when the probe snapped), ``probe_descents``
(energy descents the continuation needed) and ``linear``: 1 if there was no descent,
``|secant_to_tangent - 1| <= tol`` and ``|energy_released| <= tol * work`` with
``tol = ProbeOptions.linearity_tolerance``, else 0. The energy test matters: Newton can
carry a probe over a small energy barrier next to the stored state without any descent,
and the row then measures a different equilibrium. The summaries
(:func:`fenics_fibers.analysis.curves.probe_summary`) leave out rows with ``linear = 0``
and count them.

A probe never changes the stored state: it is restored exactly afterwards.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from fenics_fibers.errors import InputError
from fenics_fibers.network.model import FACES, Network, NodeKind
from fenics_fibers.problem import Constraint, NodalLoad, StaticProblem
from fenics_fibers.solver.continuation import Continuation, ContinuationOptions
from fenics_fibers.solver.newton import NewtonOptions
from fenics_fibers.solver.state import restore, snapshot
from fenics_fibers.solver.tangent import Tangent

__all__ = ["PROBE_METHODS", "ProbeOptions", "central_nodes", "probe_constraints", "LocalProbes"]

PROBE_METHODS = ("tangent", "force", "displacement")
_DIRS = {"x": 0, "y": 1, "z": 2}


@dataclass
class ProbeOptions:
    """Options of the local stiffness probes.

    Args:
        count: Number of probe nodes (crosslinks nearest the box centre).
        nodes: Explicit probe nodes (network indices) instead of ``count``.
        directions: Probe directions among ``x``, ``y``, ``z``.
        methods: Among :data:`PROBE_METHODS`.
        displacement: Amplitude of the displacement probe, um (paper: 0.2 um).
        substeps: Sub-steps of the displacement probe.
        force_amplitude: Displacement the force probe aims at, um (F = k_tangent * this).
        linearity_tolerance: Largest ``|k / k_tangent - 1|`` and largest energy released
            per unit work (both dimensionless) of a finite probe row that still counts as
            linear (see the module docstring).
    """

    count: int = 14
    nodes: Sequence[int] | None = None
    directions: Sequence[str] = ("x", "y")
    methods: Sequence[str] = ("tangent",)
    displacement: float = 0.2
    substeps: int = 4
    force_amplitude: float = 0.02
    linearity_tolerance: float = 0.1

    def __post_init__(self) -> None:
        for m in self.methods:
            if m not in PROBE_METHODS:
                raise InputError(f"unknown probe method (use {', '.join(PROBE_METHODS)})", field="probe_method",
                                 value=m)
        for d in self.directions:
            if d not in _DIRS:
                raise InputError("probe direction must be x, y or z", field="probe_directions", value=d)
        if self.count < 0:
            raise InputError("need a non-negative number of probes", field="probes", value=self.count)
        active = self.count > 0 or self.nodes is not None
        if active and not len(self.methods):
            raise InputError("no probe method given: nothing would be measured (use "
                             f"{', '.join(PROBE_METHODS)})", field="probe_method", value=list(self.methods))
        if active and not len(self.directions):
            raise InputError("no probe direction given: nothing would be measured", field="probe_directions",
                             value=list(self.directions))
        if self.nodes is not None:
            nodes = list(self.nodes)
            if not nodes:
                raise InputError("the list of probe nodes is empty", field="probe_nodes", value=nodes)
            twice = next((n for i, n in enumerate(nodes) if n in nodes[:i]), None)
            if twice is not None:
                raise InputError("probe node listed twice (it would be reported twice)", field="probe_nodes",
                                 value=twice)
        for name, fld in (("methods", "probe_method"), ("directions", "probe_directions")):
            vals = list(getattr(self, name))
            twice = next((v for i, v in enumerate(vals) if v in vals[:i]), None)
            if twice is not None:
                raise InputError("listed twice", field=fld, value=twice)
        if not self.displacement > 0 or not self.force_amplitude > 0:
            raise InputError("probe amplitudes must be positive (um)", field="probe_displacement",
                             value=self.displacement)
        from fenics_fibers.units import check_length

        check_length(self.displacement, "probe displacement", field="probe_displacement")
        if self.substeps < 1:
            raise InputError("need at least one sub-step", field="probe_substeps", value=self.substeps)
        if not (0.0 < self.linearity_tolerance < 10.0):
            raise InputError("the linearity tolerance must be in (0, 10) (a ratio)", field="--probe-linearity-tolerance",
                             value=self.linearity_tolerance)


def central_nodes(network: Network, count: int, min_degree: int = 3) -> npt.NDArray[np.int64]:
    """The ``count`` crosslinks nearest the centre of the box (reference positions).

    Crosslinks are nodes where at least ``min_degree`` fibers meet; nodes on a face are
    excluded. Ties are broken by node index, so the choice is reproducible.

    Args:
        network: The network (coordinates in um).
        count: Number of nodes wanted.
        min_degree: Fewest fibers meeting at a node for it to count as a crosslink.

    Returns:
        Node indices, nearest the centre first.

    Raises:
        InputError: If the network has fewer than ``count`` interior crosslinks.
    """
    kind = network.node_kind
    candidates = np.nonzero((network.node_fiber_degree >= min_degree) & (kind == NodeKind.CROSSLINK))[0]
    candidates = np.setdiff1d(candidates, network.boundary_nodes)
    if count > len(candidates):
        raise InputError(f"only {len(candidates)} interior crosslinks in the network", field="probes", value=count)
    centre = network.box.mean(axis=0)
    d = np.linalg.norm(network.nodes[candidates] - centre, axis=1)
    order = np.lexsort((candidates, d))
    return candidates[order[:count]]


def probe_constraints(support: Sequence[Constraint], base: str = "bottom") -> list[Constraint]:
    """Supports during a probe: the stretching supports (the base face, the pins, held face
    rotations) kept at their current values, every other face held in place (all three
    displacements)."""
    held = [Constraint(f, ["ux", "uy", "uz"], 0.0, hold=True) for f in FACES if f != base]
    kept = [Constraint(c.group, list(c.components), 0.0, nodes=c.nodes, hold=True) for c in support]
    return held + kept


@dataclass
class LocalProbes:
    """Runs probes on a problem's current state.

    Args:
        stretch: The problem whose state is probed (restored afterwards).
        supports: The stretching supports (see :func:`probe_constraints`).
        options: Probe options.
        newton: Newton options for the nonlinear probes.
        base: The face that keeps its stretching supports.
    """

    stretch: StaticProblem
    supports: Sequence[Constraint]
    options: ProbeOptions = field(default_factory=ProbeOptions)
    newton: NewtonOptions = field(default_factory=NewtonOptions)
    base: str = "bottom"

    def __post_init__(self) -> None:
        net = self.stretch.system.nm.network
        missing = [f for f in FACES if f != self.base and f not in net.groups]
        if missing:
            raise InputError("probes hold the top and side faces, which the network lacks", field="group",
                             value=missing)
        o = self.options
        if o.nodes is not None:
            nodes = np.asarray(o.nodes, dtype=np.int64)
            bad = nodes[(nodes < 0) | (nodes >= net.num_nodes)]
            if len(bad):
                raise InputError(f"probe node does not exist (the network has {net.num_nodes} nodes)",
                                 field="probe_nodes", value=int(bad[0]))
            self.nodes = nodes
        else:
            self.nodes = central_nodes(net, o.count)
        self.constraints = probe_constraints(self.supports, self.base)
        self._check_not_held(net)
        self.problem = StaticProblem(self.stretch.system, self.constraints)
        self.factorizations = 0
        self.newton_iterations = 0

    def _check_not_held(self, net: Network) -> None:
        """Refuse a probe along a component the probe's supports hold (k would be the
        identity row's 1.0 and the fold change 1.0 at every strain).

        Raises:
            InputError: Naming the node, the direction and the group that holds it.
        """
        comp = {"ux": 0, "uy": 1, "uz": 2, 0: 0, 1: 1, 2: 2}
        for c in self.constraints:
            held = {comp[k] for k in c.components if k in comp}
            if not held:
                continue
            nodes = c.nodes if c.nodes is not None else net.groups.get(c.group, np.zeros(0, dtype=np.int64))
            for n in self.nodes[np.isin(self.nodes, nodes)]:
                for d in self.options.directions:
                    if _DIRS[d] in held:
                        raise InputError(f"probe node {int(n)} is held in {d} by the probe's supports "
                                         f"({c.group}): its stiffness would be meaningless; choose an "
                                         "interior node", field="probe_nodes", value=int(n))

    def _continuation(self, problem: StaticProblem) -> Continuation:
        return Continuation(problem, self.newton, ContinuationOptions(initial_step=1.0 / self.options.substeps,
                                                                      max_step=1.0 / self.options.substeps))

    def measure(self) -> list[dict]:
        """Probe every node and direction with every method.

        Returns:
            Rows ``{node, direction, method, k_uN_per_um, amplitude_um}``; finite-probe rows
            also carry the linearity columns of the module docstring. The state of the
            stretched problem is unchanged.
        """
        o = self.options
        s = self.stretch.system
        stored = snapshot(self.stretch)
        self.problem.hold_current()
        pairs = [(int(n), d) for n in self.nodes for d in o.directions]
        rows: list[dict] = []
        k_tan = {}
        if pairs:
            tan = Tangent(self.problem)
            comp = tan.compliance([n for n, _ in pairs], [_DIRS[d] for _, d in pairs])
            tan.destroy()
            self.factorizations += 1
            for (n, d), c in zip(pairs, comp):
                k_tan[(n, d)] = 1.0 / c
                if "tangent" in o.methods:
                    rows.append({"node": n, "direction": d, "method": "tangent", "k_uN_per_um": 1.0 / c,
                                 "amplitude_um": 0.0})
        steps = [i / o.substeps for i in range(1, o.substeps + 1)]
        with s.rebases_suspended():  # the probes measure this state's discrete energy
            self._finite_probes(pairs, k_tan, steps, stored, rows)
        restore(self.stretch, stored)
        return rows

    def _finite_probes(self, pairs: list[tuple[int, str]], k_tan: dict, steps: list[float], stored,  # noqa: ANN001
                       rows: list[dict]) -> None:
        """The force and displacement probes of every (node, direction), appended to ``rows``."""
        o = self.options
        s = self.stretch.system
        for n, d in pairs:
            e = np.zeros(3)
            e[_DIRS[d]] = 1.0
            u0 = s.nodal_values([n])[0][_DIRS[d]]
            if "force" in o.methods:
                force = k_tan[(n, d)] * o.force_amplitude
                prob = StaticProblem(s, self.constraints, [NodalLoad("probe", force=lambda lam, f=force * e: lam * f,
                                                                     nodes=np.array([n]))])
                e0 = prob.system.total_energy()
                cont = self._continuation(prob)
                pts = [(0.0, 0.0)]  # (displacement along e, force), for the work

                def rec_f(lam: float, n=n, d=d, u0=u0, force=force) -> None:
                    pts.append((s.nodal_values([n])[0][_DIRS[d]] - u0, lam * force))

                cont.run(steps, on_record=rec_f)
                u = pts[-1][0]
                rows.append({"node": n, "direction": d, "method": "force", "k_uN_per_um": force / u,
                             "amplitude_um": u, **self._linearity(force / u, k_tan[(n, d)], pts, e0, prob, cont)})
                self._count(cont)
                restore(self.stretch, stored)
            if "displacement" in o.methods:
                delta = o.displacement
                con = Constraint("probe", [_DIRS[d]], lambda lam, dl=delta: lam * dl, nodes=np.array([n]), hold=True)
                prob = StaticProblem(s, self.constraints + [con])
                e0 = prob.system.total_energy()
                cont = self._continuation(prob)
                pts = [(0.0, 0.0)]

                def rec(lam: float, prob=prob, d=d) -> None:
                    pts.append((lam * delta, prob.reactions("probe")[_DIRS[d]]))

                cont.run(steps, on_record=rec)
                x, y = np.array(pts).T
                k = float(np.polyfit(x, y, 1)[0])
                rows.append({"node": n, "direction": d, "method": "displacement", "k_uN_per_um": k,
                             "amplitude_um": delta, **self._linearity(k, k_tan[(n, d)], pts, e0, prob, cont)})
                self._count(cont)
                restore(self.stretch, stored)

    def _linearity(self, k: float, k_tangent: float, pts: list[tuple[float, float]], e0: float,
                   prob: StaticProblem, cont: Continuation) -> dict:
        """The linearity columns of one finite probe row.

        Args:
            k: The probe's stiffness, uN/um.
            k_tangent: The tangent stiffness of the same node and direction, uN/um.
            pts: ``(displacement um, force uN)`` along the probe, from (0, 0).
            e0: Internal energy before the probe, uN um.
            prob: The probe's problem, at the end state.
            cont: The probe's continuation.

        Returns:
            ``k_tangent_uN_per_um``, ``secant_to_tangent``, ``work_uN_um``,
            ``energy_released_uN_um``, ``probe_descents``, ``linear`` (1 or 0).
        """
        x, f = np.array(pts).T
        work = float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(x)))
        released = work - (prob.system.total_energy() - e0)
        ratio = k / k_tangent
        descents = int(cont.counters["fallbacks"])  # every descent or local relaxation
        tol = self.options.linearity_tolerance
        linear = (descents == 0 and not cont.snaps and abs(ratio - 1.0) <= tol
                  and abs(released) <= tol * abs(work))
        return {"k_tangent_uN_per_um": k_tangent, "secant_to_tangent": ratio, "work_uN_um": work,
                "energy_released_uN_um": released, "probe_descents": descents, "linear": int(linear)}

    def _count(self, cont: Continuation) -> None:
        self.factorizations += cont.counters["factorizations"]
        self.newton_iterations += cont.counters["newton_iterations"]
        cont.close()
