"""Opening a file can be cancelled (Cancel button, Esc) and a solve shows real progress."""

from __future__ import annotations

import re
import time

import numpy as np
import pytest
from guihelpers import paint, widget_of
from PyQt6.QtCore import Qt
from PyQt6.QtWidgets import QApplication

pytestmark = pytest.mark.gui

ITERATION = re.compile(r"solving: iteration (\d+), residual (\S+) \(tolerance (\S+)\)")


@pytest.fixture
def other_file(tmp_path):
    from appedit_builtins.demos.patches import make_patches
    from appedit_viz.core.interchange import write_npz

    path = tmp_path / "other.npz"
    write_npz(path, make_patches(size=48, seed=2, count=3))
    return path


@pytest.fixture
def slow_reader(monkeypatch):
    """Opening takes ``seconds`` in a reader that cannot be interrupted (no progress checks)."""
    import appedit_viz.qt.app as app_module

    real = app_module.open_source
    state = {"seconds": 1.5, "finished": 0}

    def open_source(source, *args, **kwargs):
        time.sleep(state["seconds"])
        doc = real(source, *args, **kwargs)
        state["finished"] += 1
        return doc

    monkeypatch.setattr(app_module, "open_source", open_source)
    return state


def paint_two(window) -> None:
    """An edit painted on one patch and a keep constraint on the background: a solve."""
    patch = window.doc.dataset.extras["patch"]
    paint(window.doc, np.flatnonzero(patch == 0)[:30], {"kd": {"scale": [0.2, 1.0, 3.0]}})
    paint(window.doc, np.flatnonzero(patch == -1)[::50])


def test_cancel_button_stops_an_open_and_keeps_the_document(qtbot, window, other_file,
                                                             slow_reader):
    paint_two(window)
    qtbot.waitUntil(lambda: window.controller.solve_count >= 1 and window.idle(), timeout=30000)
    old = window.doc
    title = window.windowTitle()
    influence = window.doc.influence_matrix().copy()
    window.open_in_background(other_file)
    assert window.loading() and window.cancel_button.isVisible()
    qtbot.mouseClick(window.cancel_button, Qt.MouseButton.LeftButton)
    assert not window.loading()
    text = window.status_label.text() + window.status_label.toolTip()
    assert "opening other.npz cancelled" in text and "still open" in text
    assert not window.progress.isVisible() and not window.cancel_button.isVisible()
    qtbot.waitUntil(lambda: slow_reader["finished"] == 1, timeout=30000)
    qtbot.waitUntil(lambda: not any(w.isRunning() for w in window._cancelled_opens),
                    timeout=30000)
    qtbot.wait(100)  # a late result would arrive as a queued signal
    assert window.doc is old and window.windowTitle() == title
    np.testing.assert_array_equal(window.doc.influence_matrix(), influence)
    assert window.idle() and "cancelled" in window.status_label.text()
    window.open_in_background(other_file)  # the same file again opens normally
    qtbot.waitUntil(window.idle, timeout=60000)
    assert window.doc is not old and window.doc.n_samples == 48 * 48


def test_escape_stops_an_open_and_resumes_the_solve_it_interrupted(qtbot, window, other_file,
                                                                   slow_reader):
    """Esc on the 3-D view (a real key event): the open stops, the solve the open had
    stopped runs again and the status bar reports that solve, not the old file's state."""
    paint_two(window)
    solves = window.controller.solve_count
    window.open_in_background(other_file)  # the strokes' solve started: the open stops it
    assert window.controller.solve_worker.control.cancelled
    window.windowHandle().requestActivate()  # window shortcuts need the active window
    qtbot.waitUntil(lambda: QApplication.activeWindow() is window, timeout=5000)
    widget_of(window).setFocus()
    qtbot.keyClick(widget_of(window), Qt.Key.Key_Escape)
    assert not window.loading() and "cancelled" in window.status_label.text()
    qtbot.waitUntil(lambda: window.controller.solve_count > solves and window.idle(),
                    timeout=30000)
    assert window.doc.influence_matrix().shape[0] == 2
    assert window.status_label.text().startswith("solved in")


def test_a_solve_shows_iterations_and_residuals_up_to_100_percent(qtbot, window, monkeypatch):
    from appedit_viz.core.solvers import convergence

    monkeypatch.setattr(convergence, "PROGRESS_SECONDS", 0.0)  # every iteration is reported
    reports = []  # what the controller tells the progress bar during the solve
    window.controller.busy.connect(lambda stage, fraction: reports.append((stage, fraction)))
    paint_two(window)
    qtbot.waitUntil(lambda: window.controller.solve_count >= 1 and window.idle(), timeout=30000)
    solving = [(s, f) for s, f in reports if s.startswith("solving")]
    iterations = [(ITERATION.fullmatch(s), f) for s, f in solving if ITERATION.fullmatch(s)]
    assert len(iterations) >= 2, solving
    numbers = [int(m.group(1)) for m, _ in iterations]
    fractions = [f for _, f in solving]
    assert numbers == sorted(numbers) and numbers[0] >= 1
    assert all(b >= a for a, b in zip(fractions, fractions[1:], strict=False)), fractions
    assert fractions[-1] == 1.0 and len(set(fractions)) >= 3  # not a fixed 50 %
    last = iterations[-1][0]
    assert float(last.group(2)) <= float(last.group(3)) == window.doc.propagator.settings.tol
    assert reports[-1][1] < 0 and not window.progress.isVisible()  # idle: the bar is gone


def test_the_progress_text_fits_its_bar(qtbot, window):
    """A solve's longest report fits the status bar's bar whole; the graph panel's narrower
    bar elides it on one line, in full in the tooltip."""
    from appedit_viz.qt.analysis.graph_panel import GraphPanel

    text = "solving: iteration 1234, residual 3.2e-05 (tolerance 1e-08)"
    window._busy(text, 0.62)
    bar = window.progress
    qtbot.waitUntil(lambda: bar.isVisible() and bar.text() == f"{text} 62%", timeout=5000)
    assert bar.fontMetrics().horizontalAdvance(bar.text()) + 8 <= bar.width()
    panel = window.findChildren(GraphPanel)[0]
    panel._busy(text, 0.62)
    shown = panel.progress.text()
    assert shown.startswith("solving: iteration") and shown.endswith(" 62%")
    assert panel.progress.fontMetrics().horizontalAdvance(shown) + 8 <= panel.progress.width()
    assert panel.progress.toolTip() in ("", text) and (shown == f"{text} 62%"
                                                       or panel.progress.toolTip() == text)
    window._busy("", -1.0)
    qtbot.waitUntil(lambda: not bar.isVisible(), timeout=5000)
