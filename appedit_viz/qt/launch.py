"""Start the GUI with a window on screen at once.

Importing the main window pulls in VTK and pyvista (seconds on a loaded
machine), so this module imports only Qt: it shows a splash first, then
imports and opens the main window, which reads the file in a worker.
"""

from __future__ import annotations

import sys
import time

from PyQt6.QtCore import QElapsedTimer, Qt
from PyQt6.QtWidgets import QApplication, QLabel, QWidget

SHOWN_ENV = "APPEDIT_VIZ_REPORT_SHOWN"  # benchmarks: print when the first window is shown
EXPOSE_WAIT_MS = 2000  # at most this long for the window system to map the splash


class Splash(QLabel):
    """A frameless window saying what is starting; closed once the main window is up.

    A plain widget, not ``QSplashScreen``: that one waits up to a second for its
    window to be exposed, and without a window manager (Xvfb) it waits it all.
    """

    def __init__(self, what: str):
        super().__init__(f"appedit-viz\n\nstarting: {what} ...")
        self.setWindowFlags(Qt.WindowType.SplashScreen | Qt.WindowType.FramelessWindowHint
                            | Qt.WindowType.WindowStaysOnTopHint)
        self.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.setStyleSheet("background: rgb(48, 52, 58); color: rgb(230, 230, 230);")
        self.setMinimumSize(520, 120)

    def finish(self, window: QWidget) -> None:
        self.close()
        window.raise_()


def show_splash(app: QApplication, what: str) -> Splash:
    """The splash, on screen (painted) when this returns."""
    splash = Splash(what)
    splash.adjustSize()
    area = app.primaryScreen().availableGeometry()
    splash.move(area.center() - splash.rect().center())
    splash.show()
    clock = QElapsedTimer()
    clock.start()
    while not splash.windowHandle().isExposed() and clock.elapsed() < EXPOSE_WAIT_MS:
        app.processEvents()
    splash.repaint()
    app.processEvents()
    _report_shown()
    return splash


def _report_shown() -> None:
    import os

    if os.environ.get(SHOWN_ENV):  # wall clock, this process's CPU seconds, what was loaded
        heavy = "vtkmodules" in sys.modules or "appedit_viz.qt.app" in sys.modules
        print(f"{SHOWN_ENV} {time.time():.6f} cpu={time.process_time():.3f} "
              f"numpy_loaded={int('numpy' in sys.modules)} vtk_loaded={int(heavy)}",
              file=sys.stderr, flush=True)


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
