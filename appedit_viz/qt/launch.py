"""Start the GUI with a window on screen at once.

Importing the main window pulls in VTK and pyvista (seconds on a loaded
machine), so this module imports only Qt: it shows a splash first, then
imports and opens the main window, which reads the file in a worker.
"""

from __future__ import annotations

import sys
import time

from PyQt6.QtCore import Qt
from PyQt6.QtGui import QColor, QPixmap
from PyQt6.QtWidgets import QApplication, QSplashScreen

SHOWN_ENV = "APPEDIT_VIZ_REPORT_SHOWN"  # benchmarks: print when the first window is shown


def show_splash(app: QApplication, what: str) -> QSplashScreen:
    pixmap = QPixmap(520, 120)
    pixmap.fill(QColor(48, 52, 58))
    splash = QSplashScreen(pixmap)
    splash.showMessage(f"appedit-viz\n\nstarting: {what} ...",
                       Qt.AlignmentFlag.AlignCenter, QColor(230, 230, 230))
    splash.show()
    app.processEvents()
    _report_shown()
    return splash


def _report_shown() -> None:
    import os

    if os.environ.get(SHOWN_ENV):
        heavy = "vtkmodules" in sys.modules or "appedit_viz.qt.app" in sys.modules
        print(f"{SHOWN_ENV} {time.time():.6f} vtk_loaded={int(heavy)}", file=sys.stderr,
              flush=True)


def run_gui(path: str | None = None, session: str | None = None, layout: str | None = None,
            screenshot: str | None = None) -> int:
    """The splash now, the main window when its modules are in (see ``qt.app.run_gui``)."""
    loaded = None
    if session:  # checked before any window, so a bad session is one line and status 2
        from appedit_viz.model.session import load_session

        loaded = load_session(session)
    app = QApplication.instance() or QApplication(sys.argv[:1])
    splash = show_splash(app, f"opening {session or path or 'the demo'}")
    from appedit_viz.qt.app import run_gui as run_main_window

    return run_main_window(path=path, session=session, layout=layout, screenshot=screenshot,
                           splash=splash, loaded=loaded)
