"""The influence view: the selected constraint's influence function as a heatmap.

Or, in "all" mode, every constraint colour-coded by its largest influence.
It draws the same surface as the model view (render/geometry.py), can share
its camera (link toggle), follows the frame, and redraws on every influence
event, so progressive solves show live. A click (without drag) probes a sample
for graph inspection.
"""

from __future__ import annotations

import numpy as np
import vtk
from PyQt6.QtCore import QEvent, QObject, Qt
from PyQt6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QHBoxLayout,
    QLabel,
    QVBoxLayout,
    QWidget,
)
from pyvistaqt import QtInteractor

from appedit_viz.analysis.influence import COLORMAPS, dominant_colours, map_scalars
from appedit_viz.analysis.selecting import nearest_point
from appedit_viz.qt.analysis.camera_watch import CameraWatch
from appedit_viz.qt.analysis.context import AnalysisContext
from appedit_viz.qt.analysis.overlay import SampleOverlay, highlight_all
from appedit_viz.qt.analysis.widgets import ColourBar
from appedit_viz.render.actors import MULTI_SAMPLES, MaterialActor
from appedit_viz.render.camera import home_camera
from appedit_viz.render.geometry import SurfaceGeometry, geometry_for, up_axis
from appedit_viz.render.picking import project

MIN_VIEW_SIZE = (220, 160)  # pixels
CLICK_PIXELS = 4  # a press and release closer than this is a click, not a drag


