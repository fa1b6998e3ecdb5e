"""The graph panel (settings, Table-1 statistics, timings) and graph inspection.

Changing alpha, the neighbour count or the transfer function switches the
graph after a short pause (so a slider drag builds one graph, not fifty);
graphs used recently come back from the cache at once. The inspection panel
lists the probed sample's neighbours with their edge weights and the
components that hold no paint.
"""

from __future__ import annotations

import numpy as np
from PyQt6.QtCore import Qt, QTimer
from PyQt6.QtWidgets import (
    QComboBox,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QListWidget,
    QListWidgetItem,
    QProgressBar,
    QPushButton,
    QSlider,
    QSpinBox,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from appedit_viz.analysis.graph_tools import (
    component_sizes,
    degree_histogram,
    stage_timings,
    table1_stats,
    unconstrained_components,
)
from appedit_viz.core.graph import TRANSFERS
from appedit_viz.core.solvers import SOLVERS
from appedit_viz.qt.analysis.context import AnalysisContext
from appedit_viz.qt.analysis.visibility import deferred_while_hidden
from appedit_viz.qt.analysis.widgets import Histogram
from appedit_viz.qt.progress_text import set_bar_value, show_progress

ALPHA_STEPS = 100  # slider resolution: alpha = value / ALPHA_STEPS
MAX_LISTED = 200  # components listed at most (largest first)
BUSY_REFRESH_MS = 250  # at most four progress repaints a second while a job runs


MIN_TABLE_HEIGHT = 110  # pixels, about four rows; a dock squeezed smaller scrolls instead
MIN_LIST_HEIGHT = 60

class GraphPanel(QWidget):
    def __init__(self, ctx: AnalysisContext, parent: QWidget | None = None):
        super().__init__(parent)
        self.setObjectName("graphPanel")
        self.ctx = ctx
        self.alpha = QSlider(Qt.Orientation.Horizontal)
        self.alpha.setRange(0, ALPHA_STEPS)
        self.alpha_label = QLabel()
        self.neighbors = QSpinBox()
        self.neighbors.setRange(1, 200)
        self.transfer = QComboBox()
        self.transfer.addItems(TRANSFERS)
        self.solver = QComboBox()
        self.solver.addItems(SOLVERS)
        self.progress = QProgressBar()
        self.progress.setRange(0, 100)
        self.stats = QLabel()
        self.stats.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        self.histogram = Histogram()
        self.timings = QLabel()
        self.last_switch_cached: bool | None = None
        self._layout()
        self._debounce = QTimer(self)
        self._debounce.setSingleShot(True)
        self._debounce.setInterval(250)
        self._debounce.timeout.connect(self.apply)
        self.alpha.valueChanged.connect(self._alpha_moved)
        self.neighbors.valueChanged.connect(lambda _v: self._debounce.start())
        self.transfer.currentTextChanged.connect(lambda _v: self._debounce.start())
        self.solver.currentTextChanged.connect(self.ctx.set_solver)
        self._busy_timer = QTimer(self)
        self._busy_timer.setSingleShot(True)
        self._busy_timer.setInterval(BUSY_REFRESH_MS)
        self._busy_timer.timeout.connect(self._show_busy)
        self._busy_pending = ("", -1.0)
        ctx.controller.busy.connect(self._busy)
        ctx.controller.solved.connect(lambda _r: self.refresh())
        ctx.document_changed.connect(self._document)
        ctx.graph_changed.connect(self.refresh)
        ctx.params_changed.connect(lambda tool: self._sync_controls() if tool == "graph" else None)

    def _layout(self) -> None:
        alpha_row = QHBoxLayout()
        alpha_row.addWidget(self.alpha, 1)
        alpha_row.addWidget(self.alpha_label)
        form = QFormLayout()
        form.addRow("alpha (space-time)", alpha_row)
        form.addRow("neighbours", self.neighbors)
        form.addRow("transfer", self.transfer)
        form.addRow("solver", self.solver)
        form.addRow("build", self.progress)
        lay = QVBoxLayout(self)
        lay.addLayout(form)
        lay.addWidget(QLabel("<b>Table 1</b>"))
        lay.addWidget(self.stats)
        lay.addWidget(QLabel("degree histogram"))
        lay.addWidget(self.histogram)
        lay.addWidget(QLabel("<b>stage timings</b>"))
        lay.addWidget(self.timings)
        lay.addStretch(1)

    def _document(self) -> None:
        self._sync_controls()
        after_strokes(self.ctx.doc, self.refresh)
        self.refresh()

    def _sync_controls(self) -> None:
        """Show the context's graph parameters (the document's settings) without applying."""
        p = self.ctx.params.graph
        for w in (self.alpha, self.neighbors, self.transfer, self.solver):
            w.blockSignals(True)
        self.alpha.setValue(int(round(p.alpha * ALPHA_STEPS)))
        self.neighbors.setValue(p.neighbors)
        self.transfer.setCurrentText(p.transfer)
        self.solver.setCurrentText(p.solver)
        for w in (self.alpha, self.neighbors, self.transfer, self.solver):
            w.blockSignals(False)
        self.alpha_label.setText(f"{p.alpha:.2f}")

    def _alpha_moved(self, v: int) -> None:
        self.alpha_label.setText(f"{v / ALPHA_STEPS:.2f}")
        self._debounce.start()

    def apply(self) -> bool:
        """Switch to the graph the controls describe (cached: instant)."""
        self._debounce.stop()
        cached = self.ctx.set_graph(self.alpha.value() / ALPHA_STEPS, self.neighbors.value(),
                                    self.transfer.currentText())
        self.last_switch_cached = cached
        if cached:
            set_bar_value(self.progress, 100)
            self.progress.setFormat("graph from cache")
        return cached

    def _busy(self, stage: str, fraction: float) -> None:
        """Job progress, repainted at most every BUSY_REFRESH_MS (a repaint composites
        the whole window on the GUI thread): the first report and the end are shown at
        once, the latest of a run of reports when the interval is over."""
        self._busy_pending = (stage, fraction)
        if fraction < 0:
            self._busy_timer.stop()
            self._show_busy()
        elif not self._busy_timer.isActive():
            self._show_busy()
            self._busy_timer.start()

    def _show_busy(self) -> None:
        stage, fraction = self._busy_pending
        if fraction >= 0:
            show_progress(self.progress, stage, fraction)
        else:
            set_bar_value(self.progress, 100)
            self.progress.setFormat("ready")

    def refresh(self) -> None:
        if deferred_while_hidden(self, self.refresh, "refresh"):
            return
        g = self.ctx.graph()
        doc = self.ctx.doc
        if g is None or doc is None:
            self.stats.setText("graph not built yet")
            return
        painted = doc.labels() >= 0
        s = table1_stats(g, painted)
        cache = self.ctx.cache
        red = doc.propagator.reduction_report()
        reduction = ("one node per sample (reduction off)" if not red["enabled"] else
                     f"distinct appearances: {red['distinct_appearances']}\n"
                     f"nodes: {red['nodes']} (ratio {red['reduction_ratio']:.4g}, "
                     f"tolerance {red['tolerance']:g})")
        self.stats.setText(
            f"samples: {s['samples']}\n{reduction}\n"
            f"nnz(A): {s['nnz_A']}\ncomponents: {s['components']}\n"
            f"components without constraints: {s['unconstrained_components']}\n"
            f"degree: min {s['degree_min']}, mean {s['degree_mean']:.2f}, max {s['degree_max']}"
            f"\ncached graphs: {len(cache.entries)} (hits {cache.hits})")
        self.histogram.set_data(*degree_histogram(g))
        t = stage_timings(doc.propagator)
        self.timings.setText("\n".join(f"{k}: {v * 1000:.1f} ms" for k, v in t.items()))


def after_strokes(doc, refresh) -> None:
    """Call ``refresh`` when painted samples or constraints change, but during a
    stroke once at its end, not for every paint event (statistics over the whole
    graph would otherwise slow the brush down)."""
    def changed(*_args) -> None:
        if not doc.stroke_active:
            refresh()

    for sig in (doc.events.samples, doc.events.constraints):
        sig.connect(changed)
    doc.events.stroke.connect(lambda kind: refresh() if kind in ("end", "cancel") else None)


class InspectionPanel(QWidget):
    """The probed sample's neighbours and edge weights; the unpainted components."""

    def __init__(self, ctx: AnalysisContext, parent: QWidget | None = None):
        super().__init__(parent)
        self.setObjectName("inspectionPanel")
        self.ctx = ctx
        self.title = QLabel("click a sample in a view (Ctrl+click in the model view)")
        self.title.setWordWrap(True)
        self.table = QTableWidget(0, 3)
        self.table.setMinimumHeight(MIN_TABLE_HEIGHT)  # never one row
        self.table.setHorizontalHeaderLabels(["neighbour", "edge weight", "component"])
        self.table.verticalHeader().setVisible(False)
        self.select_neighbours = QPushButton("Select neighbours")
        self.components = QListWidget()
        self.components.setMinimumHeight(MIN_LIST_HEIGHT)
        self.select_component = QPushButton("Select component")
        lay = QVBoxLayout(self)
        lay.addWidget(self.title)
        lay.addWidget(self.table, 2)
        lay.addWidget(self.select_neighbours)
        lay.addWidget(QLabel("components without constraints (undefined regions)"))
        lay.addWidget(self.components, 1)
        lay.addWidget(self.select_component)
        self.select_neighbours.clicked.connect(self._select_neighbours)
        self.select_component.clicked.connect(self._select_component)
        self.components.itemDoubleClicked.connect(lambda _i: self._select_component())
        ctx.inspection_changed.connect(self.refresh_table)
        ctx.graph_changed.connect(self.refresh)
        ctx.document_changed.connect(self._document)

    def _document(self) -> None:
        after_strokes(self.ctx.doc, self.refresh_components)
        self.refresh()

    def refresh(self) -> None:
        self.refresh_table()
        self.refresh_components()

    def refresh_table(self) -> None:
        ins, g = self.ctx.inspection, self.ctx.graph()
        cur = ins.current
        if cur is None or g is None:
            self.title.setText("click a sample in a view (Ctrl+click in the model view)")
            self.table.setRowCount(0)
        else:
            self.title.setText(f"sample {cur.sample}: {len(cur.indices)} neighbours, "
                               f"component {g.components[cur.sample]}")
            self.table.setRowCount(len(cur.indices))
            for r, (j, w) in enumerate(zip(cur.indices, cur.weights, strict=True)):
                for c, text in enumerate((str(j), f"{w:.4g}", str(g.components[j]))):
                    self.table.setItem(r, c, QTableWidgetItem(text))

    def refresh_components(self) -> None:
        if deferred_while_hidden(self, self.refresh_components, "components"):
            return
        g, doc = self.ctx.graph(), self.ctx.doc
        self.components.clear()
        if g is None or doc is None:
            return
        free = unconstrained_components(g, doc.labels() >= 0)
        sizes = component_sizes(g)
        for label in free[np.argsort(-sizes[free], kind="stable")][:MAX_LISTED]:
            item = QListWidgetItem(f"component {label}: {sizes[label]} samples")
            item.setData(Qt.ItemDataRole.UserRole, int(label))
            self.components.addItem(item)

    def neighbour_rows(self) -> list[tuple[int, float]]:
        return [(int(self.table.item(r, 0).text()), float(self.table.item(r, 1).text()))
                for r in range(self.table.rowCount())]

    def _select_neighbours(self) -> None:
        cur = self.ctx.inspection.current
        if cur is not None:
            self.ctx.doc.selection.update(cur.indices, "replace")

    def _select_component(self) -> None:
        item = self.components.currentItem()
        if item is not None:
            self.ctx.select_component(int(item.data(Qt.ItemDataRole.UserRole)))
