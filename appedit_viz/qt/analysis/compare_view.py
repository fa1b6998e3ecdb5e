"""The compare view: the same strokes propagated by several methods, side by side.

Each pane draws the document's surface coloured by the strongest constraint
per sample (as the influence view's "all" mode) for one propagation method
(``appedit_viz.core.methods``), titled with the method and, where the data
has ground-truth ``labels``, its worst class and overall accuracy
(``core/methods/scoring.py``). Every pane shares the model view's camera.

AppWand's pane shows the document's own solve; the other methods run on a
worker thread after every finished solve (only while the view is shown), on
the document's propagator's features, which they only read. "Model view
shows" puts the chosen method's influences into the document, so the model
view, the edit panel and an export show that method's edit; choosing
``appwand`` again restores the document's own solve.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
from PyQt6.QtCore import pyqtSignal
from PyQt6.QtWidgets import QComboBox, QHBoxLayout, QLabel, QVBoxLayout, QWidget
from pyvistaqt import QtInteractor

from appedit_viz.analysis.influence import dominant_colours
from appedit_viz.core.methods.scoring import score
from appedit_viz.plugins import REGISTRY, propagation_method
from appedit_viz.qt.analysis.camera_watch import CameraWatch
from appedit_viz.qt.analysis.context import AnalysisContext
from appedit_viz.render.actors import MaterialActor
from appedit_viz.render.geometry import SurfaceGeometry, geometry_for

MAX_BLEND = 0.02  # score pure samples only, as the benchmark does


class MethodPane(QWidget):
    """One method's influences on the shared surface, with its title."""

    def __init__(self, index: int, parent: QWidget | None = None):
        super().__init__(parent)
        self.setObjectName(f"methodPane{index}")
        self.method = QComboBox()
        self.method.addItems(REGISTRY.names("method"))
        self.title = QLabel()
        self.title.setObjectName("methodTitle")
        self.title.setWordWrap(True)
        self.plotter = QtInteractor(self)
        self.plotter.set_background("#30343a")
        self.geometry: SurfaceGeometry | None = None
        self.actor: MaterialActor | None = None
        self.colours = np.zeros((0, 3), dtype=np.uint8)
        row = QHBoxLayout()
        row.addWidget(QLabel("method"))
        row.addWidget(self.method, 1)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(2, 2, 2, 2)
        lay.addLayout(row)
        lay.addWidget(self.title)
        lay.addWidget(self.plotter.interactor, 1)

    def set_surface(self, geometry: SurfaceGeometry, camera) -> None:
        if self.actor is not None:
            self.plotter.remove_actor(self.actor.actor, render=False)
        self.geometry = geometry
        self.actor = MaterialActor(self.plotter, geometry)
        if camera is not None:
            self.plotter.renderer.SetActiveCamera(camera)
        self.show_values(None, np.zeros((0, 3)), self.method.currentText())

    def show_values(self, values: np.ndarray | None, colours: np.ndarray, title: str) -> None:
        g = self.geometry
        if g is None:
            return
        shown = values[:, g.samples] if values is not None else np.zeros((0, g.n))
        self.colours = dominant_colours(shown, colours)
        self.actor.set_colours(self.colours)
        self.title.setText(title)
        self.plotter.renderer.ResetCameraClippingRange()
        self.plotter.render()


