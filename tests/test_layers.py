"""The package layers hold: what each package may import (README, "Architecture").

Read from the source with ``ast`` (every ``import`` and ``from ... import``, also inside functions), so a
lazy import inside a function counts as much as one at the top of a module.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _imports(package: str, root: Path = ROOT) -> dict[str, set[str]]:
    """``{module path: top-level packages it imports}`` for every ``.py`` under ``package``."""
    out: dict[str, set[str]] = {}
    for path in sorted((root / package).rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        names: set[str] = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
        out[path.relative_to(root).as_posix()] = names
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
    for path in sorted((root / package).rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        names: set[str] = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names.update(a.name for a in node.names if a.name.split(".")[0] == "api")
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                if node.module == "api":
                    names.update(f"api.{a.name}" for a in node.names)
                elif node.module.startswith("api."):
                    names.add(node.module)
        if names:
            out[path.relative_to(root).as_posix()] = names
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
