"""``install_analysis_docks``: the analysis views as docks of the main window.

The one entry point the main window calls. It creates the shared
``AnalysisContext`` (a child QObject of the window, found again with
``analysis_context``), the five docks with stable object names (layouts and
``saveState`` rely on them), the linked highlight in the model view, Ctrl+click
inspection in the model view, and closes the analysis plotters with the window.
"""

from __future__ import annotations

import numpy as np
from PyQt6.QtCore import QEvent, QObject, Qt
from PyQt6.QtWidgets import QDockWidget, QMainWindow, QScrollArea

from appedit_viz.analysis.selecting import nearest_point
from appedit_viz.model.document import Document
from appedit_viz.qt.analysis.compare_view import MethodCompareView
from appedit_viz.qt.analysis.context import AnalysisContext
from appedit_viz.qt.analysis.embedding_view import EmbeddingView
from appedit_viz.qt.analysis.graph_panel import GraphPanel, InspectionPanel
from appedit_viz.qt.analysis.influence_view import InfluenceView
from appedit_viz.qt.analysis.overlay import SampleOverlay, highlight_all
from appedit_viz.qt.analysis.time_slider import TimeSlider
from appedit_viz.render.picking import project

Area = Qt.DockWidgetArea
# object name -> (title, default area)
DOCKS = {
    "influenceDock": ("Influence", Area.RightDockWidgetArea),
    "embeddingDock": ("Embedding", Area.BottomDockWidgetArea),
    "inspectionDock": ("Graph Inspection", Area.LeftDockWidgetArea),
    "graphDock": ("Graph", Area.LeftDockWidgetArea),
    "timeDock": ("Time", Area.BottomDockWidgetArea),
    "compareDock": ("Compare Methods", Area.BottomDockWidgetArea),
}
HIDDEN_AT_START = ("compareDock",)  # shown by the compare layout (it runs extra methods)


def install_analysis_docks(main_window: QMainWindow, document: Document | None
                           ) -> dict[str, QDockWidget]:
    """Create the analysis docks on ``main_window`` and bind them to ``document``.

    Idempotent: a window that has them already gets its existing docks back.
    """
    if analysis_context(main_window) is not None:
        found = {n: main_window.findChild(QDockWidget, n) for n in DOCKS}
        if document is not None:
            analysis_context(main_window).set_document(document)
        return found
    ctx = AnalysisContext(main_window.controller, main_window)
    ctx.setObjectName("analysisContext")
    model_view = main_window.view
    widgets = {
        "influenceDock": InfluenceView(
            ctx, camera_source=lambda: model_view.plotter.renderer.GetActiveCamera()),
        "embeddingDock": EmbeddingView(ctx),
        "inspectionDock": InspectionPanel(ctx),
        "graphDock": _scrolled(GraphPanel(ctx)),
        "timeDock": TimeSlider(ctx),
        "compareDock": MethodCompareView(
            ctx, camera_source=lambda: model_view.plotter.renderer.GetActiveCamera()),
    }
    docks = {}
    for name, widget in widgets.items():
        title, area = DOCKS[name]
        dock = QDockWidget(title, main_window)
        dock.setObjectName(name)
        dock.setWidget(widget)
        main_window.addDockWidget(area, dock)
        dock.setVisible(name not in HIDDEN_AT_START)
        docks[name] = dock
    ModelViewLink(ctx, main_window)
    _follow_documents(main_window, ctx)
    if document is not None:
        ctx.set_document(document)
    return docks


def analysis_context(main_window: QMainWindow) -> AnalysisContext | None:
    return main_window.findChild(AnalysisContext, "analysisContext")


def _scrolled(widget):
    area = QScrollArea()
    area.setObjectName(widget.objectName() + "Scroll")
    area.setWidgetResizable(True)
    area.setWidget(widget)
    area.panel = widget
    return area


def _follow_documents(main_window: QMainWindow, ctx: AnalysisContext) -> None:
    """Rebind the views whenever the window opens another document."""
    main_window.document_changed.connect(ctx.set_document)


