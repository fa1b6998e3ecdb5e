"""Helpers for the GUI tests: coordinates, real mouse strokes, window grabs."""

from __future__ import annotations

import numpy as np
from PyQt6.QtCore import QPoint, QPointF, Qt
from PyQt6.QtTest import QTest


def widget_of(win):
    return win.view.plotter.interactor


def display_of(win, samples: np.ndarray) -> np.ndarray:
    """VTK display coordinates of dataset samples (grid data: sample = displayed index)."""
    return win.view.display_positions()[samples]


def to_qt(win, xy) -> QPoint:
    """VTK display pixel (origin bottom-left) -> widget coordinates."""
    w = widget_of(win)
    s = w.devicePixelRatioF()
    return QPoint(int(round(xy[0] / s)), int(round(w.height() - 1 - xy[1] / s)))


def centre_of(win, mask: np.ndarray) -> np.ndarray:
    return display_of(win, np.flatnonzero(mask)).mean(axis=0)


def stroke(qtbot, win, points, button=Qt.MouseButton.LeftButton,
           modifier=Qt.KeyboardModifier.NoModifier, release: bool = True) -> None:
    """A real press / moves / release on the interactor widget."""
    w = widget_of(win)
    pts = [to_qt(win, p) for p in points]
    qtbot.mousePress(w, button, modifier, pts[0])
    for p in pts[1:]:
        QTest.mouseMove(w, p)
        qtbot.wait(5)
    if release:
        qtbot.mouseRelease(w, button, modifier, pts[-1])


def paint(doc, samples, edits=None):
    """A constraint holding ``samples`` as one undoable stroke (the document's API)."""
    c = doc.add_constraint(edits=edits)
    doc.begin_stroke()
    doc.stroke_paint(np.asarray(samples))
    doc.end_stroke()
    return c


def grab(win) -> np.ndarray:
    """The whole window as an (h, w, 3) uint8 array, VTK content included (no brush)."""
    win.view.brush.hide()
    win.view.plotter.render()
    from PyQt6.QtWidgets import QApplication

    QApplication.processEvents()
    img = win.grab().toImage().convertToFormat(img_format())
    h, w = img.height(), img.width()
    buf = np.frombuffer(img.constBits().asstring(h * img.bytesPerLine()), dtype=np.uint8)
    return buf.reshape(h, img.bytesPerLine())[:, : w * 3].reshape(h, w, 3).copy()


def img_format():
    from PyQt6.QtGui import QImage

    return QImage.Format.Format_RGB888


def pixel(win, image: np.ndarray, xy, r: int = 2) -> np.ndarray:
    """Mean colour of a (2r+1)^2 block of ``image`` at VTK display point ``xy``."""
    p = widget_of(win).mapTo(win, to_qt(win, xy))
    block = image[p.y() - r: p.y() + r + 1, p.x() - r: p.x() + r + 1].reshape(-1, 3)
    return block.astype(float).mean(axis=0)


def pointf(p: QPoint) -> QPointF:
    return QPointF(p)


def view_part(win, image: np.ndarray) -> np.ndarray:
    """The model view's rectangle of a window grab."""
    w = widget_of(win)
    tl = w.mapTo(win, QPoint(0, 0))
    return image[tl.y(): tl.y() + w.height(), tl.x(): tl.x() + w.width()]


def machine_gauge() -> float:
    """Median seconds of a fixed numpy workload: how slow the machine is right now
    (about 3 ms on a quiet one), to scale time bounds on a loaded one."""
    import statistics
    import time

    rng = np.random.default_rng(0)
    a, v = rng.random((400, 400)), rng.random(200_000)
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        a @ a
        np.sort(v)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def new_window(qtbot, tmp_path):
    """A main window with its own settings and autosave in ``tmp_path``, 1200 x 800."""
    from PyQt6.QtCore import QSettings

    from appedit_viz.model.autosave import Autosave
    from appedit_viz.qt.app import MainWindow

    settings = QSettings(str(tmp_path / "settings.ini"), QSettings.Format.IniFormat)
    win = MainWindow(settings=settings, autosave=Autosave(tmp_path / "autosave"))
    qtbot.addWidget(win)
    win.resize(1200, 800)
    return win


def bound_window(qtbot, tmp_path, path, timeout_ms: int = 60000):
    """A new window with the material at ``path`` bound at once (read on this thread);
    returns once the window is idle (graph built)."""
    from appedit_viz.model.session import open_source

    win = new_window(qtbot, tmp_path)
    win.set_document(open_source(str(path)))
    win.show()
    qtbot.waitExposed(win)
    qtbot.waitUntil(win.idle, timeout=timeout_ms)
    return win


def close_window(win) -> None:
    """Stop the window's jobs, wait for them, close it (a test leaves no threads)."""
    win.controller.cancel_all()
    win.controller.wait()
    win.close()


def open_in_window(qtbot, tmp_path, source, timeout_ms: int = 120000):
    """A new window in the default layout, ``source`` opened the user's way
    (``open_in_background``); returns once the window is idle."""
    from appedit_viz.qt.analysis import layouts

    win = new_window(qtbot, tmp_path)
    layouts.reset_layout(win)
    win.show()
    qtbot.waitExposed(win)
    win.open_in_background(source, remember=False)
    qtbot.waitUntil(lambda: win.doc is not None and win.idle(), timeout=timeout_ms)
    return win
