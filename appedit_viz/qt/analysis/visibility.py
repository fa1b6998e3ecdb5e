"""Work for hidden views waits until they are shown.

Analysis docks that the layout hides (the embedding, the graph panels in the
painting layout) would otherwise redo per-sample work on every stroke and
preview: millions of rows for a texture set. ``deferred_while_hidden`` lets a
view's refresh return at once while the view cannot be seen and runs the
latest deferred refresh once, when the view is next shown.
"""

from __future__ import annotations

from collections.abc import Callable

from PyQt6.QtCore import QEvent, QObject, Qt
from PyQt6.QtWidgets import QWidget


class _ShowWatch(QObject):
    """Runs the pending refreshes of one widget on its next Show event."""

    def __init__(self, widget: QWidget):
        super().__init__(widget)
        self.pending: dict[str, Callable[[], None]] = {}
        widget.installEventFilter(self)

    def eventFilter(self, obj: QObject, ev: QEvent) -> bool:  # noqa: N802 (Qt API)
        if ev.type() == QEvent.Type.Show and self.pending:
            pending, self.pending = self.pending, {}
            for refresh in pending.values():
                refresh()
        return False


def deferred_while_hidden(widget: QWidget, refresh: Callable[[], None], name: str) -> bool:
    """True (and ``refresh`` kept for the next show, under ``name``) when ``widget`` is
    hidden inside a visible window; False when the caller should do the work now.

    Before the window is shown nothing is deferred, so start-up and tests that
    never show a window see every view up to date.
    """
    if widget.isVisible() or not widget.window().isVisible():
        return False
    watch = widget.findChild(_ShowWatch, "", Qt.FindChildOption.FindDirectChildrenOnly)
    if watch is None:
        watch = _ShowWatch(widget)
    watch.pending[name] = refresh
    return True
