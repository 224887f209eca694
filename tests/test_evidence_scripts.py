"""The recorded-measurement scripts (scripts/calibration_evidence/) still name what the package
has: every ``D.<name>`` of ``from vegasim import design as D`` and every ``from vegasim... import
name`` they use exists. They run for minutes, so they are not run here; after the layout move
two of their private helpers had moved and the scripts failed only after their first minute."""

from __future__ import annotations

import ast
import importlib
import pathlib

import pytest

SCRIPTS = sorted((pathlib.Path(__file__).resolve().parents[1] / "scripts" / "calibration_evidence").glob("*.py"))


def _is_module(name: str) -> bool:
    try:
        importlib.import_module(name)
    except ModuleNotFoundError:
        return False
    return True


@pytest.mark.parametrize("path", SCRIPTS, ids=lambda p: p.name)
def test_evidence_script_names_exist(path):
    tree = ast.parse(path.read_text(), filename=str(path))
    aliases = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] in ("vegasim", "synthesis"):
            mod = importlib.import_module(node.module)
            for a in node.names:
                assert hasattr(mod, a.name) or _is_module(f"{node.module}.{a.name}"), \
                    f"{path.name}:{node.lineno}: {node.module} has no {a.name}"
                aliases[a.asname or a.name] = f"{node.module}.{a.name}"
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases:
            target = aliases[node.value.id]
            try:
                mod = importlib.import_module(target)
            except ModuleNotFoundError:
                continue  # an object, not a module: its attributes are not checked
            assert hasattr(mod, node.attr), f"{path.name}:{node.lineno}: {target} has no {node.attr}"
