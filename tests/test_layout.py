"""The layering of the three packages and the size of their modules.

bayesprog ← programs ← fingerprint_slam (an arrow: "is imported by"): the engine imports
nothing of the project, the programs only the engine.  A module longer than 500 lines says
why in its docstring (a line starting "Length:").
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
ALLOWED = {"bayesprog": {"bayesprog"}, "programs": {"bayesprog", "programs"}}


def _modules(package: str):
    return sorted((ROOT / package).rglob("*.py"))


def _imported(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_a_package_imports_only_the_layers_below_it(package):
    project = {"bayesprog", "programs", "fingerprint_slam"}
    for path in _modules(package):
        wrong = (_imported(path) & project) - ALLOWED[package]
        assert not wrong, f"{path.relative_to(ROOT)} imports {sorted(wrong)}"


@pytest.mark.parametrize("package", ["bayesprog", "programs", "fingerprint_slam"])
def test_long_modules_say_why(package):
    for path in _modules(package):
        lines = path.read_text(encoding="utf-8").count("\n")
        if lines > 500:
            doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
            assert "Length:" in doc, f"{path.relative_to(ROOT)} has {lines} lines"
