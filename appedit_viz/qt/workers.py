"""Long jobs off the GUI thread: the thread and timer plumbing of the painting Logic.

A ``Worker`` runs one function in a QThread with a core ``Progress``; its
reports and previews reach the GUI thread as queued signals. Its thread, and
the threads it starts, run at a lower priority (``threads.WORKER_NICE``), so
the event loop is never kept waiting for a core by the jobs it started. Cancel sets the
Progress flag; the core raises ``Cancelled`` at its next check and nothing in
the document changes. When to build and when to solve is decided by the
Qt-free ``PaintScheduler`` (model/painting.py); ``PropagationController``
gives it a QTimer and QThread workers and re-emits its events as Qt signals.
"""

from __future__ import annotations

import traceback
from collections import deque
from collections.abc import Callable

from PyQt6 import sip
from PyQt6.QtCore import QObject, QThread, QTimer, pyqtSignal

from appedit_viz.core.errors import Cancelled
from appedit_viz.core.progress import Progress
from appedit_viz.core.threads import lower_thread_priority
from appedit_viz.model.document import Document
from appedit_viz.model.painting import JobFunction, JobHandlers, PaintScheduler
from appedit_viz.model.tracing import traced


class Worker(QThread):
    """Runs ``fn(progress, emit_preview)`` once; emits done/failed/cancelled."""

    progress = pyqtSignal(str, float, str)
    preview = pyqtSignal(object)
    done = pyqtSignal(object)
    failed = pyqtSignal(str)
    cancelled = pyqtSignal()

    def __init__(self, fn: Callable, parent: QObject | None = None):
        super().__init__(parent)
        self._fn = fn
        self.control = Progress(lambda s, f, m: self.progress.emit(s, f, m))

    def run(self) -> None:
        lower_thread_priority()  # the GUI thread gets a core first whenever it has work
        try:
            result = self._fn(self.control, self.preview.emit)
        except Cancelled:
            self.cancelled.emit()
        except Exception as err:  # shown to the user, never a silent thread death
            traceback.print_exc()
            self.failed.emit(f"{type(err).__name__}: {err}")
        else:
            self.done.emit(result)

    def cancel(self) -> None:
        self.control.cancel()

    def is_running(self) -> bool:
        return self.isRunning()


_DETACHED: list[Worker] = []  # started by start_detached and not yet deleted
_LANES: dict[str, deque[Worker]] = {}  # per lane: the running worker, then those waiting


def start_detached(worker: Worker, lane: str | None = None) -> None:
    """Start ``worker`` (made without a parent) and keep it until it has finished, then
    delete it: closing or deleting whatever started it never destroys a running thread
    (Qt aborts the process then), and finished threads do not pile up as children.

    Workers of one ``lane`` run one at a time, in the order given: the views' texture
    passes and gathers then take turns beside the solve instead of splitting two cores
    further, so the first one asked for (a stroke's first preview) is drawn first."""
    _DETACHED[:] = [w for w in _DETACHED if not sip.isdeleted(w)] + [worker]
    worker.finished.connect(worker.deleteLater)  # queued: runs once the thread ended
    if lane is None:
        worker.start()
        return
    queue = _LANES.setdefault(lane, deque())
    queue.append(worker)
    worker.finished.connect(lambda: _start_next(lane))
    if len(queue) == 1:
        worker.start()


def _start_next(lane: str) -> None:
    """The lane's running worker finished: start the next one waiting."""
    queue = _LANES[lane]
    queue.popleft()
    while queue and sip.isdeleted(queue[0]):
        queue.popleft()
    if queue:
        queue[0].start()


class _QtTimer:
    """A single-shot QTimer as the scheduler's ``Timer``."""

    def __init__(self, seconds: float, on_timeout: Callable[[], None], parent: QObject):
        self._timer = QTimer(parent)
        self._timer.setSingleShot(True)
        self._timer.setInterval(round(seconds * 1000))
        self._timer.timeout.connect(on_timeout)

    def start(self) -> None:
        self._timer.start()

    def stop(self) -> None:
        self._timer.stop()

    def is_active(self) -> bool:
        return self._timer.isActive()


class _QtRunner:
    """Jobs as ``Worker`` threads; their queued signals call the handlers on the GUI thread."""

    def __init__(self, parent: QObject):
        self._parent = parent

    def start(self, fn: JobFunction, handlers: JobHandlers) -> Worker:
        w = Worker(fn, self._parent)
        for name in ("progress", "preview", "done", "failed", "cancelled"):
            getattr(w, name).connect(traced(f"job {name}", getattr(handlers, name)))
        w.start()
        return w


class PropagationController(QObject):
    """Graph on open, a solve per stroke; reports state for the status bar."""

    status = pyqtSignal(str)  # one-line state for the status bar
    busy = pyqtSignal(str, float)  # stage, fraction; fraction < 0 = idle
    graph_ready = pyqtSignal()
    solved = pyqtSignal(object)  # the report-like dict of the last solve

    def __init__(self, parent: QObject | None = None):
        super().__init__(parent)
        self.scheduler = PaintScheduler(lambda s, cb: _QtTimer(s, cb, self), _QtRunner(self))
        ev = self.scheduler.events
        ev.status.connect(self.status.emit)
        ev.busy.connect(self.busy.emit)
        ev.graph_ready.connect(self.graph_ready.emit)
        ev.solved.connect(self.solved.emit)

    @property
    def doc(self) -> Document | None:
        return self.scheduler.doc

    @property
    def ready(self) -> bool:
        return self.scheduler.ready

    @property
    def graph_failure(self) -> str | None:
        return self.scheduler.graph_failure

    @property
    def settled(self) -> bool:
        return self.scheduler.settled

    @property
    def solve_count(self) -> int:
        return self.scheduler.solve_count

    @property
    def graph_worker(self) -> Worker | None:
        return self.scheduler.graph_job

    @property
    def solve_worker(self) -> Worker | None:
        return self.scheduler.solve_job

    def set_document(self, doc: Document) -> None:
        self.scheduler.set_document(doc)

    def build_graph(self) -> None:
        self.scheduler.build_graph()

    def ensure_graph(self) -> None:
        self.scheduler.ensure_graph()

    def schedule(self) -> None:
        self.scheduler.schedule()

    def solve_now(self) -> None:
        self.scheduler.solve_now()

    def cancel_all(self) -> None:
        self.scheduler.cancel_all()

    def busy_now(self) -> bool:
        return self.scheduler.busy()

    def wait(self, ms: int = 30000) -> None:
        self.scheduler.wait(ms)
