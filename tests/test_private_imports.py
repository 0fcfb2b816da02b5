"""No module imports another module's private (underscore) names: what crosses a module
boundary is public and documented. Read with ``ast`` over every package module."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("diffdrive_env", "deduction", "baselines", "benchmarks")


def _private_imports() -> list[str]:
    found = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            tree = ast.parse(path.read_text(), filename=str(path))
            for node in ast.walk(tree):
                if not isinstance(node, ast.ImportFrom) or node.level or not node.module:
                    continue
                if node.module.split(".")[0] not in PACKAGES:
                    continue  # third-party privates: the engine boundary's test (pymunk)
                for alias in node.names:
                    name = alias.name
                    if name.startswith("_") and not (name.startswith("__") and name.endswith("__")):
                        rel = path.relative_to(ROOT)
                        found.append(f"{rel}:{node.lineno} imports {node.module}.{name}")
    return found


def test_no_private_name_is_imported_across_modules():
    assert _private_imports() == []
