"""The relit model view: a pyvistaqt QtInteractor showing the document, with the brush.

Mouse (on the interactor widget, handled before VTK sees it):
  left drag paint into the active constraint, right drag (or E mode) erase,
  Shift + left drag move the light, Alt + left drag / middle drag rotate / pan
  the camera, wheel zoom, Ctrl + wheel brush size. Esc cancels the stroke.
The view listens to the document only; it redraws on document events, never
on a timer: renders are requested and coalesced into one per event-loop turn.
A drag paints the brush swept along the segment between consecutive mouse
positions (the release point included), picked from a screen-space index
that is rebuilt only when the camera moves; painting re-tints only the
samples whose constraint changed. A new graph with alpha > 0 splits a
texture's shading units by node: the split and its first shading run in a
worker while the view keeps showing what it showed (latest graph wins), and
the view swaps the split shader in and refreshes when it is done. A texture is
drawn through its shading units (one palette word per unit): a preview's pass
re-shades the changed units in the texel lane, and on large sets so does a
full re-shade (light, camera, an edit's value), the latest request winning.
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np
import vtk
from PyQt6 import sip
from PyQt6.QtCore import QEvent, QObject, Qt, QTimer, pyqtSignal
from PyQt6.QtWidgets import QVBoxLayout, QWidget
from pyvistaqt import QtInteractor
from vtkmodules.util.numpy_support import vtk_to_numpy

from appedit_viz.model.document import Document, ParamsChange, union_indices
from appedit_viz.model.tracing import traced
from appedit_viz.qt.workers import Worker, start_detached
from appedit_viz.render.actors import (
    MAX_UNIT_LABELS,
    MULTI_SAMPLES,
    BrushCursor,
    LightGizmo,
    MaterialActor,
)
from appedit_viz.render.camera import home_camera
from appedit_viz.render.geometry import SurfaceGeometry, geometry_for, up_axis
from appedit_viz.render.picking import GridPicker, ScreenIndex, front_facing, project
from appedit_viz.render.shading import Shader, overlay
from appedit_viz.render.texel_shading import (
    FullPass,
    ShownEdits,
    TexelShader,
    UnitColours,
    UnitPass,
    split_shader,
    texel_units,
    uses_texel_units,
)

MIN_RADIUS, MAX_RADIUS = 2.0, 300.0
MIN_FRAME_SECONDS = 0.05  # at most 20 frames a second: input is handled in between
MIN_ELEVATION = np.radians(5.0)  # the light stays this far above the horizon
# A change of more rows than this (a solve's preview or result, an edit) is compared
# and re-shaded in slices of about SHADE_SLICE_SECONDS, one per event-loop turn.
SHADE_CHUNK_ROWS = 16384
SHADE_SLICE_SECONDS = 0.012
# A texture's pass (its changed units re-shaded into the palette it is drawn through)
# runs at once up to this many units (a few milliseconds), else in a worker.
PASS_UNITS_AT_ONCE = 16384


class ModelView(QWidget):
    """Centre widget: renders the document and turns mouse drags into strokes."""

    rendered = pyqtSignal(float)  # seconds the last re-colour took
    message = pyqtSignal(str)
    # textures shaded per appearance unit and picked from the camera; False shades and
    # picks every texel on its own (the in-process baseline of benchmarks/gui_textures.py)
    per_appearance = True

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self.setObjectName("modelView")
        # no auto_update: pyvistaqt's default re-renders every 200 ms, at idle too
        self.plotter = QtInteractor(self, auto_update=False, multi_samples=MULTI_SAMPLES)
        self.plotter.set_background("#30343a")
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.plotter.interactor)
        self.doc: Document | None = None
        self.geometry: SurfaceGeometry | None = None
        self.actor: MaterialActor | None = None
        self._shader: Shader | None = None  # per displayed sample, built when needed
        self.texel_shader: TexelShader | None = None  # textures: per appearance unit
        self._units_shader: TexelShader | None = None  # the one in use (see _unit_shader)
        self._refined: tuple | None = None  # (reduction, its TexelShader) for alpha > 0
        self._split_job: tuple | None = None  # (reduction, parent, its revision, snapshot)
        self._split_failed_for = None  # a reduction whose split failed: shown unsplit
        self._split_workers: list[Worker] = []  # started and maybe still running
        self._refresh_due = False  # a refresh waits for the split shader
        # (split shader, its revision, what it was shaded for) until the refresh after its swap
        self._split_shown: tuple | None = None
        self._picker: GridPicker | None = None
        self.brush = BrushCursor(self.plotter.renderer)
        self.gizmo = LightGizmo(self.plotter.renderer)
        self.radius = 12.0
        self.erase_mode = False
        self.navigate_mode = False
        self._drag: str | None = None  # "paint", "erase", "light"
        self._last_pos = (0.0, 0.0)
        self._proj_key = None
        self._display: np.ndarray | None = None
        self._zbuffer: np.ndarray | None = None
        self.last_shade_seconds = 0.0
        self._stroke_last: tuple[float, float] | None = None
        self._painting: np.ndarray | None = None  # samples the current stroke step swept
        self._index: ScreenIndex | None = None
        self._shown_labels: np.ndarray | None = None  # per displayed sample, as tinted
        self._base_rgb: np.ndarray | None = None  # shaded colours before the tint
        self._render_timer = QTimer(self)
        self._render_timer.setSingleShot(True)
        self._render_timer.timeout.connect(traced("ModelView.render_now", self.render_now))
        self._influence_timer = QTimer(self)
        self._influence_timer.setSingleShot(True)
        self._influence_timer.setInterval(0)
        self._influence_timer.timeout.connect(traced("ModelView.refresh", self.refresh))
        self._shade_timer = QTimer(self)
        self._shade_timer.setSingleShot(True)
        self._shade_timer.setInterval(0)
        self._shade_timer.timeout.connect(traced("ModelView.shade_slice", self._shade_slice))
        self._slice_rows = SHADE_CHUNK_ROWS
        self._pass_worker: Worker | None = None  # the texture pass running, if any
        self._full_worker: Worker | None = None  # a texture's full re-shade running, if any
        # (finished at, units, the pass) of the last texture passes, for benchmarks' traces
        self.pass_log: deque[tuple[float, int, UnitPass]] = deque(maxlen=64)
        self._closed = False
        self._pass_workers: list[Worker] = []  # started and maybe still running
        self._generation = 0  # moves on with every full re-shade: older passes are stale
        self.shown_token = -1  # the document's influence_token whose colours are on screen
        self._drawn: tuple[object, int] = (None, -1)  # (document, shown_token) last reported
        self._last_render = 0.0
        self._frame_cost = 0.0  # seconds from render to the frame on screen, last frame
        self.plotter.interactor.installEventFilter(self)
        self.plotter.iren.add_observer("EndInteractionEvent", self.camera_moved)

    # -- document ---------------------------------------------------------------------
    def set_document(self, doc: Document) -> None:
        self.doc = doc
        self._build_scene()
        self.home_camera(self.plotter)
        for sig in (doc.events.display, doc.events.constraints):
            sig.connect(self._on_change)
        doc.events.edits.connect(self._on_edits)
        doc.events.influence.connect(lambda final=True: self._on_influence(final))
        doc.events.samples.connect(self._on_samples)
        doc.events.light.connect(self._on_light)
        self._update_eye()
        self._place_gizmo()
        self.refresh()

    def _build_scene(self) -> None:
        """Actor and shader for the document's current frame (the camera is kept)."""
        doc = self.doc
        if self.actor is not None:
            self.plotter.remove_actor(self.actor.actor)
        self._frame = doc.frame
        self.geometry = geometry_for(doc.dataset, doc.frame)
        # a frame's samples are sorted and distinct, so as many as the document's are all
        self._identity = self.geometry.samples.size == doc.n_samples
        self._display_rows: np.ndarray | None = None  # made on first use (_display_index)
        # where the displayed parameters may have changed since the shader last saw them
        # (the document's params events); None = anywhere, for a fresh shader
        self._changed_rows: np.ndarray | None = None
        self._changed_columns: np.ndarray | None = None
        self._proj_key = None
        self._index = self._picker = None
        self._display = None
        self._shown_labels = self._base_rgb = None
        self._queued = np.zeros(self.geometry.n, dtype=bool)  # displayed rows to re-shade
        self._queued_columns: np.ndarray | None = np.empty(0, dtype=np.int64)
        self._shade_cursor = 0
        self.actor = MaterialActor(self.plotter, self.geometry)
        self._shader = self.texel_shader = self._units_shader = None
        self._refined: tuple | None = None  # (reduction, its TexelShader) for alpha > 0
        # what the texture's texels were last gathered from: a full re-shade is due when
        # anything but the influences changed or the shader was replaced
        self._texels_of: TexelShader | None = None
        self._texels_token = -1
        # units of _texels_of to re-shade in the next pass; a pass (queued units re-shaded,
        # then shown in the palette) shows _pass_token once complete; units that newer
        # previews change meanwhile wait for the next pass, so a stream of previews cannot
        # hold every frame back until the solve ends
        self._queue: np.ndarray | None = None
        self._pass_token = -1
        self._generation += 1  # a pass of the previous scene is stale
        self._pass_worker = self._full_worker = None  # (still running: result dropped)
        self._units_shown: TexelShader | None = None  # whose units the texture is drawn by
        self._labels_due = True  # the painted labels are read again at the next full refresh
        self._split_job = self._split_shown = None  # the previous frame's split is not wanted
        if self.per_appearance and self.geometry.kind == "grid" and doc.propagator.reduced:
            units = texel_units(doc.dataset, doc.propagator.distinct().row_of,
                                self.geometry.samples)
            self.texel_shader = TexelShader(doc.model, doc.dataset.params, units,
                                            doc.light_intensity)
            self.texel_shader.set_light(doc.light)
            self._units_shader = self.texel_shader
        else:
            self.shader  # noqa: B018 (built now: meshes and points always shade per sample)
        self._update_eye()

    @property
    def _display_index(self) -> np.ndarray:
        """Each sample's displayed row, -1 where not shown (one word per sample: made
        when first needed, not while a file is bound)."""
        if self._display_rows is None:
            n, g = self.doc.n_samples, self.geometry
            if self._identity:
                self._display_rows = np.arange(n)
            else:
                self._display_rows = np.full(n, -1, dtype=np.int64)
                self._display_rows[g.samples] = np.arange(g.n)
        return self._display_rows

    @property
    def shader(self) -> Shader:
        """The per-sample shader (built on first use: a texture set uses it only when its
        influences are not one value per appearance, alpha > 0)."""
        if self._shader is None:
            g = self.geometry
            self._shader = Shader(self.doc.model, g.points, g.normals, self.doc.light_intensity)
            self._shader.set_light(self.doc.light)
            self._changed_rows = self._changed_columns = None
            # where parameters change: listened to only here, since the document works
            # its footprints out (per sample) only while someone listens
            self.doc.events.params.connect(self._collect)
            self._update_eye()
        return self._shader

    def _unit_shader(self) -> TexelShader | None:
        """The per-unit shader whose units the shown influences are constant on, or None.

        With alpha > 0 nodes split distinct rows, so units are split by the nodes of
        the current graph once it exists; until then the influences shown are the
        previous graph's, and so are the units. The split is made in a worker
        (``_awaiting_split``); until it is swapped in, this is the previous shader.
        """
        doc = self.doc
        if (self.texel_shader is None or not uses_texel_units(doc, self.geometry.kind)
                or len(doc.constraints) > MAX_UNIT_LABELS):  # its labels are bytes
            return None
        if doc.propagator.has_graph(doc.graph_settings):
            red = doc.propagator.reduction()  # cached with its graph
            if red.alpha == 0.0:
                self._units_shader = self.texel_shader
            elif self._refined is not None and self._refined[0] is red:
                self._units_shader = self._refined[1]
        return self._units_shader

    def _split_wanted(self):
        """The current graph's reduction if it needs a split shader not made yet, or None."""
        doc = self.doc
        if (self.texel_shader is None or not uses_texel_units(doc, self.geometry.kind)
                or not doc.propagator.has_graph(doc.graph_settings)):
            return None
        red = doc.propagator.reduction()
        if red.alpha == 0.0 or (self._refined is not None and self._refined[0] is red):
            return None
        return red

    def _awaiting_split(self) -> bool:
        """True while the split shader of the current graph is being made (started here
        if it is not): until then the view keeps what it shows."""
        red = self._split_wanted()
        if red is None or red is self._split_failed_for:
            return False
        if self._split_job is None or self._split_job[0] is not red:
            self._start_split(red)
        return True

    def _start_split(self, red) -> None:
        """Split units and first colours of ``red``'s graph in a worker; a newer graph's
        split replaces this one (its result is then dropped)."""
        parent, samples = self.texel_shader, self.geometry.samples
        shown = ShownEdits.of(self.doc)  # the worker never reads the document itself

        def job(_progress, _preview):
            return split_shader(parent, red.node_of, samples, shown)

        worker = Worker(job)
        token = (red, parent, parent.revision, shown)
        worker.done.connect(traced("ModelView.split_done",
                                   lambda child: self._split_done(token, child)))
        worker.failed.connect(lambda m: self._split_failed(token, m))
        self._split_workers = _running(self._split_workers) + [worker]
        self._split_job = token
        start_detached(worker)  # never a child of the view: it may close while this runs

    def _split_done(self, token: tuple, child: TexelShader) -> None:
        red, parent, revision, shown = token
        if sip.isdeleted(self) or token is not self._split_job:
            return  # a newer graph's split is on its way, or the view is gone
        self._split_job = None
        if parent is self.texel_shader and parent.revision == revision:
            self._refined = (red, child)  # light and view as the parent's, colours kept
            self._split_shown = (child, child.revision, shown)
        # else the parent changed (light, view) while it was read: the refresh starts over
        if self._refresh_due:
            self._refresh_due = False
            self.refresh()

    def _split_failed(self, token: tuple, message: str) -> None:
        """The window stays usable: the previous units are shown (one colour per old unit)."""
        if token is self._split_job:
            self._split_job = None
            self._split_failed_for = token[0]
            self.message.emit(f"splitting the texels by the new graph failed: {message}")
            self._refresh_due = False
            self.refresh()

    def _texel_shaders(self) -> list[TexelShader]:
        return [s for s in (self.texel_shader, self._refined and self._refined[1]) if s]

    def _collect(self, change: ParamsChange) -> None:
        if self._changed_rows is not None:
            self._changed_rows = union_indices(self._changed_rows, change.rows,
                                               self.doc.n_samples)
            self._changed_columns = np.union1d(self._changed_columns, change.columns)

    def _on_edits(self, *_args) -> None:
        """An edit's values: every unit re-shaded, the painted labels kept as they are."""
        self._texels_of = None
        self.refresh()

    def _on_change(self, *_args) -> None:
        self._texels_of = None  # edits, display, constraints, settings: re-shade every unit
        self._labels_due = True
        self.refresh()

    def _on_influence(self, final: bool = True) -> None:
        """New influences (a preview or a result). Previews queue up while the view is
        busy, so only the latest is shown, once (the timer). A solve's preview of a
        texture drawn through its units, with its lane free, starts the pass now
        instead: the GUI thread may have a repaint queued (another widget's, the
        stroke's last frame) that would otherwise run first, and the pass runs in its
        worker beside it. Results and cleared influences keep the timer, so that the
        document's other events of the same change are handled first."""
        if (not final and self.texel_shader is not None and self._units_shown is not None
                and self._pass_worker is None and self._full_worker is None):
            self._influence_timer.stop()
            self.refresh()
        else:
            self._influence_timer.start()

    def _on_samples(self, *_args) -> None:
        """Painted masks changed: re-tint only the samples whose constraint changed."""
        if not self._retint():
            self._labels_due = True
            self.refresh()

    def _retint(self) -> bool:
        """In-place tint update; False when a full refresh is needed instead."""
        doc, g = self.doc, self.geometry
        if (doc is None or self._shown_labels is None or self._base_rgb is None
                or doc.show_original or doc.frame != self._frame):
            return False
        hint, self._painting = self._painting, None
        if hint is not None:  # a stroke step: only the samples it swept can have changed
            shown = self._display_index[hint]
            shown = shown[shown >= 0]
            at = g.samples[shown]
            swept = np.full(len(shown), -1, dtype=np.int64)
            for i, c in enumerate(doc.constraints):
                swept[c.mask[at]] = i
            keep = swept != self._shown_labels[shown]
            rows, new = shown[keep], swept[keep]
        else:
            labels = doc.labels()
            labels = labels if self._identity else labels[g.samples]
            rows = np.flatnonzero(labels != self._shown_labels)
            new = labels[rows]
        if rows.size:
            colours = self._constraint_colours()
            if self.actor.shows_units:  # the tint is drawn from the labels
                self.actor.set_labels_rows(rows, new, colours)
            else:
                self.actor.set_colours_rows(rows, overlay(self._base_rgb[rows], new, colours))
            self._shown_labels[rows] = new
            self.request_render()
        return True

    def request_render(self) -> None:
        """Render soon; many requests before it make one frame.

        Frames are paced so that drawing takes at most half of the GUI
        thread's time (and never more than 1 / MIN_FRAME_SECONDS frames a
        second): with software OpenGL a frame can cost 100-300 ms, and input
        (paint events, the brush) must still be handled in between.
        """
        if self._render_timer.isActive():
            return
        since = time.perf_counter() - self._last_render
        wait = self._frame_cost + max(MIN_FRAME_SECONDS, self._frame_cost) - since
        self._render_timer.start(max(int(wait * 1000), 0))

    def render_now(self) -> None:
        self._render_timer.stop()
        t0 = time.perf_counter()
        self.plotter.render()  # drawn and swapped: on screen, so the frame's cost is known
        self._last_render = t0
        self._frame_cost = time.perf_counter() - t0
        self._report_drawn()

    def _report_drawn(self) -> None:
        """Tell the document that the influences of ``shown_token`` are on screen (a
        solve waiting for its first preview's frame then goes on)."""
        doc = self.doc
        if doc is not None and (self._drawn[0] is not doc or self.shown_token > self._drawn[1]):
            self._drawn = (doc, self.shown_token)
            doc.events.drawn.emit(self.shown_token)

    def _on_light(self) -> None:
        if self._shader is not None:
            self._shader.set_light(self.doc.light)
        for shader in self._texel_shaders():
            shader.set_light(self.doc.light)
        self._texels_of = None
        self._place_gizmo()
        self.refresh()

    def _place_gizmo(self) -> None:
        cam = self.plotter.renderer.GetActiveCamera()
        up = np.array(cam.GetViewUp())
        right = np.cross(np.array(cam.GetDirectionOfProjection()), up)
        self.gizmo.update(self.doc.light, right / np.linalg.norm(right), up)

    def light_axis(self) -> np.ndarray:
        """The pole of the hemisphere the light may move on: a texture's normal (+z),
        or for other data the direction towards the viewer, so what is seen stays lit."""
        if self.geometry is not None and self.geometry.kind == "grid":
            return np.array([0.0, 0.0, 1.0])
        return -np.array(self.plotter.renderer.GetActiveCamera().GetDirectionOfProjection())

    def refresh(self) -> None:
        """Re-colour from the document (only changed samples are re-shaded) and render."""
        if self.doc is None:
            return
        if self.doc.frame != self._frame:  # time-varying data: show the current frame
            self._build_scene()
        if self._awaiting_split():  # shown once the new graph's split shader is made
            self._refresh_due = True
            return
        t0 = time.perf_counter()
        doc, g = self.doc, self.geometry
        unit_shader = self._unit_shader()
        fresh, self._split_shown = self._split_shown, None
        if unit_shader is not None:
            # the worker shaded what the document shows: only the texels are due
            swapped = (fresh is not None and fresh[0] is unit_shader
                       and fresh[1] == unit_shader.revision)
            shaded = swapped and fresh[2].shows(doc)
            self._refresh_texels(unit_shader, shaded, stale=swapped and not shaded)
            self._changed_rows = self._changed_columns = None  # the sample shader is stale
            self.last_shade_seconds = time.perf_counter() - t0
            self.rendered.emit(self.last_shade_seconds)
            return
        self._texels_of = self._units_shown = None  # the texels are written per sample below
        self._labels_due = True
        self._generation += 1
        if doc.model.interactive:
            candidates, columns = self._changed_rows, self._changed_columns
            if candidates is not None:
                candidates = self._display_index[candidates]
                candidates = candidates[candidates >= 0]
            self._changed_rows = self._changed_columns = np.empty(0, dtype=np.int64)
            if (candidates is not None and len(candidates) > SHADE_CHUNK_ROWS
                    and self.shader.shaded_for(g.n)):
                self._queue_shading(candidates, columns)  # spread over event-loop turns
                rgb = self.shader.rgb
            else:
                if candidates is None:
                    self._queued[:] = False  # every row is compared below
                params = doc.displayed_params()
                rgb = self.shader.colours(params if self._identity else params[g.samples],
                                          candidates, columns)
        else:  # the model cannot shade: flat grey, strokes still drawn and editable
            rgb = np.full((g.n, 3), 150, dtype=np.uint8)
        self._base_rgb, self._shown_labels = rgb, None
        if not doc.show_original:
            labels = doc.labels()
            self._shown_labels = labels if self._identity else labels[g.samples]
            colours = np.array([c.colour for c in doc.constraints]).reshape(-1, 3)
            rgb = overlay(rgb, self._shown_labels, colours)
        self.actor.set_colours(rgb)
        self.shown_token = doc.influence_token
        self.last_shade_seconds = time.perf_counter() - t0
        self.request_render()
        self.rendered.emit(self.last_shade_seconds)

    # -- textures: passes of units re-shaded, drawn through the units ------------------
    def _refresh_texels(self, shader: TexelShader, shaded: bool = False,
                        stale: bool = False) -> None:
        """Re-shade the units whose influences changed since the texture was last shown
        (all of them, at once, after any other change). The texture is drawn through its
        units (``MaterialActor.show_units``): a pass changes the palette, one word per
        unit, and no texel is gathered. A preview's pass runs in a worker when large; a
        newer preview's units wait for the next pass, and its colours win. ``stale``: a
        split shader just swapped in, shaded for edits the document no longer shows (a
        solve's previews came meanwhile): only influences differ, so every unit goes to
        a pass, never re-shaded all at once on the GUI thread."""
        doc = self.doc
        units = None
        red = doc.influence_reduction
        # a full re-shade running in a worker: influences that change meanwhile go to
        # the passes that follow it, as if it were done
        current = shader.current or (self._full_worker is not None
                                     and self._units_shown is shader)
        if (shader is self._texels_of and self._shown_labels is not None
                and self.actor.shows_units and current):
            # only influences changed since the last pass: those of some nodes, or of
            # unknown extent (then every unit is queued: compared and re-shaded)
            nodes = None if red is None else doc.node_history.since(self._texels_token, red)
            units = (np.arange(shader.units.n_units) if nodes is None
                     else shader.units_of_nodes(nodes, red))
        self._texels_of, self._texels_token = shader, doc.influence_token
        if self._queue is None or len(self._queue) != shader.units.n_units:
            self._queue = np.zeros(shader.units.n_units, dtype=bool)
        if units is not None:
            self._queue[units] = True
            self._base_rgb = UnitColours(shader.unit_rgb, shader.units.unit_of)
            self._start_pass()
            return
        # everything may have changed: every unit, at once or in a worker
        self._generation += 1  # a pass still running is stale
        self._queue[:] = stale
        if self._labels_due or (self._shown_labels is None and not doc.show_original):
            self._labels_due = False
            self._shown_labels = None
            if not doc.show_original:
                labels = doc.labels()
                self._shown_labels = labels if self._identity else labels[self.geometry.samples]
        if not (shaded or stale):
            if shader.units.n_units > PASS_UNITS_AT_ONCE and self._units_shown is shader:
                self._show_units(shader)  # the labels now, the colours once shaded
                self._start_full(shader)
                return
            shader.update(doc)
        self._show_units(shader)
        if not stale:
            self.shown_token = doc.influence_token
        self._start_pass()

    def _show_units(self, shader: TexelShader) -> None:
        self._base_rgb = UnitColours(shader.unit_rgb, shader.units.unit_of)
        self.actor.show_units(shader.units.index_words(), shader.unit_rgb,
                              self._shown_labels, self._constraint_colours())
        self._units_shown = shader
        self.request_render()
        if shader.units.n_units > PASS_UNITS_AT_ONCE and not shader.is_spared:
            self._start_spare(shader)

    def _start_spare(self, shader: TexelShader) -> None:
        """The spare pair of a shader whose passes run in a worker, made and its pages
        written in the texel lane now, so the first stroke's pass does not fault them in."""
        shader.is_spared = True  # asked for once per shader
        worker = Worker(lambda _progress, _preview: shader.mapped_pair())
        worker.done.connect(lambda pair: shader.keep_spare(pair))
        self._pass_workers = _running(self._pass_workers) + [worker]
        start_detached(worker, lane="texels")  # never the view's child: it may close first

    def _start_full(self, shader: TexelShader) -> None:
        """Every unit re-shaded in a worker (a light or camera move, an edit's value): the
        latest request wins, one runs at a time, and a stale one's colours are dropped."""
        if self._full_worker is not None:
            return  # the running one is stale now (generation): it starts the next
        job, generation = shader.begin_full(ShownEdits.of(self.doc)), self._generation
        token = self.doc.influence_token
        worker = Worker(lambda _progress, _preview: job.run())
        worker.done.connect(traced("ModelView.full_done", lambda done: self._finish_full(
            done, generation, token, worker)))
        worker.failed.connect(lambda m: self._pass_failed(m, generation, worker))
        self._pass_workers = _running(self._pass_workers) + [worker]
        self._full_worker = worker
        start_detached(worker, lane="texels")  # never the view's child: it may close first

    def _finish_full(self, done: FullPass, generation: int, token: int, worker: Worker
                     ) -> None:
        if sip.isdeleted(self) or worker is not self._full_worker:
            return  # of a previous scene, or of a view already closed
        self._full_worker = None
        shader = self._texels_of
        if (shader is done.shader and generation == self._generation
                and shader.apply_full(done)):
            self._show_units(shader)
            self.shown_token = token
            self._start_pass()  # the previews' units queued meanwhile
        elif self.doc is not None and not self._closed:
            self._texels_of = None  # newer light, view or edits: every unit again
            self._influence_timer.start()

    def _constraint_colours(self) -> np.ndarray:
        return np.array([c.colour for c in self.doc.constraints]).reshape(-1, 3)

    def _start_pass(self) -> None:
        """The queued units re-shaded: at once when few, else in a worker, one pass at a
        time (what is queued meanwhile is the next pass)."""
        shader, queue = self._texels_of, self._queue
        # (not current: its light or view moved, and a full refresh follows)
        if (self._pass_worker is not None or shader is None or queue is None
                or self._closed or not shader.current):
            return
        units = np.flatnonzero(queue)
        if units.size == 0:
            return
        queue[units] = False
        self._pass_token = self._texels_token
        job = shader.begin_pass(units, ShownEdits.of(self.doc))
        generation = self._generation
        if units.size <= PASS_UNITS_AT_ONCE:
            self._finish_pass(job.run(), generation)
            return
        worker = Worker(lambda _progress, _preview: job.run())
        worker.done.connect(traced("ModelView.pass_done",
                                   lambda done: self._finish_pass(done, generation, worker)))
        worker.failed.connect(lambda m: self._pass_failed(m, generation, worker))
        self._pass_workers = _running(self._pass_workers) + [worker]
        self._pass_worker = worker
        start_detached(worker, lane="texels")  # never the view's child: it may close first

    def _finish_pass(self, done: UnitPass, generation: int, worker: Worker | None = None
                     ) -> None:
        """Keep a finished pass's colours and show them (the palette), unless it is stale
        (a full re-shade or another shader since it began); then the next pass."""
        if worker is not None and (sip.isdeleted(self) or worker is not self._pass_worker):
            return  # a pass of a previous scene, or of a view already closed
        self._pass_worker = None
        shader = self._texels_of
        changed = (shader.apply_pass(done)
                   if generation == self._generation and done.shader is shader else None)
        # the log holds no row arrays: a pass's would stay mapped while it is logged
        self.pass_log.append((time.perf_counter(), len(done.units), done.released()))
        if changed is None:
            if generation == self._generation and done.shader is shader:
                self._queue[done.units] = True  # the shader moved on: shaded again
                if not shader.current:  # its light or view moved: every unit again
                    self._texels_of = None
                    self._influence_timer.start()
        else:
            self.shown_token = self._pass_token
            if changed.size:
                self._base_rgb = UnitColours(shader.unit_rgb, shader.units.unit_of)
                self.actor.set_unit_colours(shader.unit_rgb)
                self.request_render()
            else:  # no colour changed: the screen shows these influences already
                self._report_drawn()
        self._start_pass()

    def _pass_failed(self, message: str, generation: int, worker: Worker) -> None:
        if worker is self._pass_worker or worker is self._full_worker:
            self._pass_worker = self._full_worker = None
            self.message.emit(f"re-shading the texture failed: {message}")
            self._texels_of = None  # the next refresh re-shades every unit at once

    # -- shading spread over event-loop turns ------------------------------------------
    def _queue_shading(self, rows: np.ndarray, columns: np.ndarray | None) -> None:
        """Displayed ``rows`` may have new parameters (only in ``columns``, None: any):
        compare and re-shade them a slice at a time, so input is handled in between."""
        self._queued[rows] = True
        if columns is None or self._queued_columns is None:
            self._queued_columns = None
        else:
            self._queued_columns = np.union1d(self._queued_columns, columns)
        if not self._shade_timer.isActive():
            self._shade_timer.start()

    def shading_pending(self) -> bool:
        """True while queued rows have still to be compared and re-shaded (a texture's
        pass included), or a refresh waits for a new graph's split shader."""
        return (self._shade_timer.isActive() or self._split_job is not None
                or self._pass_worker is not None or self._full_worker is not None)

    def _shade_slice(self) -> None:
        """One slice of the queued rows (about SHADE_SLICE_SECONDS of work), from a
        cursor that goes round the surface, so every queued row is reached."""
        doc, g, shader = self.doc, self.geometry, self.shader
        if doc is None or not shader.shaded_for(g.n):
            self._queued[:] = False
            return
        t0 = time.perf_counter()
        queued = np.flatnonzero(self._queued)
        start = int(np.searchsorted(queued, self._shade_cursor))
        rows = np.concatenate([queued[start:], queued[:start]])[:self._slice_rows]
        if rows.size == 0:
            return
        self._queued[rows] = False
        self._shade_cursor = int(rows[-1]) + 1
        params = doc.displayed_params()
        changed = shader.update_rows(rows, params[rows if self._identity else g.samples[rows]],
                                     self._queued_columns)
        if changed.size:
            base = shader.rgb
            if self._shown_labels is not None:
                colours = np.array([c.colour for c in doc.constraints]).reshape(-1, 3)
                shown = overlay(base[changed], self._shown_labels[changed], colours)
            else:
                shown = base[changed]
            self.actor.set_colours_rows(changed, shown)
            self.request_render()
        seconds = time.perf_counter() - t0
        per_row = seconds / rows.size  # the next slice fits the budget at this pace
        self._slice_rows = int(np.clip(SHADE_SLICE_SECONDS / max(per_row, 1e-9),
                                       SHADE_CHUNK_ROWS // 4, SHADE_CHUNK_ROWS * 16))
        if self._queued.any():
            self._shade_timer.start()
        else:
            self._queued_columns = np.empty(0, dtype=np.int64)

    # -- camera ------------------------------------------------------------------------
    def camera_moved(self, *_args) -> None:
        """Re-shade for the camera's new eye (VTK reports only interactive moves, so
        whoever moves the camera in code calls this)."""
        self._update_eye()
        if self.doc is not None:
            self._place_gizmo()
        self.refresh()

    def _update_eye(self) -> None:
        cam = self.plotter.renderer.GetActiveCamera()
        c = np.array(cam.GetFocalPoint())
        d = np.array(cam.GetPosition()) - c
        for shader in self._texel_shaders() if np.linalg.norm(d) > 0 else ():
            shader.set_view_direction(d)
        if self._shader is None:
            return
        if cam.GetParallelProjection():
            # an eye far along the view direction: the orthographic view direction
            self._shader.set_eye(c + d / np.linalg.norm(d) * 1e3 * max(1.0, self._scene_size()))
        else:
            self._shader.set_eye(np.array(cam.GetPosition()))

    def _scene_size(self) -> float:
        if self.geometry.kind == "grid":
            return float(np.hypot(*self.geometry.extent))
        pts = self.geometry.points
        return float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))

    def camera_state(self) -> dict:
        cam = self.plotter.renderer.GetActiveCamera()
        return {"position": list(cam.GetPosition()), "focal_point": list(cam.GetFocalPoint()),
                "view_up": list(cam.GetViewUp()), "parallel_scale": cam.GetParallelScale(),
                "parallel": bool(cam.GetParallelProjection())}

    def set_camera_state(self, state: dict) -> None:
        cam = self.plotter.renderer.GetActiveCamera()
        try:
            cam.SetPosition(*state["position"])
            cam.SetFocalPoint(*state["focal_point"])
            cam.SetViewUp(*state["view_up"])
            cam.SetParallelScale(float(state["parallel_scale"]))
            cam.SetParallelProjection(bool(state.get("parallel", True)))
        except (KeyError, TypeError, ValueError):
            self.message.emit("session camera ignored (malformed)")
            return
        self.plotter.renderer.ResetCameraClippingRange()
        self.camera_moved()

    def reset_camera(self) -> None:
        """R: back to the opening view (upright, framed)."""
        self.home_camera(self.plotter)
        self.camera_moved()

    def home_camera(self, plotter) -> None:
        """The opening view of the document in ``plotter`` (the model view or a linked one)."""
        if self.doc is not None:
            home_camera(plotter, self.geometry, up_axis(self.doc.dataset))

    # -- brush -------------------------------------------------------------------------
    def set_radius(self, radius: float) -> None:
        self.radius = float(min(max(radius, MIN_RADIUS), MAX_RADIUS))
        self.brush.show(*self._last_pos, self.radius, self._brush_colour())
        self.request_render()
        self.message.emit(f"brush radius {self.radius:.0f} px")

    def set_erase_mode(self, on: bool) -> None:
        self.erase_mode = bool(on)
        self.brush.show(*self._last_pos, self.radius, self._brush_colour())
        self.request_render()

    def _brush_colour(self) -> tuple[float, float, float]:
        if self.erase_mode or self._drag == "erase":
            return (1.0, 1.0, 1.0)
        c = self.doc.active_constraint if self.doc else None
        return c.colour if c else (1.0, 1.0, 1.0)

    def _to_display(self, pos) -> tuple[float, float]:
        """Qt widget coordinates -> VTK display pixels (origin bottom-left)."""
        w = self.plotter.interactor
        s = w.devicePixelRatioF()
        return (pos.x() * s, (w.height() - pos.y() - 1) * s)

    def display_positions(self) -> np.ndarray:
        """(n, 2) VTK display pixels (origin bottom-left) of every displayed sample."""
        return self._projection()[:, :2]

    def _camera_matrix(self) -> tuple[np.ndarray, tuple[int, int], tuple]:
        ren = self.plotter.renderer
        cam = ren.GetActiveCamera()
        size = tuple(ren.GetSize())
        m = cam.GetCompositeProjectionTransformMatrix(ren.GetTiledAspectRatio(), -1, 1)
        mat = np.array([[m.GetElement(i, j) for j in range(4)] for i in range(4)])
        return mat, size, (cam.GetMTime(), size)

    def _grid_picker(self) -> GridPicker:
        """The texture's brush picker for the current camera (no per-texel work)."""
        mat, size, key = self._camera_matrix()
        if self._picker is None or self._picker_key != key:
            cam = self.plotter.renderer.GetActiveCamera()
            facing = (-cam.GetDirectionOfProjection()[2] > 0 if cam.GetParallelProjection()
                      else cam.GetPosition()[2] > 0)
            g = self.geometry
            self._picker = GridPicker(g.grid_shape, g.extent, mat, size, bool(facing))
            self._picker_key = key
        return self._picker

    def _projection(self) -> np.ndarray:
        """Display coordinates of every displayed sample, cached per camera state."""
        ren = self.plotter.renderer
        cam = ren.GetActiveCamera()
        size = tuple(ren.GetSize())
        key = (cam.GetMTime(), size)
        if key != self._proj_key:
            m = cam.GetCompositeProjectionTransformMatrix(ren.GetTiledAspectRatio(), -1, 1)
            mat = np.array([[m.GetElement(i, j) for j in range(4)] for i in range(4)])
            self._display = project(self.geometry.points, mat, size)
            eye = np.array(cam.GetPosition())
            par = (np.array(cam.GetDirectionOfProjection())
                   if cam.GetParallelProjection() else None)
            self._facing = front_facing(self.geometry.points, self.geometry.normals, eye, par)
            self._proj_key = key
            g = self.geometry  # on-screen distance between neighbouring texels
            self._pitch = (float(np.linalg.norm(self._display[1, :2] - self._display[0, :2]))
                           if g.kind == "grid" and g.n > 1 else 0.0)
            depth = self._display[:, 2]
            self._index = ScreenIndex(self._display, (depth >= 0) & (depth <= 1) & self._facing,
                                      size, cell=max(8.0, self.radius))
        return self._display

    def _capture_depth(self) -> None:
        """Z-buffer for occlusion (meshes only; a plane cannot hide itself)."""
        self._zbuffer = None
        if self.geometry.kind == "grid":
            return
        self.brush.hide()
        self.render_now()
        win = self.plotter.render_window
        w, h = win.GetSize()
        arr = vtk.vtkFloatArray()
        win.GetZbufferData(0, 0, w - 1, h - 1, arr)
        self._zbuffer = vtk_to_numpy(arr).reshape(h, w)

    def samples_under_brush(self, x: float, y: float) -> np.ndarray:
        """Dataset indices of the visible samples within the brush radius of (x, y)."""
        return self.samples_along(x, y, x, y)

    def samples_along(self, x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
        """Dataset indices of the visible samples the brush sweeps from (x0, y0) to (x1, y1)."""
        if self.per_appearance and self.geometry.kind == "grid":
            idx = self._grid_picker().pick_segment((x0, y0), (x1, y1), self.radius)
            return self.geometry.samples[idx]
        self._projection()
        idx = self._index.pick_segment((x0, y0), (x1, y1), self.radius, self._zbuffer,
                                       pitch=self._pitch)
        return self.geometry.samples[idx]

    # -- mouse and keys ------------------------------------------------------------------
    def eventFilter(self, obj: QObject, ev: QEvent) -> bool:  # noqa: N802 (Qt API)
        t = ev.type()
        if t == QEvent.Type.MouseButtonPress:
            return self._press(ev)
        if t == QEvent.Type.MouseMove:
            return self._move(ev)
        if t == QEvent.Type.MouseButtonRelease:
            return self._release(ev)
        if t == QEvent.Type.Wheel and ev.modifiers() & Qt.KeyboardModifier.ControlModifier:
            steps = ev.angleDelta().y() / 120.0
            self.set_radius(self.radius * 1.15 ** steps)
            return True
        if t == QEvent.Type.KeyPress:
            if ev.key() == Qt.Key.Key_Escape and self.cancel_stroke():
                return True
            return True  # VTK's own keys (e = exit, w = wireframe ...) stay off
        if t == QEvent.Type.Leave:
            self.brush.hide()
            self.request_render()
        return False

    def _press(self, ev) -> bool:
        mods = ev.modifiers()
        button = ev.button()
        if self.doc is None or self.navigate_mode or mods & Qt.KeyboardModifier.AltModifier:
            return False
        if button == Qt.MouseButton.LeftButton and mods & Qt.KeyboardModifier.ShiftModifier:
            self._drag = "light"
            self._last_pos = self._to_display(ev.position())
            return True
        if button not in (Qt.MouseButton.LeftButton, Qt.MouseButton.RightButton):
            return False
        erase = self.erase_mode or button == Qt.MouseButton.RightButton
        if self.doc.active_constraint is None and not erase:
            self.doc.add_constraint()
        self._drag = "erase" if erase else "paint"
        self._capture_depth()
        self.doc.begin_stroke(erase=erase)
        self._stroke_last = None
        self._paint_at(self._to_display(ev.position()))
        return True

    def _move(self, ev) -> bool:
        x, y = self._to_display(ev.position())
        if self._drag == "light":
            self._move_light(x - self._last_pos[0], y - self._last_pos[1])
            self._last_pos = (x, y)
            return True
        if self._drag in ("paint", "erase"):
            self._paint_at((x, y))
            return True
        self._last_pos = (x, y)
        if self.doc is not None and not self.navigate_mode:
            self.brush.show(x, y, self.radius, self._brush_colour())
            self.request_render()
        return False

    def _release(self, ev) -> bool:
        drag, self._drag = self._drag, None
        if drag == "light":
            return True
        if drag in ("paint", "erase"):
            if self.doc.stroke_active:
                self._paint_at(self._to_display(ev.position()))  # the end is always painted
                self.doc.end_stroke()
            self._stroke_last = None
            return True
        return False

    def _paint_at(self, xy: tuple[float, float]) -> None:
        """Paint the brush swept from the previous stroke position to ``xy``."""
        start = self._stroke_last or xy
        self._stroke_last = self._last_pos = xy
        self.brush.show(*xy, self.radius, self._brush_colour())
        if self.doc.stroke_active:
            self._painting = self.samples_along(*start, *xy)
            self.doc.stroke_paint(self._painting)  # emits -> _retint, which reads _painting
            self._painting = None
        self.request_render()

    def cancel_stroke(self) -> bool:
        """Esc: drop the stroke in progress (its samples return to what they were)."""
        if self.doc is not None and self.doc.stroke_active:
            self._drag = None
            self.doc.cancel_stroke()
            self.message.emit("stroke cancelled")
            return True
        return False

    def _move_light(self, dx: float, dy: float) -> None:
        """Rotate the light about the camera's up (dx) and right (dy) axes."""
        cam = self.plotter.renderer.GetActiveCamera()
        up = np.array(cam.GetViewUp())
        fwd = np.array(cam.GetDirectionOfProjection())
        right = np.cross(fwd, up)
        light = _rotate(self.doc.light, up, dx * 0.01)
        light = _rotate(light, right, -dy * 0.01)
        axis = self.light_axis()
        self.doc.set_light(above_horizon(light, axis, MIN_ELEVATION))
        n = self.doc.light
        elevation = np.degrees(np.arcsin(np.clip(np.dot(n, axis), -1, 1)))
        self.message.emit(f"light: azimuth {np.degrees(np.arctan2(n[1], n[0])):.0f} deg, "
                          f"elevation {elevation:.0f} deg above the surface")

    def close(self) -> bool:
        self._closed = True  # no pass starts from now on
        self._pass_worker = self._full_worker = None  # one finishing now is not shown
        for worker in _running(self._split_workers + self._pass_workers):  # short jobs
            worker.wait()
        self.plotter.close()
        return super().close()


def _running(workers: list[Worker]) -> list[Worker]:
    """Those of ``workers`` not yet finished (finished ones may be deleted already)."""
    return [w for w in workers if not sip.isdeleted(w) and w.isRunning()]


def above_horizon(light: np.ndarray, axis: np.ndarray, min_elevation: float) -> np.ndarray:
    """``light`` moved onto the hemisphere around ``axis`` at least ``min_elevation`` above
    its horizon (unchanged when already there); unit length."""
    light = light / np.linalg.norm(light)
    axis = axis / np.linalg.norm(axis)
    lowest = np.sin(min_elevation)
    e = float(np.dot(light, axis))
    if e >= lowest:
        return light
    flat = light - e * axis
    if np.linalg.norm(flat) < 1e-9:  # straight below: any horizon direction will do
        flat = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    flat /= np.linalg.norm(flat)
    return flat * np.cos(min_elevation) + axis * lowest


def _rotate(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' rotation of ``v`` about unit ``axis``."""
    k = axis / np.linalg.norm(axis)
    return (v * np.cos(angle) + np.cross(k, v) * np.sin(angle)
            + k * np.dot(k, v) * (1 - np.cos(angle)))
