"""Progress-bar text that fits its bar: one line, elided, in full in the tooltip."""

from __future__ import annotations

from PyQt6.QtCore import Qt
from PyQt6.QtWidgets import QProgressBar


def show_progress(bar: QProgressBar, text: str, fraction: float) -> None:
    """``text`` and the percentage on ``bar``; what does not fit is elided at the end
    (a bar draws its text on one line and clips the rest)."""
    bar.setValue(int(100 * fraction))
    fm = bar.fontMetrics()
    room = bar.width() - fm.horizontalAdvance(" 100%") - 16
    shown = fm.elidedText(text, Qt.TextElideMode.ElideRight, max(room, 0))
    if bar.format() != f"{shown} %p%":  # a new format repaints the bar
        bar.setFormat(f"{shown} %p%")
        bar.setToolTip(text if shown != text else "")
