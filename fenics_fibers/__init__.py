"""fenics-fibers: mechanics of 3D random fiber networks with nonlinear beams in FEniCSx.

Units throughout: micrometres (um), micronewtons (uN), megapascals (MPa = uN/um^2).

The package is layered; data flows one way:

network (generation, statistics) -> io (files) -> mesh (distributed DOLFINx mesh)
-> physics (beam energies in UFL) -> solver (continuation) -> scenes (tensile test,
probes) -> analysis -> plotting / cli.

``import fenics_fibers`` is light: DOLFINx is only loaded by the modules that need it.
With the PyPI wheel of DOLFINx it loads ``dolfinx_solver`` first (0.4 s), which decides
the MPI library, so importing any module of the package before ``mpi4py``, ``petsc4py``
or ``dolfinx`` is safe.
"""

from __future__ import annotations

try:  # the PyPI wheel (extra ``wheel``); absent with conda-forge, Debian or Spack DOLFINx
    import dolfinx_solver  # noqa: F401
except ImportError:  # pragma: no cover - depends on the installation
    pass

__version__ = "0.1.0"

__all__ = ["__version__"]