class InfluenceView(QWidget):
    def __init__(self, ctx: AnalysisContext, camera_source=None, parent: QWidget | None = None):
        super().__init__(parent)
        self.setObjectName("influenceView")
        self.ctx = ctx
        self.camera_source = camera_source  # () -> the model view's vtkCamera, or None
        # render on change only, no multisampling (see render.actors.MULTI_SAMPLES)
        self.plotter = QtInteractor(self, auto_update=False, multi_samples=MULTI_SAMPLES)
        self.plotter.interactor.setMinimumSize(*MIN_VIEW_SIZE)  # never a thumbnail
        self.plotter.set_background("#30343a")
        self.geometry: SurfaceGeometry | None = None
        self.actor: MaterialActor | None = None
        self.overlay = SampleOverlay(self.plotter, lambda: self.geometry, "influence")
        self.values = np.zeros(0)  # the scalars shown (displayed samples), for tests/tooltips
        self.colours = np.zeros((0, 3), dtype=np.uint8)
        self._own_camera = vtk.vtkCamera()
        self._press = None
        self._build_controls()
        self.plotter.interactor.installEventFilter(self)
        self._camera_watch = CameraWatch(self.plotter.render, self)
        ctx.document_changed.connect(self.rebuild)
        ctx.frame_changed.connect(lambda _f: self.rebuild())
        ctx.inspection_changed.connect(self.highlight)
        ctx.params_changed.connect(self._params_changed)

    def _build_controls(self) -> None:
        self.mode = QComboBox()
        self.mode.addItems(["selected", "all"])
        self.mode.setToolTip("selected: the active constraint's influence; "
                             "all: each sample coloured by its strongest constraint")
        self.cmap = QComboBox()
        self.cmap.addItems(COLORMAPS)
        self.link = QCheckBox("link camera")
        self.bar = ColourBar()
        self.label = QLabel()
        row = QHBoxLayout()
        for w in (QLabel("show"), self.mode, QLabel("map"), self.cmap, self.link):
            row.addWidget(w)
        row.addStretch(1)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(2, 2, 2, 2)
        lay.addLayout(row)
        lay.addWidget(self.plotter.interactor, 1)
        lay.addWidget(self.bar)
        lay.addWidget(self.label)
        self._sync_controls()
        self.mode.currentTextChanged.connect(lambda v: self._set(mode=v))
        self.cmap.currentTextChanged.connect(lambda v: self._set(colormap=v))
        self.link.toggled.connect(lambda v: self._set(camera_link=bool(v)))
        self.bar.limits_changed.connect(lambda lo, hi: self._set(vmin=lo, vmax=hi))

    # -- parameters ---------------------------------------------------------------
    @property
    def params(self):
        return self.ctx.params.influence

    def _set(self, **changes) -> None:
        self.ctx.apply_params({"influence": changes})

    def _params_changed(self, tool: str) -> None:
        if tool == "influence":
            self._sync_controls()
            self.apply_camera_link()
            self.refresh()

    def _sync_controls(self) -> None:
        p = self.params
        for w, v in ((self.mode, p.mode), (self.cmap, p.colormap)):
            w.blockSignals(True)
            w.setCurrentText(v)
            w.blockSignals(False)
        self.link.blockSignals(True)
        self.link.setChecked(p.camera_link)
        self.link.blockSignals(False)
        self.bar.set_colormap(p.colormap)
        self.bar.set_limits(p.vmin, p.vmax)

    # -- document -------------------------------------------------------------------
    def rebuild(self) -> None:
        """New document or frame: new surface, reconnect, redraw."""
        doc = self.ctx.doc
        if doc is None:
            return
        if self.actor is not None:
            self.plotter.remove_actor(self.actor.actor, render=False)
        self.overlay.clear()
        self.geometry = geometry_for(doc.dataset, doc.frame)
        self.actor = MaterialActor(self.plotter, self.geometry)
        for sig in (doc.events.influence, doc.events.active, doc.events.constraints):
            sig.connect(self._on_doc)
        doc.selection.changed.connect(self.highlight)
        self.apply_camera_link()
        if not self.params.camera_link:
            self._reset_camera()
        self.refresh()

    def _on_doc(self, *_args) -> None:
        self.refresh()

    def _reset_camera(self) -> None:
        if self.ctx.doc is not None:
            home_camera(self.plotter, self.geometry, up_axis(self.ctx.doc.dataset))

    def apply_camera_link(self) -> None:
        """Share the model view's camera object (linked) or use an own copy."""
        ren = self.plotter.renderer
        source = self.camera_source() if self.camera_source else None
        if self.params.camera_link and source is not None:
            if ren.GetActiveCamera() is not source:
                ren.SetActiveCamera(source)
                self._camera_watch.watch(source)
        elif ren.GetActiveCamera() is not self._own_camera:
            self._own_camera.DeepCopy(ren.GetActiveCamera())
            ren.SetActiveCamera(self._own_camera)
            self._camera_watch.watch(None)
        ren.ResetCameraClippingRange()
        self.plotter.render()

    # -- drawing --------------------------------------------------------------------
    def current_row(self) -> int:
        return self.ctx.doc.active if self.ctx.doc is not None else -1

    def refresh(self) -> None:
        doc, g = self.ctx.doc, self.geometry
        if doc is None or g is None:
            return
        p = self.params
        inf = doc.influence_matrix()
        if p.mode == "all":
            colours = np.array([c.colour for c in doc.constraints]).reshape(-1, 3)
            shown = inf[:, g.samples] if inf is not None else np.zeros((0, g.n))
            self.values = shown.max(axis=0) if len(shown) else np.zeros(g.n)
            self.colours = dominant_colours(shown, colours)
            what = "largest influence per sample"
        else:
            row = self.current_row()
            c = doc.active_constraint
            u = doc.influence_of(c.cid) if c is not None else None
            self.values = np.zeros(g.n) if u is None else np.asarray(u)[g.samples]
            self.colours = map_scalars(self.values, p.vmin, p.vmax, p.colormap)
            what = f"influence of '{c.name}'" if c is not None and row >= 0 else "no constraint"
        self.actor.set_colours(self.colours)
        self.label.setText(f"{what}: min {self.values.min():.3f}, max {self.values.max():.3f}"
                           if self.values.size else what)
        self.highlight()

    def highlight(self) -> None:
        doc = self.ctx.doc
        if doc is None or self.geometry is None:
            return
        ins = self.ctx.inspection
        nb = ins.current.indices if ins.current is not None else np.zeros(0, dtype=np.int64)
        highlight_all(self.overlay, doc.selection.mask, nb, ins.sample)
        self.plotter.render()

    # -- picking --------------------------------------------------------------------
    def displayed_positions(self) -> np.ndarray:
        """VTK display pixels (origin bottom-left) of the displayed samples."""
        ren = self.plotter.renderer
        cam = ren.GetActiveCamera()
        m = cam.GetCompositeProjectionTransformMatrix(ren.GetTiledAspectRatio(), -1, 1)
        mat = np.array([[m.GetElement(i, j) for j in range(4)] for i in range(4)])
        return project(self.geometry.points, mat, tuple(ren.GetSize()))[:, :2]

    def sample_at(self, x: float, y: float, radius: float = 8.0) -> int | None:
        i = nearest_point(self.displayed_positions(), (x, y), radius)
        return None if i is None else int(self.geometry.samples[i])

    def eventFilter(self, obj: QObject, ev: QEvent) -> bool:  # noqa: N802 (Qt API)
        t = ev.type()
        if t == QEvent.Type.MouseButtonPress and ev.button() == Qt.MouseButton.LeftButton:
            self._press = ev.position()
        elif t == QEvent.Type.MouseButtonRelease and self._press is not None:
            moved = (ev.position() - self._press).manhattanLength()
            self._press = None
            if moved < CLICK_PIXELS and self.geometry is not None:
                w = self.plotter.interactor
                s = w.devicePixelRatioF()
                x, y = ev.position().x() * s, (w.height() - ev.position().y() - 1) * s
                sample = self.sample_at(x, y)
                if sample is not None:
                    self.ctx.probe(sample)
        elif t == QEvent.Type.KeyPress:
            return True  # VTK's own keys (e = exit ...) stay off
        return False

    def close(self) -> bool:
        self._camera_watch.watch(None)
        self.plotter.close()
        return super().close()
