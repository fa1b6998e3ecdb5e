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
from matplotlib.ticker import MaxNLocator, ScalarFormatter
from PyQt6.QtCore import QPointF, QRectF, Qt, pyqtSignal
from PyQt6.QtGui import QColor, QImage, QPainter, QPen, QPolygonF
from PyQt6.QtWidgets import (
    QComboBox,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSizePolicy,
    QSpinBox,
    QToolTip,
    QVBoxLayout,
    QWidget,
)

from appedit_viz.analysis.embedding import (
    normalisation,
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
from appedit_viz.qt.analysis.visibility import deferred_while_hidden
from appedit_viz.qt.workers import Worker
from appedit_viz.render.shading import radiance, srgb8

BACKGROUND = np.array([36, 39, 43], dtype=np.uint8)
FRAME = np.array([48, 52, 58], dtype=np.uint8)  # around the plot, where the axes are
MARGINS = (64, 8, 12, 40)  # left, top, right, bottom pixels for ticks and axis titles
ZOOM_STEP = 0.8  # visible range per wheel notch
DENSITY_DEPTH = 0.5  # a lone point is drawn at 1 - this of its colour's brightness
UNPAINTED = np.array([150, 150, 150], dtype=np.uint8)
HIGHLIGHT = {"selection": (255, 255, 255), "neighbours": (26, 242, 242), "probe": (255, 26, 255)}
CLICK_PIXELS = 4


class ScatterCanvas(QWidget):
    """Rasterised scatter in a plot frame with axes; lasso/box, zoom, pan and hover.

    2-D: x and y each fill the plot frame (robust percentile limits), the wheel
    zooms about the cursor, right or middle drag pans, ticks and labels name
    the axes. 3-D: right drag rotates, middle drag pans, one scale for all axes.
    Overlapping points are shaded by density (brighter where more fall on a pixel).
    """

    lasso = pyqtSignal(object, str)  # (N,) bool mask over samples, combine mode
    clicked = pyqtSignal(int)  # sample index
    hovered = pyqtSignal(int, object)  # sample index (-1: none), global position
    rotated = pyqtSignal()

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self.setMinimumSize(240, 180)
        self.setMouseTracking(True)
        self.coords = np.zeros((0, 2), dtype=np.float32)
        self.colours = np.zeros((0, 3), dtype=np.uint8)
        self.dim = np.zeros(0, dtype=bool)
        self.highlights: dict[str, np.ndarray] = {}
        self.point_size = 2
        self.yaw, self.pitch = 0.6, 0.35
        self.tool = "lasso"
        self.screen = np.zeros((0, 2))
        self.last_render_seconds = 0.0
        self.view_range = np.array([-1.0, 1.0, -1.0, 1.0])  # x0, x1, y0, y1 (plot units)
        self.axis_names = ("", "")
        self.axis_offset, self.axis_span = np.zeros(2), np.ones(2)  # plot unit -> axis value
        self._image: QImage | None = None
        self._buffer: np.ndarray | None = None
        self._path: list[QPointF] = []
        self._drag: str | None = None
        self._last = QPointF()
        self._stale = False

    # -- data ------------------------------------------------------------------------
    def set_data(self, coords: np.ndarray, colours: np.ndarray, dim: np.ndarray,
                 keep_view: bool = False) -> None:
        same_shape = coords.shape == self.coords.shape
        self.coords, self.colours, self.dim = coords, colours, dim
        if not (keep_view and same_shape):
            self.view_range = self.home_range()
        self.redraw()

    def set_axes(self, names: tuple[str, str], offset=(0.0, 0.0), span=(1.0, 1.0)) -> None:
        """Axis titles, and the affine map from plot units to the values the ticks show."""
        self.axis_names = names
        self.axis_offset, self.axis_span = np.asarray(offset, float), np.asarray(span, float)
        self.update()

    def set_highlights(self, highlights: dict[str, np.ndarray]) -> None:
        self.highlights = highlights
        self.redraw()

    def home_range(self) -> np.ndarray:
        """2-D: the 0.5-99.5 percentiles of each axis plus a margin; 3-D: one scale."""
        r = self.plot_rect()
        if self.coords.shape[1] == 3 or not len(self.coords):
            aspect = r.width() / max(r.height(), 1)
            sx, sy = 1.15 * max(aspect, 1.0), 1.15 * max(1.0 / aspect, 1.0)
            return np.array([-sx, sx, -sy, sy])
        lo, hi = np.percentile(self.coords[:, :2], [0.5, 99.5], axis=0)
        pad = np.where(hi > lo, 0.06 * (hi - lo), 0.5)
        return np.array([lo[0] - pad[0], hi[0] + pad[0], lo[1] - pad[1], hi[1] + pad[1]])

    def reset_view(self) -> None:
        self.view_range = self.home_range()
        self.redraw()

    def plot_rect(self) -> QRectF:
        left, top, right, bottom = MARGINS if self.coords.shape[1] == 2 else (4, 4, 4, 4)
        return QRectF(left, top, max(self.width() - left - right, 1),
                      max(self.height() - top - bottom, 1))

    def screen_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) canvas pixel positions (Qt convention, y down) and depth."""
        xy, depth = project(self.coords, self.yaw, self.pitch) if len(self.coords) else (
            np.zeros((0, 2)), np.zeros(0))
        r, (x0, x1, y0, y1) = self.plot_rect(), self.view_range
        px = np.column_stack([r.left() + (xy[:, 0] - x0) / (x1 - x0) * r.width(),
                              r.bottom() - (xy[:, 1] - y0) / (y1 - y0) * r.height()])
        return px, depth

    def to_plot(self, pos: QPointF) -> tuple[float, float]:
        """Canvas pixel -> plot units."""
        r, (x0, x1, y0, y1) = self.plot_rect(), self.view_range
        return (x0 + (pos.x() - r.left()) / r.width() * (x1 - x0),
                y0 + (r.bottom() - pos.y()) / r.height() * (y1 - y0))

    def zoom(self, factor: float, about: QPointF | None = None) -> None:
        """Scale the visible range by ``factor`` (< 1 zooms in) about a canvas point."""
        cx, cy = self.to_plot(about if about is not None else self.plot_rect().center())
        x0, x1, y0, y1 = self.view_range
        self.view_range = np.array([cx + (x0 - cx) * factor, cx + (x1 - cx) * factor,
                                    cy + (y0 - cy) * factor, cy + (y1 - cy) * factor])
        self.redraw()

    def pan(self, dx: float, dy: float) -> None:
        """Move the content by (dx, dy) canvas pixels."""
        r, (x0, x1, y0, y1) = self.plot_rect(), self.view_range
        sx, sy = -dx / r.width() * (x1 - x0), dy / r.height() * (y1 - y0)
        self.view_range = np.array([x0 + sx, x1 + sx, y0 + sy, y1 + sy])
        self.redraw()

    # -- rasterising -------------------------------------------------------------------
    def redraw(self) -> None:
        if self.window().isVisible() and not self.isVisible():  # in a hidden dock
            self._stale = True
            return
        self._stale = False
        t0 = time.perf_counter()
        w, h = max(self.width(), 1), max(self.height(), 1)
        buf = np.empty((h, w, 3), dtype=np.uint8)
        buf[:] = FRAME
        r = self.plot_rect()
        left, top = int(r.left()), int(r.top())
        plot = buf[top: top + int(r.height()), left: left + int(r.width())]
        plot[:] = BACKGROUND
        self.screen, depth = self.screen_positions()
        if len(self.screen):
            local = self.screen - (left, top)
            order = np.argsort(depth, kind="stable") if self.coords.shape[1] == 3 else None
            cols = _density_shaded(self.colours, local, plot.shape[:2], ~self.dim)
            cols[self.dim] = (cols[self.dim].astype(np.uint16) * 3 // 10).astype(np.uint8)
            # dimmed samples first, so the current frame's samples stay on top
            idx = np.arange(len(cols)) if order is None else order
            idx = np.concatenate([idx[self.dim[idx]], idx[~self.dim[idx]]])
            _splat(plot, local[idx], cols[idx], self.point_size)
            sel = self.highlights.get("selection")
            if sel is not None and len(sel):  # a white ring, the point's own colour inside
                _splat(plot, local[sel], np.array([HIGHLIGHT["selection"]], np.uint8),
                       self.point_size + 2)
                _splat(plot, local[sel], cols[sel], self.point_size)
            for kind, size in (("neighbours", self.point_size + 2),
                               ("probe", self.point_size + 5)):
                pick = self.highlights.get(kind)
                if pick is not None and len(pick):
                    _splat(plot, local[pick], np.array([HIGHLIGHT[kind]], np.uint8), size)
        self._buffer = buf
        self._image = QImage(buf.data, w, h, 3 * w, QImage.Format.Format_RGB888)
        self.last_render_seconds = time.perf_counter() - t0
        self.update()

    def showEvent(self, ev) -> None:  # noqa: N802 (Qt API)
        super().showEvent(ev)
        if self._stale:
            self.redraw()

    def resizeEvent(self, ev) -> None:  # noqa: N802 (Qt API)
        super().resizeEvent(ev)
        if self.coords.shape[1] == 3:
            self.view_range = self.home_range()
        self.redraw()

    def paintEvent(self, _ev) -> None:  # noqa: N802 (Qt API)
        p = QPainter(self)
        if self._image is not None:
            p.drawImage(0, 0, self._image)
        if self.coords.shape[1] == 2:
            self._draw_axes(p)
        elif self.axis_names[0]:
            p.setPen(QColor(200, 200, 200))
            p.drawText(QPointF(8, 16), self.axis_names[0])
        if self._path and self._drag == "select":
            p.setPen(QPen(QColor(255, 255, 255), 1, Qt.PenStyle.DashLine))
            if self.tool == "box":
                p.drawRect(QRectF(self._path[0], self._path[-1]))
            else:
                p.drawPolyline(QPolygonF(self._path))
        p.end()

    def ticks(self) -> tuple[list[tuple[float, str]], list[tuple[float, str]]]:
        """Per axis, (canvas pixel, label) of the ticks inside the plot frame."""
        r, (x0, x1, y0, y1) = self.plot_rect(), self.view_range
        out = []
        for k, (lo, hi, a, b) in enumerate(((x0, x1, r.left(), r.right()),
                                            (y0, y1, r.bottom(), r.top()))):
            off, span = self.axis_offset[k], self.axis_span[k]
            vlo, vhi = sorted((off + lo * span, off + hi * span))
            nbins = max(int((abs(b - a)) // (90 if k == 0 else 45)), 2)
            values = MaxNLocator(nbins=nbins).tick_values(vlo, vhi)
            fmt = ScalarFormatter(useOffset=False)
            fmt.create_dummy_axis()
            fmt.set_locs(values)
            axis = []
            for v in values:
                t = ((v - off) / span - lo) / (hi - lo)
                if 0 <= t <= 1:
                    axis.append((a + t * (b - a), fmt(v)))
            out.append(axis)
        return out[0], out[1]

    def _draw_axes(self, p: QPainter) -> None:
        r = self.plot_rect()
        fg = QColor(210, 210, 210)
        p.setPen(QPen(fg, 1))
        p.drawRect(r)
        xt, yt = self.ticks()
        fm = p.fontMetrics()
        for x, label in xt:
            p.drawLine(QPointF(x, r.bottom()), QPointF(x, r.bottom() + 4))
            p.drawText(QPointF(x - fm.horizontalAdvance(label) / 2, r.bottom() + 4 + fm.ascent()),
                       label)
        for y, label in yt:
            p.drawLine(QPointF(r.left() - 4, y), QPointF(r.left(), y))
            p.drawText(QPointF(r.left() - 6 - fm.horizontalAdvance(label), y + fm.ascent() / 2
                               - 1), label)
        xname, yname = self.axis_names
        p.drawText(QPointF(r.center().x() - fm.horizontalAdvance(xname) / 2,
                           self.height() - 4), xname)
        p.save()
        p.translate(fm.ascent() + 1, r.center().y() + fm.horizontalAdvance(yname) / 2)
        p.rotate(-90)
        p.drawText(QPointF(0, 0), yname)
        p.restore()

    # -- mouse -------------------------------------------------------------------------
    def mousePressEvent(self, ev) -> None:  # noqa: N802 (Qt API)
        b, three_d = ev.button(), self.coords.shape[1] == 3
        if b == Qt.MouseButton.LeftButton:
            self._drag = "select"
            self._path = [ev.position()]
        elif b == Qt.MouseButton.RightButton and three_d:
            self._drag = "rotate"
        elif b in (Qt.MouseButton.RightButton, Qt.MouseButton.MiddleButton):
            self._drag = "pan"
        self._last = ev.position()

    def mouseMoveEvent(self, ev) -> None:  # noqa: N802 (Qt API)
        d = ev.position() - self._last
        if self._drag == "select":
            self._path.append(ev.position())
            self.update()
        elif self._drag == "rotate":
            self.yaw += d.x() * 0.01
            self.pitch = float(np.clip(self.pitch + d.y() * 0.01, -1.5, 1.5))
            self._last = ev.position()
            self.redraw()
            self.rotated.emit()
        elif self._drag == "pan":
            self._last = ev.position()
            self.pan(d.x(), d.y())
        elif self._drag is None and len(self.screen):
            i = nearest_point(self.screen, (ev.position().x(), ev.position().y()), 8.0)
            self.hovered.emit(-1 if i is None else int(i), ev.globalPosition().toPoint())

    def wheelEvent(self, ev) -> None:  # noqa: N802 (Qt API)
        steps = ev.angleDelta().y() / 120.0
        if steps:
            self.zoom(ZOOM_STEP ** steps, ev.position())
        ev.accept()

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


def _density_shaded(colours: np.ndarray, px: np.ndarray, shape: tuple[int, int],
                    counted: np.ndarray) -> np.ndarray:
    """Colours dimmed where few points fall on a pixel, full where many do (log scale)."""
    h, w = shape
    x, y = np.floor(px[:, 0]).astype(np.int64), np.floor(px[:, 1]).astype(np.int64)
    ok = (x >= 0) & (x < w) & (y >= 0) & (y < h)
    cell = np.where(ok, y * w + x, 0)
    counts = np.bincount(cell[ok & counted], minlength=w * h)
    top = counts.max() if counts.size else 0
    if top <= 1:
        return colours.copy()
    level = np.log1p(counts[cell]) / np.log1p(top)
    factor = (1.0 - DENSITY_DEPTH) + DENSITY_DEPTH * level
    return np.clip(colours * factor[:, None], 0, 255).astype(np.uint8)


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
        self._spectral: dict = {}  # (graph settings, dims) -> (coordinates, eigenvalues)
        self._axis_info: tuple = ((), np.zeros(0), np.ones(0))  # names, centre, span
        self.hover_text = ""
        self.worker: Worker | None = None
        self.spectral_seconds = 0.0  # time of the last spectral embedding (0: none yet)
        self._build_controls()
        self.canvas.lasso.connect(lambda mask, mode: self.ctx.select(mask, mode))
        self.canvas.clicked.connect(self.ctx.probe)
        self.canvas.hovered.connect(self._hover)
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
        for box in self.axes:
            box.setRange(0, 63)
        self.colour_by = QComboBox()
        self.colour_by.addItems(COLOUR_BY)
        self.tool = QComboBox()
        self.tool.addItems(["lasso", "box"])
        self.to_new = QPushButton("Selection -> new constraint")
        self.to_active = QPushButton("Add selection to active")
        self.clear_selection = QPushButton("Clear selection")
        self.fit = QPushButton("Fit")
        self.fit.setToolTip("Show all points again after zooming or panning (wheel zooms, "
                            "right or middle drag pans)")
        self.info = QLabel()
        # its text changes with every redraw: it must never re-lay out the docks
        self.info.setSizePolicy(QSizePolicy.Policy.Ignored, QSizePolicy.Policy.Preferred)
        self.info.setMinimumWidth(120)
        top = QHBoxLayout()
        for w in (self.method, self.dims, QLabel("axes"), *self.axes, QLabel("colour"),
                  self.colour_by, self.tool):
            top.addWidget(w)
        top.addStretch(1)
        bottom = QHBoxLayout()
        for w in (self.to_new, self.to_active, self.clear_selection, self.fit):
            bottom.addWidget(w)
        bottom.addWidget(self.info, 1)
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
        self.clear_selection.clicked.connect(
            lambda: self.ctx.doc is not None and self.ctx.doc.selection.clear())
        self.fit.clicked.connect(self.canvas.reset_view)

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
            box.setPrefix("PC" if p.method == "pca" else "coordinate ")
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
            found = self._spectral_of(graph, doc.graph_settings, max(axes) + 1)
            if found is None:
                return None
            full, values = found
            coords = full[:, list(axes)]
            names = [f"spectral coordinate {a} (eigenvalue {values[a]:.3g})" for a in axes]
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
            total = float(np.var(vectors, axis=0).sum()) or 1.0
            names = [f"PC{a} ({100 * float(np.var(vectors[:, a])) / total:.1f} % of feature "
                     f"variance)" for a in axes]
        centre, span = normalisation(coords)
        self._axis_info = (tuple(names), centre, span)
        self._raw = ((coords - centre) / span).astype(np.float32)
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
            coords, values = spectral_embedding(graph, dims=dims)
            return key, (coords, values), time.perf_counter() - t0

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
        if doc is None or deferred_while_hidden(self, self.rebuild, "rebuild"):
            return
        for sig in (doc.events.constraints, doc.events.samples):
            sig.connect(self._on_doc)
        doc.events.influence.connect(self._on_influence)
        doc.events.edits.connect(self._on_edits)
        doc.selection.changed.connect(self.highlight)
        coords = self.coordinates()
        if coords is None:
            self.canvas.set_data(np.zeros((0, 2), np.float32), np.zeros((0, 3), np.uint8),
                                 np.zeros(0, bool))
            return
        names, centre, span = self._axis_info
        if coords.shape[1] == 2:
            self.canvas.set_axes(names[:2], centre[:2], span[:2])
        else:
            self.canvas.set_axes(("x: " + ", y: ".join(names[:2]) + ", z: " + names[2], ""))
        self.canvas.set_data(coords, self.sample_colours(), self._dimmed(), keep_view=True)
        self.highlight()

    def _hover(self, i: int, where) -> None:
        """The sample under the cursor and its parameters, as a tooltip."""
        doc = self.ctx.doc
        if i < 0 or doc is None or i >= doc.n_samples:
            self.hover_text = ""
            QToolTip.hideText()
            return
        ds = doc.dataset
        lines = [f"sample {i}" + (f", frame {int(ds.frame[i])}" if ds.frame is not None else "")]
        label = int(doc.labels()[i])
        if label >= 0:
            lines.append(f"painted into {doc.constraints[label].name}")
        values = doc.displayed_params()[i]
        shown = [f"{n} = {v:.4g}" for n, v in zip(ds.param_names, values, strict=True)]
        lines.append(", ".join(shown[:6]) + (f" (+{len(shown) - 6} more)" if len(shown) > 6
                                            else ""))
        self.hover_text = "\n".join(lines)
        QToolTip.showText(where, self.hover_text, self.canvas)

    def _on_doc(self, *_args) -> None:
        self.recolour()

    def _on_influence(self, *_args) -> None:
        """Only the influence and rendered colourings depend on influences: every
        preview of a solve would otherwise redraw the whole scatter for nothing."""
        if self.params.colour_by in ("influence", "rendered"):
            self.recolour()

    def _on_edits(self, *_args) -> None:
        """Only the rendered colours depend on edit values: a slider drag would
        otherwise redraw the whole scatter for nothing."""
        if self.params.colour_by == "rendered":
            self.recolour()

    def recolour(self) -> None:
        if deferred_while_hidden(self, self.recolour, "recolour"):
            return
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
