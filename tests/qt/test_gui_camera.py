"""The model opens upright and framed, and R returns there."""

from __future__ import annotations

import numpy as np
import pytest

from appedit_viz.model.session import open_source
from appedit_viz.render.picking import project

pytestmark = pytest.mark.gui


def _screen_up_angle(view, world_up: np.ndarray) -> float:
    """Degrees between the model's up axis as drawn on screen and the screen's up."""
    ren = view.plotter.renderer
    m = ren.GetActiveCamera().GetCompositeProjectionTransformMatrix(
        ren.GetTiledAspectRatio(), -1, 1)
    mat = np.array([[m.GetElement(i, j) for j in range(4)] for i in range(4)])
    pts = view.geometry.points
    centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    step = 0.1 * np.linalg.norm(np.ptp(pts, axis=0))
    a, b = project(np.array([centre, centre + step * world_up]), mat, tuple(ren.GetSize()))
    d = (b - a)[:2]
    return float(np.degrees(np.arccos(d[1] / np.linalg.norm(d))))  # display y points up


def _framed(view) -> bool:
    disp = view._projection()
    w, h = view.plotter.renderer.GetSize()
    inside = (disp[:, 0] >= 0) & (disp[:, 0] < w) & (disp[:, 1] >= 0) & (disp[:, 1] < h)
    spread = np.ptp(disp[:, :2], axis=0)
    return bool(inside.all() and spread.max() > 0.3 * min(w, h))


def test_spot_opens_upright_and_reset_returns_there(qtbot, window, shared_data):
    spot = shared_data / "spot" / "spot.obj"
    if not spot.exists():
        pytest.skip("spot.obj is not in ../shared/data")
    window.set_document(open_source(str(spot)))
    qtbot.waitUntil(window.idle, timeout=60000)
    view = window.view
    y_up = np.array([0.0, 1.0, 0.0])  # OBJ convention
    assert _screen_up_angle(view, y_up) < 30
    assert _framed(view)
    home = view.camera_state()
    cam = view.plotter.camera  # turned and upside down, as after a tumble
    cam.Azimuth(70)
    cam.Roll(180)
    view.camera_moved()
    assert _screen_up_angle(view, y_up) > 60
    window.reset_camera_action.trigger()
    assert _screen_up_angle(view, y_up) < 30
    assert np.allclose(_direction(view.camera_state()), _direction(home), atol=1e-6)
    assert _framed(view)
    assert np.allclose(view.camera_state()["view_up"], home["view_up"], atol=1e-6)


def _direction(state: dict) -> np.ndarray:
    d = np.subtract(state["position"], state["focal_point"])
    return d / np.linalg.norm(d)
