"""The package layers hold: what each package may import (README, "Architecture").

Read from the source with ``ast`` (every ``import`` and ``from ... import``, also inside functions), so a
lazy import inside a function counts as much as one at the top of a module.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


#: One import statement: ``(module, names)``; ``module`` is ``None`` for ``import a.b, c`` (names
#: ``["a.b", "c"]``) and the module of ``from module import names`` (absolute imports only).
Statement = tuple[str | None, list[str]]


def _statements(package: str, root: Path = ROOT) -> Iterator[tuple[Path, list[Statement]]]:
    """Every ``.py`` under ``package`` (path relative to ``root``) with its import statements, lazy
    ones inside functions included."""
    for path in sorted((root / package).rglob("*.py")):
        stmts: list[Statement] = []
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
            if isinstance(node, ast.Import):
                stmts.append((None, [a.name for a in node.names]))
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                stmts.append((node.module, [a.name for a in node.names]))
        yield path.relative_to(root), stmts


def _imports(package: str, root: Path = ROOT) -> dict[str, set[str]]:
    """``{module path: top-level packages it imports}`` for every ``.py`` under ``package``."""
    out: dict[str, set[str]] = {}
    for rel, stmts in _statements(package, root):
        names: set[str] = set()
        for module, aliases in stmts:
            names.update(n.split(".")[0] for n in (aliases if module is None else [module]))
        out[rel.as_posix()] = names
    return out


@pytest.mark.parametrize(
    ("package", "forbidden"),
    [
        ("controller", {"api", "plant_sim", "pvdr"}),  # the core knows no HTTP and no simulator
        ("api", {"plant_sim", "pvdr"}),  # the controller service needs no simulator
        ("plant_sim", {"pvdr"}),  # the command line composes the packages; none of them imports it
    ],
)
def test_package_does_not_import(package, forbidden):
    bad = {mod: sorted(names & forbidden) for mod, names in _imports(package).items() if names & forbidden}
    assert not bad, f"{package} imports {bad}"


def _api_modules(package: str, root: Path = ROOT) -> dict[str, set[str]]:
    """``{module path: api modules it imports}`` (dotted names under ``api``) for ``package``."""
    out: dict[str, set[str]] = {}
    for rel, stmts in _statements(package, root):
        names: set[str] = set()
        for module, aliases in stmts:
            if module is None:
                names.update(n for n in aliases if n.split(".")[0] == "api")
            elif module == "api":
                names.update(f"api.{n}" for n in aliases)
            elif module.startswith("api."):
                names.add(module)
        if names:
            out[rel.as_posix()] = names
    return out


def test_plant_reaches_the_controller_only_through_the_client():
    """The simulator imports nothing of the service but its client interface (``api.client``); which
    controller it drives (HTTP, in-process) is chosen by the caller (the ``pvdr`` command line)."""
    bad = {m: sorted(n - {"api.client"}) for m, n in _api_modules("plant_sim").items() if n - {"api.client"}}
    assert not bad, f"plant_sim imports {bad}"


def test_the_scan_sees_imports_inside_functions(tmp_path):
    pkg = tmp_path / "core"
    pkg.mkdir()
    (pkg / "m.py").write_text("def f():\n    from api.client import X\n    import plant_sim.ewh\n")
    assert _imports("core", tmp_path) == {"core/m.py": {"api", "plant_sim"}}
    (pkg / "n.py").write_text("from api import inprocess\nfrom api.client import X\nimport api.errors\n")
    assert _api_modules("core", tmp_path)["core/n.py"] == {"api.inprocess", "api.client", "api.errors"}


def _module_graph(package: str, root: Path = ROOT) -> dict[str, set[str]]:
    """``{module: modules of the same package it imports}`` (dotted names, lazy imports included)."""
    graph: dict[str, set[str]] = {}
    for rel, stmts in _statements(package, root):
        parts = rel.with_suffix("").parts
        deps: set[str] = set()
        for module, aliases in stmts:
            deps.update(aliases if module is None else [module, *(f"{module}.{n}" for n in aliases)])
        graph[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = deps
    return {m: {d for d in deps if d in graph and d != m} for m, deps in graph.items()}


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph`` (its modules in order), or ``None``."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        path.append(m)
        for d in sorted(graph[m]):
            if state.get(d) == 1:
                return [*path[path.index(d) :], d]
            if d not in state and (found := visit(d)):
                return found
        path.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (found := visit(m)):
            return found
    return None


@pytest.mark.parametrize("package", ["controller", "api", "plant_sim", "pvdr"])
def test_no_import_cycle_inside_a_package(package):
    assert _cycle(_module_graph(package)) is None


def test_the_cycle_check_finds_a_lazy_cycle(tmp_path):
    pkg = tmp_path / "p"
    pkg.mkdir()
    (pkg / "a.py").write_text("from p.b import f\n")
    (pkg / "b.py").write_text("def f():\n    from p import a\n")
    assert _cycle(_module_graph("p", tmp_path)) == ["p.a", "p.b", "p.a"]


#: ``plant_sim``'s sub-packages and top modules from the top down (docs/architecture.md's diagram).
PLANT_FLOORS = (
    "reproduce",
    "studies",
    "loop",
    "plots",
    "inputs",
    "forecast",
    "devices",
    "grid",
    "timebase",
    "errors",
)


def test_plant_sub_packages_import_only_those_below_them():
    graph = {m: deps for m, deps in _module_graph("plant_sim").items() if m != "plant_sim"}
    unit = {
        m: m.split(".")[1] for m in {*graph, *(d for deps in graph.values() for d in deps)} - {"plant_sim"}
    }
    assert set(unit.values()) <= set(PLANT_FLOORS), sorted(set(unit.values()) - set(PLANT_FLOORS))
    up = sorted(
        f"{m} -> {d}"
        for m, deps in graph.items()
        for d in deps - {"plant_sim"}
        if PLANT_FLOORS.index(unit[d]) < PLANT_FLOORS.index(unit[m])
    )
    assert not up, f"imports that run up: {up}"
