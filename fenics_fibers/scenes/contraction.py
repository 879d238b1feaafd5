r"""A contracting cell in the network: a sphere that pulls the fibers attached to its surface.

Cells sense and remodel the matrix by pulling on it; the paper's question - how local
stiffness and anisotropy follow local strain - is sharpest around such a cell. The cell is
a sphere of radius :math:`R` at centre :math:`c`: the fibers are cut where they cross its
surface and the part inside is removed (:func:`~fenics_fibers.network.inclusions.carve_sphere`),
so every fiber that reached the cell ends on it. The surface nodes move radially,

.. math::

    u_i = -\lambda R\, n_i, \qquad n_i = \frac{x_i - c}{|x_i - c|},

with the load parameter :math:`\lambda` the contraction (the cell radius shrinks to
:math:`(1 - \lambda) R`); their rotations are free (``hinged``, focal adhesions as pins) or
held (``clamped``). The six faces of the box are held in all translations (the far field).
The work :math:`\int P\, d\lambda` of the surface reactions, with
:math:`P = \sum_i r_i \cdot \partial u_i / \partial \lambda` (:meth:`StaticProblem.load_power`),
equals the stored energy until a fiber snaps; the contraction force is :math:`P / R`, the
total inward radial force of the cell (uN).

Every record adds a row to ``global.csv`` and, per shell of reference distance from the
centre, a row to ``profiles.csv``: the mean radial displacement of the nodes
(:math:`u \cdot n`, um, negative inwards), the fiber energy per shell volume (MPa =
uN um / um^3) and the radial order :math:`S_r = \langle (3 (t \cdot n)^2 - 1)/2 \rangle` of
the deformed elements (1: all radial, -1/2: all tangential, 0: random). Probe crosslinks in
every shell give the local stiffness a neighbouring cell would feel, along the radial
direction and across it (the tangent, one factorisation per record): ``probes.csv`` per node,
``probe_summary.csv`` mean +- s.e. per shell of the fold changes against the first record
and of the radial/tangential anisotropy (the cell's analogue of the paper's Y/X).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from fenics_fibers._mpi import MPI
from fenics_fibers.errors import InputError
from fenics_fibers.io.results import ResultFolder
from fenics_fibers.network.inclusions import carve_sphere
from fenics_fibers.network.model import FACES, Network
from fenics_fibers.problem import Constraint
from fenics_fibers.scenes.runner import RecordedRun
from fenics_fibers.scenes.tensile import record_strains
from fenics_fibers.solver.options import ContinuationOptions, DescentOptions, NewtonOptions

__all__ = ["ContractionOptions", "CellContraction", "ATTACHMENTS"]

ATTACHMENTS = ("hinged", "clamped")
GLOBAL_COLUMNS = ["contraction", "radial_displacement_um", "contraction_force_uN", "U_stretch", "U_bend",
                  "U_torsion", "U_shear", "U_total", "Us_over_Ub", "work_uN_um", "max_rotation_rad",
                  "newton_iterations", "steps", "fallbacks", "factorizations", "residual", "converged",
                  "negative_eigenvalues", "wall_time_s"]
PROFILE_COLUMNS = ["contraction", "r_inner_um", "r_outer_um", "nodes", "u_radial_um", "elements",
                   "energy_density_MPa", "radial_order"]
PROBE_COLUMNS = ["contraction", "node", "r_um", "shell", "k_radial_uN_per_um", "k_tangential_uN_per_um",
                 "fold_change_radial", "fold_change_tangential", "anisotropy_rt"]


@dataclass
class ContractionOptions:
    """Options of the cell contraction.

    Args:
        radius: Cell radius R (um).
        centre: Cell centre (um); None: the centre of the box.
        max_contraction: Largest contraction lambda (the surface moves inwards by lambda R).
        record_every: Contraction between records.
        attachment: ``hinged`` (surface nodes free to rotate) or ``clamped``.
        bins: Shells of ``profiles.csv`` between R and the nearest box face.
        probes_per_shell: Crosslinks probed per shell (those nearest the shell's middle;
            0: no probes). Each is probed with the tangent: its stiffness to a point force
            along the radial direction and (mean compliance of two orthogonal ones) the
            tangential directions.
        model, element, E, nu, rotation_update, rotation_interpolation: Beam model
            (:class:`~fenics_fibers.physics.beam.BeamSystem`); E in MPa.
        fiber_radius: Fiber radius (um) overriding the network's, or None.
        fields: Write VTU/XDMF fields at every record.
        newton, continuation, descent: Solver options (docs/options.md).
    """

    radius: float = 5.0
    centre: tuple[float, float, float] | None = None
    max_contraction: float = 0.3
    record_every: float = 0.05
    attachment: str = "hinged"
    bins: int = 8
    probes_per_shell: int = 3
    model: str = "reissner"
    element: str = "P1P1"
    E: float = 10.0
    nu: float = 0.3
    rotation_update: str = "auto"
    rotation_interpolation: str | None = None
    fiber_radius: float | None = None
    fields: bool = True
    newton: NewtonOptions = field(default_factory=NewtonOptions)
    continuation: ContinuationOptions = field(default_factory=ContinuationOptions)
    descent: DescentOptions = field(default_factory=DescentOptions)

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly parameters."""
        return json.loads(json.dumps(asdict(self), default=str))


