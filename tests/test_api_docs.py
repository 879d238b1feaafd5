"""The package's documentation policy, checked on the source (no import, no MPI).

Every module has a docstring; every module that defines public names lists them in
``__all__`` (and only names it defines or imports); every public function, class and
method has a docstring (CONTRIBUTING.md: "every public function has a docstring with units").
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "fenics_fibers"
MODULES = sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def _all_names(tree: ast.Module) -> list[str] | None:
    for node in tree.body:
        target = None
        if isinstance(node, ast.Assign) and len(node.targets) == 1:
            target, value = node.targets[0], node.value
        elif isinstance(node, ast.AnnAssign):
            target, value = node.target, node.value
        if isinstance(target, ast.Name) and target.id == "__all__":
            return [ast.literal_eval(e) for e in value.elts]  # type: ignore[union-attr]
    return None


def _defined(tree: ast.Module) -> set[str]:
    names: set[str] = set()
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
        elif isinstance(node, ast.Assign):
            names.update(t.id for t in node.targets if isinstance(t, ast.Name))
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
    return names


def _public(body: list[ast.stmt]) -> list[ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef]:
    """The functions and classes of a body whose names do not start with an underscore."""
    return [n for n in body
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and not n.name.startswith("_")]


def _undocumented(body: list[ast.stmt], prefix: str = "") -> list[str]:
    missing = []
    for node in _public(body):
        if not ast.get_docstring(node):
            missing.append(f"{prefix}{node.name} (line {node.lineno})")
        if isinstance(node, ast.ClassDef):
            missing += _undocumented(node.body, f"{node.name}.")
    return missing


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PACKAGE.parent)))
def test_module_documents_its_public_api(path: Path) -> None:
    tree = ast.parse(path.read_text(), filename=str(path))
    assert ast.get_docstring(tree), f"{path}: no module docstring"
    missing = _undocumented(tree.body)
    assert not missing, f"{path}: public names without a docstring: {', '.join(missing)}"
    public = [n.name for n in _public(tree.body)]
    names = _all_names(tree)
    if public and path.name != "__main__.py":
        assert names is not None, f"{path}: defines {public[:3]} ... but has no __all__"
    if names is not None:
        unknown = sorted(set(names) - _defined(tree))
        assert not unknown, f"{path}: __all__ lists names the module does not define: {unknown}"


def test_the_checks_can_fail() -> None:
    """The helpers flag what the policy forbids (so a green run means something)."""
    tree = ast.parse('"""m"""\n__all__ = ["f", "ghost"]\ndef f(x):\n    return x\nclass C:\n'
                     '    """c"""\n    def g(self):\n        pass\n')
    assert _undocumented(tree.body) == ["f (line 3)", "C.g (line 7)"]
    assert sorted(set(_all_names(tree)) - _defined(tree)) == ["ghost"]
    assert _all_names(ast.parse("def f():\n    pass\n")) is None
