"""A material of one appearance (an untextured asset) in the window, and a graph that
fails: the window says so and settles instead of waiting for a graph that never comes."""

import numpy as np
import pytest

from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.errors import InputError
from appedit_viz.core.interchange import write_npz
from tests.qt.guihelpers import bound_window, close_window, paint

pytestmark = pytest.mark.gui

WARD = ("kd_r", "kd_g", "kd_b", "ks_r", "ks_g", "ks_b", "alpha")


@pytest.fixture
def one_appearance(tmp_path):
    """A 20 x 20 grid mesh whose every vertex holds the same Ward parameters."""
    side = 20
    y, x = np.mgrid[0:side, 0:side].astype(np.float64) / (side - 1)
    positions = np.stack([x.ravel(), y.ravel(), np.zeros(side * side)], axis=1)
    quads = np.arange(side * side).reshape(side, side)[:-1, :-1].ravel()
    faces = np.concatenate([np.stack([quads, quads + 1, quads + side], axis=1),
                            np.stack([quads + 1, quads + side + 1, quads + side], axis=1)])
    params = np.tile([0.5, 0.4, 0.3, 0.04, 0.04, 0.04, 0.2], (side * side, 1))
    path = tmp_path / "plain.npz"
    write_npz(path, MaterialDataset("ward", WARD, params, positions, faces=faces))
    return path


def test_a_stroke_on_one_appearance_edits_all_of_it(qtbot, tmp_path, one_appearance):
    win = bound_window(qtbot, tmp_path, one_appearance)
    try:
        assert win.doc.propagator.graph().n_samples == 1  # one node
        paint(win.doc, np.arange(5))
        qtbot.waitUntil(lambda: win.controller.solve_count >= 1 and win.idle(), timeout=30000)
        influence = win.doc.influence_matrix()
        assert influence.shape == (1, 400) and np.allclose(influence, 1.0, atol=1e-6)
    finally:
        close_window(win)


def test_a_failed_graph_is_shown_and_the_window_settles(qtbot, tmp_path, one_appearance,
                                                         monkeypatch):
    from appedit_viz.core.propagation import Propagator

    def fail(self, progress=None):
        raise InputError("no room for the graph")

    monkeypatch.setattr(Propagator, "prepare", fail)
    win = bound_window(qtbot, tmp_path, one_appearance)  # returns once idle()
    try:
        assert not win.controller.ready
        assert win.controller.graph_failure == "graph failed: InputError: no room for the graph"
        assert "graph failed: InputError: no room" in win._status_text
    finally:
        close_window(win)


def test_one_materials_unused_files_and_warnings_are_shown(qtbot, tmp_path):
    from PIL import Image

    folder = tmp_path / "set"
    folder.mkdir()
    rng = np.random.default_rng(0)
    Image.fromarray(rng.integers(0, 255, (16, 16, 3), dtype=np.uint8)).save(
        folder / "crate_Color.png")
    Image.fromarray(rng.integers(0, 255, (8, 8), dtype=np.uint8)).save(
        folder / "crate_Roughness.png")  # half the size: read at the nearest texel
    (folder / "notes.txt").write_text("from the asset store")
    win = bound_window(qtbot, tmp_path, folder)
    try:
        note = win.materials_panel.note.text()
        assert note.startswith("one material; not used: notes.txt; crate_Roughness.png")
        assert "nearest texel" in note
    finally:
        close_window(win)


def test_closing_the_window_releases_every_views_gl_context(qtbot, tmp_path, one_appearance):
    """Closed views hold no context, and the contexts no pyvistaqt slot (whose partial
    PyQt may free before the window's deletion emits ``destroyed``)."""
    from pyvistaqt import QtInteractor

    win = bound_window(qtbot, tmp_path, one_appearance)
    plotters = win.findChildren(QtInteractor)
    assert any(p.context() is not None for p in plotters)
    close_window(win)
    assert all(p._ctx is None for p in plotters)