class CellContraction(RecordedRun):
    """One contracting spherical cell in a network (module docstring).

    Args:
        network: The network (with its six faces).
        options: Contraction options.
        comm: Communicator.
        source: Name of the network file (for messages and metadata).
    """

    field_stem = "contract"
    load_column = "contraction"
    schedule_key = "max_contraction"
    load_timer = "contract"

    def __init__(self, network: Network, options: ContractionOptions | None = None, comm: MPI.Comm = MPI.COMM_WORLD,
                 source: str | None = None):
        self.options = o = options or ContractionOptions()
        self.source = source
        if o.attachment not in ATTACHMENTS:
            raise InputError(f"use {', '.join(ATTACHMENTS)}", field="attachment", value=o.attachment)
        if not 0 < o.max_contraction < 1:
            raise InputError("the contraction must be in (0, 1) of the radius", field="max_contraction",
                             value=o.max_contraction)
        try:
            self.records = record_strains(o.max_contraction, o.record_every)
        except InputError as exc:  # named as the tensile test names them: rename
            raise InputError(exc.message.replace("max_strain", "max_contraction"),
                             field={"max_strain": "max_contraction"}.get(exc.field, exc.field), value=exc.value) from None
        if o.fiber_radius is not None:
            network = network.with_radius(o.fiber_radius)
        self.centre = network.box.mean(axis=0) if o.centre is None else np.asarray(o.centre, dtype=np.float64)
        network, self.surface = carve_sphere(network, self.centre, o.radius, label="cell")
        c, R = self.centre, o.radius

        def radial(lam: float, x: np.ndarray) -> np.ndarray:
            n = x - c
            return -lam * R * n / np.linalg.norm(n, axis=1)[:, None]

        held = [Constraint(f, ["ux", "uy", "uz"]) for f in FACES if f in network.groups]
        cell = [Constraint("cell", ["ux", "uy", "uz"], field=radial)]
        if o.attachment == "clamped":
            cell.append(Constraint("cell", ["rx", "ry", "rz"]))
        self.build(network, held + cell, comm)
        self.r_max = float(np.min(np.minimum(c - network.box[0], network.box[1] - c)))
        self.edges = np.linspace(R, self.r_max, o.bins + 1)
        self.profile_rows: list[dict] = []
        self.probe_rows: list[dict] = []
        self.probe_nodes, self.probe_shells = self._choose_probes()

    def driving_force(self) -> float:
        """Work rate of the cell surface per unit contraction (uN um): R times the contraction force."""
        return self.problem.load_power()

    def _record(self, lam: float, t_start: float, counts0: dict) -> dict:
        R = self.options.radius
        self._profiles(lam)
        return {"contraction": lam, "radial_displacement_um": -lam * R, "contraction_force_uN": self.driving_force() / R,
                **self._state_columns(counts0)}

    def _profiles(self, lam: float) -> None:
        """Rows of ``profiles.csv`` at this record: shells of reference distance from the centre."""
        net, c = self.network, self.centre
        u = self.system.nodal_values()[:, :3]
        x0 = net.nodes
        r_node = np.linalg.norm(x0 - c, axis=1)
        u_rad = np.einsum("ij,ij->i", u, (x0 - c) / np.maximum(r_node, 1e-300)[:, None])
        x = x0 + u
        a, b = net.elements[:, 0], net.elements[:, 1]
        mid0 = 0.5 * (x0[a] + x0[b])
        r_el = np.linalg.norm(mid0 - c, axis=1)
        t = x[b] - x[a]
        t /= np.linalg.norm(t, axis=1)[:, None]
        n = 0.5 * (x[a] + x[b]) - c
        n /= np.linalg.norm(n, axis=1)[:, None]
        order = 1.5 * np.einsum("ij,ij->i", t, n) ** 2 - 0.5
        energy = sum(self.system.element_energies().values())
        for lo, hi in zip(self.edges[:-1], self.edges[1:]):
            nodes = (r_node >= lo) & (r_node < hi)
            els = (r_el >= lo) & (r_el < hi)
            shell = 4.0 / 3.0 * np.pi * (hi**3 - lo**3)
            self.profile_rows.append({
                "contraction": lam, "r_inner_um": lo, "r_outer_um": hi, "nodes": int(nodes.sum()),
                "u_radial_um": float(u_rad[nodes].mean()) if nodes.any() else float("nan"),
                "elements": int(els.sum()), "energy_density_MPa": float(energy[els].sum() / shell),
                "radial_order": float(order[els].mean()) if els.any() else float("nan")})

    def _choose_probes(self) -> tuple[np.ndarray, np.ndarray]:
        """Interior crosslinks (3 or more elements, not on a face or the cell) nearest each shell's middle."""
        net, k = self.network, self.options.probes_per_shell
        r = np.linalg.norm(net.nodes - self.centre, axis=1)
        free = net.node_element_degree >= 3
        for f in (*FACES, "cell"):
            free[net.groups.get(f, [])] = False
        nodes, shells = [], []
        for i, (lo, hi) in enumerate(zip(self.edges[:-1], self.edges[1:])):
            cand = np.nonzero(free & (r >= lo) & (r < hi))[0]
            pick = cand[np.lexsort((cand, np.abs(r[cand] - 0.5 * (lo + hi))))][:k]
            nodes += pick.tolist()
            shells += [i] * len(pick)
        return np.array(nodes, dtype=np.int64), np.array(shells, dtype=np.int64)

    def _measure(self, lam: float, row: dict) -> None:
        """Radial and tangential tangent stiffness of the probe nodes (one factorisation)."""
        if not len(self.probe_nodes):
            return
        from fenics_fibers.analysis.statistics import anisotropy, fold_change
        from fenics_fibers.solver.tangent import Tangent

        tan = Tangent(self.problem)
        blocks = tan.compliance_blocks(self.probe_nodes)
        tan.destroy()
        row["factorizations"] += 1
        x0 = self.network.nodes[self.probe_nodes]
        first = {r["node"]: r for r in self.probe_rows if r["contraction"] == self.records[0]}
        for node, shell, x, C in zip(self.probe_nodes, self.probe_shells, x0, blocks):
            n = (x - self.centre) / np.linalg.norm(x - self.centre)
            t1 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
            t1 /= np.linalg.norm(t1)
            t2 = np.cross(n, t1)
            k_r, k_t = 1.0 / (n @ C @ n), 2.0 / (t1 @ C @ t1 + t2 @ C @ t2)
            ref = first.get(int(node), {"k_radial_uN_per_um": k_r, "k_tangential_uN_per_um": k_t})
            fr, ft = fold_change(k_r, ref["k_radial_uN_per_um"]), fold_change(k_t, ref["k_tangential_uN_per_um"])
            self.probe_rows.append({"contraction": lam, "node": int(node), "r_um": float(np.linalg.norm(x - self.centre)),
                                    "shell": int(shell), "k_radial_uN_per_um": k_r, "k_tangential_uN_per_um": k_t,
                                    "fold_change_radial": fr, "fold_change_tangential": ft,
                                    "anisotropy_rt": anisotropy(fr, ft)})

    def _probe_summary(self) -> list[dict]:
        """Mean +- s.e. over the probes of each shell and record."""
        from fenics_fibers.analysis.statistics import mean_se

        out = []
        for lam in dict.fromkeys(r["contraction"] for r in self.probe_rows):
            for i, (lo, hi) in enumerate(zip(self.edges[:-1], self.edges[1:])):
                sel = [r for r in self.probe_rows if r["contraction"] == lam and r["shell"] == i]
                for q in ("fold_change_radial", "fold_change_tangential", "anisotropy_rt"):
                    m, se, n = mean_se([r[q] for r in sel])
                    out.append({"contraction": lam, "r_inner_um": lo, "r_outer_um": hi, "quantity": q, "mean": m,
                                "se": se, "n": n})
        return out

    def _extra_tables(self) -> dict[str, list]:
        return {"profile_rows": self.profile_rows, "probe_rows": self.probe_rows}

    def _restore_tables(self, meta: dict) -> None:
        self.profile_rows, self.probe_rows = meta["profile_rows"], meta["probe_rows"]

    def _write_tables(self, out: ResultFolder) -> None:
        out.write_csv("global.csv", self.rows, GLOBAL_COLUMNS)
        out.write_csv("profiles.csv", self.profile_rows, PROFILE_COLUMNS)
        if len(self.probe_nodes):
            out.write_csv("probes.csv", self.probe_rows, PROBE_COLUMNS)
            out.write_csv("probe_summary.csv", self._probe_summary())

    def _meta(self) -> dict:
        return {"recorded_contractions": self.records, "cell": {"centre_um": self.centre.tolist(),
                "radius_um": self.options.radius, "surface_nodes": len(self.surface)},
                "probe_nodes": self.probe_nodes.tolist(),
                "box_um": self.network.box.tolist()}

    def _fingerprint(self, options: ContractionOptions | None = None, schedule: bool = True) -> str:
        """Hash of the network and the options (without the schedule and solver if not ``schedule``)."""
        opts = (options or self.options).as_dict()
        if not schedule:
            for key in ("max_contraction", "record_every", "newton", "continuation", "descent"):
                opts.pop(key, None)
        data = json.dumps({"options": opts, "nodes": self.network.num_nodes,
                           "coords": hashlib.sha256(self.network.nodes.tobytes()).hexdigest()}, sort_keys=True)
        return hashlib.sha256(data.encode()).hexdigest()[:16]
