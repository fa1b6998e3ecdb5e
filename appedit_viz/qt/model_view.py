"""The relit model view: a pyvistaqt QtInteractor showing the document, with the brush.

Mouse (on the interactor widget, handled before VTK sees it):
  left drag paint into the active constraint, right drag (or E mode) erase,
  Shift + left drag move the light, Alt + left drag / middle drag rotate / pan
  the camera, wheel zoom, Ctrl + wheel brush size. Esc cancels the stroke.
The view listens to the document only; it redraws on document events.
"""

from __future__ import annotations

import time

import numpy as np
import vtk
from PyQt6.QtCore import QEvent, QObject, Qt, pyqtSignal
from PyQt6.QtWidgets import QVBoxLayout, QWidget
from pyvistaqt import QtInteractor
from vtkmodules.util.numpy_support import vtk_to_numpy

from appedit_viz.model.document import Document, ParamsChange, union_indices
from appedit_viz.render.actors import BrushCursor, MaterialActor
from appedit_viz.render.geometry import SurfaceGeometry, geometry_for
from appedit_viz.render.picking import brush_pick, front_facing, project
from appedit_viz.render.shading import Shader, overlay

MIN_RADIUS, MAX_RADIUS = 2.0, 300.0


class ModelView(QWidget):
    """Centre widget: renders the document and turns mouse drags into strokes."""

    rendered = pyqtSignal(float)  # seconds the last re-colour took
    message = pyqtSignal(str)

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self.setObjectName("modelView")
        self.plotter = QtInteractor(self)
        self.plotter.set_background("#30343a")
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.plotter.interactor)
        self.doc: Document | None = None
        self.geometry: SurfaceGeometry | None = None
        self.actor: MaterialActor | None = None
        self.shader: Shader | None = None
        self.brush = BrushCursor(self.plotter.renderer)
        self.radius = 12.0
        self.erase_mode = False
        self.navigate_mode = False
        self._drag: str | None = None  # "paint", "erase", "light"
        self._last_pos = (0.0, 0.0)
        self._proj_key = None
        self._display: np.ndarray | None = None
        self._zbuffer: np.ndarray | None = None
        self.last_shade_seconds = 0.0
        self.plotter.interactor.installEventFilter(self)
        self.plotter.iren.add_observer("EndInteractionEvent", self.camera_moved)

    # -- document ---------------------------------------------------------------------
    def set_document(self, doc: Document) -> None:
        self.doc = doc
        self._build_scene()
        if self.geometry.kind == "grid":
            self.plotter.view_xy()
        else:
            self.plotter.reset_camera()
        doc.events.params.connect(self._collect)
        for sig in (doc.events.samples, doc.events.edits, doc.events.influence,
                    doc.events.display, doc.events.constraints):
            sig.connect(self._on_change)
        doc.events.light.connect(self._on_light)
        self._update_eye()
        self.refresh()

    def _build_scene(self) -> None:
        """Actor and shader for the document's current frame (the camera is kept)."""
        doc = self.doc
        if self.actor is not None:
            self.plotter.remove_actor(self.actor.actor)
        self._frame = doc.frame
        self.geometry = geometry_for(doc.dataset, doc.frame)
        n = doc.n_samples
        self._identity = np.array_equal(self.geometry.samples, np.arange(n))
        self._display_index = np.full(n, -1, dtype=np.int64)
        self._display_index[self.geometry.samples] = np.arange(self.geometry.n)
        # where the displayed parameters may have changed since the shader last saw them
        # (the document's params events); None = anywhere, for a fresh shader
        self._changed_rows: np.ndarray | None = None
        self._changed_columns: np.ndarray | None = None
        self._proj_key = None
        self.actor = MaterialActor(self.plotter, self.geometry)
        self.shader = Shader(doc.model, self.geometry.points, self.geometry.normals,
                             doc.light_intensity)
        self.shader.set_light(doc.light)
        self._update_eye()

    def _collect(self, change: ParamsChange) -> None:
        if self._changed_rows is not None:
            self._changed_rows = union_indices(self._changed_rows, change.rows,
                                               self.doc.n_samples)
            self._changed_columns = np.union1d(self._changed_columns, change.columns)

    def _on_change(self, *_args) -> None:
        self.refresh()

    def _on_light(self) -> None:
        self.shader.set_light(self.doc.light)
        self.refresh()

    def refresh(self) -> None:
        """Re-colour from the document (only changed samples are re-shaded) and render."""
        if self.doc is None:
            return
        if self.doc.frame != self._frame:  # time-varying data: show the current frame
            self._build_scene()
        t0 = time.perf_counter()
        doc, g = self.doc, self.geometry
        if doc.model.interactive:
            params = doc.displayed_params()
            candidates, columns = self._changed_rows, self._changed_columns
            if candidates is not None:
                candidates = self._display_index[candidates]
                candidates = candidates[candidates >= 0]
            self._changed_rows = self._changed_columns = np.empty(0, dtype=np.int64)
            rgb = self.shader.colours(params if self._identity else params[g.samples],
                                      candidates, columns)
        else:  # the model cannot shade: flat grey, strokes still drawn and editable
            rgb = np.full((g.n, 3), 150, dtype=np.uint8)
        if not doc.show_original:
            labels = doc.labels()
            colours = np.array([c.colour for c in doc.constraints]).reshape(-1, 3)
            rgb = overlay(rgb, labels if self._identity else labels[g.samples], colours)
        self.actor.set_colours(rgb)
        self.last_shade_seconds = time.perf_counter() - t0
        self.plotter.render()
        self.rendered.emit(self.last_shade_seconds)

    # -- camera ------------------------------------------------------------------------
    def camera_moved(self, *_args) -> None:
        """Re-shade for the camera's new eye (VTK reports only interactive moves, so
        whoever moves the camera in code calls this)."""
        self._update_eye()
        self.refresh()

    def _update_eye(self) -> None:
        cam = self.plotter.renderer.GetActiveCamera()
        if self.shader is None:
            return
        if cam.GetParallelProjection():
            # an eye far along the view direction: the orthographic view direction
            c = np.array(cam.GetFocalPoint())
            d = np.array(cam.GetPosition()) - c
            self.shader.set_eye(c + d / np.linalg.norm(d) * 1e3 * max(1.0, self._scene_size()))
        else:
            self.shader.set_eye(np.array(cam.GetPosition()))

    def _scene_size(self) -> float:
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
        if self.geometry is not None and self.geometry.kind == "grid":
            self.plotter.view_xy()
        else:
            self.plotter.reset_camera()
        self.camera_moved()

    # -- brush -------------------------------------------------------------------------
    def set_radius(self, radius: float) -> None:
        self.radius = float(min(max(radius, MIN_RADIUS), MAX_RADIUS))
        self.brush.show(*self._last_pos, self.radius, self._brush_colour())
        self.plotter.render()
        self.message.emit(f"brush radius {self.radius:.0f} px")

    def set_erase_mode(self, on: bool) -> None:
        self.erase_mode = bool(on)
        self.brush.show(*self._last_pos, self.radius, self._brush_colour())
        self.plotter.render()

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
        return self._display

    def _capture_depth(self) -> None:
        """Z-buffer for occlusion (meshes only; a plane cannot hide itself)."""
        self._zbuffer = None
        if self.geometry.kind == "grid":
            return
        self.brush.hide()
        self.plotter.render()
        win = self.plotter.render_window
        w, h = win.GetSize()
        arr = vtk.vtkFloatArray()
        win.GetZbufferData(0, 0, w - 1, h - 1, arr)
        self._zbuffer = vtk_to_numpy(arr).reshape(h, w)

    def samples_under_brush(self, x: float, y: float) -> np.ndarray:
        """Dataset indices of the visible samples within the brush radius of (x, y)."""
        display = self._projection()
        idx = brush_pick(display, (x, y), self.radius, self._facing, self._zbuffer,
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
            self.plotter.render()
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
            self.plotter.render()
        return False

    def _release(self, ev) -> bool:
        drag, self._drag = self._drag, None
        if drag == "light":
            return True
        if drag in ("paint", "erase"):
            if self.doc.stroke_active:
                self.doc.end_stroke()
            return True
        return False

    def _paint_at(self, xy: tuple[float, float]) -> None:
        self._last_pos = xy
        self.brush.show(*xy, self.radius, self._brush_colour())
        if self.doc.stroke_active:
            self.doc.stroke_paint(self.samples_under_brush(*xy))  # emits -> refresh
        self.plotter.render()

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
        self.doc.set_light(light)
        n = self.doc.light
        self.message.emit(f"light: azimuth {np.degrees(np.arctan2(n[1], n[0])):.0f} deg, "
                          f"elevation {np.degrees(np.arcsin(np.clip(n[2], -1, 1))):.0f} deg")

    def close(self) -> bool:
        self.plotter.close()
        return super().close()


def _rotate(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' rotation of ``v`` about unit ``axis``."""
    k = axis / np.linalg.norm(axis)
    return (v * np.cos(angle) + np.cross(k, v) * np.sin(angle)
            + k * np.dot(k, v) * (1 - np.cos(angle)))
