"""Redraw a view when a camera it shares with another view moves."""

from __future__ import annotations

from collections.abc import Callable

from PyQt6.QtCore import QObject, QTimer


class CameraWatch(QObject):
    """Calls ``redraw`` on the next event-loop turn after the watched camera moves, so a
    burst of camera events (one drag) costs one render."""

    def __init__(self, redraw: Callable[[], None], parent: QObject) -> None:
        super().__init__(parent)
        self._timer = QTimer(self)
        self._timer.setSingleShot(True)
        self._timer.setInterval(0)
        self._timer.timeout.connect(redraw)
        self._watched = None

    def watch(self, camera) -> None:
        """Watch ``camera`` (``None``: none), releasing the camera watched before."""
        if self._watched is not None:
            cam, tag = self._watched
            cam.RemoveObserver(tag)
        self._watched = None
        if camera is not None:
            tag = camera.AddObserver("ModifiedEvent", lambda *_: self._timer.start())
            self._watched = (camera, tag)
