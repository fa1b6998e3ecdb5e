"""VTK/pyvista actors for the model view: a textured plane, a coloured mesh or points.

Colours come from ``render.shading``; the actors only show them, unlit (the
shading is ours, VTK's lighting is off), and update in place on change.
"""

from __future__ import annotations

import numpy as np
import pyvista as pv
import vtk
from vtkmodules.util.numpy_support import numpy_to_vtk

from appedit_viz.render.geometry import SurfaceGeometry

# No multisampling in the 3-D views: software OpenGL fills every sample, so 4x MSAA
# makes each frame several times dearer, and it would only smooth the surface's
# outline and the brush ring (texels are drawn unfiltered, colours are our shading).
MULTI_SAMPLES = 0


class MaterialActor:
    """The material's surface in a pyvista plotter, with per-sample colours."""

    def __init__(self, plotter: pv.BasePlotter, geometry: SurfaceGeometry):
        self.plotter = plotter
        self.geometry = geometry
        self._rgb = np.zeros((geometry.n, 3), dtype=np.uint8)
        if geometry.kind == "grid":
            self.actor = self._add_plane()
        else:
            self.actor = self._add_mesh()

    def _add_plane(self) -> vtk.vtkActor:
        rows, cols = self.geometry.grid_shape
        w, h = self.geometry.extent
        plane = pv.PolyData(np.array([[0, 0, 0], [w, 0, 0], [w, h, 0], [0, h, 0]], float),
                            faces=np.array([4, 0, 1, 2, 3]))
        # v runs downwards, so texture row 0 is the image's top row: texels are stored in
        # displayed-sample order and a gather writes them in place, with no flip
        plane.active_texture_coordinates = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], float)
        self._image = vtk.vtkImageData()
        self._image.SetDimensions(cols, rows, 1)
        # RGBA: one 4-byte word per texel, the unit a gather writes (alpha is 255; the
        # actor is forced opaque, so VTK never scans the alpha for translucency)
        self._texels = np.full((rows * cols, 4), 255, dtype=np.uint8)
        self._spare: np.ndarray | None = None  # the other buffer, written off screen
        self._show(self._texels)
        texture = vtk.vtkTexture()
        texture.SetInputData(self._image)
        texture.InterpolateOff()
        texture.SetColorModeToDirectScalars()
        self._plane = plane
        shown = pv.Texture(texture)
        # pyvista's texture holds its own image (sharing the scalars): the one to swap in
        self._image = shown.GetInput()
        actor = self.plotter.add_mesh(plane, texture=shown, lighting=False,
                                      name="material", pickable=False)
        actor.ForceOpaqueOn()
        return actor

    def _add_mesh(self) -> vtk.vtkActor:
        g = self.geometry
        if g.kind == "mesh":
            faces = np.column_stack([np.full(len(g.faces), 3), g.faces]).ravel()
            mesh = pv.PolyData(g.points, faces=faces)
        else:
            mesh = pv.PolyData(g.points)
        mesh.point_data["rgb"] = self._rgb
        self._mesh = mesh
        return self.plotter.add_mesh(
            mesh, scalars="rgb", rgb=True, lighting=False, name="material", pickable=False,
            point_size=4 if g.kind == "points" else 5.0,
            render_points_as_spheres=g.kind == "points",
        )

    def set_colours(self, rgb: np.ndarray) -> None:
        """Per displayed sample sRGB uint8 (n, 3); updates the VTK data in place."""
        if self.geometry.kind == "grid":
            self._texels[:, :3] = rgb
            self.texels_modified()
        else:
            self._mesh.point_data["rgb"][:] = rgb
            self._mesh.point_data.GetArray("rgb").Modified()
            self._mesh.Modified()

    def set_colours_rows(self, rows: np.ndarray, rgb: np.ndarray) -> None:
        """Colours of some displayed samples only (a stroke's re-tint), in place."""
        if self.geometry.kind == "grid":
            self._texels[rows, :3] = rgb
            self.texels_modified()
        else:
            self._mesh.point_data["rgb"][rows] = rgb
            self._mesh.point_data.GetArray("rgb").Modified()
            self._mesh.Modified()

    def _show(self, texels: np.ndarray) -> None:
        arr = numpy_to_vtk(texels, deep=False)  # shares the buffer (kept in _texels)
        arr.SetName("rgb")
        self._image.GetPointData().SetScalars(arr)

    def spare_words(self) -> np.ndarray:
        """A texture's second buffer of (n,) RGBA words, not shown: a worker may fill it
        while the shown one is drawn and re-tinted, then ``show_words`` swaps them."""
        if self._spare is None:  # every word is written before it is shown: left unset
            self._spare = np.empty_like(self._texels)
        return self._spare.view(np.uint32).ravel()

    def show_words(self, words: np.ndarray) -> None:
        """Show the spare buffer ``words`` (from ``spare_words``, every texel written);
        the shown one becomes the spare. Upload follows with the next render."""
        if self._spare is None or not np.may_share_memory(words, self._spare):
            raise ValueError("show_words takes the buffer spare_words gave")
        self._spare, self._texels = self._texels, self._spare
        self._show(self._texels)
        self.texels_modified()

    @property
    def texel_words(self) -> np.ndarray:
        """A texture's (n,) uint32 RGBA words in displayed-sample order, written in place
        by ``gather_words`` (call ``texels_modified`` after writing them)."""
        return self._texels.view(np.uint32).ravel()

    def texels_modified(self) -> None:
        """The texture's texels were rewritten: upload them with the next render."""
        self._image.GetPointData().GetScalars().Modified()
        self._image.Modified()

    def texel_rgb(self) -> np.ndarray:
        """The colours as shown, in displayed-sample order (for tests)."""
        if self.geometry.kind == "grid":
            return self._texels[:, :3].copy()
        return np.asarray(self._mesh.point_data["rgb"]).copy()


