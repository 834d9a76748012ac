"""The PyInstaller build of ``tests/ui/test_packaging.py``, started in the background as soon
as the test is collected (``tests/conftest.py``): it takes minutes of one core, mostly
waiting on PyInstaller's single process, so the rest of the suite runs meanwhile; the test
then waits for it and checks its result."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PYINSTALLER = Path(sys.executable).parent / "pyinstaller"


@dataclass
class Build:
    """A build under way in ``folder`` (``dist/``, ``work/``, ``build.log``)."""

    folder: Path
    proc: subprocess.Popen[bytes]
    t0: float

    @property
    def dist(self) -> Path:
        return self.folder / "dist"

    def wait(self, timeout_s: float) -> tuple[int, str, float]:
        """The build's exit status, the end of its log and how long it took (s)."""
        rc = self.proc.wait(timeout=timeout_s)
        log = (self.folder / "build.log").read_text(errors="replace")
        return rc, log[-6000:], time.monotonic() - self.t0

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        shutil.rmtree(self.folder, ignore_errors=True)


_build: Build | None = None


def available() -> bool:
    return PYINSTALLER.is_file()


def start() -> Build | None:
    """Start the build once (None when PyInstaller is not installed)."""
    global _build
    if _build is None and available():
        folder = Path(tempfile.mkdtemp(prefix="threedarm-pyinstaller-"))
        with open(folder / "build.log", "wb") as log:
            proc = subprocess.Popen(
                [
                    str(PYINSTALLER), "--noconfirm", "--log-level", "WARN",
                    "--distpath", str(folder / "dist"), "--workpath", str(folder / "work"),
                    str(ROOT / "packaging" / "threedarm.spec"),
                ],
                cwd=ROOT, stdout=log, stderr=subprocess.STDOUT,
                # Background work: the tests that check time stamps get the CPU first.
                preexec_fn=lambda: os.nice(10),
            )  # fmt: skip
        _build = Build(folder, proc, time.monotonic())
    return _build


def stop() -> None:
    """End of the test session: kill a build still running and remove its folder."""
    global _build
    if _build is not None:
        _build.stop()
        _build = None