class MethodCompareView(QWidget):
    """Two to four method panes and the model view's method."""

    results_ready = pyqtSignal(object)  # (revision, cids, {method: (values, seconds)})

    def __init__(self, ctx: AnalysisContext, camera_source=None, parent: QWidget | None = None):
        super().__init__(parent)
        self.setObjectName("compareView")
        self.ctx = ctx
        self.camera_source = camera_source  # () -> the model view's vtkCamera, or None
        self.model_method = QComboBox()
        self.model_method.setObjectName("modelMethod")
        self.model_method.addItems(REGISTRY.names("method"))
        self.model_method.setToolTip("the method whose influences the model view's edit uses")
        self.status = QLabel()
        self.panes: list[MethodPane] = []
        self._pane_row = QHBoxLayout()
        top = QHBoxLayout()
        top.addWidget(QLabel("model view shows"))
        top.addWidget(self.model_method)
        top.addWidget(self.status, 1)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(2, 2, 2, 2)
        lay.addLayout(top)
        lay.addLayout(self._pane_row, 1)
        self.results: dict[str, tuple[np.ndarray, float]] = {}
        self.scores: dict[str, dict | None] = {}
        self._cids: list[int] = []
        self._own: tuple[list[int], np.ndarray] | None = None  # the document's own solve
        self._applying = False
        self._replaced = False  # the document shows another method's influences, put by us
        self._dirty = True
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="compare")
        self._camera_watch = CameraWatch(self._render_panes, self)
        self.results_ready.connect(self._show_results)
        self.model_method.currentTextChanged.connect(lambda v: self._set(model=v))
        ctx.document_changed.connect(self.rebuild)
        ctx.frame_changed.connect(lambda _f: self.rebuild())
        ctx.params_changed.connect(self._params_changed)
        self._built = False  # panes (VTK windows) are made when the view is first shown
        self._sync_model_method()

    # -- parameters -------------------------------------------------------------------
    @property
    def params(self):
        return self.ctx.params.compare

    def _set(self, **changes) -> None:
        self.ctx.apply_params({"compare": changes})

    def _params_changed(self, tool: str) -> None:
        if tool != "compare":
            return
        self._sync_model_method()
        if self._built:
            self._sync_panes()
            self.rebuild()

    def _sync_model_method(self) -> None:
        self.model_method.blockSignals(True)
        self.model_method.setCurrentText(self.params.model)
        self.model_method.blockSignals(False)

    def _sync_panes(self) -> None:
        names = self.params.method_list()
        while len(self.panes) < len(names):
            pane = MethodPane(len(self.panes), self)
            i = len(self.panes)
            pane.method.currentTextChanged.connect(lambda v, i=i: self._set_pane(i, v))
            self._pane_row.addWidget(pane, 1)
            self.panes.append(pane)
        while len(self.panes) > len(names):
            pane = self.panes.pop()
            pane.plotter.close()
            pane.setParent(None)
        for pane, name in zip(self.panes, names, strict=True):
            pane.method.blockSignals(True)
            pane.method.setCurrentText(name)
            pane.method.blockSignals(False)

    def _set_pane(self, index: int, name: str) -> None:
        names = self.params.method_list()
        names[index] = name
        self._set(methods=",".join(names))

    # -- document -----------------------------------------------------------------------
    def rebuild(self) -> None:
        doc = self.ctx.doc
        if doc is None or not self._built:
            self._dirty = True
            return
        geometry = geometry_for(doc.dataset, doc.frame)
        camera = self.camera_source() if self.camera_source else None
        for pane in self.panes:
            pane.set_surface(geometry, camera)
        self._camera_watch.watch(camera)
        doc.events.influence.connect(self._on_influence)
        doc.events.constraints.connect(self._on_constraints)
        self._dirty = True
        self.recompute()

    def _render_panes(self) -> None:
        for pane in self.panes:
            pane.plotter.renderer.ResetCameraClippingRange()
            pane.plotter.render()

    def _on_influence(self, final: bool = True) -> None:
        if self._applying or not final:
            return
        self._own = None
        self._replaced = False  # a finished solve of the document's own
        self._dirty = True
        self.recompute()

    def _on_constraints(self, *_args) -> None:
        self._dirty = True
        self.recompute()

    def showEvent(self, event) -> None:  # noqa: N802 (Qt API)
        super().showEvent(event)
        if not self._built:
            self._built = True
            self._sync_panes()
            self.rebuild()
        elif self._dirty:
            self.recompute()

    # -- computing ------------------------------------------------------------------------
    def own_solve(self) -> tuple[list[int], np.ndarray] | None:
        """The document's own (AppWand) influences of the painted constraints."""
        if self._own is None:
            doc = self.ctx.doc
            request = doc.solve_request() if doc is not None else None
            if request is None:
                return None
            rows = [doc.influence_of(cid) for cid in request.cids]
            if any(r is None for r in rows):
                return None
            self._own = (list(request.cids), np.array(rows))
        return self._own

    def recompute(self) -> None:
        """Run the panes' (and the model view's) methods on the painted constraints."""
        doc = self.ctx.doc
        if doc is None or not self.isVisible() or not self.ctx.graph_ready():
            return
        self._dirty = False
        request = doc.solve_request()
        own = self.own_solve()
        if request is None or own is None:
            self.results, self.scores = {}, {}
            self._update_panes()
            return
        wanted = {*self.params.method_list(), self.params.model} - {"appwand"}
        propagator, constraints, revision = doc.propagator, request.constraints, \
            request.revision
        self.status.setText("computing " + ", ".join(sorted(wanted)) if wanted else "")

        def job():
            out = {}
            for name in sorted(wanted):
                inf = propagation_method(name).influence(propagator, constraints)
                out[name] = (inf.values, inf.seconds)
            return out

        future = self._pool.submit(job)
        future.add_done_callback(lambda f: self.results_ready.emit(
            (revision, list(request.cids), f.result() if f.exception() is None
             else f.exception())))

    def _show_results(self, payload) -> None:
        revision, cids, results = payload
        doc = self.ctx.doc
        if doc is None or revision != doc.mask_revision:
            return  # painted since: a newer solve brings newer results
        if isinstance(results, Exception):
            self.status.setText(f"compare failed: {results}")
            return
        own = self.own_solve()
        if own is None:
            return
        results["appwand"] = (own[1], 0.0)
        self.results, self._cids = results, cids
        constraints = [doc.constraint(cid).to_core(doc.model) for cid in cids]
        labels = doc.dataset.extras.get("labels")
        blend = doc.dataset.extras.get("blend")
        self.scores = {}
        for name, (values, _) in results.items():
            if labels is None:
                self.scores[name] = None
                continue
            best = np.argmax(values, axis=0)
            best[values.max(axis=0) <= 0] = -1
            self.scores[name] = score(best, np.asarray(labels).ravel(), constraints, blend,
                                      MAX_BLEND)
        self.status.setText("")
        self._update_panes()
        self._apply_model_method()

    def title_of(self, name: str) -> str:
        s = self.scores.get(name)
        if not s or s.get("accuracy") is None:
            return name
        return (f"{name}: worst class {s['worst_class']} {s['worst_accuracy']:.3f}, "
                f"overall {s['accuracy']:.3f}")

    def _update_panes(self) -> None:
        doc = self.ctx.doc
        colours = np.array([doc.constraint(cid).colour for cid in self._cids]).reshape(-1, 3) \
            if doc is not None else np.zeros((0, 3))
        for pane in self.panes:
            name = pane.method.currentText()
            values = self.results.get(name, (None, 0.0))[0]
            pane.show_values(values, colours, self.title_of(name))

    def _apply_model_method(self) -> None:
        """Put the chosen method's influences (or the own solve back) into the document."""
        doc, name = self.ctx.doc, self.params.model
        if name == "appwand" and not self._replaced:
            return  # the document shows its own solve (or a preview of the next one)
        source = self.own_solve() if name == "appwand" else (
            (self._cids, self.results[name][0]) if name in self.results else None)
        if doc is None or source is None:
            return
        cids, values = source
        current = [doc.influence_of(cid) for cid in cids]
        if all(c is not None and np.array_equal(c, v) for c, v in zip(current, values,
                                                                      strict=True)):
            return
        self._applying = True
        try:
            doc.set_influence(list(cids), values)
        finally:
            self._applying = False
        self._replaced = name != "appwand"

    def closeEvent(self, event) -> None:  # noqa: N802 (Qt API)
        self.close_views()
        super().closeEvent(event)

    def close_views(self) -> None:
        self._camera_watch.watch(None)
        self._pool.shutdown(wait=True, cancel_futures=True)
        for pane in self.panes:
            pane.plotter.close()

