"""The hub the analysis views share: document, inspection, parameters, graph cache.

It re-emits what the views need as Qt signals (document switched, graph
ready, frame changed) so a view connects once, and it owns the few actions
that change the document on behalf of the analysis tools (selection to
constraint, frame, graph settings: the latter as undoable document commands).
Views read from it; they never hold each other.
"""

from __future__ import annotations

import numpy as np
from PyQt6.QtCore import QObject, QTimer, pyqtSignal

from appedit_viz.analysis.graph_tools import GraphCache
from appedit_viz.analysis.inspection import Inspection
from appedit_viz.analysis.params import AnalysisParams
from appedit_viz.analysis.selecting import normalise_mode
from appedit_viz.analysis.timeline import Timeline
from appedit_viz.core.graph import AppearanceGraph
from appedit_viz.model.document import Document

GRAPH_SWITCH_POLL_MS = 20  # how often a settings switch checks that cancelled jobs returned


class AnalysisContext(QObject):
    document_changed = pyqtSignal()
    graph_changed = pyqtSignal()  # a (new) graph is ready in the propagator
    frame_changed = pyqtSignal(int)
    inspection_changed = pyqtSignal()
    params_changed = pyqtSignal(str)  # which tool's parameters changed

    def __init__(self, controller, parent: QObject | None = None):
        super().__init__(parent)
        self.controller = controller
        self.doc: Document | None = None
        self.cache: GraphCache | None = None
        self.timeline = Timeline(1)
        self.params = AnalysisParams()
        self.inspection = Inspection()
        self.inspection.changed.connect(self.inspection_changed.emit)
        # a settings switch waiting for cancelled jobs to return: (document, graph, solver)
        self._pending_settings: tuple = (None, None, None)
        controller.graph_ready.connect(self._graph_ready)

    # -- document -----------------------------------------------------------------
    def set_document(self, doc: Document) -> None:
        if self.doc is not None:
            self.doc.events.settings.disconnect(self._settings_changed)
        self.doc = doc
        self.cache = GraphCache(doc.propagator)
        self.timeline = Timeline(doc.dataset.n_frames, frame=doc.frame,
                                 fps=self.params.time.fps, loop=self.params.time.loop)
        self.inspection.current = None
        self.inspection.component = None
        self._mirror_settings()
        doc.events.settings.connect(self._settings_changed)
        self.document_changed.emit()
        if self.graph_ready():
            self._graph_ready()

    def _mirror_settings(self) -> None:
        """The graph panel's parameters follow the document's settings (undo included)."""
        g, p = self.doc.graph_settings, self.params.graph
        p.alpha, p.neighbors, p.transfer, p.solver = g.alpha, g.neighbors, g.transfer, \
            self.doc.solver

    def _settings_changed(self, _change) -> None:
        self._mirror_settings()
        self.params_changed.emit("graph")

    def graph_ready(self) -> bool:
        return (self.doc is not None and self.controller.doc is self.doc
                and self.controller.ready)

    def graph(self) -> AppearanceGraph | None:
        """The current graph, or None while it is being built (never blocks)."""
        return self.doc.graph() if self.graph_ready() else None

    def _graph_ready(self) -> None:
        if self.cache is not None and self.controller.doc is self.doc:
            if self.inspection.current is not None:
                self.inspection.probe(self.doc.graph(), self.inspection.sample)
            self.graph_changed.emit()

    # -- frames ---------------------------------------------------------------------
    def set_frame(self, frame: int) -> None:
        f = self.timeline.clamp(frame)
        self.timeline.frame = f
        if self.doc is not None and f != self.doc.frame:
            self.doc.set_frame(f)  # the model view follows the document's display event
            self.frame_changed.emit(f)

    # -- inspection ------------------------------------------------------------------
    def probe(self, sample: int) -> bool:
        g = self.graph()
        if g is None:
            return False
        self.inspection.probe(g, int(sample))
        return True

    def select_component(self, label: int) -> None:
        g = self.graph()
        if g is None:
            return
        self.inspection.component = int(label)
        self.doc.selection.update(np.flatnonzero(g.components == label), "replace")
        self.inspection_changed.emit()

    # -- selection -------------------------------------------------------------------
    def select(self, mask: np.ndarray, mode: str) -> None:
        self.doc.selection.update(np.flatnonzero(mask), normalise_mode(mode))

    def selection_to_new_constraint(self) -> int:
        """A new constraint painted with the selection (undo: stroke, then add)."""
        if self.doc is None or not self.doc.selection.mask.any():
            return 0
        self.doc.add_constraint()
        return self.selection_to_active()

    def selection_to_active(self) -> int:
        """Paint the selection into the active constraint as one undoable stroke."""
        doc = self.doc
        if doc is None or doc.active_constraint is None or not doc.selection.mask.any():
            return 0
        doc.begin_stroke()
        changed = doc.stroke_paint(doc.selection.indices)
        doc.end_stroke()
        return changed

    # -- graph ------------------------------------------------------------------------
    def set_graph(self, alpha: float, neighbors: int, transfer: str) -> bool:
        """Switch the graph (one undo step); True if it comes from the cache.

        Running jobs are cancelled first so no solve reads a half-switched
        propagator. The switch waits for them on the event loop (polling),
        never by blocking the GUI thread, and is then a document command: the
        controller re-solves on a cached graph or builds the missing one with
        progress and re-solves when it is ready.
        """
        if self.doc is None or self.cache is None:
            return False
        settings = self.cache.settings_for(alpha, neighbors, transfer)
        if settings == self.doc.graph_settings:
            self._drop_pending(graph=True)  # a switch back cancels one still waiting
            self.controller.ensure_graph()
            return self.controller.ready
        self.cache.count(settings)
        self._switch_when_idle(settings, None)
        return self.doc.propagator.has_graph(settings)

    def set_solver(self, solver: str) -> None:
        """Switch the solver (one undo step) once cancelled jobs returned, as ``set_graph``."""
        if self.doc is None:
            return
        if solver == self.doc.solver:
            self._drop_pending(graph=False)
        else:
            self._switch_when_idle(None, solver)

    def _drop_pending(self, graph: bool) -> None:
        """Forget the waiting switch of the graph (or of the solver), keep the other."""
        doc, pending_graph, pending_solver = self._pending_settings
        pending_graph, pending_solver = ((None, pending_solver) if graph
                                         else (pending_graph, None))
        self._pending_settings = ((doc, pending_graph, pending_solver)
                                  if pending_graph is not None or pending_solver is not None
                                  else (None, None, None))

    def _switch_when_idle(self, graph, solver: str | None) -> None:
        doc, pending_graph, pending_solver = self._pending_settings
        if doc is self.doc:  # a switch still waiting: this one adds to it
            graph = graph if graph is not None else pending_graph
            solver = solver if solver is not None else pending_solver
        self.controller.cancel_all()
        self._pending_settings = (self.doc, graph, solver)
        self._apply_when_idle()

    def _apply_when_idle(self) -> None:
        doc, graph, solver = self._pending_settings
        if doc is None or doc is not self.doc:
            return
        if self.controller.busy_now():  # a cancelled job has not returned yet
            QTimer.singleShot(GRAPH_SWITCH_POLL_MS, self._apply_when_idle)
            return
        self._pending_settings = (None, None, None)
        doc.set_settings(graph=graph, solver=solver)

    # -- parameters -------------------------------------------------------------------
    def apply_params(self, data: dict) -> None:
        """Merge partial JSON settings (a layout's or a session's) and tell the views."""
        new = self.params.merged(data)
        for key in data:
            setattr(self.params, key, getattr(new, key))
            self.params_changed.emit(key)
