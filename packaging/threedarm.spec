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


def analysis(script):
    return Analysis(  # noqa: F821
        [str(script)],
        pathex=[str(ROOT)],
        hiddenimports=hidden,
        datas=datas,
        excludes=excludes,
        noarchive=False,
    )


gui = analysis(ROOT / "packaging" / "launch_gui.py")
cli = analysis(ROOT / "packaging" / "launch_cli.py")
MERGE((gui, "threedarm-gui", "threedarm-gui"), (cli, "threedarm", "threedarm"))  # noqa: F821

gui_exe = EXE(  # noqa: F821
    PYZ(gui.pure),  # noqa: F821
    gui.scripts,
    [],
    exclude_binaries=True,
    name="threedarm-gui",
    console=True,  # keeps --demo's output and exit status visible; no console window on Linux
)
cli_exe = EXE(  # noqa: F821
    PYZ(cli.pure),  # noqa: F821
    cli.scripts,
    [],
    exclude_binaries=True,
    name="threedarm",
    console=True,
)
COLLECT(  # noqa: F821
    gui_exe,
    gui.binaries,
    gui.datas,
    cli_exe,
    cli.binaries,
    cli.datas,
    name="threedarm",
)
