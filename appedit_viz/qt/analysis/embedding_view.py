"""The embedding view: every sample as a point in appearance space (2-D or 3-D).

Coordinates are PCA axes of the features or a spectral embedding of the
graph (analysis/embedding.py). The scatter is rasterised with numpy into one
QImage (no per-point items), so it stays interactive at the paper's sizes.
Left drag draws a lasso (or a box with the box tool) that becomes the shared
selection: Shift adds, Ctrl subtracts, Shift+Ctrl intersects. A click probes
the nearest sample (graph inspection); right drag rotates the 3-D view.
Samples outside the current frame are dimmed.
"""

from __future__ import annotations

import time

import numpy as np
from PyQt6.QtCore import QPointF, QRectF, Qt, pyqtSignal
from PyQt6.QtGui import QColor, QImage, QPainter, QPen, QPolygonF
from PyQt6.QtWidgets import (
    QComboBox,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)

from appedit_viz.analysis.embedding import (
    normalise_coordinates,
    pca_coordinates,
    project,
    spectral_embedding,
)
from appedit_viz.analysis.influence import (
    categorical_colours,
    dominant,
    map_scalars,
)
from appedit_viz.analysis.params import COLOUR_BY
from appedit_viz.analysis.selecting import (
    mode_for_modifiers,
    nearest_point,
    points_in_box,
    points_in_polygon,
)
from appedit_viz.qt.analysis.context import AnalysisContext
from appedit_viz.qt.workers import Worker
from appedit_viz.render.shading import radiance, srgb8

BACKGROUND = np.array([36, 39, 43], dtype=np.uint8)
UNPAINTED = np.array([150, 150, 150], dtype=np.uint8)
HIGHLIGHT = {"selection": (255, 255, 255), "neighbours": (26, 242, 242), "probe": (255, 26, 255)}
CLICK_PIXELS = 4


