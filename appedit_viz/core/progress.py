"""Progress and cancellation from the core, without knowing a GUI exists.

Long functions take a ``Progress`` and call ``report`` and ``check``; the CLI
prints reports, the Qt workers forward them as signals and set ``cancel``.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from appedit_viz.core.errors import Cancelled

ProgressCallback = Callable[[str, float, str], None]


class Progress:
    """Reports (stage, fraction in [0, 1], message) and carries a cancel flag."""

    def __init__(self, callback: ProgressCallback | None = None):
        self._callback = callback
        self._cancel = threading.Event()

    def report(self, stage: str, fraction: float, message: str = "") -> None:
        self.check()
        if self._callback is not None:
            self._callback(stage, min(max(float(fraction), 0.0), 1.0), message)

    def cancel(self) -> None:
        self._cancel.set()

    @property
    def cancelled(self) -> bool:
        return self._cancel.is_set()

    def check(self) -> None:
        """Raise ``Cancelled`` if someone asked to stop."""
        if self._cancel.is_set():
            raise Cancelled("cancelled")


def as_progress(progress: Progress | ProgressCallback | None) -> Progress:
    """Accept a Progress, a bare callback or None."""
    if isinstance(progress, Progress):
        return progress
    return Progress(progress)
