"""File ▸ Export report…: the PDF report of a session (clinical or ergonomic), made off the
GUI thread by the same code as ``threedarm report``.

The session is the one being replayed, else one the user picks. The report tracks the
session again (the result does not depend on what the window shows) in the loop's
executor, so the window stays live while it is made; its errors reach the user as the
command's one-line messages.
"""

from __future__ import annotations

import asyncio
import gc
from collections.abc import Callable, Coroutine
from pathlib import Path
from typing import Any

from PySide6.QtCore import QObject, Signal
from PySide6.QtWidgets import QFileDialog, QInputDialog, QWidget

KINDS: tuple[str, ...] = ("clinical", "ergonomic")


def _run_report(session: Path, out: Path, kind: str) -> str | None:
    """Make the report (blocking: run it in an executor); the error line, or None."""
    import numpy as np

    from threedarm_gui.cli.main import UserError, build_parser

    args = build_parser().parse_args(["report", str(session), "-o", str(out), "--kind", kind])
    try:
        with np.errstate(all="ignore"):  # as the command: bad data is reported, not warned
            args.func(args)
    except UserError as exc:
        return f"Report of {session.name}: {exc}"
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        return f"Report of {session.name}: {where}{exc.strerror or exc}"
    except ValueError as exc:
        return f"Report of {session.name}: {exc}"
    return None


class ReportExporter(QObject):
    """Asks for the session, kind and output file, then makes the report in the background.

    ``current_session()`` is the replayed file (or None), ``folder()`` where to look for
    sessions; ``run_task`` runs a coroutine on the loop; ``report(text)`` / ``error(text)``
    tell the user.
    """

    done = Signal(str)  # the PDF written
    failed = Signal(str)  # the one-line reason

    def __init__(
        self,
        window: QWidget,
        current_session: Callable[[], Path | None],
        folder: Callable[[], Path],
        run_task: Callable[[Coroutine[Any, Any, Any]], Any],
        report: Callable[[str], None],
        error: Callable[[str], None],
    ) -> None:
        super().__init__(window)
        self.window = window
        self._current, self._folder, self._run_task = current_session, folder, run_task
        self._report, self._error = report, error
        self.busy = False

    def choose(self) -> None:
        """The menu action: the dialogs, then ``export`` on the loop."""
        if self.busy:
            self._report("A report is being made; wait for it to finish.")
            return
        session = self._current()
        if session is None:
            name, _ = QFileDialog.getOpenFileName(
                self.window, "Report of which session?", str(self._folder()), "Sessions (*.csv)"
            )
            if not name:
                return
            session = Path(name)
        kind, ok = QInputDialog.getItem(
            self.window, "Export report", "Kind of report", list(KINDS), 0, False
        )
        if not ok:
            return
        default = session.with_name(f"{session.stem}_{kind}.pdf")
        out, _ = QFileDialog.getSaveFileName(
            self.window, "Save report", str(default), "PDF (*.pdf)"
        )
        if out:
            self._run_task(self.export(session, Path(out), str(kind)))

    async def export(self, session: Path, out: Path, kind: str = "clinical") -> Path | None:
        """Write the ``kind`` report of ``session`` to ``out`` off the GUI thread; the path
        written, or None after telling the user why not."""
        if kind not in KINDS:
            raise ValueError(f"report kind must be one of {KINDS}, got {kind!r}")
        self.busy = True
        self._report(f"Making the {kind} report of {session.name}…")
        try:
            loop = asyncio.get_running_loop()
            # Collect the garbage here, on the GUI thread: a collection the report's
            # thread runs (matplotlib allocates a lot) would otherwise destroy unreachable
            # Qt objects there, which can deadlock (the likely cause of one hang in CI).
            gc.collect()
            problem = await loop.run_in_executor(None, _run_report, session, out, kind)
        finally:
            self.busy = False
        if problem is not None:
            self._error(problem)
            self.failed.emit(problem)
            return None
        self._report(f"Report saved: {out}")
        self.done.emit(str(out))
        return out