class ScatterCanvas(QWidget):
    """Rasterised scatter with lasso/box drawing; emits picks in canvas pixels."""

    lasso = pyqtSignal(object, str)  # (N,) bool mask over samples, combine mode
    clicked = pyqtSignal(int)  # sample index
    rotated = pyqtSignal()

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self.setMinimumSize(240, 200)
        self.setMouseTracking(False)
        self.coords = np.zeros((0, 2), dtype=np.float32)
        self.colours = np.zeros((0, 3), dtype=np.uint8)
        self.dim = np.zeros(0, dtype=bool)
        self.highlights: dict[str, np.ndarray] = {}
        self.point_size = 2
        self.yaw, self.pitch = 0.6, 0.35
        self.tool = "lasso"
        self.screen = np.zeros((0, 2))
        self.last_render_seconds = 0.0
        self._image: QImage | None = None
        self._buffer: np.ndarray | None = None
        self._path: list[QPointF] = []
        self._drag: str | None = None
        self._last = QPointF()

    # -- data ------------------------------------------------------------------------
    def set_data(self, coords: np.ndarray, colours: np.ndarray, dim: np.ndarray) -> None:
        self.coords, self.colours, self.dim = coords, colours, dim
        self.redraw()

    def set_highlights(self, highlights: dict[str, np.ndarray]) -> None:
        self.highlights = highlights
        self.redraw()

    def screen_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) canvas pixel positions (Qt convention, y down) and depth."""
        xy, depth = project(self.coords, self.yaw, self.pitch) if len(self.coords) else (
            np.zeros((0, 2)), np.zeros(0))
        w, h = self.width(), self.height()
        scale = 0.45 * min(w, h)
        px = np.column_stack([w / 2 + xy[:, 0] * scale, h / 2 - xy[:, 1] * scale])
        return px, depth

    # -- rasterising -------------------------------------------------------------------
    def redraw(self) -> None:
        t0 = time.perf_counter()
        w, h = max(self.width(), 1), max(self.height(), 1)
        buf = np.empty((h, w, 3), dtype=np.uint8)
        buf[:] = BACKGROUND
        self.screen, depth = self.screen_positions()
        if len(self.screen):
            order = np.argsort(depth, kind="stable") if self.coords.shape[1] == 3 else None
            cols = self.colours.copy()
            cols[self.dim] = (cols[self.dim].astype(np.uint16) * 3 // 10).astype(np.uint8)
            # dimmed samples first, so the current frame's samples stay on top
            idx = np.arange(len(cols)) if order is None else order
            idx = np.concatenate([idx[self.dim[idx]], idx[~self.dim[idx]]])
            _splat(buf, self.screen[idx], cols[idx], self.point_size)
            for kind, size in (("selection", self.point_size + 1), ("neighbours",
                                                                     self.point_size + 2),
                               ("probe", self.point_size + 5)):
                sel = self.highlights.get(kind)
                if sel is not None and len(sel):
                    _splat(buf, self.screen[sel], np.array([HIGHLIGHT[kind]], np.uint8), size)
        self._buffer = buf
        self._image = QImage(buf.data, w, h, 3 * w, QImage.Format.Format_RGB888)
        self.last_render_seconds = time.perf_counter() - t0
        self.update()

    def resizeEvent(self, ev) -> None:  # noqa: N802 (Qt API)
        super().resizeEvent(ev)
        self.redraw()

    def paintEvent(self, _ev) -> None:  # noqa: N802 (Qt API)
        p = QPainter(self)
        if self._image is not None:
            p.drawImage(0, 0, self._image)
        if self._path and self._drag == "select":
            p.setPen(QPen(QColor(255, 255, 255), 1, Qt.PenStyle.DashLine))
            if self.tool == "box":
                p.drawRect(QRectF(self._path[0], self._path[-1]))
            else:
                p.drawPolyline(QPolygonF(self._path))
        p.end()

    # -- mouse -------------------------------------------------------------------------
    def mousePressEvent(self, ev) -> None:  # noqa: N802 (Qt API)
        if ev.button() == Qt.MouseButton.LeftButton:
            self._drag = "select"
            self._path = [ev.position()]
        elif ev.button() == Qt.MouseButton.RightButton and self.coords.shape[1] == 3:
            self._drag = "rotate"
        self._last = ev.position()

    def mouseMoveEvent(self, ev) -> None:  # noqa: N802 (Qt API)
        if self._drag == "select":
            self._path.append(ev.position())
            self.update()
        elif self._drag == "rotate":
            d = ev.position() - self._last
            self.yaw += d.x() * 0.01
            self.pitch = float(np.clip(self.pitch + d.y() * 0.01, -1.5, 1.5))
            self._last = ev.position()
            self.redraw()
            self.rotated.emit()

    def mouseReleaseEvent(self, ev) -> None:  # noqa: N802 (Qt API)
        drag, self._drag = self._drag, None
        if drag != "select":
            return
        path = [(p.x(), p.y()) for p in [*self._path, ev.position()]]
        self._path = []
        self.update()
        span = np.ptp(np.array(path), axis=0).max() if len(path) > 1 else 0.0
        if span < CLICK_PIXELS:
            i = nearest_point(self.screen, path[-1], 8.0)
            if i is not None:
                self.clicked.emit(int(i))
            return
        mods = ev.modifiers()
        mode = mode_for_modifiers(bool(mods & Qt.KeyboardModifier.ShiftModifier),
                                  bool(mods & Qt.KeyboardModifier.ControlModifier))
        self.lasso.emit(self.pick(path), mode)

    def pick(self, path: list[tuple[float, float]]) -> np.ndarray:
        """Mask of the samples inside a lasso path (or the box of its ends)."""
        if self.tool == "box":
            return points_in_box(self.screen, path[0], path[-1])
        return points_in_polygon(self.screen, np.array(path))


def _splat(buf: np.ndarray, px: np.ndarray, colours: np.ndarray, size: int) -> None:
    """Square points of ``size`` pixels, later points over earlier ones."""
    h, w = buf.shape[:2]
    x0 = np.rint(px[:, 0]).astype(np.int64) - size // 2
    y0 = np.rint(px[:, 1]).astype(np.int64) - size // 2
    cols = np.broadcast_to(colours, (len(px), 3))
    for dy in range(size):
        for dx in range(size):
            x, y = x0 + dx, y0 + dy
            ok = (x >= 0) & (x < w) & (y >= 0) & (y < h)
            buf[y[ok], x[ok]] = cols[ok]


class EmbeddingView(QWidget):
    """Controls + canvas, bound to ``ctx.params.embedding``."""

    def __init__(self, ctx: AnalysisContext, parent: QWidget | None = None):
        super().__init__(parent)
        self.setObjectName("embeddingView")
        self.ctx = ctx
        self.canvas = ScatterCanvas(self)
        self._coords_key = None
        self._raw: np.ndarray | None = None
        self._spectral: dict = {}  # (graph settings, dims) -> coordinates
        self.worker: Worker | None = None
        self.spectral_seconds = 0.0  # time of the last spectral embedding (0: none yet)
        self._build_controls()
        self.canvas.lasso.connect(lambda mask, mode: self.ctx.select(mask, mode))
        self.canvas.clicked.connect(self.ctx.probe)
        ctx.document_changed.connect(self.rebuild)
        ctx.graph_changed.connect(self._graph_changed)
        ctx.frame_changed.connect(lambda _f: self.recolour())
        ctx.inspection_changed.connect(self.highlight)
        ctx.params_changed.connect(self._params_changed)

    def _build_controls(self) -> None:
        self.method = QComboBox()
        self.method.addItems(["pca", "spectral"])
        self.dims = QComboBox()
        self.dims.addItems(["2-D", "3-D"])
        self.axes = [QSpinBox() for _ in range(3)]
        for i, box in enumerate(self.axes):
            box.setRange(0, 63)
            box.setPrefix("PC" if i == 0 else "")
        self.colour_by = QComboBox()
        self.colour_by.addItems(COLOUR_BY)
        self.tool = QComboBox()
        self.tool.addItems(["lasso", "box"])
        self.to_new = QPushButton("Selection -> new constraint")
        self.to_active = QPushButton("Add selection to active")
        self.info = QLabel()
        top = QHBoxLayout()
        for w in (self.method, self.dims, QLabel("axes"), *self.axes, QLabel("colour"),
                  self.colour_by, self.tool):
            top.addWidget(w)
        top.addStretch(1)
        bottom = QHBoxLayout()
        for w in (self.to_new, self.to_active, self.info):
            bottom.addWidget(w)
        bottom.addStretch(1)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(2, 2, 2, 2)
        lay.addLayout(top)
        lay.addWidget(self.canvas, 1)
        lay.addLayout(bottom)
        self._sync_controls()
        self.method.currentTextChanged.connect(lambda v: self._set(method=v))
        self.dims.currentIndexChanged.connect(lambda i: self._set(dims=2 + i))
        for box in self.axes:
            box.valueChanged.connect(lambda _v: self._set(axes=[b.value() for b in self.axes]))
        self.colour_by.currentTextChanged.connect(lambda v: self._set(colour_by=v))
        self.tool.currentTextChanged.connect(self._set_tool)
        self.to_new.clicked.connect(self.ctx.selection_to_new_constraint)
        self.to_active.clicked.connect(self.ctx.selection_to_active)

    @property
    def params(self):
        return self.ctx.params.embedding

    def _set(self, **changes) -> None:
        try:
            self.ctx.apply_params({"embedding": changes})
        except ValueError as err:
            self.info.setText(str(err))

    def _set_tool(self, tool: str) -> None:
        self.canvas.tool = tool

    def _sync_controls(self) -> None:
        p = self.params
        widgets = [self.method, self.dims, self.colour_by, *self.axes]
        for w in widgets:
            w.blockSignals(True)
        self.method.setCurrentText(p.method)
        self.dims.setCurrentIndex(p.dims - 2)
        self.colour_by.setCurrentText(p.colour_by)
        for box, a in zip(self.axes, p.axes, strict=True):
            box.setValue(a)
        self.axes[2].setEnabled(p.dims == 3)
        for w in widgets:
            w.blockSignals(False)
        self.canvas.point_size = p.point_size

    def _params_changed(self, tool: str) -> None:
        if tool == "embedding":
            self._sync_controls()
            self.rebuild()

    def _graph_changed(self) -> None:
        waiting = self.canvas.coords.shape[0] != self.ctx.doc.n_samples
        if waiting or self.params.method == "spectral" or self.params.colour_by == "component":
            self.rebuild()

    # -- coordinates --------------------------------------------------------------------
    def coordinates(self) -> np.ndarray | None:
        """Normalised (N, dims) coordinates for the current parameters (cached)."""
        doc, p = self.ctx.doc, self.params
        graph = self.ctx.graph()
        # the graph's settings name it: a graph rebuilt for the same settings is the same
        key = (id(doc), p.method, p.dims, tuple(p.axes),
               doc.graph_settings if p.method == "spectral" and graph is not None else None)
        if key == self._coords_key:
            return self._raw
        axes = tuple(p.axes[: p.dims])
        if p.method == "spectral":
            if graph is None:
                self.info.setText("spectral embedding: waiting for the graph")
                return None
            full = self._spectral_of(graph, doc.graph_settings, max(axes) + 1)
            if full is None:
                return None
            coords = full[:, list(axes)]
        else:
            if not self.ctx.graph_ready():  # features come with the graph job
                self.info.setText("PCA: waiting for the features")
                return None
            vectors = doc.propagator.features().vectors
            try:
                coords = pca_coordinates(vectors, axes)
            except ValueError as err:
                self.info.setText(str(err))
                return None
        self._raw = normalise_coordinates(coords)
        self._coords_key = key
        return self._raw

    def _spectral_of(self, graph, settings, dims: int) -> np.ndarray | None:
        """Cached spectral coordinates, or None while a worker computes them."""
        key = (settings, dims)
        if key in self._spectral:
            return self._spectral[key]
        if self.worker is not None and self.worker.isRunning():
            return None

        def job(_progress, _preview):
            t0 = time.perf_counter()
            return key, spectral_embedding(graph, dims=dims)[0], time.perf_counter() - t0

        self.worker = w = Worker(job, self)
        w.done.connect(self._spectral_done)
        w.failed.connect(lambda m: self.info.setText(f"spectral embedding failed: {m}"))
        self.info.setText(f"computing the spectral embedding of {graph.n_samples} samples ...")
        w.start()
        return None

    def _spectral_done(self, result) -> None:
        key, coords, seconds = result
        self._spectral = {key: coords}  # one graph's worth is enough
        self.spectral_seconds = seconds
        self.rebuild()

    def rebuild(self) -> None:
        doc = self.ctx.doc
        if doc is None:
            return
        for sig in (doc.events.influence, doc.events.constraints, doc.events.samples):
            sig.connect(self._on_doc)
        doc.events.edits.connect(self._on_edits)
        doc.selection.changed.connect(self.highlight)
        coords = self.coordinates()
        if coords is None:
            self.canvas.set_data(np.zeros((0, 2), np.float32), np.zeros((0, 3), np.uint8),
                                 np.zeros(0, bool))
            return
        self.canvas.set_data(coords, self.sample_colours(), self._dimmed())
        self.highlight()

    def _on_doc(self, *_args) -> None:
        self.recolour()

    def _on_edits(self, *_args) -> None:
        """Only the rendered colours depend on edit values: a slider drag would
        otherwise redraw the whole scatter for nothing."""
        if self.params.colour_by == "rendered":
            self.recolour()

    def recolour(self) -> None:
        if self.canvas.coords.shape[0] != (self.ctx.doc.n_samples if self.ctx.doc else -1):
            self.rebuild()
            return
        self.canvas.colours = self.sample_colours()
        self.canvas.dim = self._dimmed()
        self.canvas.redraw()

    def _dimmed(self) -> np.ndarray:
        ds = self.ctx.doc.dataset
        if not ds.is_time_varying:
            return np.zeros(ds.n_samples, dtype=bool)
        return ds.frame != self.ctx.doc.frame

    def sample_colours(self) -> np.ndarray:
        doc, p = self.ctx.doc, self.params
        n = doc.n_samples
        by = p.colour_by
        if by == "constraint":
            out = np.tile(UNPAINTED, (n, 1))
            lab = doc.labels()
            if doc.constraints:
                table = np.rint(np.array([c.colour for c in doc.constraints]) * 255)
                out[lab >= 0] = table[lab[lab >= 0]].astype(np.uint8)
            return out
        if by == "influence":
            inf = doc.influence_matrix()
            best = dominant(inf)[1] if inf is not None else np.zeros(n)
            return map_scalars(best, 0.0, 1.0, p.colormap)
        if by == "frame":
            frame = doc.dataset.frame if doc.dataset.frame is not None else np.zeros(n, int)
            return map_scalars(frame, 0, max(doc.dataset.n_frames - 1, 1), p.colormap)
        if by == "component":
            g = self.ctx.graph()
            return categorical_colours(g.components if g is not None else np.full(n, -1))
        return rendered_colours(doc)

    # -- highlights ----------------------------------------------------------------------
    def highlight(self) -> None:
        doc = self.ctx.doc
        if doc is None or self.canvas.coords.shape[0] != doc.n_samples:
            return
        ins = self.ctx.inspection
        hl = {"selection": doc.selection.indices}
        if ins.current is not None:
            hl["neighbours"] = ins.current.indices
            hl["probe"] = np.array([ins.sample])
        self.canvas.set_highlights(hl)
        self.info.setText(f"{doc.selection.mask.sum()} selected of {doc.n_samples}; "
                          f"drawn in {self.canvas.last_render_seconds * 1000:.0f} ms")


def rendered_colours(doc) -> np.ndarray:
    """Each sample's edited BRDF lit by the document's light, seen from the normal."""
    params = doc.displayed_params()
    n = len(params)
    wi = np.tile(doc.light, (n, 1))
    wo = np.tile([0.0, 0.0, 1.0], (n, 1))
    return srgb8(radiance(doc.model, params, wi, wo, doc.light_intensity))
