"""``threedarm-gui`` / ``python -m threedarm_gui``: start the desktop app.

Sets up what every Qt + OpenGL app here needs before the ``QApplication`` exists
(``AA_ShareOpenGLContexts``: otherwise a second GL view draws nothing), the log file in the
user's log folder, uncaught exceptions shown to the user, and the qasync event loop.

``--demo`` connects the simulated sensors at start; with ``--record DIR --duration S`` the
app runs headless: it waits for the aligned still-pose calibration, records S seconds of
session time into DIR, saves per the session contract, prints the file path and exits 0.

SIGTERM or SIGHUP (a logout, ``kill``, a service manager) shuts down as closing the window
does: the recording is stopped and its files closed, the worker thread ends. The headless
``--record`` run then prints the path of what was recorded and exits 143 (128 + SIGTERM).

Losing the display (the X server ends, a forwarded X session drops; ``ui.display_loss``)
closes the recording and stops the worker thread without touching the display again, says
so on stderr (the headless run also prints the recording's path) and exits 3
(``DISPLAY_LOST``).
"""

from __future__ import annotations

import asyncio
import logging
import logging.handlers
import os
import signal
import sys
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from types import TracebackType
from typing import NoReturn

from threedarm_gui import __version__
from threedarm_gui.cli.gui_options import build_parser
from threedarm_gui.resources import resource_path

log = logging.getLogger("threedarm_gui")

ORG = "3DArm"
APP = "threedarm-gui"


def log_folder() -> Path:
    from PySide6.QtCore import QStandardPaths

    base = QStandardPaths.writableLocation(QStandardPaths.StandardLocation.AppLocalDataLocation)
    return Path(base or Path.home() / ".threedarm") / "logs"


def setup_logging() -> Path | None:
    """Log to ``AppLocalDataLocation/logs/threedarm-gui.log`` (rotating) and stderr."""
    root = logging.getLogger()
    root.setLevel(logging.INFO)
    fmt = logging.Formatter("%(asctime)s %(levelname)s %(threadName)s %(name)s: %(message)s")
    from threedarm_gui.storage.private_files import (
        PrivateRotatingFileHandler,
        SubjectCodeRedactor,
    )

    path: Path | None = None
    try:
        folder = log_folder()
        path = folder / "threedarm-gui.log"
        # Health data: the log is the user's alone (0600 in a 0700 folder), and subject codes
        # are replaced by a placeholder before a line reaches it (``storage.subject_codes``).
        fh = PrivateRotatingFileHandler(path, maxBytes=2_000_000, backupCount=3)
        fh.addFilter(SubjectCodeRedactor())
        fh.setFormatter(fmt)
        root.addHandler(fh)
    except OSError as exc:  # a read-only home must not stop the app
        print(f"threedarm-gui: cannot write the log file: {exc}", file=sys.stderr)
    sh = logging.StreamHandler()
    sh.setLevel(logging.WARNING)
    sh.addFilter(SubjectCodeRedactor())  # stderr often ends up in a log too
    sh.setFormatter(fmt)
    root.addHandler(sh)
    return path


def remember_earlier_subject_codes(extra: Sequence[str] = ()) -> None:
    """Know the codes of earlier sessions before anything is logged: the last one entered
    (settings), those with saved calibrations, and ``extra`` (the command line's)."""
    from PySide6.QtCore import QSettings

    from threedarm_gui.storage.calibration_store import CalibrationStore
    from threedarm_gui.storage.subject_codes import remember_subject_code
    from threedarm_gui.ui.wizard.wizard import calibrations_folder

    remember_subject_code(QSettings().value("subject_code", ""))
    for code in extra:
        remember_subject_code(code)
    CalibrationStore(calibrations_folder()).load()  # remembers each entry's code


def make_application(argv: Sequence[str]) -> object:
    """The ``QApplication`` (created once), with GL context sharing switched on first."""
    from PySide6.QtCore import QCoreApplication, Qt
    from PySide6.QtWidgets import QApplication

    app = QApplication.instance()
    if app is None:
        QCoreApplication.setAttribute(Qt.ApplicationAttribute.AA_ShareOpenGLContexts)
        QCoreApplication.setOrganizationName(ORG)
        QCoreApplication.setApplicationName(APP)
        QCoreApplication.setApplicationVersion(__version__)
        app = QApplication(list(argv))
        icon = resource_path("threedarm.svg")
        if icon.is_file():
            from PySide6.QtGui import QIcon

            app.setWindowIcon(QIcon(str(icon)))
    return app


def _install_excepthook(window: object) -> None:
    def hook(tp: type[BaseException], exc: BaseException, tb: TracebackType | None) -> None:
        log.error("uncaught exception:\n%s", "".join(traceback.format_exception(tp, exc, tb)))
        show = getattr(window, "show_error", None)
        if show is not None:
            show(f"Unexpected error: {tp.__name__}: {exc}")

    sys.excepthook = hook


