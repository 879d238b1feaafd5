"""Solvers: Newton (PETSc SNES), continuation, the energy-descent fallback, arc length, tangents."""
