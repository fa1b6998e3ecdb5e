"""Progress-bar text that fits its bar: one line, elided, in full in the tooltip."""

from __future__ import annotations

from PyQt6.QtCore import Qt
from PyQt6.QtWidgets import QProgressBar


def set_bar_value(bar: QProgressBar, value: int) -> None:
    """``bar.setValue(value)`` with the repaint scheduled, not made at once.

    ``QProgressBar.setValue`` repaints synchronously; with the window's OpenGL views
    every repaint composites the whole window on the GUI thread. With updates off
    the value is only stored, and turning them on again posts one update that the
    event loop merges with the next frame's."""
    if bar.value() == value:
        return
    bar.setUpdatesEnabled(False)
    bar.setValue(value)
    bar.setUpdatesEnabled(True)


def show_progress(bar: QProgressBar, text: str, fraction: float) -> None:
    """``text`` and the percentage on ``bar``; what does not fit is elided at the end
    (a bar draws its text on one line and clips the rest)."""
    set_bar_value(bar, int(100 * fraction))
    fm = bar.fontMetrics()
    room = bar.width() - fm.horizontalAdvance(" 100%") - 16
    shown = fm.elidedText(text, Qt.TextElideMode.ElideRight, max(room, 0))
    if bar.format() != f"{shown} %p%":  # a new format repaints the bar
        bar.setFormat(f"{shown} %p%")
        bar.setToolTip(text if shown != text else "")
