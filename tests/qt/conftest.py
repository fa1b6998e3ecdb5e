"""GUI fixtures: a main window on a small demo, fresh settings, no leftovers.

Runs under Xvfb (pytest-xvfb starts it); QtInteractor needs the xcb platform.
"""

from __future__ import annotations

import pytest

pytest.importorskip("pyvistaqt")

from PyQt6.QtCore import QSettings  # noqa: E402

from appedit_viz.core.interchange import write_npz  # noqa: E402
from appedit_viz.model.autosave import Autosave  # noqa: E402
from appedit_viz.model.session import open_source  # noqa: E402


@pytest.fixture
def material(tmp_path):
    from appedit_builtins.demos.patches import make_patches

    path = tmp_path / "patches.npz"
    write_npz(path, make_patches(size=64, seed=3, count=8))
    return path


@pytest.fixture
def window(qtbot, tmp_path, material):
    from appedit_viz.qt.app import MainWindow

    settings = QSettings(str(tmp_path / "settings.ini"), QSettings.Format.IniFormat)
    win = MainWindow(settings=settings, autosave=Autosave(tmp_path / "autosave"))
    qtbot.addWidget(win)
    win.resize(1200, 800)
    win.set_document(open_source(str(material)))
    win.show()
    qtbot.waitExposed(win)
    qtbot.waitUntil(win.idle, timeout=60000)
    yield win
    win.controller.cancel_all()
    win.controller.wait()
    win.close()
