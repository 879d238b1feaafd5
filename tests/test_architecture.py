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


# ------------------------------------------------------------------ the whole package
PACKAGE = SOLVER.parent

#: Layers of the package, bottom up: a module may import only from its own unit or a
#: lower layer (data flows network -> mesh -> model -> solve -> results -> reports; the
#: command line sits on top and nothing imports it).
LAYERS = [
    {"errors", "_mpi"},
    {"units", "budget"},
    {"network"},
    {"io", "mesh"},
    {"physics", "analysis"},
    {"problem", "plotting"},
    {"solver"},
    {"scenes", "verification"},
    {"cli"},
    {"__main__"},
]
RANK = {unit: i for i, layer in enumerate(LAYERS) for unit in layer}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path) -> list[str]:
    """Every ``fenics_fibers`` module a file imports, at the top or inside a function."""
    tree = ast.parse(path.read_text())
    here = _module_name(path).split(".")
    out = []
    for n in ast.walk(tree):
        if isinstance(n, ast.ImportFrom):
            if n.level:  # relative import
                base = here[: len(here) - n.level + (1 if path.name == "__init__.py" else 0)]
                mod = ".".join(base + ([n.module] if n.module else []))
            else:
                mod = n.module or ""
            out.append(mod)
            out += [f"{mod}.{a.name}" for a in n.names]  # "from package import module"
        elif isinstance(n, ast.Import):
            out += [a.name for a in n.names]
    return [m for m in out if m == "fenics_fibers" or m.startswith("fenics_fibers.")]


def _unit(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


FILES = sorted(PACKAGE.rglob("*.py"))


def test_every_unit_has_a_layer():
    units = {_unit(_module_name(p)) for p in FILES} - {"__init__"}
    assert units <= set(RANK), f"place these in LAYERS: {sorted(units - set(RANK))}"


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_only_go_down(path):
    me = _unit(_module_name(path))
    if me == "__init__":
        return  # the package face re-exports
    names = {_module_name(p) for p in FILES}
    up = [m for m in _imports(path) if m in names and m != "fenics_fibers" and _unit(m) != me
          and RANK.get(_unit(m), 99) >= RANK[me]]
    assert not up, f"{path.relative_to(PACKAGE)} ({me}, layer {RANK[me]}) imports upward: {up}"


def test_no_import_cycle_between_modules():
    names = {_module_name(p): p for p in FILES}
    graph = {m: {i for i in _imports(p) if i in names and i != m} for m, p in names.items()}
    # a package's __init__ is imported by each of its modules; leave those arrows out
    graph = {m: {i for i in deps if not m.startswith(i + ".")} for m, deps in graph.items()}
    index, low, stack, on, cycles = {}, {}, [], set(), []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    assert not cycles, f"modules importing each other: {cycles}"


def test_options_page_is_generated_from_the_definition():
    from fenics_fibers.solver.options import options_reference

    page = (PACKAGE.parent / "docs" / "options.md").read_text()
    assert page.endswith(options_reference()), "docs/options.md is stale: regenerate its table"
