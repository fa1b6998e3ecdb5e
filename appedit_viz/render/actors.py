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
from appedit_viz.render.shading import overlay

# A texture shown through its units (``MaterialActor.show_units``): the fragment shader
# looks each texel's unit up in the index texture (24 bits in RGB), its colour in the
# palette and its constraint in the label texture (0: none), and blends the tint as
# ``render.shading.overlay`` does. Only the palette (one word per unit) and, on strokes,
# the labels (one byte per texel) are uploaded again; the texels are never gathered.
UNIT_FRAGMENT = """
  ivec2 tsize = textureSize(unitIndex, 0);
  ivec2 at = clamp(ivec2(tcoordVCVSOutput * vec2(tsize)), ivec2(0), tsize - 1);
  ivec3 code = ivec3(round(texelFetch(unitIndex, at, 0).rgb * 255.0));
  int unit = code.r + 256 * code.g + 65536 * code.b;
  int width = textureSize(palette, 0).x;
  vec3 rgb = round(texelFetch(palette, ivec2(unit % width, unit / width), 0).rgb * 255.0);
  int label = int(round(texelFetch(labels, at, 0).r * 255.0));
  if (label > 0) {
    vec3 tint = texelFetch(tintColours, ivec2(label - 1, 0), 0).rgb * 255.0;
    rgb = roundEven((1.0 - TINT_OPACITY) * rgb + TINT_OPACITY * tint);
  }
  gl_FragData[0] = vec4(rgb / 255.0, 1.0);
"""
TINT_OPACITY = 0.45  # the default opacity of ``render.shading.overlay``
MAX_UNIT_LABELS = 254  # constraints a unit-shown texture can tint (its labels are bytes)

# No multisampling in the 3-D views: software OpenGL fills every sample, so 4x MSAA
# makes each frame several times dearer, and it would only smooth the surface's
# outline and the brush ring (texels are drawn unfiltered, colours are our shading).
MULTI_SAMPLES = 0


