"""Long jobs off the GUI thread: features + graph on open, and every solve.

A ``Worker`` runs one function in a QThread with a core ``Progress``; its
reports and previews reach the GUI thread as queued signals. Cancel sets the
Progress flag; the core raises ``Cancelled`` at its next check and nothing in
the document changes. ``PropagationController`` is the glue between the
document and the workers: it builds the graph when a document opens and
re-solves (warm-started) after each stroke, cancelling an older solve.
"""

from __future__ import annotations

import traceback
from collections.abc import Callable

from PyQt6.QtCore import QObject, QThread, QTimer, pyqtSignal

from appedit_viz.core.errors import Cancelled
from appedit_viz.core.progress import Progress
from appedit_viz.model.document import Document
from appedit_viz.model.solving import run_solve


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


class PropagationController(QObject):
    """Graph on open, a solve per stroke; reports state for the status bar."""

    status = pyqtSignal(str)  # one-line state for the status bar
    busy = pyqtSignal(str, float)  # stage, fraction; fraction < 0 = idle
    graph_ready = pyqtSignal()
    solved = pyqtSignal(object)  # the report-like dict of the last solve

    def __init__(self, parent: QObject | None = None):
        super().__init__(parent)
        self.doc: Document | None = None
        self.ready = False
        self.graph_worker: Worker | None = None
        self.solve_worker: Worker | None = None
        self._retired: list[Worker] = []
        self._pending = False
        self._jobs: set[Worker] = set()  # started, result not yet handled on this thread
        self.solve_count = 0
        self._debounce = QTimer(self)
        self._debounce.setSingleShot(True)
        self._debounce.setInterval(30)
        self._debounce.timeout.connect(self.solve_now)

    # -- document --------------------------------------------------------------
    def set_document(self, doc: Document) -> None:
        self.cancel_all()
        self.doc = doc
        self.ready = False
        doc.events.samples.connect(self._on_samples)
        doc.events.constraints.connect(self._on_constraints)
        doc.events.stroke.connect(self._on_stroke)
        self._counts = self._sample_counts()
        self.build_graph()

    def build_graph(self) -> None:
        doc = self.doc

        def job(progress, _preview):
            # everything that does not depend on the paint (graph, multigrid set-up)
            prepare = getattr(doc.propagator, "prepare", doc.propagator.graph)
            prepare(progress)
            return doc

        self.graph_worker = w = Worker(job, self)
        w.progress.connect(lambda s, f, m: self.busy.emit(m or s, f))
        w.done.connect(self._graph_done)
        w.cancelled.connect(lambda: self._stopped("graph cancelled: painting is kept; "
                                                  "use Propagate to compute it"))
        w.failed.connect(lambda m: self._stopped(f"graph failed: {m}"))
        self.busy.emit("features and graph", 0.0)
        self.status.emit(f"computing features and graph of {doc.n_samples} samples ...")
        self._start(w)

    def _graph_done(self, doc) -> None:
        if doc is not self.doc:
            return
        self.ready = True
        g = doc.propagator.graph()
        t = doc.propagator.timings
        hint = g.hint()
        self.busy.emit("", -1.0)
        self.status.emit(
            f"graph ready: {doc.n_samples} samples, {g.n_samples} node(s), "
            f"{g.n_components} component(s), "
            f"features {t.get('features', 0):.2f} s, graph {t.get('graph', 0):.2f} s, "
            f"solver set-up {t.get('solver_setup', 0):.2f} s"
            + (f"; {hint}" if hint else "")
        )
        self.graph_ready.emit()
        if self._pending or doc.solve_request() is not None:
            self.solve_now()

    def _stopped(self, message: str) -> None:
        self.busy.emit("", -1.0)
        self.status.emit(message)

    # -- solves -------------------------------------------------------------------
    def _sample_counts(self) -> tuple:
        return tuple((c.cid, c.count) for c in self.doc.constraints) if self.doc else ()

    def _on_samples(self, _cids) -> None:
        if not self.doc.stroke_active:
            self.schedule()

    def _on_stroke(self, kind: str) -> None:
        if kind == "end":
            self.schedule()

    def _on_constraints(self) -> None:
        counts = self._sample_counts()
        if counts != self._counts:  # add/remove changes the system; rename does not
            self.schedule()

    def schedule(self) -> None:
        self._counts = self._sample_counts()
        self._debounce.start()

    def solve_now(self) -> None:
        """Cancel any running solve and start a new one, warm-started."""
        doc = self.doc
        if doc is None:
            return
        if not self.ready:
            self._pending = True
            if self.graph_worker is None or not self.graph_worker.isRunning():
                self.build_graph()
            return
        self._pending = False
        self._cancel_solve()
        request = doc.solve_request()
        if request is None:
            doc.clear_influence()
            return

        def job(progress, emit_preview):
            return run_solve(doc.propagator, request, progress,
                             preview=lambda it, v: emit_preview((it, v)))

        self.solve_worker = w = Worker(job, self)
        w.preview.connect(lambda p: self._preview(doc, request, p))
        w.done.connect(lambda v: self._solve_done(doc, request, v))
        w.cancelled.connect(lambda: self._solve_cancelled(w))
        w.failed.connect(lambda m: self._stopped(f"solve failed: {m}"))
        self.busy.emit("solving", 0.0)
        self.status.emit(f"solving {len(request.cids)} influence function(s) ...")
        self._start(w)

    def _start(self, w: Worker) -> None:
        """Track the job until its outcome was handled here (after the main handlers)."""
        self._jobs.add(w)
        for sig in (w.done, w.failed, w.cancelled):
            sig.connect(lambda *_a, w=w: self._jobs.discard(w))
        w.start()

    def _preview(self, doc, request, payload) -> None:
        it, values = payload
        if doc is self.doc and doc.set_influence(request.cids, values, request.revision, False):
            self.busy.emit(f"solving: iteration {it}", 0.5)

    def _solve_done(self, doc, request, values) -> None:
        if doc is not self.doc or not doc.set_influence(request.cids, values, request.revision):
            return
        self.solve_count += 1
        self.busy.emit("", -1.0)
        t = doc.propagator.timings
        res = doc.propagator._last.result if doc.propagator._last else None
        iters = int(res.iterations.max()) if res is not None else 0
        self.status.emit(f"solved in {t.get('solve', 0) * 1000:.0f} ms ({iters} iterations)")
        self.solved.emit({"solve": t.get("solve", 0.0), "iterations": iters})

    def _solve_cancelled(self, worker: Worker) -> None:
        if worker is self.solve_worker:
            self.doc.revert_preview()  # previews of the stopped solve are not a result
            self._stopped("solve cancelled: strokes kept, previous result shown")

    def _cancel_solve(self) -> None:
        w = self.solve_worker
        if w is not None and w.isRunning():
            w.cancel()
            self._retired.append(w)
        self._retired = [r for r in self._retired if r.isRunning()]

    def cancel_all(self) -> None:
        """Stop whatever runs (the Cancel button)."""
        self._debounce.stop()
        self._pending = False
        for w in (self.graph_worker, self.solve_worker):
            if w is not None and w.isRunning():
                w.cancel()

    def busy_now(self) -> bool:
        """A job runs or its result is still on its way, or a solve is about to start."""
        return bool(self._jobs) or self._debounce.isActive()

    def wait(self, ms: int = 30000) -> None:
        for w in [self.graph_worker, self.solve_worker, *self._retired]:
            if w is not None:
                w.wait(ms)