async def run_demo_recording(
    window: object, folder: Path, duration_s: float, timeout_s: float, subject: str = "DEMO"
) -> Path:
    """Connect simulated sensors, wait for the still-pose calibration, record, save."""
    from threedarm_gui.ui.main_window import MainWindow

    assert isinstance(window, MainWindow)
    window.set_sessions_folder(folder)
    window.subject_edit.setText(subject)
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    await window.connect_simulated(window.demo_movement)
    while window.live.worker.phase != "tracking":
        if window.live.worker.failed or loop.time() > deadline:
            raise RuntimeError(
                f"no calibration from the still pose (tracker phase {window.live.worker.phase!r})"
            )
        await asyncio.sleep(0.02)
    tracker = window.live.worker.tracker
    window.calibration = tracker.calibration if tracker is not None else None
    rec = window.live.recorder
    rec.stop_after_s = duration_s  # exactly S seconds, however bursty the delivery
    window.toggle_recording()
    if not rec.recording:
        raise RuntimeError("recording did not start: " + "; ".join(window.errors))
    while rec.last_t_s < duration_s:
        if loop.time() > deadline:
            raise RuntimeError(f"recorded only {rec.last_t_s:.1f} s before the timeout")
        await asyncio.sleep(0.02)
    path = rec.path
    window.toggle_recording()
    await window.shutdown()
    assert path is not None
    return path


#: Exit status of a headless recording stopped by SIGTERM / SIGHUP.
TERMINATED = 128 + signal.SIGTERM


def _on_termination(callback: Callable[[], None]) -> None:
    """SIGTERM / SIGHUP call ``callback`` on the event loop (the handler itself only
    schedules it: Python runs it on the GUI thread between two slots)."""
    from PySide6.QtCore import QTimer

    def handler(signum: int, _frame: object) -> None:
        log.warning("signal %d received: shutting down", signum)
        QTimer.singleShot(0, callback)

    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, handler)


#: Exit status when the display went away (see ``ui.display_loss``).
DISPLAY_LOST = 3


def _exit_without_display(window: object, reason: str, headless: bool) -> NoReturn:
    """The display is gone: close the recording, stop the worker, exit ``DISPLAY_LOST``.
    Nothing here may touch the display, and Python's own shutdown would (Qt objects)."""
    from threedarm_gui.ui.main_window import MainWindow

    assert isinstance(window, MainWindow)
    log.error("the display was lost (%s): closing the recording and exiting", reason)
    path = None
    try:
        live = window.live
        path = live.recorder.path if live.recorder.recording else None
        live.stop_recording()  # the file closed, its sidecar finalised
        window.lsl.close()
        live.worker.request_stop()
        if not live.worker.wait(10_000):
            log.error("the fusion worker did not stop within 10 s")
    except Exception:  # exiting regardless; what failed is in the log
        log.exception("closing after the display was lost failed")
    if path is not None and headless:
        print(path)
    saved = f"; the recording was closed: {path}" if path is not None else ""
    print(f"threedarm-gui: error: the display was lost ({reason}){saved}", file=sys.stderr)
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(DISPLAY_LOST)


def main(argv: Sequence[str] | None = None) -> int:
    from threedarm_gui.blas_threads import one_blas_thread

    one_blas_thread()  # numpy is first imported below, with the first numeric module
    args = build_parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    headless = args.record is not None
    if headless and not args.demo:
        print("threedarm-gui: error: --record needs --demo (simulated sensors)", file=sys.stderr)
        return 2
    if headless and not os.environ.get("DISPLAY") and not os.environ.get("QT_QPA_PLATFORM"):
        os.environ["QT_QPA_PLATFORM"] = "offscreen"  # no screen: still run the whole app
    app = make_application([sys.argv[0]])
    remember_earlier_subject_codes([args.subject] if headless else [])
    log_path = setup_logging()
    log.info("threedarm-gui %s starting (log %s)", __version__, log_path)

    import qasync

    from threedarm_gui.ui.main_window import MainWindow

    loop = qasync.QEventLoop(app)
    asyncio.set_event_loop(loop)
    window = MainWindow(sim_time_scale=args.time_scale)
    window.demo_movement = args.movement
    _install_excepthook(window)
    from threedarm_gui.ui.display_loss import watch_display

    watch_display(lambda reason: _exit_without_display(window, reason, headless))
    from PySide6.QtGui import QGuiApplication

    if QGuiApplication.platformName() not in ("offscreen", "minimal"):
        window.show()  # without a screen there is no GL context: run the app unshown
    code = 0
    with loop:
        if headless:
            task = asyncio.ensure_future(
                run_demo_recording(window, args.record, args.duration, args.timeout, args.subject)
            )

            def cancel() -> None:
                task.cancel()

            _on_termination(cancel)
            try:
                print(loop.run_until_complete(task))
            except asyncio.CancelledError:  # SIGTERM: keep what was recorded
                path = window.live.stop_recording()
                loop.run_until_complete(window.shutdown())
                if path is not None:
                    print(path)
                code = TERMINATED
            except Exception as exc:
                log.exception("demo recording failed")
                print(f"threedarm-gui: error: {exc}", file=sys.stderr)
                code = 1
            window.close()
        else:
            if args.demo:
                window.run_task(window.connect_simulated(args.movement))
            else:
                window.run_task(window.start_default_sources())
            done = asyncio.Event()
            app.lastWindowClosed.connect(done.set)  # type: ignore[attr-defined]

            def terminate() -> None:
                window.close()  # saves settings, stops the recording and the worker
                done.set()  # also when the window was never shown (no screen)

            _on_termination(terminate)
            loop.run_until_complete(done.wait())
    return code


if __name__ == "__main__":
    raise SystemExit(main())