class MaterialActor:
    """The material's surface in a pyvista plotter, with per-sample colours."""

    def __init__(self, plotter: pv.BasePlotter, geometry: SurfaceGeometry):
        self.plotter = plotter
        self.geometry = geometry
        self._units: _UnitTextures | None = None  # set while shown through units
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
        # per-texel colours, made on first use (``_texel_buffer``): a texture shown
        # through its units never needs them; until then the plane draws one white texel
        self._texels: np.ndarray | None = None
        texture = vtk.vtkTexture()
        texture.SetInputData(_tiny_image())
        texture.InterpolateOff()
        texture.SetColorModeToDirectScalars()
        self._plane = plane
        self._texture = pv.Texture(texture)
        actor = self.plotter.add_mesh(plane, texture=self._texture, lighting=False,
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
        mesh.point_data["rgb"] = np.zeros((g.n, 3), dtype=np.uint8)
        self._mesh = mesh
        return self.plotter.add_mesh(
            mesh, scalars="rgb", rgb=True, lighting=False, name="material", pickable=False,
            point_size=4 if g.kind == "points" else 5.0,
            render_points_as_spheres=g.kind == "points",
        )

    # -- a texture shown through its units -----------------------------------------
    @property
    def shows_units(self) -> bool:
        return self._units is not None

    def show_units(self, index_words: np.ndarray, unit_rgb: np.ndarray,
                   labels: np.ndarray | None, colours: np.ndarray) -> None:
        """Show the texture as ``unit_rgb`` (U, 3) looked up per texel through
        ``index_words`` (``TexelUnits.index_words``), tinted by ``labels`` (per texel,
        -1 none) with ``colours`` (C, 3 in [0, 1]). Replaces the per-texel colours
        until ``set_colours`` is called."""
        if self.geometry.kind != "grid":
            raise ValueError("only a texture is shown through units")
        if self._units is None or self._units.index is not index_words:
            self._drop_units()
            self._units = _UnitTextures(self.geometry.grid_shape, index_words)
            self._units.attach(self.actor)
            self._texture.SetInputData(_tiny_image())  # the per-texel one is not drawn
        self._units.set_palette(unit_rgb)
        self._units.set_labels(labels)
        self._units.set_tints(colours)

    def set_unit_colours(self, unit_rgb: np.ndarray) -> None:
        """New colours of every unit (the palette, one word per unit, is uploaded)."""
        self._units.set_palette(unit_rgb)

    def set_labels_rows(self, rows: np.ndarray, labels: np.ndarray,
                        colours: np.ndarray) -> None:
        """Constraint labels (-1 none) of some texels (a stroke's re-tint)."""
        self._units.set_labels_rows(rows, labels)
        self._units.set_tints(colours)

    def _drop_units(self) -> None:
        if self._units is not None:
            self._units.detach(self.actor)
            self._units = None
            if self._texels is not None:
                self._texture.SetInputData(self._image)

    def _texel_buffer(self) -> np.ndarray:
        """The per-texel colours the plane draws when not shown through units: RGBA,
        one 4-byte word per texel (alpha 255; the actor is forced opaque, so VTK never
        scans the alpha for translucency), made and attached on first use."""
        if self._texels is None:
            rows, cols = self.geometry.grid_shape
            self._texels = np.full((rows * cols, 4), 255, dtype=np.uint8)
            self._show(self._texels)
            if self._units is None:
                self._texture.SetInputData(self._image)
        return self._texels

    def set_colours(self, rgb: np.ndarray) -> None:
        """Per displayed sample sRGB uint8 (n, 3); updates the VTK data in place."""
        self._drop_units()
        if self.geometry.kind == "grid":
            self._texel_buffer()[:, :3] = rgb
            self.texels_modified()
        else:
            self._mesh.point_data["rgb"][:] = rgb
            self._mesh.point_data.GetArray("rgb").Modified()
            self._mesh.Modified()

    def set_colours_rows(self, rows: np.ndarray, rgb: np.ndarray) -> None:
        """Colours of some displayed samples only (a stroke's re-tint), in place."""
        if self._units is not None:
            raise ValueError("a texture shown through units takes labels, not colours")
        if self.geometry.kind == "grid":
            self._texel_buffer()[rows, :3] = rgb
            self.texels_modified()
        else:
            self._mesh.point_data["rgb"][rows] = rgb
            self._mesh.point_data.GetArray("rgb").Modified()
            self._mesh.Modified()

    def _show(self, texels: np.ndarray) -> None:
        arr = numpy_to_vtk(texels, deep=False)  # shares the buffer (kept in _texels)
        arr.SetName("rgb")
        self._image.GetPointData().SetScalars(arr)

    def texels_modified(self) -> None:
        """The texture's texels were rewritten: upload them with the next render."""
        self._image.GetPointData().GetScalars().Modified()
        self._image.Modified()

    def texel_rgb(self) -> np.ndarray:
        """The colours as shown, in displayed-sample order (for tests); through units,
        what the fragment shader draws (its rounding may differ by one level)."""
        if self._units is not None:
            return self._units.texel_rgb()
        if self.geometry.kind == "grid":
            return self._texel_buffer()[:, :3].copy()
        return np.asarray(self._mesh.point_data["rgb"]).copy()


def _tiny_image() -> vtk.vtkImageData:
    image = vtk.vtkImageData()
    image.SetDimensions(1, 1, 1)
    image.GetPointData().SetScalars(numpy_to_vtk(np.full((1, 4), 255, dtype=np.uint8)))
    return image


class _Image:
    """A uint8 vtkImageData sharing ``array`` (rows x cols texels, C channels) and the
    nearest-sampled vtkTexture drawing it."""

    def __init__(self, array: np.ndarray, cols: int, rows: int):
        self.array = array
        self.image = vtk.vtkImageData()
        self.image.SetDimensions(cols, rows, 1)
        scalars = numpy_to_vtk(array, deep=False)  # shares the buffer (kept in array)
        scalars.SetName("values")
        self.image.GetPointData().SetScalars(scalars)
        self.texture = vtk.vtkTexture()
        self.texture.SetInputData(self.image)
        self.texture.InterpolateOff()
        self.texture.MipmapOff()
        self.texture.SetColorModeToDirectScalars()

    def modified(self) -> None:
        self.image.GetPointData().GetScalars().Modified()
        self.image.Modified()


class _UnitTextures:
    """The index, palette, label and tint textures of a texture shown through units."""

    def __init__(self, grid_shape: tuple[int, int], index_words: np.ndarray):
        rows, cols = grid_shape
        self.index = index_words
        self.n_units = 0
        self._index = _Image(index_words.view(np.uint8).reshape(-1, 4), cols, rows)
        self._palette: _Image | None = None
        self._labels = _Image(np.zeros(rows * cols, dtype=np.uint8), cols, rows)
        self._tints = _Image(np.zeros((MAX_UNIT_LABELS, 4), dtype=np.uint8), MAX_UNIT_LABELS, 1)
        self._colours = np.zeros((0, 3))
        self._actor: vtk.vtkActor | None = None
        self._labels_of: np.ndarray | None = None  # the labels last set (see set_labels)
        self._labels_set = False

    def attach(self, actor: vtk.vtkActor) -> None:
        prop = actor.GetProperty()
        for name, image in self._named():
            prop.SetTexture(name, image.texture)
        self._actor = actor
        code = UNIT_FRAGMENT.replace("TINT_OPACITY", f"{TINT_OPACITY!r}")
        actor.GetShaderProperty().AddFragmentShaderReplacement(
            "//VTK::TCoord::Impl", True, code, False)

    def detach(self, actor: vtk.vtkActor) -> None:
        self._actor = None
        prop = actor.GetProperty()
        for name, _image in self._named():
            prop.RemoveTexture(name)
        actor.GetShaderProperty().ClearAllFragmentShaderReplacements()

    def _named(self):
        return (("unitIndex", self._index), ("palette", self._palette_for(self.n_units)),
                ("labels", self._labels), ("tintColours", self._tints))

    def _palette_for(self, n_units: int) -> _Image:
        """A square palette of at least ``n_units`` words (rows of it: the fetch's y)."""
        if self._palette is None or self._palette.array.shape[0] < n_units:
            width = max(int(np.ceil(np.sqrt(max(n_units, 1)))), 1)
            self._palette = _Image(np.full((width * width, 4), 255, dtype=np.uint8),
                                   width, width)
            if self._actor is not None:  # a larger one replaces it
                self._actor.GetProperty().RemoveTexture("palette")
                self._actor.GetProperty().SetTexture("palette", self._palette.texture)
        return self._palette

    def set_palette(self, unit_rgb: np.ndarray) -> None:
        self.n_units = len(unit_rgb)
        image = self._palette_for(self.n_units)
        image.array[:self.n_units, :3] = unit_rgb
        image.modified()

    def set_labels(self, labels: np.ndarray | None) -> None:
        """Every texel's label (None: none painted); the same array as last time is taken
        as unchanged (its changes came through ``set_labels_rows``): nothing is copied
        or uploaded again."""
        if labels is self._labels_of and self._labels_set:
            return
        if labels is None:
            self._labels.array[:] = 0
        else:
            np.add(labels, 1, out=self._labels.array, casting="unsafe")
        self._labels_of, self._labels_set = labels, True
        self._labels.modified()

    def set_labels_rows(self, rows: np.ndarray, labels: np.ndarray) -> None:
        self._labels.array[rows] = labels + 1
        self._labels.modified()

    def set_tints(self, colours: np.ndarray) -> None:
        colours = np.asarray(colours, dtype=np.float64).reshape(-1, 3)
        if len(colours) > MAX_UNIT_LABELS:
            raise ValueError(f"at most {MAX_UNIT_LABELS} constraints tint a texture")
        if np.array_equal(colours, self._colours):
            return
        self._colours = colours
        self._tints.array[:len(colours), :3] = np.rint(colours * 255)
        self._tints.modified()

    def texel_rgb(self) -> np.ndarray:
        """What the shader draws, on the CPU: the palette gathered, the tint blended."""
        unit_of = self.index.astype(np.int64) & 0xFFFFFF
        labels = self._labels.array.astype(np.int64) - 1
        return overlay(self._palette.array[:self.n_units, :3][unit_of], labels, self._colours)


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
