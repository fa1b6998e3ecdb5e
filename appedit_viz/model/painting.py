"""The painting tool's Logic: when to build the graph and when to solve (no Qt).

A stroke's end starts a solve at once (the end of a stroke is one request);
other requests (undo, redo, constraints added or removed) closer together
than the debounce interval make one solve. A stroke's beginning stops the
running solve, whose result the stroke makes stale. A request while the
graph is being built waits and solves once when the graph is ready; a new
solve cancels the running one without waiting for it (it stops at its next
check, and the solver never makes a new solve wait for it); and a result
whose revision is older than the document's is dropped (the document
refuses it, see ``Document.set_influence``). A change of the graph
or solver settings stops every job first and then switches to a cached graph
(and re-solves) or builds the new one. A running solve sends its next
preview only once the last one was handled, so previews never queue up
behind a busy GUI thread. A stroke's solve gives the cores to the views once
it has sent its first preview: it waits until a view reports that preview drawn
(``Document.events.drawn``), at most FRAME_WAIT_SECONDS from when the GUI thread
applied it, so the texture pass and frame that show it do not share two cores
with the solve's threads.

The timer and the job runner are injected, so this runs the same under the
GUI (``qt/workers.py`` passes QTimer and QThread adapters) and in tests (a
manual clock and jobs finished by hand): the Logic / Widget split of 3D
Slicer modules.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from appedit_viz.core.kernels import copy_columns, moved_columns
from appedit_viz.core.progress import Progress
from appedit_viz.core.propagation import Propagator
from appedit_viz.core.reduction import Reduction
from appedit_viz.model.document import Document, SettingsChange, SolveRequest
from appedit_viz.model.events import Signal

DEBOUNCE_SECONDS = 0.03  # requests other than a stroke's end closer than this make one solve
PREVIEW_SECONDS = 0.1  # at most one preview of a running solve per interval
PREVIEW_TOLERANCE = 1 / 512  # a preview re-sends a sample whose influence moved more
FRAME_WAIT_SECONDS = 0.2  # a solve waits this long for its first preview's frame once applied
CANCEL_POLL_SECONDS = 0.005  # how often that wait looks for a cancel

JobFunction = Callable[[Progress, Callable[[Any], None]], Any]  # (progress, emit_preview)


class Timer(Protocol):
    """A single-shot countdown that calls back once when it runs out."""

    def start(self) -> None:
        """Start the countdown, or restart it if it runs."""

    def stop(self) -> None: ...

    def is_active(self) -> bool: ...


TimerFactory = Callable[[float, Callable[[], None]], Timer]  # (seconds, on_timeout)


class Job(Protocol):
    """A running job: cancel asks it to stop at its next progress check."""

    def cancel(self) -> None: ...

    def is_running(self) -> bool: ...

    def wait(self, ms: int) -> None: ...


@dataclass
class JobHandlers:
    """Where a job reports; the runner calls these on the scheduler's thread.

    Every job ends with exactly one of ``done``, ``failed`` or ``cancelled``.
    """

    progress: Callable[[str, float, str], None]
    preview: Callable[[Any], None]
    done: Callable[[Any], None]
    failed: Callable[[str], None]
    cancelled: Callable[[], None]


class JobRunner(Protocol):
    def start(self, fn: JobFunction, handlers: JobHandlers) -> Job:
        """Run ``fn(progress, emit_preview)`` elsewhere; handlers are called later,
        never from inside ``start``."""


@dataclass
class SolveOutcome:
    """What a finished solve hands back: influences (C, N) and its iteration count;
    with the appearance reduction also (C, M) on the nodes of ``reduction``."""

    values: np.ndarray
    iterations: int
    seconds: float
    node_values: np.ndarray | None = None
    reduction: Reduction | None = None


def run_solve(propagator: Propagator, request: SolveRequest, progress: Progress,
              preview: Callable[[int, np.ndarray], None] | None = None,
              preview_interval: float = PREVIEW_SECONDS) -> SolveOutcome:
    """Solve the request (only reads the propagator and the snapshot: safe off the main
    thread); previews at most every ``preview_interval`` s, of (C, M) influences on the
    nodes of ``solve_reduction(propagator)`` if it is not None, else of (C, N)."""
    red = solve_reduction(propagator)
    result = propagator.influence(request.constraints, progress=progress,
                                  preview_values=preview, preview_interval=preview_interval,
                                  preview_nodes=red is not None)
    iterations = np.asarray(result.result.iterations)
    return SolveOutcome(result.values, int(iterations.max()) if iterations.size else 0,
                        float(propagator.timings.get("solve", 0.0)),
                        result.node_values if red is not None else None, red)


def solve_reduction(propagator: Propagator) -> Reduction | None:
    """The reduction whose nodes a solve of the current settings runs on, or None
    (per-sample pipeline). Call it where the graph is ready (it is cached with it)."""
    return propagator.reduction() if propagator.reduced else None


def stage_text(stage: str, message: str) -> str:
    """What the progress bar says: the stage and what it does now ("graph: kd-tree
    neighbour search"), the message alone if it names the stage ("graph ready")."""
    if not message or message.split()[0] == stage.split()[0]:
        return message or stage
    return f"{stage}: {message}"
class PreviewDiff:
    """What a solve's previews have shown so far, kept in the worker: each preview
    sends only the entries (graph nodes with the appearance reduction, else samples)
    whose influence moved by more than PREVIEW_TOLERANCE since (the others keep
    what was shown), so the GUI thread re-edits and re-shades those alone. The
    finished solve is always sent whole."""

    def __init__(self, start: list[np.ndarray | None], n_entries: int) -> None:
        self.shown = np.zeros((len(start), n_entries))
        for c, row in enumerate(start):
            if row is not None:
                self.shown[c] = row
        self._sent = False  # ``shown`` itself was sent: the next update writes a copy

    def update(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(influences to show, the entries where they differ from the last ones);
        ``values`` is the caller's no longer (it may be kept as what was shown).
        What is returned is never written here afterwards: the block is sent itself
        and copied before the next update writes it, so a stroke's first preview,
        which every entry moved in, is sent without a copy."""
        rows = moved_columns(values, self.shown, PREVIEW_TOLERANCE)
        whole = values.dtype == np.float64 and values.flags.c_contiguous \
            and values.flags.writeable
        if whole and len(rows) == self.shown.shape[1]:  # all moved: keep ``values``
            self.shown = values
        else:
            if self._sent:  # what was sent is the GUI thread's: write a copy
                self.shown = self.shown.copy()
            copy_columns(values, self.shown, rows)
        self._sent = True
        return self.shown, rows


def preview_start(doc: Document, cids: list[int], reduction: Reduction | None
                  ) -> tuple[list[np.ndarray | None], int]:
    """What the document shows now for ``cids`` in the previews' terms (node rows of
    ``reduction``, else sample rows), and the rows' length. Rows the document holds
    on other nodes are left None: the first preview is then a full update anyway."""
    if reduction is None:
        return [doc.influence_of(cid) for cid in cids], doc.n_samples
    if doc.influence_reduction is not reduction:
        return [None] * len(cids), reduction.n_nodes
    return [doc.node_influence(cid) for cid in cids], reduction.n_nodes


def wait_until_drawn(drawn: threading.Event, progress: Progress,
                     seconds: float | None = None,
                     applied_at: Callable[[], float | None] | None = None) -> bool:
    """Block the solve's thread until ``drawn`` is set, ``progress`` is cancelled or
    ``seconds`` (None: FRAME_WAIT_SECONDS) passed; whether it was drawn. The solve's
    kernels are idle meanwhile, so the cores go to the texture pass and the frame.

    ``applied_at``: when the GUI thread applied the preview (perf_counter), None until
    then. The bound then counts from that moment, since a preview may wait in the GUI
    thread's queue before its pass and frame even begin; the whole wait stays within
    twice the bound.
    """
    bound = FRAME_WAIT_SECONDS if seconds is None else seconds
    start = time.perf_counter()
    while not progress.cancelled:
        since = None if applied_at is None else applied_at()
        if since is None:
            since = start if applied_at is None else start + bound
        left = min(since + bound, start + 2 * bound) - time.perf_counter()
        if left <= 0:
            break
        if drawn.wait(min(left, CANCEL_POLL_SECONDS)):
            return True
    return drawn.is_set()


class SchedulerEvents:
    def __init__(self) -> None:
        self.status = Signal("status")  # one line for the status bar
        self.busy = Signal("busy")  # (stage, fraction); fraction < 0 = idle
        self.graph_ready = Signal("graph_ready")
        self.solved = Signal("solved")  # {"solve": seconds, "iterations": n}


class PaintScheduler:
    """Graph on open, one solve per burst of strokes, for the current document."""

    def __init__(self, make_timer: TimerFactory, runner: JobRunner,
                 debounce: float = DEBOUNCE_SECONDS) -> None:
        self.runner = runner
        self.events = SchedulerEvents()
        self.doc: Document | None = None
        self.ready = False  # the graph (and solver set-up) of the current settings exists
        self.graph_failure: str | None = None  # why the current settings' graph failed
        self.graph_job: Job | None = None
        self.solve_job: Job | None = None
        self.solve_count = 0
        self._pending = False  # a solve was asked for before the graph was ready
        self._stopped_by_stroke = False  # a stroke's beginning stopped a solve still due
        self._retired: list[Job] = []  # cancelled solves that may still run
        self._open: list[Job] = []  # started, outcome not yet handled here
        self._counts: tuple = ()
        self._debounce = make_timer(debounce, self.solve_now)
        self.views_report_frames = False  # a view reported a frame drawn (events.drawn)
        self._awaited: tuple[int, threading.Event] | None = None  # token a solve waits for

    # -- document ------------------------------------------------------------------------
    def set_document(self, doc: Document) -> None:
        self.cancel_all()
        if self.doc is not None:
            self._connect(self.doc, False)
        self.doc = doc
        self.ready = False
        self._connect(doc, True)
        self._counts = self._sample_counts()
        self.build_graph()

    def _connect(self, doc: Document, on: bool) -> None:
        ev = doc.events
        for sig, slot in ((ev.samples, self._on_samples), (ev.constraints, self._on_constraints),
                          (ev.stroke, self._on_stroke), (ev.drawn, self._on_drawn),
                          (ev.settings_changing, self._on_settings_changing),
                          (ev.settings, self._on_settings)):
            sig.connect(slot) if on else sig.disconnect(slot)

    def build_graph(self) -> None:
        """Everything that does not depend on the paint (graph, solver set-up), off-thread."""
        doc = self.doc

        def job(progress, _preview):
            doc.propagator.prepare(progress)
            return doc

        def if_current(fn: Callable[..., Any]) -> Callable[..., None]:
            """Outcomes of a graph job that was replaced (settings switched) are ignored."""
            return lambda *args: fn(*args) if self.graph_job is handle else None

        self.graph_failure = None
        self.events.busy.emit("features and graph", 0.0)
        self.events.status.emit(f"computing features and graph of {doc.n_samples} samples ...")
        handle = self._start(job, JobHandlers(
            progress=if_current(lambda s, f, m: self.events.busy.emit(stage_text(s, m), f)),
            preview=lambda _p: None,
            done=if_current(self._graph_done),
            failed=if_current(self._graph_failed),
            cancelled=if_current(lambda: self._stopped(
                "graph cancelled: painting is kept; use Propagate to compute it")),
        ))
        self.graph_job = handle

    def ensure_graph(self) -> None:
        """Build the graph unless it is ready or being built."""
        if not self.ready and (self.graph_job is None or not self.graph_job.is_running()):
            self.build_graph()

    def _graph_done(self, doc: Document) -> None:
        if doc is not self.doc:
            return
        self.ready = True
        g = doc.propagator.graph()
        t = doc.propagator.timings
        hint = g.hint()
        self.events.busy.emit("", -1.0)
        self.events.status.emit(
            f"graph ready: {doc.n_samples} samples, {g.n_samples} node(s), "
            f"{g.n_components} component(s), "
            f"features {t.get('features', 0):.2f} s, graph {t.get('graph', 0):.2f} s, "
            f"solver set-up {t.get('solver_setup', 0):.2f} s"
            + (f"; {hint}" if hint else "")
        )
        self.events.graph_ready.emit()
        if self._pending or doc.solve_request() is not None:
            self.solve_now()

    def _graph_failed(self, message: str) -> None:
        self.graph_failure = f"graph failed: {message}"
        self._stopped(self.graph_failure)

    @property
    def settled(self) -> bool:
        """The graph is ready or its build failed: nothing more comes without the user."""
        return self.ready or self.graph_failure is not None

    def _stopped(self, message: str) -> None:
        self.events.busy.emit("", -1.0)
        self.events.status.emit(message)

    # -- what asks for a solve -------------------------------------------------------------
    def _sample_counts(self) -> tuple:
        return tuple((c.cid, c.count) for c in self.doc.constraints) if self.doc else ()

    def _on_samples(self, _cids) -> None:
        if not self.doc.stroke_active:  # during a stroke, its end asks once
            self.schedule()

    def _on_stroke(self, kind: str) -> None:
        if kind == "begin":
            self._stop_for_stroke()
        elif kind == "end":
            self._counts = self._sample_counts()
            self.solve_now()
        elif self._stopped_by_stroke:  # a no-op or cancelled stroke: what ran is still due
            self.solve_now()

    def _stop_for_stroke(self) -> None:
        """Cancel the running solve or the one about to start: the stroke changes the
        paint, so its result would be refused, and it would only take the CPU from the
        stroke and from the solve at the stroke's end."""
        job = self.solve_job
        running = job is not None and job.is_running()
        self._stopped_by_stroke = running or self._debounce.is_active()
        self._debounce.stop()
        if running:
            self._cancel_solve()
            self.solve_job = None  # its late outcome is no one's: no revert, no status

    def _on_constraints(self) -> None:
        if self._sample_counts() != self._counts:  # add/remove changes the system; rename not
            self.schedule()

    def _on_settings_changing(self, _change: SettingsChange) -> None:
        """Stop every job: no job may read the propagator while its settings switch. The
        window's switches (graph panel, undo) cancel and wait for the jobs on its event
        loop before they switch, so the wait here returns at once there."""
        self.cancel_all()
        self.wait()
        self.graph_job = None  # their late outcomes must not end what starts next
        if self.solve_job is not None:
            self.solve_job = None
            self.doc.revert_preview()

    def _on_settings(self, change: SettingsChange) -> None:
        if change.graph:
            self.graph_failure = None  # a failure was of the previous settings' graph
            self.ready = self.doc.propagator.has_graph(self.doc.graph_settings)
            if not self.ready:
                self.build_graph()
                return
            self.events.graph_ready.emit()
        self.solve_now()

    def schedule(self) -> None:
        """Ask for a solve after the debounce interval (a new request restarts it)."""
        self._counts = self._sample_counts()
        self._debounce.start()

    # -- solves ----------------------------------------------------------------------------
    def solve_now(self) -> None:
        """Cancel any running solve and start a new one (warm-started by the propagator)."""
        doc = self.doc
        if doc is None:
            return
        if not self.ready:
            self._pending = True
            self.ensure_graph()
            return
        self._pending = False
        self._stopped_by_stroke = False
        self._debounce.stop()  # a request due later is answered by this solve
        self._cancel_solve()
        request = doc.solve_request()
        if request is None:
            doc.clear_influence()
            return

        free = threading.Event()  # no preview is on its way: the next one may be sent
        free.set()
        drawn = threading.Event()  # the first preview is on screen (or no view will say)
        applied_at: list[float | None] = [None]  # when the GUI thread applied that preview
        wait_for_frame = self.views_report_frames
        reduction = solve_reduction(doc.propagator)
        start, width = preview_start(doc, request.cids, reduction)  # never written in place
        base = [doc.influence_token]  # what the next preview's rows are relative to

        first = [wait_for_frame]  # the first preview is still to be sent (and waited for)

        def job(progress, emit_preview):
            shown = PreviewDiff(start, width)

            def preview(it: int, values: np.ndarray) -> None:
                if free.is_set():  # one in flight at most: a busy GUI thread gets no backlog
                    free.clear()
                    emit_preview((it, *shown.update(values)))
                    if first[0]:
                        first[0] = False
                        wait_until_drawn(drawn, progress, applied_at=lambda: applied_at[0])
            return run_solve(doc.propagator, request, progress, preview=preview)

        def show(payload) -> None:
            try:
                it, values, rows = payload
                applied = self._preview(doc, request, values, rows, base[0], reduction)
                base[0] = doc.influence_token if applied else None
                if applied_at[0] is None:
                    applied_at[0] = time.perf_counter()
            finally:
                free.set()
                if wait_for_frame and not drawn.is_set():
                    if applied_and_current(base[0]):
                        self._awaited = (base[0], drawn)  # a view's frame sets it
                    else:
                        drawn.set()

        def applied_and_current(token: int | None) -> bool:
            return token is not None and self.solve_job is handle

        handle = self._start(job, JobHandlers(
            progress=lambda s, f, m: self._solve_progress(handle, s, f, m),
            preview=show,
            done=lambda outcome: self._solve_done(doc, request, outcome),
            failed=lambda m: self._stopped(f"solve failed: {m}"),
            cancelled=lambda: self._solve_cancelled(handle),
        ))
        self.solve_job = handle
        # reported after the start: the status bar's repaint need not delay the solve
        self.events.busy.emit("solving", 0.0)
        self.events.status.emit(f"solving {len(request.cids)} influence function(s) ...")

    def _start(self, fn: JobFunction, handlers: JobHandlers) -> Job:
        """Start a job, tracked until its outcome was handled here."""
        def finish(handler):
            def call(*args):
                try:
                    handler(*args)
                finally:
                    if job in self._open:
                        self._open.remove(job)
            return call

        handlers.done = finish(handlers.done)
        handlers.failed = finish(handlers.failed)
        handlers.cancelled = finish(handlers.cancelled)
        job = self.runner.start(fn, handlers)
        self._open.append(job)
        return job

    def _on_drawn(self, token: int) -> None:
        """A view drew the influences of ``token``: a solve waiting for its first
        preview's frame goes on."""
        self.views_report_frames = True
        if self._awaited is not None and token >= self._awaited[0]:
            self._awaited[1].set()
            self._awaited = None

    def _release_awaited(self) -> None:
        if self._awaited is not None:
            self._awaited[1].set()
            self._awaited = None

    def _solve_progress(self, job: Job, stage: str, fraction: float, message: str) -> None:
        """The running solve's iteration and residual (``ConvergenceReport``)."""
        if job is self.solve_job:
            self.events.busy.emit(stage_text("solving" if stage == "solve" else stage, message),
                                  fraction)

    def _preview(self, doc: Document, request: SolveRequest, values: np.ndarray,
                 rows: np.ndarray, base: int | None, reduction: Reduction | None) -> bool:
        return doc is self.doc and doc.set_influence(request.cids, values, request.revision,
                                                     False, rows=rows, base=base,
                                                     reduction=reduction)

    def _solve_done(self, doc: Document, request: SolveRequest, outcome: SolveOutcome) -> None:
        by_node = outcome.reduction is not None
        if doc is not self.doc or not doc.set_influence(
                request.cids, outcome.node_values if by_node else outcome.values,
                request.revision, reduction=outcome.reduction):
            return  # a result of an older revision (or document) is not shown
        self.solve_count += 1
        self.events.busy.emit("", -1.0)
        self.events.status.emit(f"solved in {outcome.seconds * 1000:.0f} ms "
                                f"({outcome.iterations} iterations)")
        self.events.solved.emit({"solve": outcome.seconds, "iterations": outcome.iterations})

    def _solve_cancelled(self, job: Job) -> None:
        if job is self.solve_job:
            self.doc.revert_preview()  # previews of the stopped solve are not a result
            self._stopped("solve cancelled: strokes kept, previous result shown")

    def _cancel_solve(self) -> None:
        self._release_awaited()
        job = self.solve_job
        if job is not None and job.is_running():
            job.cancel()
            self._retired.append(job)
        self._retired = [r for r in self._retired if r.is_running()]

    def cancel_all(self) -> None:
        """Stop whatever runs and forget a solve that was about to start (Cancel button)."""
        self._debounce.stop()
        self._pending = self._stopped_by_stroke = False
        self._release_awaited()
        for job in (self.graph_job, self.solve_job):
            if job is not None and job.is_running():
                job.cancel()

    def busy(self) -> bool:
        """A job runs or its outcome is still on its way, or a solve is about to start."""
        return bool(self._open) or self._debounce.is_active()

    def wait(self, ms: int = 30000) -> None:
        """Block until the jobs started so far have stopped running."""
        for job in [self.graph_job, self.solve_job, *self._retired]:
            if job is not None:
                job.wait(ms)