class ModelViewLink(QObject):
    """What the analysis tools add to the model view, from the outside.

    The linked highlight (selection, probe, neighbours) as overlay points; a
    Ctrl+click probes the sample under the cursor; after a frame change the
    highlight is re-placed on that frame's samples. It also closes the
    analysis plotters when the window closes.
    """

    def __init__(self, ctx: AnalysisContext, main_window: QMainWindow):
        super().__init__(main_window)
        self.ctx, self.window, self.view = ctx, main_window, main_window.view
        self.overlay = SampleOverlay(self.view.plotter, lambda: self.view.geometry, "model")
        self._probing = False
        self.view.plotter.interactor.installEventFilter(self)
        main_window.installEventFilter(self)
        ctx.document_changed.connect(self._document)
        ctx.frame_changed.connect(self._frame)
        ctx.inspection_changed.connect(self.highlight)

    def _document(self) -> None:
        self.ctx.doc.selection.changed.connect(self.highlight)
        self.highlight()

    def _frame(self, frame: int) -> None:
        """The model view re-shows itself on the display event; only re-place the highlight."""
        self.highlight()

    def highlight(self) -> None:
        doc = self.ctx.doc
        if doc is None or self.view.geometry is None:
            return
        ins = self.ctx.inspection
        nb = ins.current.indices if ins.current is not None else np.zeros(0, dtype=np.int64)
        highlight_all(self.overlay, doc.selection.mask, nb, ins.sample)
        self.view.plotter.render()

    def sample_at(self, x: float, y: float, radius: float = 8.0) -> int | None:
        """The displayed sample nearest VTK display point (x, y), if within ``radius``."""
        ren = self.view.plotter.renderer
        cam = ren.GetActiveCamera()
        m = cam.GetCompositeProjectionTransformMatrix(ren.GetTiledAspectRatio(), -1, 1)
        mat = np.array([[m.GetElement(i, j) for j in range(4)] for i in range(4)])
        g = self.view.geometry
        i = nearest_point(project(g.points, mat, tuple(ren.GetSize()))[:, :2], (x, y), radius)
        return None if i is None else int(g.samples[i])

    def eventFilter(self, obj: QObject, ev: QEvent) -> bool:  # noqa: N802 (Qt API)
        t = ev.type()
        if obj is self.window:
            if t == QEvent.Type.Close:
                self.close_views()
            return False
        ctrl = t in (QEvent.Type.MouseButtonPress, QEvent.Type.MouseButtonRelease) and \
            ev.button() == Qt.MouseButton.LeftButton and \
            bool(ev.modifiers() & Qt.KeyboardModifier.ControlModifier)
        if t == QEvent.Type.MouseButtonPress and ctrl and self.view.geometry is not None:
            w = self.view.plotter.interactor
            s = w.devicePixelRatioF()
            sample = self.sample_at(ev.position().x() * s, (w.height() - ev.position().y() - 1)
                                    * s)
            if sample is not None:
                self.ctx.probe(sample)
            self._probing = True
            return True
        if t == QEvent.Type.MouseButtonRelease and self._probing:
            self._probing = False
            return True
        return False

    def close_views(self) -> None:
        for view in self.window.findChildren(InfluenceView):
            view.close()
        for compare in self.window.findChildren(MethodCompareView):
            compare.close_views()
        for emb in self.window.findChildren(EmbeddingView):
            if emb.worker is not None:
                emb.worker.wait()


def analysis_view_state(main_window: QMainWindow) -> dict:
    """The analysis tools' parameters for a session's ``view`` state (key ``analysis``)."""
    ctx = analysis_context(main_window)
    return {} if ctx is None else {"analysis": ctx.params.to_json()}


def restore_analysis_view_state(main_window: QMainWindow, view_state: dict | None) -> None:
    """Apply a session's saved analysis parameters; ValueError on unknown keys or values."""
    ctx = analysis_context(main_window)
    data = (view_state or {}).get("analysis")
    if ctx is not None and data:
        ctx.apply_params({k: v for k, v in data.items() if k != "graph"})
