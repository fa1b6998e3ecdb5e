"""Painting on a mesh picks only the visible side (z-buffer + facing test)."""

from __future__ import annotations

import numpy as np
import pytest
from guihelpers import grab, stroke, view_part

from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.model.document import Document
from appedit_viz.plugins import brdf_model

pytestmark = pytest.mark.gui


def sphere_dataset() -> MaterialDataset:
    import pyvista as pv

    s = pv.Sphere(radius=1.0, theta_resolution=40, phi_resolution=40)
    pts = np.asarray(s.points, dtype=float)
    faces = np.asarray(s.faces).reshape(-1, 4)[:, 1:]
    model = brdf_model("ward")
    params = np.tile(model.defaults, (len(pts), 1))
    params[pts[:, 0] > 0, :3] = [0.6, 0.1, 0.1]  # two materials, split at x = 0
    return MaterialDataset("ward", model.param_names, params, pts, faces=faces)


def test_brush_on_a_sphere_paints_only_the_front(qtbot, window):
    ds = sphere_dataset()
    window.set_document(Document(ds, brdf_model("ward")))
    qtbot.waitUntil(window.idle, timeout=60000)
    view = window.view
    view.plotter.view_xy()  # camera on +z looking down -z
    view.reset_camera()
    view.plotter.view_xy()
    view.camera_moved()
    img = view_part(window, grab(window))
    assert img.std() > 10  # the sphere is drawn, not just picked
    view.set_radius(60)
    centre = view.display_positions()[np.argmax(ds.positions[:, 2])]  # front pole
    stroke(qtbot, window, [centre])
    painted = window.doc.constraints[0].samples
    assert len(painted) > 10
    expected = np.linalg.norm(view.display_positions() - centre, axis=1) <= view.radius
    expected &= ds.positions[:, 2] > 0
    assert len(painted) >= 0.9 * expected.sum()  # the depth test keeps the visible ones
    assert ds.positions[painted, 2].min() > 0.3  # none from the hidden back half


def test_time_varying_grid_shows_and_paints_the_current_frame(qtbot, window):
    model = brdf_model("ward")
    side, frames = 16, 2
    n = side * side
    params = np.tile(model.defaults, (n * frames, 1))
    params[n:, :3] = 0.1  # frame 1 is darker
    u = np.tile((np.arange(n) % side + 0.5) / side, frames)
    v = np.tile((np.arange(n) // side + 0.5) / side, frames)
    ds = MaterialDataset("ward", model.param_names, params,
                         np.column_stack([u, v, np.zeros(n * frames)]),
                         frame=np.repeat(np.arange(frames), n),
                         frame_times=np.array([0.0, 1.0]), grid_shape=(side, side))
    window.set_document(Document(ds, brdf_model("ward")))
    qtbot.waitUntil(window.idle, timeout=60000)
    view = window.view
    first = view.actor.texel_rgb().astype(int)
    window.doc.set_frame(1)
    np.testing.assert_array_equal(view.geometry.samples, np.arange(n, 2 * n))
    second = view.actor.texel_rgb().astype(int)
    assert (first - second).mean() > 20
    centre = view.display_positions().mean(axis=0)
    stroke(qtbot, window, [centre])
    painted = window.doc.constraints[0].samples
    assert len(painted) > 0 and painted.min() >= n