class BrushCursor:
    """The brush radius drawn as a 2-D circle over the view."""

    def __init__(self, renderer: vtk.vtkRenderer):
        self.source = vtk.vtkRegularPolygonSource()
        self.source.SetNumberOfSides(48)
        self.source.GeneratePolygonOff()
        mapper = vtk.vtkPolyDataMapper2D()
        mapper.SetInputConnection(self.source.GetOutputPort())
        self.actor = vtk.vtkActor2D()
        self.actor.SetMapper(mapper)
        self.actor.GetProperty().SetLineWidth(1.5)
        self.actor.GetProperty().SetColor(1.0, 1.0, 1.0)
        self.actor.VisibilityOff()
        renderer.AddViewProp(self.actor)

    def show(self, x: float, y: float, radius: float, colour=(1.0, 1.0, 1.0)) -> None:
        self.source.SetCenter(x, y, 0.0)
        self.source.SetRadius(radius)
        self.actor.GetProperty().SetColor(*colour)
        self.actor.VisibilityOn()

    def hide(self) -> None:
        self.actor.VisibilityOff()


class LightGizmo:
    """Where the light comes from: a disc (the lit hemisphere, seen from the viewer) in a
    corner of the view with a dot at the light direction's screen projection."""

    def __init__(self, renderer: vtk.vtkRenderer, radius: float = 34.0):
        self.radius = radius
        self.centre = (radius + 14.0, radius + 14.0)
        self.disc = vtk.vtkRegularPolygonSource()
        self.disc.SetNumberOfSides(48)
        self.disc.GeneratePolygonOff()
        self.disc.SetRadius(radius)
        self.disc.SetCenter(*self.centre, 0.0)
        self.dot = vtk.vtkRegularPolygonSource()
        self.dot.SetNumberOfSides(16)
        self.dot.SetRadius(5.0)
        self.line = vtk.vtkLineSource()
        self.actors = []
        for source, colour, width in ((self.disc, (0.75, 0.75, 0.75), 1.0),
                                      (self.line, (1.0, 0.85, 0.3), 1.5),
                                      (self.dot, (1.0, 0.85, 0.3), 1.0)):
            mapper = vtk.vtkPolyDataMapper2D()
            mapper.SetInputConnection(source.GetOutputPort())
            actor = vtk.vtkActor2D()
            actor.SetMapper(mapper)
            actor.GetProperty().SetColor(*colour)
            actor.GetProperty().SetLineWidth(width)
            renderer.AddViewProp(actor)
            self.actors.append(actor)

    def update(self, light: np.ndarray, right: np.ndarray, up: np.ndarray) -> tuple[float, float]:
        """Place the dot for unit ``light`` given the camera's screen axes; returns it."""
        x = self.centre[0] + self.radius * float(np.dot(light, right))
        y = self.centre[1] + self.radius * float(np.dot(light, up))
        self.dot.SetCenter(x, y, 0.0)
        self.line.SetPoint1(*self.centre, 0.0)
        self.line.SetPoint2(x, y, 0.0)
        return x, y
