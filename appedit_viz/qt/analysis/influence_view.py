"""The influence view: the selected constraint's influence function as a heatmap.

Or, in "all" mode, every constraint colour-coded by its largest influence.
It draws the same surface as the model view (render/geometry.py), can share
its camera (link toggle), follows the frame, and redraws on every influence
event, so progressive solves show live. A click (without drag) probes a sample
for graph inspection.
"""

from __future__ import annotations

import time

import numpy as np
import vtk
from PyQt6.QtCore import QEvent, QObject, Qt, QTimer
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
from appedit_viz.model.tracing import traced
from appedit_viz.qt.analysis.camera_watch import CameraWatch
from appedit_viz.qt.analysis.context import AnalysisContext
from appedit_viz.qt.analysis.overlay import SampleOverlay, highlight_all
from appedit_viz.qt.analysis.visibility import deferred_while_hidden
from appedit_viz.qt.analysis.widgets import ColourBar
from appedit_viz.render.actors import MULTI_SAMPLES, MaterialActor
from appedit_viz.render.camera import home_camera
from appedit_viz.render.geometry import SurfaceGeometry, geometry_for, up_axis
from appedit_viz.render.picking import project
from appedit_viz.render.texel_shading import texel_units

PREVIEW_SECONDS = 0.25  # a running solve's previews are drawn at most this often
FRAME_HOLD_SECONDS = 0.25  # a preview waits at most this long for the model view's frame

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
        self._values: np.ndarray | tuple = np.zeros(0)  # shown scalars, or (per node, nodes)
        self.colours = np.zeros((0, 3), dtype=np.uint8)  # per displayed sample, if gathered
        # (reduction, node of each displayed sample, nodes shown or None: every node)
        self._nodes: tuple | None = None
        self._members: tuple | None = None  # (reduction, one sample of each node)
        self._overlays_due = True  # a new surface: overlays placed with the next refresh
        # previews arrive faster than a large texture redraws: one redraw per loop turn
        self._refresh_timer = QTimer(self)
        self._refresh_timer.setSingleShot(True)
        self._refresh_timer.setInterval(0)
        self._refresh_timer.timeout.connect(traced("InfluenceView.refresh", self.refresh))
        # (node of each displayed texel, as index words) of the texture drawn per node
        self._node_words: tuple | None = None
        self._last_refresh = -np.inf
        # a preview's token held for the model view's frame (_on_drawn); the document
        # whose views reported frames, and the last token they reported drawn
        self._after_frame: int | None = None
        self._frames_of, self._frames_reported, self._drawn_token = None, False, -1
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
        self._node_words = None
        self._nodes = None  # the shown samples' nodes are the new surface's
        self._overlays_due = True
        # a frame's samples are sorted and distinct: as many as the document's are all
        self._all_shown = self.geometry.samples.size == doc.n_samples
        for sig in (doc.events.active, doc.events.constraints):
            sig.connect(self._on_doc)
        doc.events.influence.connect(self._on_influence)
        if doc is not self._frames_of:  # what this document's views reported drawn
            doc.events.drawn.connect(self._on_drawn)
            self._frames_of, self._frames_reported, self._drawn_token = doc, False, -1
            self._after_frame = None
        doc.selection.changed.connect(self.highlight)
        self.apply_camera_link()
        if not self.params.camera_link:
            self._reset_camera()
        self.refresh()

    def _on_doc(self, *_args) -> None:
        self._refresh_timer.start(0)

    def _on_influence(self, final: bool) -> None:
        """Results at once; a solve's previews at most every PREVIEW_SECONDS (each costs a
        frame of this view, and the model view shows every preview), and, where a view
        reports its frames, only once that preview is drawn there (or FRAME_HOLD_SECONDS
        passed): the model view's texture pass and frame of a stroke's first preview
        then have the cores and the GUI thread to themselves."""
        if final:
            self._after_frame = None
            self._refresh_timer.start(0)
        elif not self._refresh_timer.isActive():
            wait = self._last_refresh + PREVIEW_SECONDS - time.perf_counter()
            doc = self.ctx.doc
            if self._frames_reported and doc.influence_token > self._drawn_token:
                self._after_frame = doc.influence_token
                wait = max(wait, FRAME_HOLD_SECONDS)
            self._refresh_timer.start(max(int(wait * 1000), 0))

    def _on_drawn(self, token: int) -> None:
        """A view drew the influences of ``token``: a preview held for it is drawn here."""
        self._frames_reported, self._drawn_token = True, token
        if self._after_frame is not None and token >= self._after_frame:
            self._after_frame = None
            wait = self._last_refresh + PREVIEW_SECONDS - time.perf_counter()
            self._refresh_timer.start(max(int(wait * 1000), 0))

    @property
    def values(self) -> np.ndarray:
        """The scalars shown, per displayed sample (for tests and tooltips)."""
        if isinstance(self._values, tuple):
            per_node, nodes = self._values  # nodes None: one value on every sample
            self._values = (np.full(self.geometry.n, per_node[0]) if nodes is None
                            else per_node[nodes])
        return self._values

    def _node_values(self, cid: int) -> np.ndarray | None:
        """(M,) influences of ``cid`` on the current graph's nodes: the document's node row
        when it keeps them on these nodes (no per-sample row is read), else gathered."""
        doc, red = self.ctx.doc, self._nodes[0]
        if doc.influence_reduction is red:
            return doc.node_influence(cid)
        u = doc.influence_of(cid)
        if u is None:
            return None
        if self._members is None or self._members[0] is not red:
            member = np.empty(red.n_nodes, dtype=np.int64)
            member[red.node_of] = np.arange(red.n_samples)
            self._members = (red, member)
        return np.asarray(u)[self._members[1]]

    def _node_index(self) -> tuple | None:
        """(node of each displayed sample, the nodes shown or None for every node) of the
        current graph's reduction, whose influences are one value per node; None without
        one. Showing every sample (a texture), the reduction's own index is used."""
        doc = self.ctx.doc
        p = doc.propagator
        if not p.reduced or not p.has_graph(doc.graph_settings):
            return None
        red = p.reduction()  # cached with its graph
        if self._nodes is None or self._nodes[0] is not red:
            if self._all_shown:  # every node holds a sample, and every sample is shown
                self._nodes = (red, red.node_of, None)
            else:
                shown = red.node_of[self.geometry.samples]
                present = np.zeros(red.n_nodes, dtype=bool)
                present[shown] = True
                self._nodes = (red, shown, np.flatnonzero(present))
        return self._nodes[1:]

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
        self._refresh_timer.stop()
        if deferred_while_hidden(self, self.refresh, "refresh"):
            return
        self._last_refresh = time.perf_counter()
        p = self.params
        if p.mode == "all":
            inf = doc.influence_matrix()
            colours = np.array([c.colour for c in doc.constraints]).reshape(-1, 3)
            shown = inf[:, g.samples] if inf is not None else np.zeros((0, g.n))
            self._values = shown.max(axis=0) if len(shown) else np.zeros(g.n)
            self.colours = dominant_colours(shown, colours)
            what = "largest influence per sample"
            lo_hi = self._values
        else:
            row = self.current_row()
            c = doc.active_constraint
            nodes = self._node_index() if c is not None else None
            per_node = None if nodes is None else self._node_values(c.cid)
            if nodes is not None and per_node is None:  # not solved yet: 0 on every node
                per_node = np.zeros(self._nodes[0].n_nodes)
            if per_node is not None:  # one colour per node, gathered to the samples
                shown_nodes, present = nodes
                self._values = (per_node, shown_nodes)
                lo_hi = per_node if present is None else per_node[present]
                what = f"influence of '{c.name}'" if row >= 0 else "no constraint"
                self._show_node_colours(map_scalars(per_node, p.vmin, p.vmax, p.colormap),
                                        shown_nodes)
                self._label(what, lo_hi)
                return
            u = doc.influence_of(c.cid) if c is not None else None
            what = f"influence of '{c.name}'" if c is not None and row >= 0 else "no constraint"
            if u is None and self._show_uniform(0.0):  # nothing solved: 0 on every sample
                self._label(what, np.zeros(1))
                return
            self._values = np.zeros(g.n) if u is None else np.asarray(u)[g.samples]
            self.colours = map_scalars(self._values, p.vmin, p.vmax, p.colormap)
            lo_hi = self._values
        self.actor.set_colours(self.colours)
        self._label(what, lo_hi)

    def _label(self, what: str, lo_hi: np.ndarray) -> None:
        self.label.setText(f"{what}: min {lo_hi.min():.3f}, max {lo_hi.max():.3f}"
                           if lo_hi.size else what)
        # the overlays change with the selection and inspection only (``highlight``), so
        # they are placed again only for a new surface
        if self._overlays_due:
            self._overlays_due = False
            self._overlays(True)
        else:
            self.plotter.render()

    def _show_uniform(self, value: float) -> bool:
        """``value`` on every sample of a texture whose appearances are reduced, drawn
        through its texel units (the ones its model view draws, made when it was read)
        with one colour in every palette entry: no per-texel work on the GUI thread, as
        when a texture set has just been opened. False for other surfaces."""
        doc, g = self.ctx.doc, self.geometry
        if g.kind != "grid" or not doc.propagator.reduced:
            return False
        units = texel_units(doc.dataset, doc.propagator.distinct().row_of, g.samples)
        p = self.params
        colour = map_scalars(np.array([value]), p.vmin, p.vmax, p.colormap)
        self._values = (np.array([value]), None)
        self.colours = np.zeros((0, 3), dtype=np.uint8)  # not gathered per sample
        self.actor.show_units(units.index_words(), np.repeat(colour, units.n_units, axis=0),
                              None, np.zeros((0, 3)))
        return True

    def _show_node_colours(self, per_node: np.ndarray, shown_nodes: np.ndarray) -> None:
        """Per-node colours onto the surface: a texture is drawn through its texels' nodes
        (``MaterialActor.show_units``: the node colours are its palette, no texel is
        gathered); other surfaces get a colour per sample."""
        if self.geometry.kind != "grid" or len(per_node) > 1 << 24:
            self.colours = per_node[shown_nodes]
            self.actor.set_colours(self.colours)
            return
        self.colours = np.zeros((0, 3), dtype=np.uint8)  # not gathered per sample
        red = self._nodes[0]
        if red.alpha == 0.0 and self._all_shown:
            # each texel unit (a distinct row and normal) lies in one node: the units'
            # index texture, made when the set was read, with a node colour per unit
            units = texel_units(self.ctx.doc.dataset, self.ctx.doc.propagator.distinct().row_of,
                                self.geometry.samples)
            if self._node_words is None or self._node_words[0] is not red:
                self._node_words = (red, red.node_of[units.sample])  # each unit's node
            self.actor.show_units(units.index_words(), per_node[self._node_words[1]], None,
                                  np.zeros((0, 3)))
            return
        if self._node_words is None or self._node_words[0] is not shown_nodes:
            words = shown_nodes.astype(np.uint32)  # once per graph: the index texture
            words |= np.uint32(0xFF000000)
            self._node_words = (shown_nodes, words)
        self.actor.show_units(self._node_words[1], per_node, None, np.zeros((0, 3)))

    def highlight(self) -> None:
        self._overlays(render=True)

    def _overlays(self, render: bool) -> None:
        """Selection, probed sample and neighbours drawn over the surface."""
        doc = self.ctx.doc
        if doc is None or self.geometry is None:
            return
        ins = self.ctx.inspection
        nb = ins.current.indices if ins.current is not None else np.zeros(0, dtype=np.int64)
        highlight_all(self.overlay, doc.selection.mask, nb, ins.sample)
        if render:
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
