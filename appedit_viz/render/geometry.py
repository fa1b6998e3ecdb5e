"""Where the displayed samples sit in the 3-D scene, per kind of dataset.

Texture-like data (``grid_shape``) becomes a plane of texels, image
convention (row 0 at the top); mesh data (``faces``) keeps its positions with
area-weighted vertex normals; anything else is a point cloud, facing along
``extras["surface_normals"]`` where the reader knows the surface (texels
placed on a mesh), else +z.
"""

from __future__ import annotations

import weakref

import numpy as np

from appedit_viz.core.dataset import MaterialDataset


class SurfaceGeometry:
    """What a view draws: ``kind`` "grid", "mesh" or "points"; ``samples`` are the
    dataset indices of the displayed samples, ``points`` / ``normals`` (n, 3) their
    world positions and normals. A grid's are computed on first use only: a texture
    is drawn as one textured quad and picked analytically, so a view of millions of
    texels never needs them (its brush and shading work from the grid shape)."""

    def __init__(self, kind: str, samples: np.ndarray, points: np.ndarray | None = None,
                 normals: np.ndarray | None = None, grid_shape: tuple[int, int] | None = None,
                 faces: np.ndarray | None = None, extent: tuple[float, float] = (1.0, 1.0)):
        self.kind = kind
        self.samples = samples
        self._points = points
        self._normals = normals
        self.grid_shape = grid_shape
        self.faces = faces  # into the displayed samples
        self.extent = extent  # plane width, height (grid)

    @property
    def n(self) -> int:
        return len(self.samples)

    @property
    def points(self) -> np.ndarray:
        if self._points is None:
            self._points = grid_points(self.grid_shape, self.extent)
        return self._points

    @property
    def normals(self) -> np.ndarray:
        if self._normals is None:
            self._normals = np.tile([0.0, 0.0, 1.0], (self.n, 1))
        return self._normals


def geometry_for(dataset: MaterialDataset, frame: int = 0) -> SurfaceGeometry:
    """The surface of ``dataset``'s frame ``frame``: one object for the frame last asked
    for, shared by the views (they only read it), so a 16.7 M-texel texture's samples
    and texel centres are made once, not once per view."""
    last = _LAST_FRAME.get(dataset)
    if last is None or last[0] != frame:
        last = _LAST_FRAME[dataset] = (frame, _geometry(dataset, frame))
    return last[1]


_LAST_FRAME: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _geometry(dataset: MaterialDataset, frame: int) -> SurfaceGeometry:
    samples = dataset.frame_samples(frame)
    if dataset.grid_shape is not None:
        return _grid(dataset.grid_shape, samples)
    if dataset.faces is not None and len(dataset.faces):
        return _mesh(dataset.positions, dataset.faces, samples)
    pts = dataset.positions[samples]
    normals = dataset.extras.get("surface_normals")
    if normals is None or np.shape(normals) != (dataset.n_samples, 3):
        return SurfaceGeometry("points", samples, pts, np.tile([0.0, 0.0, 1.0], (len(pts), 1)))
    return SurfaceGeometry("points", samples, pts, np.asarray(normals, float)[samples])


def _grid(shape: tuple[int, int], samples: np.ndarray) -> SurfaceGeometry:
    rows, cols = shape
    side = max(rows, cols)
    return SurfaceGeometry("grid", samples, grid_shape=shape, extent=(cols / side, rows / side))


def grid_points(shape: tuple[int, int], extent: tuple[float, float]) -> np.ndarray:
    """(rows * cols, 3) texel centres on the plane z = 0, row 0 at the top."""
    rows, cols = shape
    w, h = extent
    r, c = np.divmod(np.arange(rows * cols), cols)
    return np.column_stack([(c + 0.5) / cols * w, h - (r + 0.5) / rows * h,
                            np.zeros(rows * cols)])


def _mesh(positions: np.ndarray, faces: np.ndarray, samples: np.ndarray) -> SurfaceGeometry:
    """Faces are kept only where all three corners are displayed."""
    pos = np.full(len(positions), -1, dtype=np.int64)
    pos[samples] = np.arange(len(samples))
    f = pos[faces]
    f = f[(f >= 0).all(axis=1)]
    pts = positions[samples]
    return SurfaceGeometry("mesh", samples, pts, vertex_normals(pts, f), faces=f)


def vertex_normals(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    a, b, c = (points[faces[:, k]] for k in range(3))
    fn = np.cross(b - a, c - a)  # length = 2 * area: area weighting for free
    out = np.zeros_like(points)
    for k in range(3):
        np.add.at(out, faces[:, k], fn)
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    out = np.where(norm > 0, out / np.maximum(norm, 1e-300), [0.0, 0.0, 1.0])
    return out


Y_UP = np.array([0.0, 1.0, 0.0])


def up_axis(dataset: MaterialDataset) -> np.ndarray:
    """The model's up direction: an ``up_axis`` extra (3 values) if the file gives one,
    else +Y, the convention of OBJ and glTF (and of the built-in mesh demos)."""
    up = np.asarray(dataset.extras.get("up_axis", Y_UP), dtype=np.float64).ravel()
    n = np.linalg.norm(up) if up.shape == (3,) else 0.0
    return up / n if n > 0 and np.isfinite(n) else Y_UP.copy()


def default_view(up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(direction from the focal point to the camera, view up) of the opening view.

    A three-quarter view from the front (+Z for Y-up, the OBJ/glTF facing
    direction), a little from above, with ``up`` pointing up on screen.
    """
    up = up / np.linalg.norm(up)
    helper = np.array([0.0, 0.0, 1.0]) if abs(up[2]) < 0.9 else np.array([0.0, -1.0, 0.0])
    front = helper - up * np.dot(helper, up)
    front /= np.linalg.norm(front)
    right = np.cross(up, front)
    direction = 0.6 * front + right + 0.4 * up
    return direction / np.linalg.norm(direction), up
