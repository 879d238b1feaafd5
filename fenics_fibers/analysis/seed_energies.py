r"""The paper's energy estimators (Koren et al., Methods 2.2, Eqs. 5-7), from a deformed network.

The paper does not integrate the beams' strain energy: it post-processes the nodal output of
Abaqus (positions and the total rotation vectors ``UR``) element by element,

.. math::

    U_s \approx \tfrac{EA}{2} \sum_i l_i\, \varepsilon_i^2, \qquad
    \varepsilon_i = \ln\frac{l_i}{L_i} \quad\text{(Eq. 5, logarithmic strain of the chord)},

    U_b \approx \tfrac{EI}{2} \sum_i l_i \Big|\frac{(\theta_{2,i} - \theta_{1,i})_\perp}{l_i}\Big|^2
    \quad\text{(Eq. 6)}, \qquad
    U_t \approx \tfrac{GJ}{2} \sum_i l_i \Big(\frac{(\theta_{2,i} - \theta_{1,i})\cdot s_i}{l_i}\Big)^2
    \quad\text{(Eq. 7)},

with :math:`\theta` the nodal rotation vectors, :math:`s_i` the element's axis and
:math:`(\cdot)_\perp` the part perpendicular to it, :math:`G = E / (2 (1 + \nu))`,
:math:`J = 2 I`. The difference of two rotation vectors is the relative rotation only when
the rotations are small: for nodes that have both turned by a large angle it over-states the
relative rotation (the inverse of the exponential map's differential), so Eq. 6 over-states
the bending energy of fibers that have re-oriented. fenics-fibers' own energies
(:meth:`~fenics_fibers.physics.beam.BeamSystem.energies`) integrate the exact strain measures;
these estimators exist to compare with the paper on its own terms (docs/results.md).

The paper does not say whether :math:`s_i` and :math:`l_i` are the reference or the current
element axis and length. ``axis`` chooses the axis (default: current, as Abaqus reports beam
section quantities in the current frame); the length :math:`l_i` of Eqs. 5-7 is taken as the
reference length (the other choice changes the sums by the order of the axial strain).

Serial post-processing (numpy): call it on one rank with the whole network.
Units: um, MPa, uN um.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import numpy.typing as npt

from fenics_fibers.errors import InputError

__all__ = ["read_record", "seed_energies", "seed_energies_from_vtu"]


def seed_energies(reference: npt.ArrayLike, displacement: npt.ArrayLike, rotation: npt.ArrayLike,
                  elements: npt.ArrayLike, radius: npt.ArrayLike, E: float, nu: float,
                  axis: str = "current") -> dict[str, float]:
    """The paper's Eqs. 5-7 summed over the elements.

    Args:
        reference: Reference node coordinates (N, 3), um.
        displacement: Nodal displacements (N, 3), um.
        rotation: Total nodal rotation vectors (N, 3), rad (axis times angle, as Abaqus ``UR``).
        elements: Element node pairs (M, 2).
        radius: Fiber radius per element (M,) or one value, um.
        E: Young's modulus, MPa.
        nu: Poisson ratio (G = E / (2 (1 + nu))).
        axis: ``"current"`` or ``"reference"``: the element axis s of Eqs. 6-7.

    Returns:
        ``{"stretch", "bending", "torsion"}``: the estimates of U_s, U_b, U_t in uN um.
    """
    if axis not in ("current", "reference"):
        raise InputError("expected 'current' or 'reference'", field="axis", value=axis)
    X = np.asarray(reference, dtype=np.float64).reshape(-1, 3)
    u = np.asarray(displacement, dtype=np.float64).reshape(-1, 3)
    th = np.asarray(rotation, dtype=np.float64).reshape(-1, 3)
    cells = np.asarray(elements, dtype=np.int64).reshape(-1, 2)
    r = np.broadcast_to(np.asarray(radius, dtype=np.float64), (len(cells),))
    if u.shape != X.shape or th.shape != X.shape:
        raise InputError(f"expected {X.shape} arrays like the coordinates, got displacement {u.shape} "
                         f"and rotation {th.shape}", field="displacement/rotation")
    a, b = cells[:, 0], cells[:, 1]
    d0 = X[b] - X[a]
    d = d0 + u[b] - u[a]
    L = np.linalg.norm(d0, axis=1)
    length = np.linalg.norm(d, axis=1)
    if np.any(L <= 0) or np.any(length <= 0):
        raise InputError("an element has zero length", field="elements")
    area, inertia = math.pi * r**2, math.pi * r**4 / 4.0
    G = E / (2.0 * (1.0 + nu))
    s = d / length[:, None] if axis == "current" else d0 / L[:, None]
    dtheta = th[b] - th[a]
    twist = np.sum(dtheta * s, axis=1)
    bend = dtheta - twist[:, None] * s
    return {"stretch": float(np.sum(0.5 * E * area * L * np.log(length / L) ** 2)),
            "bending": float(np.sum(0.5 * E * inertia * np.sum(bend**2, axis=1) / L)),
            "torsion": float(np.sum(0.5 * G * 2.0 * inertia * twist**2 / L))}


def read_record(path: str | os.PathLike) -> dict:
    """The arrays of one record's VTU file that the estimators and the comparison need.

    Args:
        path: A ``fields/*.vtu`` file of a run (point data ``displacement`` and ``rotation``,
            cell data ``radius`` and ``energy_*``; reference points with
            ``deformed_position``, or deformed points in files written before that).

    Returns:
        ``{"reference", "displacement", "rotation", "elements", "radius"}`` (um, rad) and
        ``"exact"``: fenics-fibers' integrated ``{"stretch", "bending", "torsion", "shear"}``
        in uN um.
    """
    import meshio

    path = Path(path)
    try:
        m = meshio.read(path)
    except Exception as exc:  # noqa: BLE001  (meshio raises many types)
        raise InputError(f"unreadable VTU file ({exc})", file=path) from None
    missing = [k for k in ("displacement", "rotation") if k not in m.point_data]
    missing += [k for k in ("radius", "energy_stretch", "energy_bending", "energy_torsion", "energy_shear")
                if k not in m.cell_data]
    if missing or len(m.cells) != 1 or m.cells[0].type != "line":
        raise InputError(f"not a fenics-fibers record (missing {missing or 'a single line cell block'})",
                         file=path)
    u = np.asarray(m.point_data["displacement"])
    reference = m.points if "deformed_position" in m.point_data else m.points - u
    return {"reference": reference, "displacement": u, "rotation": np.asarray(m.point_data["rotation"]),
            "elements": m.cells[0].data, "radius": np.asarray(m.cell_data["radius"][0]),
            "exact": {k: float(np.sum(m.cell_data[f"energy_{k}"][0]))
                      for k in ("stretch", "bending", "torsion", "shear")}}


def seed_energies_from_vtu(path: str | os.PathLike, E: float, nu: float,
                           axis: str = "current") -> dict[str, dict[str, float]]:
    """The paper's estimators and fenics-fibers' own energies of one record's VTU file.

    Args:
        path: A ``fields/*.vtu`` file of a run (see :func:`read_record`).
        E: Young's modulus of the run, MPa (its meta.json).
        nu: Poisson ratio of the run.
        axis: See :func:`seed_energies`.

    Returns:
        ``{"seed": {...}, "exact": {"stretch", "bending", "torsion", "shear"}}`` in uN um.
    """
    rec = read_record(path)
    seed = seed_energies(rec["reference"], rec["displacement"], rec["rotation"], rec["elements"], rec["radius"],
                         E, nu, axis)
    return {"seed": seed, "exact": rec["exact"]}
