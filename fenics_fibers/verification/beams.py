"""The straight test beam of the verification cases, and the solver plumbing they share.

A beam of length :data:`LENGTH` (um) on the oblique axis :data:`AXIS`, loaded along
:data:`NORMAL` and bent about :data:`BINORMAL`, so that no coordinate alignment can hide
an error; E = 10 MPa, nu = 0.3, solid circular sections (:class:`Section`). Units: um,
uN, MPa.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

import fenics_fibers._mpi  # noqa: F401  (MPI first)
from fenics_fibers._mpi import MPI
from fenics_fibers.mesh import create_network_mesh
from fenics_fibers.network.shapes import straight_beam
from fenics_fibers.physics.beam import BeamSystem, Discretisation
from fenics_fibers.physics.material import Material
from fenics_fibers.problem import StaticProblem
from fenics_fibers.solver.continuation import Continuation, ContinuationOptions
from fenics_fibers.solver.newton import NewtonOptions, NewtonSolver

__all__ = [
    "AXIS", "NORMAL", "BINORMAL", "LENGTH", "Section", "build", "CONT_NEWTON", "polish", "release",
    "converged_continuation", "observed_orders", "energy_parts_error", "solve_at_full_load",
]

#: Oblique beam axis (not aligned with any coordinate axis or plane), its unit normal
#: (the load / bending direction) and the binormal (moment axis).
AXIS = np.array([1.0, 2.0, 2.0]) / 3.0
NORMAL = np.cross(AXIS, [0.0, 0.0, 1.0]) / np.linalg.norm(np.cross(AXIS, [0.0, 0.0, 1.0]))
BINORMAL = np.cross(AXIS, NORMAL)
LENGTH = 10.0  # um


@dataclass(frozen=True)
class Section:
    """Stiffnesses of a solid circular section (independent of the library's code).

    Args:
        r: Radius (um).
        E: Young's modulus (MPa).
        nu: Poisson ratio.
    """

    r: float
    E: float = 10.0
    nu: float = 0.3

    @property
    def A(self) -> float:  # noqa: N802
        """Area pi r^2 (um^2)."""
        return math.pi * self.r**2

    @property
    def I(self) -> float:  # noqa: N802,E743
        """Second moment of area pi r^4 / 4 (um^4)."""
        return math.pi * self.r**4 / 4

    @property
    def J(self) -> float:  # noqa: N802
        """Polar moment pi r^4 / 2 (um^4)."""
        return math.pi * self.r**4 / 2

    @property
    def G(self) -> float:  # noqa: N802
        """Shear modulus E / (2 (1 + nu)) (MPa)."""
        return self.E / (2 * (1 + self.nu))

    @property
    def ks(self) -> float:
        """Shear coefficient of a solid circle, 6 (1 + nu) / (7 + 6 nu)."""
        return 6 * (1 + self.nu) / (7 + 6 * self.nu)

    @property
    def EA(self) -> float:  # noqa: N802
        """Axial stiffness (uN)."""
        return self.E * self.A

    @property
    def EI(self) -> float:  # noqa: N802
        """Bending stiffness (uN um^2)."""
        return self.E * self.I

    @property
    def GJ(self) -> float:  # noqa: N802
        """Torsional stiffness (uN um^2)."""
        return self.G * self.J

    @property
    def GAs(self) -> float:  # noqa: N802
        """Shear stiffness k_s G A (uN)."""
        return self.ks * self.G * self.A


# ---------------------------------------------------------------------------- plumbing
def build(N: int, r: float, disc: Discretisation, model: str = "reissner", comm=MPI.COMM_WORLD,  # noqa: ANN001
          direction=AXIS, rotation_update: str = "total", length: float = LENGTH,  # noqa: ANN001
          rotation_interpolation: str | None = None):
    """A straight beam of N elements and its :class:`BeamSystem` (E = 10 MPa, nu = 0.3)."""
    net = straight_beam(length, N, r, direction)
    nm = create_network_mesh(net, comm)
    system = BeamSystem(nm, model=model, material=Material(E=10.0, nu=0.3), discretisation=disc,
                        rotation_update=rotation_update, rotation_interpolation=rotation_interpolation)
    return net, system


#: Newton options for continuation. The absolute tolerance is looser than the default
#: (1e-13 EA): the round-off floor of the force residual grows like eps EA |u| / h and
#: reaches 1e-13 EA for large displacements on fine meshes (see docs/verification.md);
#: every recorded state is then polished by :func:`polish` down to round-off.
CONT_NEWTON = dict(atol=1e-11, rtol=1e-10)


def polish(problem: StaticProblem, iterations: int = 2) -> None:
    """A fixed number of extra Newton iterations (no convergence test): round-off level.

    Workaround for the Continuation's own polish, whose tolerance (1e-2 x atol) lies
    below the round-off floor of the residual and raises ConvergenceError on
    converged states (see docs/verification.md).
    """
    solver = getattr(problem, "_verify_polisher", None)
    if solver is None:
        solver = NewtonSolver(problem, NewtonOptions(rtol=1e-300, atol=1e-300, max_iterations=iterations,
                                                     detect_cycles=False, divergence_factor=1e300))
        problem._verify_polisher = solver  # type: ignore[attr-defined]
    solver.solve()
    problem.to_vec(problem.x)
    problem.residual(problem.x, problem.b)  # reactions at the polished state


def solve_at_full_load(problem: StaticProblem, what: str, polish_iterations: int = 1):  # noqa: ANN201
    """Solve ``problem`` at load 1 in one Newton solve, polish, and free the solver.

    Args:
        problem: The problem (its load set to 1 here).
        what: The case, named in the error.
        polish_iterations: Newton iterations of the polish (see :func:`polish`).

    Returns:
        The Newton result (``iterations``, ``reason``...).

    Raises:
        RuntimeError: Newton did not converge.
    """
    problem.set_load(1.0)
    newton = NewtonSolver(problem, NewtonOptions())
    res = newton.solve()
    if not res.converged:
        raise RuntimeError(f"{what}: {res.reason}")
    polish(problem, polish_iterations)
    release(problem, newton)
    return res


def release(problem: StaticProblem, *solvers) -> None:  # noqa: ANN002
    """Destroy the SNES of every solver used on ``problem`` (and the polisher).

    Workaround: a NewtonSolver's SNES keeps references to the solver's bound methods, a
    cycle through a PETSc object that Python's garbage collector cannot break, so the
    problem, its mesh and their MPI communicators are never freed; after a few hundred
    problems in one process MPICH runs out of communicators (MPI_COMM_NULL abort).
    """
    pol = getattr(problem, "_verify_polisher", None)
    for s in (*solvers, pol):
        if s is not None:
            s.destroy()
    problem._verify_polisher = None  # type: ignore[attr-defined]


def converged_continuation(problem: StaticProblem, targets, on_record=None, initial_step: float = 0.05,  # noqa: ANN001
                           max_step: float | None = None, check_stability: bool = True) -> Continuation:
    """Run the Continuation engine through ``targets``; polish and call ``on_record`` at each.

    ``check_stability=False`` for benchmarks that follow a branch known to be unstable in
    3D (the roll-up circle under an axial end moment is stable only in its plane).
    """
    cont = Continuation(problem, newton=NewtonOptions(**CONT_NEWTON),
                        options=ContinuationOptions(initial_step=initial_step, max_step=max_step, polish=1.0,
                                                    check_stability=check_stability))

    def rec(lam: float) -> None:
        polish(problem)
        if on_record:
            on_record(lam)

    try:
        cont.run(list(targets), on_record=rec)
    finally:
        release(problem, cont.solver)
    return cont


def observed_orders(hs, errors) -> list[float | None]:  # noqa: ANN001
    """Observed orders log(e_i-1 / e_i) / log(h_i-1 / h_i) (None for the first and at round-off)."""
    out: list[float | None] = [None]
    for i in range(1, len(hs)):
        e0, e1 = errors[i - 1], errors[i]
        # errors at round-off level (exact discrete solutions) have no order
        ok = e0 > 1e-11 and e1 > 1e-11 and math.isfinite(e0) and math.isfinite(e1)
        out.append(math.log(e0 / e1) / math.log(hs[i - 1] / hs[i]) if ok else None)
    return out


def energy_parts_error(system: BeamSystem) -> float:
    """Relative difference |sum of the energy parts - energy form| / energy form of ``system``."""
    parts = system.energies()
    total = system.total_energy()
    return abs(sum(parts[k] for k in ("stretch", "bending", "torsion", "shear")) - total) / max(abs(total), 1e-300)

