"""The app's main window run headless for a benchmark (``bench_gui``, ``bench_lsl``).

``open_app`` starts a virtual X display when there is none (or uses Qt's offscreen
platform, which has no GL), keeps the user's settings and folders untouched (QSettings test
mode, cleared), and makes the application, its qasync event loop and a 1280×800
``MainWindow``. ``run`` runs one coroutine on that loop and then deletes the window while
the application still exists; ``leave`` ends the process once the output is written.
"""

from __future__ import annotations

import asyncio
import os
import sys
from collections.abc import Callable, Coroutine
from dataclasses import dataclass
from typing import Any, TypeVar

T = TypeVar("T")

WIDTH, HEIGHT = 1280, 800


@dataclass
class HeadlessApp:
    """The running application, its event loop, its main window and the virtual display
    started for it (None when a display was there, or offscreen)."""

    app: Any
    loop: Any
    window: Any
    display: Any


def _start_display(offscreen: bool) -> Any:
    if offscreen:
        os.environ["QT_QPA_PLATFORM"] = "offscreen"
        return None
    display = None
    if not os.environ.get("DISPLAY"):
        from pyvirtualdisplay.display import Display

        display = Display(visible=False, size=(WIDTH, HEIGHT), color_depth=24)
        display.start()
    os.environ.setdefault("QT_QPA_PLATFORM", "xcb")
    return display


def open_app(name: str, *, offscreen: bool = False, **window_kwargs: Any) -> HeadlessApp:
    """The application ``name`` with a ``MainWindow(**window_kwargs)`` of 1280×800, shown
    unless ``offscreen`` (offscreen has no GL: the tests' way, nothing shown)."""
    display = _start_display(offscreen)
    import qasync
    from PySide6.QtCore import QSettings, QStandardPaths

    from threedarm_gui.ui.app import make_application

    app = make_application([name])
    QStandardPaths.setTestModeEnabled(True)  # keep the user's settings and folders untouched
    QSettings.setDefaultFormat(QSettings.Format.IniFormat)
    QSettings().clear()
    from threedarm_gui.ui.main_window import MainWindow

    loop = qasync.QEventLoop(app)
    asyncio.set_event_loop(loop)
    window = MainWindow(**window_kwargs)
    window.resize(WIDTH, HEIGHT)
    if not offscreen:
        window.show()
    return HeadlessApp(app, loop, window, display)


def run(headless: HeadlessApp, main: Callable[[], Coroutine[Any, Any, T]]) -> T:
    """``main()`` run to its end on the app's loop; then the window is deleted."""
    from PySide6.QtCore import QCoreApplication, QEvent

    with headless.loop:
        result: T = headless.loop.run_until_complete(main())
        # Delete the window (and its GL window and context) now, while the application
        # exists: left to the interpreter's exit, it went after the QApplication (exit 139).
        headless.window.close()
        headless.window.deleteLater()
        QCoreApplication.sendPostedEvents(None, QEvent.Type.DeferredDelete)
    return result


def leave(headless: HeadlessApp) -> int:
    """Exit status 0 once stdout is flushed. With a virtual display, leave without Qt's
    teardown: Qt would notice its X server going away during that teardown and abort."""
    sys.stdout.flush()
    if headless.display is not None:
        headless.display.stop()
        os._exit(0)
    return 0
