"""The layer boundaries, enforced: the numeric core, simulator, storage, tracking plumbing,
exports and reports stay free of Qt, bleak and asyncio; only the UI layer imports Qt; the UI
layer holds only Qt code (every module imports Qt, every class is a Qt class or a Protocol,
every public function uses Qt); and every package but the UI imports without Qt installed.
Each check is also run on a small bad example, to show that it can fail."""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "threedarm_gui"
QT = ("PySide6", "pyqtgraph", "qasync", "OpenGL", "shiboken6")
UI_ONLY = QT
PURE_LAYERS = ("core", "sim", "storage", "tracking", "exports", "report")
PURE_FORBIDDEN = (*UI_ONLY, "bleak", "asyncio", "threedarm_gui.ui", "threedarm_gui.devices")
#: Modules outside ``ui`` that may import it: the GUI's entry points.
UI_ENTRY_POINTS = ("__main__.py",)


def _is(mod: str, prefixes: tuple[str, ...]) -> bool:
    return any(mod == p or mod.startswith(p + ".") for p in prefixes)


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
        if _is(mod, forbidden)
    ]


def qt_free_logic(path: Path) -> list[str]:
    """What in the UI module ``path`` is not Qt code: no Qt import at all; a class
    that derives from neither a Qt class (directly or through a class of the module) nor
    ``Protocol``; a public function that uses no Qt name (nor a Qt class or Qt-using
    function of the module)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    body = [n for n in tree.body if not isinstance(n, ast.Expr)]  # the docstring
    if not body:
        return []
    problems: list[str] = []
    qt_modules = (*QT, "threedarm_gui.ui")  # a UI module is Qt code by this same rule
    if not any(_is(m, qt_modules) for _, m in imported_modules(path)):
        problems.append(f"{path.name}: imports no Qt")
    qt_names: set[str] = {"Protocol"}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import | ast.ImportFrom):
            if any(
                _is(m, QT) or _is(m, ("threedarm_gui.ui",)) for _, m in imported_modules_of(node)
            ):
                qt_names |= {(a.asname or a.name).split(".")[0] for a in node.names}
    defs = [
        n for n in tree.body if isinstance(n, ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef)
    ]
    changed = True
    while changed:  # classes and functions built on Qt names count as Qt names in turn
        changed = False
        for d in defs:
            if d.name not in qt_names and _uses(d, qt_names):
                qt_names.add(d.name)
                changed = True
    for d in defs:
        if isinstance(d, ast.ClassDef):
            if not any(_uses(b, qt_names) for b in d.bases):
                problems.append(f"{path.name}:{d.lineno} class {d.name} is not a Qt class")
        elif not d.name.startswith("_") and d.name not in qt_names:
            problems.append(f"{path.name}:{d.lineno} function {d.name} uses no Qt")
    return problems


def imported_modules_of(node: ast.Import | ast.ImportFrom) -> list[tuple[int, str]]:
    if isinstance(node, ast.Import):
        return [(node.lineno, a.name) for a in node.names]
    return [(node.lineno, node.module)] if node.module and node.level == 0 else []


def _uses(node: ast.AST, names: set[str]) -> bool:
    return any(isinstance(n, ast.Name) and n.id in names for n in ast.walk(node)) or any(
        isinstance(n, ast.Constant) and isinstance(n.value, str) and n.value in names
        for n in ast.walk(node)  # string annotations
    )


@pytest.mark.parametrize("layer", PURE_LAYERS)
def test_pure_layers_import_no_qt_bleak_or_asyncio(layer: str) -> None:
    files = sorted((PKG / layer).rglob("*.py"))
    assert files, f"layer {layer} has no modules"
    assert violations(files, PURE_FORBIDDEN) == []


def _outside_ui() -> list[Path]:
    return [f for f in PKG.rglob("*.py") if f.relative_to(PKG).parts[0] != "ui"]


def test_only_the_ui_layer_imports_qt() -> None:
    assert violations(_outside_ui(), UI_ONLY) == []


def test_only_the_gui_entry_points_import_the_ui() -> None:
    files = [f for f in _outside_ui() if f.name not in UI_ENTRY_POINTS or f.parent != PKG]
    assert violations(files, ("threedarm_gui.ui",)) == []


def test_the_ui_layer_holds_only_qt_code() -> None:
    files = sorted((PKG / "ui").rglob("*.py"))
    assert len(files) > 5
    assert [p for f in files for p in qt_free_logic(f)] == []


def test_the_check_catches_a_forbidden_import(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("import numpy\nfrom PySide6 import QtCore\nimport asyncio.tasks\n")
    assert len(violations([bad], PURE_FORBIDDEN)) == 2


def test_the_check_catches_qt_free_logic_in_the_ui(tmp_path: Path) -> None:
    good = tmp_path / "good.py"
    good.write_text(
        textwrap.dedent(
            '''
            """A widget."""
            from typing import Protocol
            from PySide6.QtWidgets import QWidget

            class Host(Protocol):
                def show(self) -> None: ...

            class Base(QWidget):
                pass

            class Panel(Base):
                pass

            def make() -> "Panel":
                return Panel()

            def _helper(x: float) -> float:
                return 2 * x
            '''
        )
    )
    assert qt_free_logic(good) == []
    bad = tmp_path / "bad.py"
    bad.write_text(
        textwrap.dedent(
            """
            from dataclasses import dataclass
            import numpy as np

            @dataclass
            class Outcome:
                score: int

            def score(x: float) -> float:
                return float(np.clip(x, 0, 1))
            """
        )
    )
    found = qt_free_logic(bad)
    assert len(found) == 3, found
    assert "imports no Qt" in found[0]
    assert "class Outcome is not a Qt class" in found[1]
    assert "function score uses no Qt" in found[2]


# -- importing without Qt ------------------------------------------------------------------

#: Run in a child: block the Qt modules with a meta-path hook, import every module given on
#: the command line, print the failures as JSON.
_BLOCKED_IMPORT = """
import importlib, json, sys
BLOCKED = {blocked!r}
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ImportError(f"{{name}} is blocked (not installed)")
        return None
