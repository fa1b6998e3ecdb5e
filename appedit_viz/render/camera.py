"""The opening camera of a view: a texture face-on, a mesh upright and framed."""

from __future__ import annotations

import numpy as np

from appedit_viz.render.geometry import SurfaceGeometry, default_view


def home_camera(plotter, geometry: SurfaceGeometry | None, up: np.ndarray) -> None:
    """Grid data seen face-on; a mesh from the front with ``up`` up on screen, framed."""
    if geometry is None:
        return
    if geometry.kind == "grid":
        plotter.view_xy()
        return
    direction, up = default_view(up)
    pts = geometry.points
    centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    size = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0))) or 1.0
    cam = plotter.renderer.GetActiveCamera()
    cam.SetFocalPoint(*centre)
    cam.SetPosition(*(centre + direction * size * 2.0))
    cam.SetViewUp(*up)
    cam.OrthogonalizeViewUp()
    plotter.reset_camera()
