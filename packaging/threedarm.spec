# PyInstaller spec: a one-folder build of the 3DArm desktop app (`threedarm-gui`) with the
# `threedarm` command line beside it, sharing one set of libraries.
#
#   pyinstaller --noconfirm packaging/threedarm.spec       (output: dist/threedarm/)
#
# Modules imported by name at run time (CLI subcommands, device kinds, the simulator and
# storage behind lazy imports, PyOpenGL's platform modules, bleak's backends) are collected
# explicitly; Qt is limited to the modules the app uses.
# ruff: noqa
from pathlib import Path

from PyInstaller.utils.hooks import collect_data_files, collect_submodules

ROOT = Path(SPECPATH).resolve().parent  # noqa: F821 - SPECPATH is set by PyInstaller

hidden = (
    collect_submodules("threedarm_gui")
    + collect_submodules("pyqtgraph", filter=lambda m: "examples" not in m and "jupyter" not in m)
    + collect_submodules("OpenGL.platform")
    + collect_submodules("OpenGL.arrays")
    + collect_submodules("bleak")
    + collect_submodules("qasync")
)
datas = collect_data_files("pyqtgraph", excludes=["**/examples/**"]) + [
    (str(ROOT / "threedarm_gui" / "py.typed"), "threedarm_gui"),
]
resources = ROOT / "resources"
if resources.is_dir() and any(resources.iterdir()):
    datas.append((str(resources), "resources"))

excludes = [
    "tkinter", "matplotlib", "IPython", "PyQt5", "PyQt6", "PySide2", "pytest", "hypothesis",
    "PySide6.QtWebEngineCore", "PySide6.QtQuick", "PySide6.QtQml", "PySide6.Qt3DCore",
    "PySide6.QtMultimedia", "PySide6.QtCharts", "PySide6.QtDataVisualization",
]


# One analysis for both programs (the dependency analysis is most of the build time); the
# launcher picks the program from the executable's name.
a = Analysis(  # noqa: F821
    [str(ROOT / "packaging" / "launch.py")],
    pathex=[str(ROOT)],
    hiddenimports=hidden,
    datas=datas,
    excludes=excludes,
    noarchive=False,
    # The package as source files, not only bytecode in the archive: numba caches a compiled
    # kernel only where it finds the function's source file, so with them the app compiles
    # its kernels on its first start and loads them from the cache afterwards.
    module_collection_mode={"threedarm_gui": "py"},
)
pyz = PYZ(a.pure)  # noqa: F821


def executable(name):
    return EXE(  # noqa: F821
        pyz,
        a.scripts,
        [],
        exclude_binaries=True,
        name=name,
        console=True,  # keeps --demo's output and exit status visible; no console window on Linux
    )


COLLECT(  # noqa: F821
    executable("threedarm-gui"),
    executable("threedarm"),
    a.binaries,
    a.datas,
    name="threedarm",
)