sys.meta_path.insert(0, Block())
failed = {{}}
for mod in sys.argv[1:]:
    try:
        importlib.import_module(mod)
    except Exception as exc:
        failed[mod] = f"{{type(exc).__name__}}: {{exc}}"
print(json.dumps(failed))
"""


def import_without_qt(modules: list[str], path: Path) -> dict[str, str]:
    """Modules of ``modules`` that fail to import with Qt blocked (``path`` first on the
    path): module → error."""
    env = dict(
        os.environ, PYTHONPATH=os.pathsep.join([str(path), os.environ.get("PYTHONPATH", "")])
    )
    code = _BLOCKED_IMPORT.format(blocked=set(QT))
    run = subprocess.run(
        [sys.executable, "-c", code, *modules],
        env=env,
        cwd=path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    failed: dict[str, str] = json.loads(run.stdout.strip().splitlines()[-1])
    return failed


def non_ui_modules() -> list[str]:
    mods = []
    for f in sorted(_outside_ui()):
        rel = f.relative_to(ROOT).with_suffix("")
        if rel.name == "__main__":
            continue  # the GUI's entry point
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        mods.append(".".join(parts))
    return mods


def test_every_package_but_the_ui_imports_without_qt() -> None:
    mods = non_ui_modules()
    assert "threedarm_gui.core.pipeline" in mods and "threedarm_gui.devices.registry" in mods
    assert not any(m.startswith("threedarm_gui.ui") for m in mods)
    assert import_without_qt(mods, ROOT) == {}


def test_the_blocked_import_check_catches_a_qt_import(tmp_path: Path) -> None:
    (tmp_path / "leaky.py").write_text("import numpy\nimport pyqtgraph\n")
    (tmp_path / "clean.py").write_text("import numpy\n")
    failed = import_without_qt(["leaky", "clean"], tmp_path)
    assert list(failed) == ["leaky"] and "blocked" in failed["leaky"]


# -- no import cycles -----------------------------------------------------------------------


def _module_name(root: Path, f: Path) -> str:
    rel = f.relative_to(root).with_suffix("")
    return ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)


def import_graph(root: Path, package: str) -> dict[str, set[str]]:
    """Module → the package's modules it imports (anywhere in it, lazily too; relative
    imports resolved; ``importlib.import_module("literal")`` counted, and
    ``import_module(f"prefix{…}")`` as every module starting with the prefix)."""
    files = {_module_name(root, f): f for f in (root / package).rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, f in files.items():
        pkg = name if f.name == "__init__.py" else name.rpartition(".")[0]
        out: set[str] = set()
        for n in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if isinstance(n, ast.Import):
                out |= {a.name for a in n.names}
            elif isinstance(n, ast.ImportFrom):
                base = n.module or ""
                if n.level:
                    up = pkg.split(".")[: len(pkg.split(".")) - (n.level - 1)]
                    base = ".".join(up + ([n.module] if n.module else []))
                for a in n.names:
                    sub = f"{base}.{a.name}"
                    out.add(sub if sub in files else base)
            elif (
                isinstance(n, ast.Call)
                and isinstance(n.func, ast.Attribute | ast.Name)
                and (n.func.attr if isinstance(n.func, ast.Attribute) else n.func.id)
                == "import_module"
                and n.args
            ):
                arg = n.args[0]
                if isinstance(arg, ast.Constant):
                    out.add(str(arg.value))
                elif (
                    isinstance(arg, ast.JoinedStr)
                    and arg.values
                    and isinstance(arg.values[0], ast.Constant)
                ):
                    # f"pkg.mod_{name}": any module the literal start can begin.
                    start = str(arg.values[0].value)
                    out |= {m for m in files if m.startswith(start)}
        graph[name] = {t for t in out if t in files and t != name}
    return graph


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected groups of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                found.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_package_has_no_import_cycles() -> None:
    graph = import_graph(ROOT, "threedarm_gui")
    assert "threedarm_gui.core.pipeline" in graph["threedarm_gui.cli.cmd_process"]
    assert import_cycles(graph) == []


def test_the_cycle_check_catches_a_cycle(tmp_path: Path) -> None:
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("from pkg.sub.a import A\n")
    (pkg / "sub" / "a.py").write_text("from pkg import b\nA = 1\n")
    (pkg / "b.py").write_text("import importlib\nimportlib.import_module('pkg.sub')\n")
    (pkg / "c.py").write_text("from .sub import a\n")
    # A cycle through an f-string import: d loads cmd_* by name, and cmd_x imports d.
    (pkg / "d.py").write_text("import importlib\nimportlib.import_module(f'pkg.cmd_{n}')\n")
    (pkg / "cmd_x.py").write_text("from pkg import d\n")
    graph = import_graph(tmp_path, "pkg")
    assert graph["pkg.c"] == {"pkg.sub.a"}
    assert graph["pkg.d"] == {"pkg.cmd_x"}
    assert import_cycles(graph) == [["pkg.b", "pkg.sub", "pkg.sub.a"], ["pkg.cmd_x", "pkg.d"]]


def test_the_entry_points_ask_for_one_blas_thread_before_numpy() -> None:
    """``threedarm`` sets the BLAS thread count before any of its imports loads numpy (set
    later, OpenBLAS has already started its threads), and a user's own setting wins."""
    import os
    import subprocess
    import sys

    code = (
        "import sys, os; import threedarm_gui.cli.main; "
        "assert 'numpy' not in sys.modules, 'numpy imported before the BLAS setting'; "
        "print(os.environ['OPENBLAS_NUM_THREADS'])"
    )
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "1", out.stderr
    env["OPENBLAS_NUM_THREADS"] = "2"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "2", out.stderr
