"""The layer boundaries, enforced: the numeric core, simulator and storage stay free of Qt,
bleak and asyncio; only the UI layer imports Qt."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "threedarm_gui"
UI_ONLY = ("PySide6", "pyqtgraph", "qasync", "OpenGL")
PURE_FORBIDDEN = (*UI_ONLY, "bleak", "asyncio", "threedarm_gui.ui", "threedarm_gui.devices")


def imported_modules(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.lineno, node.module))
    return found


def violations(files: list[Path], forbidden: tuple[str, ...]) -> list[str]:
    return [
        f"{f.name}:{line} imports {mod}"
        for f in files
        for line, mod in imported_modules(f)
        if any(mod == bad or mod.startswith(bad + ".") for bad in forbidden)
    ]


@pytest.mark.parametrize("layer", ["core", "sim", "storage"])
def test_pure_layers_import_no_qt_bleak_or_asyncio(layer: str) -> None:
    files = sorted((PKG / layer).rglob("*.py"))
    assert files, f"layer {layer} has no modules"
    assert violations(files, PURE_FORBIDDEN) == []


def test_only_the_ui_layer_imports_qt() -> None:
    files = [f for f in PKG.rglob("*.py") if "ui" not in f.relative_to(PKG).parts]
    assert violations(files, UI_ONLY) == []


def test_the_check_catches_a_forbidden_import(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("import numpy\nfrom PySide6 import QtCore\nimport asyncio.tasks\n")
    assert len(violations([bad], PURE_FORBIDDEN)) == 2
