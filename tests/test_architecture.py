"""Layering rules of the package, checked on the source (no import, no MPI).

The solver knows forms and dof layouts, not beams or networks (issue 28): its modules
import nothing from ``physics``, ``network``, ``mesh``, ``scenes``, ``analysis`` or
``plotting``, and reach the structure only through ``StaticProblem.layout``
(:class:`fenics_fibers.problem.DofLayout`). ``solver/state.py`` (the checkpoint of a beam
system in network numbering) is the one module still allowed to read the mesh numbering.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SOLVER = Path(__file__).resolve().parents[1] / "fenics_fibers" / "solver"
FORBIDDEN_PACKAGES = ("fenics_fibers.physics", "fenics_fibers.network", "fenics_fibers.mesh",
                      "fenics_fibers.scenes", "fenics_fibers.analysis", "fenics_fibers.plotting")
#: attributes that walk from a problem into the beam network or its mesh numbering
FORBIDDEN_ATTRIBUTES = {"nm", "network", "vertex_node", "vertex_dofs", "cell_element"}
ALLOWED = {"state.py": FORBIDDEN_ATTRIBUTES}


@pytest.mark.parametrize("path", sorted(SOLVER.glob("*.py")), ids=lambda p: p.name)
def test_solver_modules_know_layouts_not_networks(path):
    tree = ast.parse(path.read_text())
    imports = [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module]
    imports += [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    bad = [m for m in imports if m.startswith(FORBIDDEN_PACKAGES)]
    assert not bad, f"{path.name} imports {bad}"
    allowed = ALLOWED.get(path.name, set())
    walks = sorted({(n.attr, n.lineno) for n in ast.walk(tree) if isinstance(n, ast.Attribute)
                    and n.attr in FORBIDDEN_ATTRIBUTES - allowed})
    assert not walks, f"{path.name} reaches into the network or mesh numbering: {walks}"
