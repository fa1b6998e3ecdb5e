"""Highlights drawn into a pyvista view: the selection, the probe and its neighbours.

One small point-cloud actor per kind, placed at the displayed samples'
positions slightly in front of the surface, so the same linked highlight
shows in the model view and the influence view without touching their
material actors.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pyvista as pv

from appedit_viz.render.geometry import SurfaceGeometry

STYLES = {  # kind -> (colour, point size); white: no colour map or constraint uses it
    "selection": ((1.0, 1.0, 1.0), 5.0),
    "neighbours": ((0.1, 0.95, 0.95), 7.0),
    "probe": ((1.0, 0.1, 1.0), 11.0),
}


class SampleOverlay:
    """Points over a view for a set of dataset samples, per kind."""

    def __init__(self, plotter, geometry: Callable[[], SurfaceGeometry | None], name: str):
        self.plotter = plotter
        self.geometry = geometry
        self.name = name
        self.actors: dict[str, object] = {}
        self.shown: dict[str, np.ndarray] = {}

    def show(self, kind: str, samples: np.ndarray) -> int:
        """Highlight ``samples`` (dataset indices) that the view displays; returns how many."""
        g = self.geometry()
        self.hide(kind)
        if g is None or not len(samples):
            return 0
        pos = np.full(int(max(g.samples.max(), np.max(samples))) + 1, -1, dtype=np.int64)
        pos[g.samples] = np.arange(g.n)
        local = pos[np.asarray(samples, dtype=np.int64)]
        local = local[local >= 0]
        if not local.size:
            return 0
        offset = 2e-3 * _size(g.points)
        pts = g.points[local] + g.normals[local] * offset
        colour, size = STYLES[kind]
        self.actors[kind] = self.plotter.add_mesh(
            pv.PolyData(pts), color=colour, point_size=size, lighting=False,
            render_points_as_spheres=False, name=f"{self.name}-{kind}", pickable=False,
            reset_camera=False,
        )
        self.shown[kind] = local
        return int(local.size)

    def hide(self, kind: str) -> None:
        actor = self.actors.pop(kind, None)
        self.shown.pop(kind, None)
        if actor is not None:
            self.plotter.remove_actor(actor, render=False)

    def clear(self) -> None:
        for kind in list(self.actors):
            self.hide(kind)


def _size(points: np.ndarray) -> float:
    return float(np.linalg.norm(points.max(axis=0) - points.min(axis=0))) or 1.0


def highlight_all(overlay: SampleOverlay, selection: np.ndarray, neighbours: np.ndarray,
                  probe: int | None) -> None:
    overlay.show("selection", np.flatnonzero(selection))
    overlay.show("neighbours", neighbours)
    overlay.show("probe", np.array([] if probe is None else [probe], dtype=np.int64))
