"""GUI test fixtures: settings and standard paths kept off the user's, GL context sharing on,
GL tests skipped (at test time, once pytest-xvfb has started Xvfb) when no GL is available."""

from __future__ import annotations

import gc
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PySide6.QtCore import QCoreApplication, Qt

from tests.qt_support import isolated_settings, live_main_window, qasync_loop
from threedarm_gui.ui.arm_view import ARM_RGBA, JOINT_RGBA

# Must happen before pytest-qt creates the QApplication: without it a second GL view in
# the process draws nothing (pyqtgraph issues #1822, #2008).
QCoreApplication.setAttribute(Qt.ApplicationAttribute.AA_ShareOpenGLContexts)
QCoreApplication.setOrganizationName("3DArm-tests")
QCoreApplication.setApplicationName("threedarm-gui-tests")


@pytest.fixture(autouse=True)
def temp_settings(tmp_path: Path) -> Iterator[Path]:
    """Every test gets empty QSettings and test-mode standard paths."""
    yield from isolated_settings(tmp_path / "settings")


@pytest.fixture(autouse=True)
def collect_qt_garbage() -> Iterator[None]:
    """After each test, the garbage it left (windows, refinements, their Qt objects in
    reference cycles) is collected on this, the GUI thread. Left for later, a collection in
    another thread (a report made in an executor) would destroy them there, which can
    deadlock: once in CI the report-export test hung with its report thread blocked inside
    matplotlib and the GUI thread idle, which is what that looks like (not proven)."""
    yield
    gc.collect()


@pytest.fixture
def loop(qapp: Any) -> Iterator[Any]:
    yield from qasync_loop(qapp)


TIME_SCALE = 3.0  # session seconds per wall second: the pipeline keeps up with 2×100 Hz × 3
STILL_S = 3.0  # a shorter still pose (simulated person and tracker alike) keeps tests quick


@pytest.fixture
def window(qtbot: Any, loop: Any, tmp_path: Path) -> Iterator[Any]:
    """The main window on fast simulated sensors (``TIME_SCALE``, ``STILL_S``)."""
    yield from live_main_window(qtbot, loop, tmp_path, time_scale=TIME_SCALE, still_s=STILL_S)


@pytest.fixture
def gl_ok(qapp: object) -> None:
    """Skip unless Qt runs on a real (X) platform that can create an OpenGL context."""
    from PySide6.QtGui import QGuiApplication, QOffscreenSurface, QOpenGLContext

    platform = QGuiApplication.platformName()
    if platform in ("offscreen", "minimal"):
        pytest.skip(f"Qt platform {platform!r} cannot create an OpenGL context (run under Xvfb)")
    ctx = QOpenGLContext()
    surface = QOffscreenSurface()
    surface.create()
    if not ctx.create() or not ctx.makeCurrent(surface):
        pytest.skip("no OpenGL context available on this display")
    ctx.doneCurrent()


@pytest.fixture
def screens_dir(tmp_path: Path) -> Path:
    """Where GL screenshots go (``THREEDARM_SCREENS`` to keep them, else a temp folder)."""
    import os

    d = Path(os.environ.get("THREEDARM_SCREENS", tmp_path / "screens"))
    d.mkdir(parents=True, exist_ok=True)
    return d


def _arm_mask(img: np.ndarray) -> np.ndarray:
    """Pixels close to the arm colour (RGB)."""
    target = np.array(ARM_RGBA[:3]) * 255
    return np.all(np.abs(img[..., :3].astype(float) - target) < 40, axis=-1)


def _joint_mask(img: np.ndarray) -> np.ndarray:
    """Pixels close to the joints' colour (RGB)."""
    target = np.array(JOINT_RGBA[:3]) * 255
    return np.all(np.abs(img[..., :3].astype(float) - target) < 40, axis=-1)


def _grab_rgb(view: Any, path: Path) -> np.ndarray:
    """The GL view's framebuffer as (h, w, 3) uint8 RGB, also saved to ``path``."""
    from PySide6.QtGui import QImage

    img = view.grabFramebuffer()
    img.save(str(path))
    img = img.convertToFormat(QImage.Format.Format_RGB888)
    h, w = img.height(), img.width()
    buf = np.frombuffer(img.constBits(), dtype=np.uint8, count=img.bytesPerLine() * h)
    return buf.reshape(h, img.bytesPerLine())[:, : 3 * w].reshape(h, w, 3).copy()


@pytest.fixture
def arm_mask() -> Callable[[np.ndarray], np.ndarray]:
    return _arm_mask


@pytest.fixture
def joint_mask() -> Callable[[np.ndarray], np.ndarray]:
    return _joint_mask


@pytest.fixture
def grab_rgb() -> Callable[[Any, Path], np.ndarray]:
    return _grab_rgb
