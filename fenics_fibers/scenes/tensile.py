r"""The uniaxial tensile test of the paper (Methods 2.2.3, Fig. 3) with local probes.

Boundary conditions (box :math:`[0, L]^3`, stretch axis y):

* bottom face (y = 0): :math:`u_y = 0`; top face (y = L): :math:`u_y = \varepsilon L`;
* lateral faces traction free, rotations free everywhere;
* the three rigid-body motions the faces leave free (translation in x and z, rotation
  about y) are removed by the fewest extra constraints: :math:`u_x = u_z = 0` at the
  bottom node nearest the bottom face's centre (pin A) and :math:`u_z = 0` at the bottom
  node farthest from A in x (pin B). Lateral contraction stays free.

These are the default ``grips = "sliding"``: the faces slide freely in their planes. Two
other grips hold the faces laterally, as glued plates would (the paper says only that "the
nodes at the bottom of the network were fixed, whereas the nodes at the top were pulled
upwards"): ``"fixed-base"`` holds all three translations of the bottom face (the top face
moves along y only), ``"clamped"`` also holds the top face's x and z translations. Nodal
rotations stay free unless ``held_rotations`` is ``"base"`` (the bottom face's nodal
rotations held as well: Abaqus' ENCASTRE on a fixed face) or ``"both"`` (the top face's too).

At every recorded strain (default every 2.5 %, the solver chooses its own steps in
between) the test records the nominal stress :math:`\sigma = F_y / (L_x L_z)`, the
differential modulus :math:`K = d\sigma/d\varepsilon` from the tangent (one linear solve),
the lateral strains and Poisson ratio, the energies :math:`U_s, U_b, U_t, U_{sh}`, the
nematic order parameter of the current end-to-end fiber vectors, the work of the top
reaction so far, solver counts, and (optionally) local stiffness probes
(:mod:`~fenics_fibers.scenes.probes`). Results are written as each record completes, with
a checkpoint from which ``resume=True`` continues exactly.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from fenics_fibers._mpi import MPI
from fenics_fibers.analysis.curves import critical_strain, finite_difference_modulus, probe_summary
from fenics_fibers.analysis.statistics import fold_change
from fenics_fibers.errors import InputError
from fenics_fibers.io.results import ResultFolder
from fenics_fibers.network.model import Network
from fenics_fibers.network.stats import fiber_vectors, nematic_order
from fenics_fibers.network.validate import require_groups, require_path
from fenics_fibers.problem import Constraint
from fenics_fibers.scenes.beads import BeadOptions, BeadProbes, choose_bead_centres, insert_beads
from fenics_fibers.scenes.probes import LocalProbes, ProbeOptions
from fenics_fibers.scenes.runner import RecordedRun
from fenics_fibers.solver.continuation import ContinuationOptions
from fenics_fibers.solver.minimize import DescentOptions
from fenics_fibers.solver.newton import NewtonOptions
from fenics_fibers.solver.tangent import Tangent

__all__ = ["TensileOptions", "TensileTest", "GLOBAL_COLUMNS", "PROBE_COLUMNS", "record_strains"]

#: loading axis -> (axis index, base face, loaded face)
AXES = {"x": (0, "x0", "x1"), "y": (1, "bottom", "top"), "z": (2, "z0", "z1")}

#: how the base and loaded faces are held (module docstring)
GRIPS = ("sliding", "fixed-base", "clamped")
#: faces whose nodal rotations are held
HELD_ROTATIONS = ("none", "base", "both")

GLOBAL_COLUMNS = [
    "strain", "stress_MPa", "force_uN", "modulus_MPa", "modulus_fd_MPa", "U_stretch", "U_bend", "U_torsion",
    "U_shear", "U_total", "Us_over_Ub", "work_uN_um", "nop", "lateral_strain_x", "lateral_strain_y", "lateral_strain_z",
    "poisson",
    "max_rotation_rad", "newton_iterations", "steps", "fallbacks", "factorizations", "residual", "converged",
    "negative_eigenvalues", "wall_time_s",
]
PROBE_COLUMNS = ["strain", "node", "direction", "method", "k_uN_per_um", "fold_change", "amplitude_um",
                 "k_tangent_uN_per_um", "secant_to_tangent", "work_uN_um", "energy_released_uN_um", "probe_descents",
                 "linear"]
BEAD_COLUMNS = ["strain", "bead", "direction", "method", "k_uN_per_um", "fold_change", "G_eff_Pa"]


def record_strains(max_strain: float, every: float) -> list[float]:
    """Recorded strains 0, every, 2 every, ... and max_strain (rounded to 1e-12).

    Args:
        max_strain: Largest nominal strain (dimensionless, in (0, 5]).
        every: Strain between records (dimensionless, in (0, max_strain]).

    Returns:
        The recorded strains, increasing from 0; the last is ``max_strain``.

    Raises:
        InputError: If either value is out of range.
    """
    if not (np.isfinite(max_strain) and 0 < max_strain <= 5):
        raise InputError("maximum strain must be in (0, 5]", field="max_strain", value=max_strain)
    if not (np.isfinite(every) and 0 < every <= max_strain):
        raise InputError("record interval must be in (0, max_strain]", field="record_every", value=every)
    from fenics_fibers.budget import check_count

    check_count(np.floor(max_strain / every + 1e-9) + 1, "recorded strains", field="record_every",
                value=every, detail="each record writes a row, probes and fields")
    n = int(np.floor(max_strain / every + 1e-9))
    vals = [round(i * every, 12) for i in range(n + 1)]
    if max_strain - vals[-1] > 1e-9:
        vals.append(round(max_strain, 12))
    return vals


@dataclass
class TensileOptions:
    """Options of the tensile test.

    Args:
        axis: Loading axis ``x``, ``y`` (default, the paper's) or ``z``: the base face
            (``x0``, ``bottom``, ``z0``) is held along the axis, the opposite face
            (``x1``, ``top``, ``z1``) is displaced.
        grips: How the two loaded faces are held across the axis: ``sliding`` (free in
            their planes, the default), ``fixed-base`` (the base face's translations all
            zero) or ``clamped`` (both faces held across the axis).
        held_rotations: Faces whose nodal rotations are held at zero: ``none`` (the
            default), ``base`` or ``both`` (base and loaded face).
        max_strain: Largest nominal strain (paper: 0.63, 60 um on 95 um); negative for a
            compression test.
        record_every: Strain between records (paper: 0.025).
        strains: Explicit recorded strains (increasing), instead of the two above.
        model: ``reissner``, ``linear`` or ``truss``.
        element: Discretisation label (``P1P1``, ``P2P1``, ``P2P1-q3``...).
        rotation_update: ``auto``, ``total`` or ``incremental``.
        rotation_interpolation: ``vector`` (the default; None means it too) or ``relative``
            (objective, path independent: the energy is the same under every rotation
            update; linear rotations only), see
            :data:`~fenics_fibers.physics.beam.ROTATION_INTERPOLATIONS` and docs/solver.md.
        E: Young's modulus, MPa.
        nu: Poisson ratio.
        radius: Fiber radius in um overriding the network's, or None.
        probes: Probe options (``count = 0``: no probes).
        beads: Virtual bead probes (``count = 0``: none), see :mod:`~fenics_fibers.scenes.beads`.
        fields: Write VTU fields at every record.
        check_stability: At every record, count the negative eigenvalues of the tangent
            (inertia of an LDL^T factorisation); at a saddle (an unstable branch, e.g. a
            straight compressed fiber past buckling) descend to a stable state first
            (sets ``continuation.check_stability``).
        newton: Newton options.
        continuation: Continuation options.
        descent: Options of the energy-descent fallback (method and iteration limits).
    """

    axis: str = "y"
    grips: str = "sliding"
    held_rotations: str = "none"
    max_strain: float = 0.63
    record_every: float = 0.025
    strains: list[float] | None = None
    model: str = "reissner"
    element: str = "P1P1"
    rotation_update: str = "auto"
    rotation_interpolation: str | None = None
    E: float = 10.0
    nu: float = 0.3
    radius: float | None = None
    probes: ProbeOptions = field(default_factory=ProbeOptions)
    beads: BeadOptions = field(default_factory=BeadOptions)
    fields: bool = True
    check_stability: bool = True
    newton: NewtonOptions = field(default_factory=NewtonOptions)
    continuation: ContinuationOptions = field(default_factory=ContinuationOptions)
    descent: DescentOptions = field(default_factory=DescentOptions)

    def record_points(self) -> list[float]:
        """The recorded strains, validated (from 0, strictly monotonic)."""
        if self.axis not in AXES:
            raise InputError("loading axis must be x, y or z", field="axis", value=self.axis)
        if self.grips not in GRIPS:
            raise InputError(f"grips must be one of {', '.join(GRIPS)}", field="grips", value=self.grips)
        if self.held_rotations not in HELD_ROTATIONS:
            raise InputError(f"held_rotations must be one of {', '.join(HELD_ROTATIONS)}", field="held_rotations",
                             value=self.held_rotations)
        from fenics_fibers.budget import check_count, check_step_count

        if self.strains is None:
            sign = -1.0 if self.max_strain < 0 else 1.0
            check_step_count(abs(self.max_strain), self.continuation.max_step)
            return [sign * v + 0.0 for v in record_strains(abs(self.max_strain), self.record_every)]

        check_count(len(self.strains), "recorded strains", field="strains", value=len(self.strains))
        s = [float(v) for v in self.strains]
        if not s or s[0] != 0.0:
            s = [0.0] + s
        sign = 1.0 if s[-1] >= 0 else -1.0
        check_step_count(max(abs(v) for v in s), self.continuation.max_step)
        for a, b in zip(s, s[1:]):
            if not sign * b > sign * a:
                raise InputError("recorded strains must move away from 0 monotonically", field="strains",
                                 value=[a, b])
        return s

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly parameters."""
        return json.loads(json.dumps(asdict(self), default=str))


def check_truss_rigidity(network: Network, source: object = None) -> None:
    """Maxwell count for a bar network: fewer bars than free degrees of freedom is a mechanism.

    With N nodes and B bars a pin-jointed network in 3D is floppy if B < 3 N - 6 (the
    supports only remove a few more dofs); mean connectivities below 6 (isostatic point)
    always are. Raises :class:`~fenics_fibers.errors.MechanismError`.
    """
    from fenics_fibers.errors import MechanismError

    n, b = network.num_nodes, network.num_elements
    supports = len(network.groups.get("bottom", [])) + len(network.groups.get("top", [])) + 3
    if b < 3 * n - supports:
        raise MechanismError(
            f"{source or 'network'}: as a truss (central forces only) the network is a mechanism: {b} bars for "
            f"{3 * n} nodal dofs (Maxwell count, mean z = {2 * b / n:.2f} < 6 = 2d); sub-isostatic networks only "
            "resist through fiber bending: use --model reissner or linear")


class TensileTest(RecordedRun):
    """A uniaxial tensile test of a network.

    Args:
        network: The network (must have the six faces).
        options: Test options.
        comm: Communicator.
        source: Name of the network file (for messages and metadata).
        energy: Optional energy density law for :class:`~fenics_fibers.physics.beam.BeamSystem`.
    """

    def __init__(self, network: Network, options: TensileOptions | None = None, comm: MPI.Comm = MPI.COMM_WORLD,
                 source: str | None = None, energy=None):  # noqa: ANN001
        self.options = o = options or TensileOptions()
        self.source = source
        self.strains = self.records = o.record_points()
        self.axis, self.base, self.loaded = AXES[o.axis]
        require_groups(network, (self.base, self.loaded), source)
        require_path(network, self.base, self.loaded, source)
        if o.radius is not None:
            network = network.with_radius(o.radius)
        self.node_map = np.arange(network.num_nodes)
        if o.model == "truss":  # a node inside a fiber would be a free hinge of a truss
            network, self.node_map = network.collapse_fibers()
            check_truss_rigidity(network, source)
        self.bead_nodes: list = []
        if o.beads.active:
            b = o.beads
            centres = np.asarray(b.centres, dtype=np.float64) if b.centres else choose_bead_centres(
                network, b.count, b.radius, b.seed, b.region, b.min_fibers)
            network, self.bead_nodes = insert_beads(network, centres, b.radius)
            self.bead_centres = centres
        self.network = network
        a = self.axis
        self.L = float(network.size[a])
        self.work_scale = self.L  # the top face moves by L per unit strain
        self.area = float(np.prod([network.size[i] for i in range(3) if i != a]))
        self.supports = self._supports()
        L, comp = self.L, ["ux", "uy", "uz"][self.axis]
        loaded = [Constraint(self.loaded, [comp], lambda lam: lam * L)]
        if o.grips == "clamped":
            loaded.append(Constraint(self.loaded, [c for c in ("ux", "uy", "uz") if c != comp]))
        o.continuation.check_stability = o.check_stability
        self.build(network, self.supports + loaded, comm, energy=energy)
        self.probes = None
        if o.probes.count > 0 or o.probes.nodes is not None:
            popt = o.probes
            if popt.nodes is not None and o.model == "truss":
                mapped = [int(self.node_map[n]) if 0 <= n < len(self.node_map) else -1 for n in popt.nodes]
                if min(mapped) < 0:
                    raise InputError("probe node is inside a fiber, which the truss model removes",
                                     field="probe_nodes", value=popt.nodes[mapped.index(min(mapped))])
                popt = replace(popt, nodes=mapped)
            self.probes = LocalProbes(self.problem, self.supports, popt, o.newton, base=self.base)
        self.beads = None
        if self.bead_nodes:
            self.beads = BeadProbes(self.problem, self.supports, self.bead_nodes, o.beads.radius, o.beads, o.newton,
                                    base=self.base)
        self.probe_rows: list[dict] = []
        self.bead_rows: list[dict] = []

    field_stem = "stretch"
    load_column = "strain"
    schedule_key = "max_strain"
    load_timer = "stretch"

    def axial_force(self) -> float:
        """Reaction on the loaded face along the axis at the last residual (uN)."""
        return float(self.problem.reactions(self.loaded)[self.axis])

    def driving_force(self) -> float:
        """The axial force (uN): its work over the strain, times L, is the work of the test."""
        return self.axial_force()

    def _supports(self) -> list[Constraint]:
        """Base face held along the axis, plus two pins for the three rigid motions left.

        With axis a and the other axes (b, c): pin A (the base node nearest the base
        face's centre) fixes u_b and u_c, pin B (the base node farthest from A along b)
        fixes u_c. These remove the translations along b and c and the rotation about a.
        With ``grips`` other than ``sliding`` the base face is held in all three
        translations instead, and there are no pins.
        """
        faces = {"none": (), "base": (self.base,), "both": (self.base, self.loaded)}[self.options.held_rotations]
        held = [Constraint(f, ["rx", "ry", "rz"]) for f in faces]
        if self.options.grips != "sliding":
            self.pins = ()
            return [Constraint(self.base, ["ux", "uy", "uz"])] + held
        net = self.network
        a = self.axis
        b, c = [i for i in range(3) if i != a]
        names = ["ux", "uy", "uz"]
        base = net.groups[self.base]
        xb = net.nodes[base]
        centre = net.box.mean(axis=0)
        d = np.linalg.norm(xb[:, [b, c]] - centre[[b, c]], axis=1)
        pa = int(base[np.lexsort((base, d))[0]])
        far = np.abs(xb[:, b] - net.nodes[pa, b])
        pb = int(base[np.lexsort((base, -far))[0]])
        if pa == pb:
            raise InputError("the base face needs two nodes to remove rigid rotations", file=self.source,
                             field=f"group {self.base!r}", value=len(base))
        self.pins = (pa, pb)
        return [Constraint(self.base, [names[a]]),
                Constraint("pinA", [names[b], names[c]], nodes=np.array([pa])),
                Constraint("pinB", [names[c]], nodes=np.array([pb]))] + held


    def _record(self, strain: float, t_start: float, counts0: dict) -> dict:
        p, s, net = self.problem, self.system, self.network
        force = self.axial_force()
        tan = Tangent(p)
        xdot, rates = tan.load_rate()
        tan.destroy()
        self.continuation.set_rate(xdot)  # tangent predictor for the next step
        disp = s.nodal_values()[:, :3]
        vec = fiber_vectors(net, disp)
        lateral = {}
        for i, (lo, hi) in enumerate((("x0", "x1"), ("bottom", "top"), ("z0", "z1"))):
            ok = i != self.axis and lo in net.groups and hi in net.groups
            lateral[i] = ((disp[net.groups[hi], i].mean() - disp[net.groups[lo], i].mean()) / float(net.size[i])
                          if ok else float("nan"))
        lat = [lateral[i] for i in range(3) if i != self.axis]
        row = {
            "strain": strain, "stress_MPa": force / self.area, "force_uN": force,
            "modulus_MPa": rates[self.loaded][self.axis] / self.area, "modulus_fd_MPa": float("nan"),
            "nop": nematic_order(vec, axis=self.axis),
            "lateral_strain_x": lateral[0], "lateral_strain_y": lateral[1], "lateral_strain_z": lateral[2],
            "poisson": -(lat[0] + lat[1]) / (2 * strain) if strain != 0 else float("nan"),
            **self._state_columns(counts0),
        }
        row["factorizations"] += 1  # the tangent of the modulus
        return row

    def _measure(self, strain: float, row: dict) -> None:
        """Probes and beads at a record, and the fold changes against the first record."""
        if self.probes is not None:
            for r in self.probes.measure():
                self.probe_rows.append({"strain": strain, **r, "fold_change": float("nan")})
            row["factorizations"] += self.probes.factorizations
            self.probes.factorizations = 0
        if self.beads is not None:
            for r in self.beads.measure():
                self.bead_rows.append({"strain": strain, **r, "fold_change": float("nan")})
            row["factorizations"] += self.beads.factorizations
            self.beads.factorizations = 0
        self._fold_changes()

    def _after_record(self) -> None:
        finite_difference_modulus(self.rows)

    def _extra_tables(self) -> dict[str, list]:
        return {"probe_rows": self.probe_rows, "bead_rows": self.bead_rows}

    def _restore_tables(self, meta: dict) -> None:
        self.probe_rows, self.bead_rows = meta["probe_rows"], meta["bead_rows"]

    def _fold_changes(self) -> None:
        for rows, who in ((self.probe_rows, "node"), (self.bead_rows, "bead")):
            first = {}
            for r in rows:
                key = (r[who], r["direction"], r["method"])
                if key not in first:
                    first[key] = r["k_uN_per_um"]
                r["fold_change"] = fold_change(r["k_uN_per_um"], first[key])

    # ------------------------------------------------------------- checkpoint
    def _fingerprint(self, options: TensileOptions | None = None, schedule: bool = True) -> str:
        """Hash of the network and the options (if not ``schedule``: without the strain
        schedule and the solver options)."""
        opts = (options or self.options).as_dict()
        # the descent method is solver strategy, and checkpoints written before it was an
        # option must keep their fingerprints
        opts.pop("descent", None)
        # likewise the boundary options at their defaults, which were the only behaviour
        # before they were options
        for key, default in (("grips", "sliding"), ("held_rotations", "none")):
            if opts.get(key) == default:
                opts.pop(key)
        # likewise ``vector``, the only rotation interpolation before it was an option (None means it)
        if opts.get("rotation_interpolation") in (None, "vector"):
            opts.pop("rotation_interpolation", None)
        # likewise the probes' linearity tolerance at its default (0.1)
        if isinstance(opts.get("probes"), dict) and opts["probes"].get("linearity_tolerance") == 0.1:
            opts["probes"].pop("linearity_tolerance")
        if not schedule:
            # the schedule may grow, and the solver strategy may change, on a resume (a
            # stuck run can continue with other solver settings); the physics may not
            for key in ("max_strain", "record_every", "strains", "newton", "continuation"):
                opts.pop(key, None)
        data = json.dumps({"options": opts, "nodes": self.network.num_nodes,
                           "elements": self.network.num_elements,
                           "coords": hashlib.sha256(self.network.nodes.tobytes()).hexdigest()}, sort_keys=True)
        return hashlib.sha256(data.encode()).hexdigest()[:16]

    def _compatible(self, meta: dict, previous_max_strain: float | None = None) -> bool:
        """Same network and options; a longer strain schedule may extend a run.

        Args:
            meta: The checkpoint's metadata.
            previous_max_strain: The maximum strain the run was started with (from its
                meta.json), needed only for checkpoints older than the schedule-free
                fingerprint.
        """
        if meta["fingerprint"] == self._fingerprint():
            return True
        done = [float(r["strain"]) for r in meta["rows"]]
        if not np.allclose(self.strains[: len(done)], done, rtol=0, atol=1e-12):
            return False
        if "fingerprint2" in meta:
            return meta["fingerprint2"] == self._fingerprint(schedule=False)
        # checkpoints written before the schedule-free fingerprint: the old schedule ended
        # at the last recorded strain (a finished run) or at the run's own maximum strain
        candidates = [done[-1]] if done else []
        if previous_max_strain is not None:
            candidates.append(float(previous_max_strain))
        return any(meta["fingerprint"] == self._fingerprint(replace(self.options, max_strain=m, strains=None))
                   for m in candidates)







    def _write_tables(self, out: ResultFolder) -> None:
        out.write_csv("global.csv", self.rows, GLOBAL_COLUMNS)
        if self.probes is not None:
            out.write_csv("probes.csv", self.probe_rows, PROBE_COLUMNS)
            out.write_csv("probe_summary.csv", probe_summary(self.probe_rows))
        if self.beads is not None:
            out.write_csv("beads.csv", self.bead_rows, BEAD_COLUMNS)
            out.write_csv("bead_summary.csv", probe_summary([{**r, "node": r["bead"]} for r in self.bead_rows]))

    def _meta(self) -> dict:
        return {
            "recorded_strains": self.strains, "pins": list(self.pins),
            "probe_nodes": [] if self.probes is None else self.probes.nodes.tolist(),
            "beads": None if self.beads is None else {
                "centres_um": np.asarray(self.bead_centres).tolist(), "radius_um": self.options.beads.radius,
                "nodes": [len(b) for b in self.bead_nodes],
                "note": "beads are rigid only while probing (their fibers are free during the stretch)"},
            "box_um": self.network.box.tolist(), "cross_section_um2": self.area, "eps_cr": critical_strain(self.rows),
        }
