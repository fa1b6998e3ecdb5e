"""The analysis views with real mouse and key events (pytest-qt under Xvfb).

Each test builds GUI-1's main window the way tests/qt/conftest.py does and
installs the analysis docks on it, as the application will.
"""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest
from guihelpers import close_window, paint
from PyQt6.QtCore import QPoint, QPointF, QSettings, Qt
from PyQt6.QtGui import QImage
from PyQt6.QtTest import QTest
from PyQt6.QtWidgets import QApplication

from appedit_viz.analysis.influence import dominant_colours, map_scalars
from appedit_viz.analysis.selecting import nearest_point, points_in_polygon
from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.edits import Constraint
from appedit_viz.core.errors import InputError
from appedit_viz.core.interchange import write_npz
from appedit_viz.core.propagation import PropagationSettings, Propagator
from appedit_viz.model.autosave import Autosave
from appedit_viz.model.session import open_source

pytestmark = pytest.mark.gui
SOLVE_TIMEOUT = 60000


# -- helpers (own copies: the model view's test helpers belong to another lane) ----------
def widget_of(win):
    return win.view.plotter.interactor


def to_qt(win, xy) -> QPoint:
    """VTK display pixel (origin bottom-left) of the model view -> its widget coordinates."""
    w = widget_of(win)
    s = w.devicePixelRatioF()
    return QPoint(int(round(xy[0] / s)), int(round(w.height() - 1 - xy[1] / s)))


def grab(win) -> np.ndarray:
    """The whole window as (h, w, 3) uint8, VTK content included (brush hidden)."""
    win.view.brush.hide()
    win.view.plotter.render()
    QApplication.processEvents()
    img = win.grab().toImage().convertToFormat(QImage.Format.Format_RGB888)
    h, w = img.height(), img.width()
    buf = np.frombuffer(img.constBits().asstring(h * img.bytesPerLine()), dtype=np.uint8)
    return buf.reshape(h, img.bytesPerLine())[:, : w * 3].reshape(h, w, 3).copy()


def pixel(win, image: np.ndarray, xy, r: int = 2) -> np.ndarray:
    """Mean colour of a (2r+1)^2 block of a window grab at model-view display point ``xy``."""
    p = widget_of(win).mapTo(win, to_qt(win, xy))
    block = image[p.y() - r: p.y() + r + 1, p.x() - r: p.x() + r + 1].reshape(-1, 3)
    return block.astype(float).mean(axis=0)


def stroke(qtbot, win, points) -> None:
    """A real left-button press / moves / release on the model view."""
    w = widget_of(win)
    pts = [to_qt(win, p) for p in points]
    qtbot.mousePress(w, Qt.MouseButton.LeftButton, pos=pts[0])
    for p in pts[1:]:
        QTest.mouseMove(w, p)
        qtbot.wait(5)
    qtbot.mouseRelease(w, Qt.MouseButton.LeftButton, pos=pts[-1])


# -- fixtures ------------------------------------------------------------------------
def open_window(qtbot, tmp_path, dataset, settings=None):
    from appedit_viz.qt.analysis.docks import install_analysis_docks
    from appedit_viz.qt.app import MainWindow

    path = tmp_path / "material.npz"
    write_npz(path, dataset)
    settings = settings or QSettings(str(tmp_path / "settings.ini"), QSettings.Format.IniFormat)
    win = MainWindow(settings=settings, autosave=Autosave(tmp_path / "autosave"))
    qtbot.addWidget(win)
    win.resize(1500, 950)
    docks = install_analysis_docks(win, None)
    win.set_document(open_source(str(path)))
    for d in docks.values():
        d.show()
    win.show()
    qtbot.waitExposed(win)
    qtbot.waitUntil(win.idle, timeout=SOLVE_TIMEOUT)
    wait_settled(qtbot, docks["embeddingDock"].widget().canvas)
    return win, docks


def wait_settled(qtbot, canvas, timeout_ms: int = 10_000) -> None:
    """Until the scatter's screen positions stop moving (docks settle after the first
    layout and the embedding refits to its canvas), so tests lasso what is shown."""
    previous = None
    for _ in range(timeout_ms // 50):
        qtbot.wait(50)
        current = None if canvas.screen is None else canvas.screen.copy()
        if current is not None and previous is not None and current.shape == previous.shape \
                and np.array_equal(current, previous):
            return
        previous = current


@pytest.fixture
def patches():
    from appedit_builtins.demos.patches import make_patches

    return make_patches(size=64, seed=3, count=8)


@pytest.fixture
def analysis(qtbot, tmp_path, patches):
    win, docks = open_window(qtbot, tmp_path, patches)
    yield win, docks
    close_window(win)


def ctx_of(win):
    from appedit_viz.qt.analysis.docks import analysis_context

    return analysis_context(win)


def wait_solved(qtbot, win, before: int):
    qtbot.waitUntil(lambda: win.controller.solve_count > before and win.idle(),
                    timeout=SOLVE_TIMEOUT)


def drag(qtbot, widget, points, modifier=Qt.KeyboardModifier.NoModifier):
    pts = [QPoint(int(round(x)), int(round(y))) for x, y in points]
    qtbot.mousePress(widget, Qt.MouseButton.LeftButton, modifier, pts[0])
    for p in pts[1:]:
        QTest.mouseMove(widget, p)
        qtbot.wait(2)
    qtbot.mouseRelease(widget, Qt.MouseButton.LeftButton, modifier, pts[-1])
    return np.array([(p.x(), p.y()) for p in pts], float)


def lasso_around(screen: np.ndarray, inside: np.ndarray, pad: float = 3.0) -> list:
    """A rectangle-shaped lasso path (many vertices) around the points ``inside``."""
    lo, hi = screen[inside].min(axis=0) - pad, screen[inside].max(axis=0) + pad
    xs, ys = np.linspace(lo[0], hi[0], 8), np.linspace(lo[1], hi[1], 8)
    return ([(x, lo[1]) for x in xs] + [(hi[0], y) for y in ys] + [(x, hi[1]) for x in xs[::-1]]
            + [(lo[0], y) for y in ys[::-1]])


# -- embedding: lasso -> shared selection -> model view -> constraint --------------------
def test_lasso_selects_samples_that_light_up_and_become_a_propagating_constraint(
        qtbot, analysis):
    win, docks = analysis
    doc, emb = win.doc, docks["embeddingDock"].widget()
    canvas = emb.canvas
    labels = doc.dataset.extras["labels"]
    screen = canvas.screen.copy()
    assert screen.shape == (doc.n_samples, 2)
    paint_pts = labels == 1
    # upper half (on screen) of the paint cluster; PC0 separates the two materials
    upper = paint_pts & (screen[:, 1] < np.median(screen[paint_pts, 1]))
    path = lasso_around(screen, upper, pad=0.4)
    before = grab(win)
    sent = drag(qtbot, canvas, path)
    expect = points_in_polygon(screen, sent)
    np.testing.assert_array_equal(doc.selection.mask, expect)
    assert expect.sum() > 100 and not (expect & ~paint_pts).any()
    # the selection lights up in the model view: white points over the selected texels
    after = grab(win)
    view = win.view
    disp = view.display_positions()
    sel = np.flatnonzero(doc.selection.mask)[:40]
    lit = np.array([pixel(win, after, disp[i], r=1) for i in sel])
    dark = np.array([pixel(win, before, disp[i], r=1) for i in sel])
    assert lit.min() > 240 and dark.max() < 200  # white now, not before
    untouched = np.flatnonzero(labels == 0)[::97][:30]
    diff = [np.abs(pixel(win, after, disp[i], 1) - pixel(win, before, disp[i], 1)).max()
            for i in untouched]
    assert max(diff) <= 2
    # Shift adds, Ctrl subtracts: the other half joins, then a box-free lasso removes it
    lower = paint_pts & ~upper
    drag(qtbot, canvas, lasso_around(screen, lower, pad=0.4), Qt.KeyboardModifier.ShiftModifier)
    assert not (doc.selection.mask & ~paint_pts).any()
    # robust axis limits leave the outermost points outside the frame, where no lasso reaches
    assert (doc.selection.mask == paint_pts).mean() > 0.995
    joined = doc.selection.mask.copy()
    removed = points_in_polygon(screen, drag(qtbot, canvas, lasso_around(screen, lower, pad=0.4),
                                             Qt.KeyboardModifier.ControlModifier))
    # Ctrl removes what the lasso encloses; its box around the lower half may also enclose
    # a few points of the upper half next to the median line. The canvas clips the path to
    # its frame, so points at the frame's edge may fall either way.
    assert np.mean(doc.selection.mask != (joined & ~removed)) < 0.005
    assert not (doc.selection.mask & ~expect).any()
    assert doc.selection.mask.sum() > 0.95 * expect.sum()
    expect = doc.selection.mask.copy()
    # selection -> new constraint, then propagation reaches the unselected paint
    solved = win.controller.solve_count
    qtbot.mouseClick(emb.to_new, Qt.MouseButton.LeftButton)
    c = doc.active_constraint
    np.testing.assert_array_equal(c.mask, expect)
    keep = paint(doc, np.flatnonzero(labels == 0)[::150])  # a second constraint: background
    wait_solved(qtbot, win, solved)
    u = doc.influence_of(c.cid)
    assert u[lower].mean() > 0.9 and u[labels == 0].max() < 0.1
    assert keep.count > 10
    # add-to-active paints the rest into the active constraint (one undo step)
    doc.set_active(doc.index_of(c.cid))
    doc.selection.update(np.flatnonzero(lower), "replace")
    steps = len(doc.undo)
    qtbot.mouseClick(emb.to_active, Qt.MouseButton.LeftButton)
    assert c.count == ((expect | lower) & ~keep.mask).sum()
    assert len(doc.undo) == steps + 1


def test_embedding_scatter_is_fast_at_250k_points(qtbot):
    from appedit_viz.qt.analysis.embedding_view import BACKGROUND, ScatterCanvas

    canvas = ScatterCanvas()
    qtbot.addWidget(canvas)
    canvas.resize(800, 500)
    rng = np.random.default_rng(0)
    n = 250_000
    coords = rng.normal(0, 0.4, (n, 3)).astype(np.float32)
    colours = rng.integers(0, 255, (n, 3), dtype=np.uint8)
    canvas.set_data(coords, colours, np.zeros(n, bool))
    canvas.set_highlights({"selection": np.arange(0, n, 10)})
    assert canvas.last_render_seconds < 1.0  # interactive, with room for a loaded machine
    # every point lands where the projection says
    i = 12345
    x, y = np.rint(canvas.screen[i]).astype(int)
    if 0 <= x < 800 and 0 <= y < 500:
        shown = canvas.grab().toImage().pixelColor(x, y)
        assert [shown.red(), shown.green(), shown.blue()] != BACKGROUND.tolist()


def test_spectral_and_3d_embedding_with_rotation(qtbot, analysis):
    from appedit_viz.analysis.embedding import normalise_coordinates, spectral_embedding

    win, docks = analysis
    emb, doc = docks["embeddingDock"].widget(), win.doc
    emb.method.setCurrentText("spectral")
    qtbot.waitUntil(lambda: emb.spectral_seconds > 0
                    and emb.canvas.coords.shape[0] == doc.n_samples, timeout=SOLVE_TIMEOUT)
    ref = normalise_coordinates(spectral_embedding(doc.graph(), dims=2)[0])
    np.testing.assert_allclose(np.abs(emb.canvas.coords), np.abs(ref), atol=1e-3)
    # two components (the two materials): the first axis is constant on each, and differs
    g = doc.graph()
    assert g.n_components == 2
    a = emb.canvas.coords[:, 0]
    lo = [a[g.components == k] for k in (0, 1)]
    assert max(np.ptp(lo[0]), np.ptp(lo[1])) < 1e-2 * abs(lo[0].mean() - lo[1].mean())
    emb.method.setCurrentText("pca")
    emb.dims.setCurrentIndex(1)
    assert emb.canvas.coords.shape == (doc.n_samples, 3)
    before = emb.canvas.screen.copy()
    yaw = emb.canvas.yaw
    c = emb.canvas.rect().center()
    qtbot.mousePress(emb.canvas, Qt.MouseButton.RightButton, pos=c)
    QTest.mouseMove(emb.canvas, c + QPoint(40, 10))
    qtbot.mouseRelease(emb.canvas, Qt.MouseButton.RightButton, pos=c + QPoint(40, 10))
    assert emb.canvas.yaw == pytest.approx(yaw + 0.4)
    assert np.abs(emb.canvas.screen - before).max() > 1


# -- graph inspection -------------------------------------------------------------------
def test_clicking_a_sample_highlights_exactly_its_graph_neighbours(qtbot, analysis):
    win, docks = analysis
    doc, ctx = win.doc, ctx_of(win)
    emb, ins_panel = docks["embeddingDock"].widget(), docks["inspectionDock"].widget()
    screen = emb.canvas.screen
    target = np.rint(screen[np.flatnonzero(doc.dataset.extras["labels"] == 1)[17]])
    qtbot.mouseClick(emb.canvas, Qt.MouseButton.LeftButton,
                     pos=QPoint(int(target[0]), int(target[1])))
    expect = nearest_point(screen, target, 8.0)
    g = doc.graph()  # per sample (a view of the node graph when reduced)
    idx, weights = g.neighbors_of(expect)
    row = SimpleNamespace(indices=idx, data=weights)
    assert ctx.inspection.sample == expect
    assert set(ctx.inspection.current.indices) == set(row.indices)
    # the inspection table lists them with their edge weights
    listed = dict(ins_panel.neighbour_rows())
    assert set(listed) == set(row.indices)
    for j, w in zip(row.indices, row.data, strict=True):
        assert listed[j] == pytest.approx(w, rel=1e-3)
    # highlighted in every view: embedding, model view overlay, influence view overlay
    np.testing.assert_array_equal(np.sort(emb.canvas.highlights["neighbours"]),
                                  np.sort(row.indices))
    model_overlay = _model_overlay(win)
    np.testing.assert_array_equal(np.sort(model_overlay.shown["neighbours"]),
                                  np.sort(row.indices))
    inf_overlay = docks["influenceDock"].widget().overlay
    np.testing.assert_array_equal(np.sort(inf_overlay.shown["neighbours"]), np.sort(row.indices))
    # Ctrl+click in the model view probes the texel under the cursor
    view = win.view
    disp = view.display_positions()
    k = int(np.flatnonzero(doc.dataset.extras["labels"] == 0)[300])
    qtbot.mouseClick(widget_of(win), Qt.MouseButton.LeftButton,
                     Qt.KeyboardModifier.ControlModifier, to_qt(win, disp[k]))
    assert ctx.inspection.sample == k
    assert doc.active_constraint is None or doc.active_constraint.count == 0  # no paint


def _model_overlay(win):
    from appedit_viz.qt.analysis.docks import ModelViewLink

    return win.findChild(ModelViewLink).overlay


def test_unconstrained_components_are_listed_and_selectable(qtbot, analysis):
    win, docks = analysis
    doc = win.doc
    labels = doc.dataset.extras["labels"]
    solved = win.controller.solve_count
    paint(doc, np.flatnonzero(labels == 1)[:10])
    wait_solved(qtbot, win, solved)
    panel = docks["inspectionDock"].widget()
    g = doc.graph()
    free = set(np.setdiff1d(np.arange(g.n_components), np.unique(g.components[labels == 1])))
    items = [panel.components.item(i) for i in range(panel.components.count())]
    assert {int(it.data(Qt.ItemDataRole.UserRole)) for it in items} == free
    label = int(items[0].data(Qt.ItemDataRole.UserRole))
    panel.components.setCurrentRow(0)
    qtbot.mouseClick(panel.select_component, Qt.MouseButton.LeftButton)
    np.testing.assert_array_equal(doc.selection.mask, g.components == label)


# -- graph panel: alpha (Fig. 6) -----------------------------------------------------------
def test_alpha_slider_rebuilds_the_graph_and_confines_the_edit(qtbot, tmp_path):
    from appedit_builtins.demos.patches import make_patches

    ds = make_patches(size=80, seed=11, count=10, noise=0.02)
    win, docks = open_window(qtbot, tmp_path, ds)
    try:
        doc = win.doc
        patch, labels = ds.extras["patch"], ds.extras["labels"]
        solved = win.controller.solve_count
        c = paint(doc, np.flatnonzero(patch == 0)[::3][:20], {"kd": {"scale": 1.5}})
        paint(doc, np.flatnonzero(labels == 0)[::211][:20])
        doc.set_active(0)
        wait_solved(qtbot, win, solved)
        iv = docks["influenceDock"].widget()
        u0 = doc.influence_of(c.cid).copy()
        # alpha 0: painting one patch reaches every patch of the material
        assert min(u0[patch == k].mean() for k in range(patch.max() + 1)) > 0.9
        np.testing.assert_array_equal(iv.values, u0)
        panel = docks["graphDock"].widget().panel
        graph0 = doc.graph()
        solved = win.controller.solve_count
        panel.alpha.setFocus()
        for _ in range(3):
            qtbot.keyClick(panel.alpha, Qt.Key.Key_PageUp)  # page step 10 = alpha 0.1
        qtbot.waitUntil(lambda: doc.graph_settings.alpha == pytest.approx(0.3),
                        timeout=5000)
        wait_solved(qtbot, win, solved)
        assert doc.graph() is not graph0 and panel.last_switch_cached is False
        u3 = doc.influence_of(c.cid)
        # alpha 0.3: only the painted patch (the paper's Fig. 6)
        assert u3[patch == 0].mean() > 0.9
        assert max(u3[patch == k].mean() for k in range(1, patch.max() + 1)) < 0.1
        np.testing.assert_array_equal(iv.values, u3)
        assert "samples: 6400" in panel.stats.text()
        # back to alpha 0: the cached graph, instantly, and the same influence again
        solved = win.controller.solve_count
        for _ in range(3):
            qtbot.keyClick(panel.alpha, Qt.Key.Key_PageDown)
        qtbot.waitUntil(lambda: doc.graph_settings.alpha == 0.0, timeout=5000)
        wait_solved(qtbot, win, solved)
        assert panel.last_switch_cached is True and doc.graph() is graph0
        np.testing.assert_allclose(doc.influence_of(c.cid), u0, atol=1e-4)
        # a graph switch is an undo step: the panel follows and the cached graph serves
        solved = win.controller.solve_count
        doc.do_undo()
        assert doc.graph_settings.alpha == pytest.approx(0.3) and panel.alpha.value() == 30
        wait_solved(qtbot, win, solved)
        np.testing.assert_allclose(doc.influence_of(c.cid), u3, atol=1e-4)
    finally:
        close_window(win)


# -- influence view = core values ---------------------------------------------------------
def test_influence_view_shows_the_values_the_core_computed(qtbot, analysis, patches):
    win, docks = analysis
    doc = win.doc
    labels = patches.extras["labels"]
    paint_s, bg_s = np.flatnonzero(labels == 1)[::40], np.flatnonzero(labels == 0)[::300]
    solved = win.controller.solve_count
    red = paint(doc, paint_s, {"kd": {"scale": 0.5}})
    blue = paint(doc, bg_s)
    doc.set_active(doc.index_of(red.cid))
    wait_solved(qtbot, win, solved)
    from appedit_builtins.brdf.ward import WardModel

    core = Propagator(patches, WardModel(), PropagationSettings(
        graph=doc.graph_settings, solver="direct"))
    ref = core.influence([Constraint("r", paint_s), Constraint("b", bg_s)]).values
    iv = docks["influenceDock"].widget()
    np.testing.assert_allclose(iv.values, ref[0], atol=1e-5)

    def drawn():  # a texture is drawn through its texels' nodes, at once
        return iv.actor.texel_rgb()

    np.testing.assert_array_equal(drawn(), map_scalars(iv.values, 0, 1, "viridis"))
    # colour map and limits from the widgets
    iv.cmap.setCurrentText("magma")
    iv.bar.high.setValue(0.5)
    np.testing.assert_array_equal(drawn(), map_scalars(ref[0], 0, 0.5, "magma"))
    # all constraints: the strongest one's colour per sample
    iv.mode.setCurrentText("all")
    colours = np.array([red.colour, blue.colour])
    np.testing.assert_array_equal(iv.actor.texel_rgb(), dominant_colours(
        doc.influence_matrix(), colours))
    # a progressive preview is shown as it arrives
    iv.mode.setCurrentText("selected")
    preview = np.full((2, doc.n_samples), 0.25)
    assert doc.set_influence([red.cid, blue.cid], preview, doc.mask_revision, final=False)
    qtbot.waitUntil(lambda: bool(np.all(iv.values == 0.25)), timeout=10000)  # the next turn
    np.testing.assert_array_equal(drawn(), map_scalars(iv.values, 0, 0.5, "magma"))


def test_influence_camera_follows_the_model_view_when_linked(qtbot, analysis):
    win, docks = analysis
    iv = docks["influenceDock"].widget()
    model_cam = win.view.plotter.renderer.GetActiveCamera()
    assert iv.plotter.renderer.GetActiveCamera() is model_cam
    model_cam.Zoom(1.5)
    assert iv.plotter.renderer.GetActiveCamera().GetParallelScale() == \
        model_cam.GetParallelScale()
    iv.link.setChecked(False)
    own = iv.plotter.renderer.GetActiveCamera()
    assert own is not model_cam
    scale = own.GetParallelScale()
    model_cam.Zoom(2.0)
    assert own.GetParallelScale() == scale


# -- time ------------------------------------------------------------------------------
def stacked(frames: int = 3):
    """Patches that move over time: the same two materials, a new layout per frame."""
    from appedit_builtins.demos.patches import make_patches

    parts = [make_patches(size=40, seed=5 + f, count=5, noise=0.02) for f in range(frames)]
    first = parts[0]
    n = first.n_samples
    return MaterialDataset(
        first.model, first.param_names, np.vstack([p.params for p in parts]),
        np.vstack([first.positions] * frames), frame=np.repeat(np.arange(frames), n),
        frame_times=np.arange(frames, dtype=float), grid_shape=first.grid_shape,
        extras={k: np.concatenate([p.extras[k] for p in parts]) for k in first.extras},
    )


def test_time_slider_changes_the_frame_of_every_view(qtbot, tmp_path):
    ds = stacked()
    win, docks = open_window(qtbot, tmp_path, ds)
    try:
        doc, ts = win.doc, docks["timeDock"].widget()
        iv, emb = docks["influenceDock"].widget(), docks["embeddingDock"].widget()
        assert ts.isEnabled() and ts.slider.maximum() == 2
        view = win.view
        disp = view.display_positions()
        n = ds.n_samples // 3
        lab0, lab1 = ds.extras["labels"][:n], ds.extras["labels"][n: 2 * n]
        changes = disp[np.flatnonzero((lab0 == 1) & (lab1 == 0))[5]]  # paint, then background
        probe_px = disp[np.flatnonzero(lab1 == 1)[20]]
        before = grab(win)
        ts.slider.setFocus()
        qtbot.keyClick(ts.slider, Qt.Key.Key_Right)
        assert doc.frame == 1
        frame1 = ds.frame_samples(1)
        np.testing.assert_array_equal(view.geometry.samples, frame1)
        np.testing.assert_array_equal(iv.geometry.samples, frame1)
        np.testing.assert_array_equal(emb.canvas.dim, ds.frame != 1)
        assert "frame 2/3" in ts.label.text()
        after = grab(win)
        assert np.abs(pixel(win, after, changes) - pixel(win, before, changes)).max() > 30
        # painting on frame 1 constrains frame-1 samples only; propagation reaches all frames
        solved = win.controller.solve_count
        win.constraints_panel.add_button.click()
        stroke(qtbot, win, [probe_px])
        c = doc.active_constraint
        assert c.count > 0 and np.all(ds.frame[c.samples] == 1)
        paint(doc, np.flatnonzero(ds.extras["labels"] == 0)[::97])
        wait_solved(qtbot, win, solved)
        u = doc.influence_of(c.cid)
        paint_all = ds.extras["labels"] == 1
        for f in range(3):
            assert u[paint_all & (ds.frame == f)].mean() > 0.9, f
            assert u[~paint_all & (ds.frame == f)].mean() < 0.1, f
        # a click on the groove jumps there; frame keys work wherever the focus is
        qtbot.mouseClick(ts.slider, Qt.MouseButton.LeftButton,
                         pos=QPoint(ts.slider.width() - 3, ts.slider.height() // 2))
        assert doc.frame == 2
        qtbot.mouseClick(ts.slider, Qt.MouseButton.LeftButton,
                         pos=QPoint(3, ts.slider.height() // 2))
        assert doc.frame == 0
        QApplication.setActiveWindow(win)  # shortcuts fire in the active window (no WM here)
        win.view.plotter.interactor.setFocus()
        qtbot.keyClick(win.view.plotter.interactor, Qt.Key.Key_Right,
                       Qt.KeyboardModifier.AltModifier)
        assert doc.frame == 1
        qtbot.keyClick(win.view.plotter.interactor, Qt.Key.Key_Period)
        assert doc.frame == 2
        qtbot.keyClick(win.view.plotter.interactor, Qt.Key.Key_Comma)
        assert doc.frame == 1
        # play with loop: frames advance and wrap
        seen = set()
        ctx = ctx_of(win)
        ctx.frame_changed.connect(seen.add)
        ts.fps.setValue(40)
        qtbot.mouseClick(ts.play, Qt.MouseButton.LeftButton)
        qtbot.waitUntil(lambda: seen >= {0, 1, 2}, timeout=5000)
        qtbot.mouseClick(ts.play, Qt.MouseButton.LeftButton)
        assert not ctx.timeline.playing
    finally:
        close_window(win)


# -- layouts -------------------------------------------------------------------------------
def test_every_layout_loads_and_shows_its_docks(qtbot, analysis, tmp_path):
    from appedit_viz.qt.analysis import layouts

    win, docks = analysis
    names = layouts.layout_names()
    assert {"painting", "graph-analysis", "time-varying"} <= set(names)
    actions = layouts.layout_menu_actions(win)
    by_name = {a.objectName(): a for a in actions}
    for name in names:
        by_name[f"layout-{name}"].trigger()
        qtbot.wait(20)
        data = json.loads(layouts.layout_path(name).read_text())
        current = layouts.docks_of(win)
        for dock_name, spec in data["docks"].items():
            assert current[dock_name].isVisible() == spec["visible"], (name, dock_name)
            if spec["visible"]:
                assert win.dockWidgetArea(current[dock_name]) == layouts.AREAS[spec["area"]]
        for key, value in data["views"].get("influence", {}).items():
            assert getattr(ctx_of(win).params.influence, key) == value
        assert win.settings.value(layouts.SETTINGS_KEY) == name
    # one toggle per dock, and it hides/shows the dock
    toggles = [a for a in actions if a.isCheckable() and not a.objectName().startswith("layout")]
    assert len(toggles) == len(layouts.docks_of(win))
    by_name["layout-reset"].trigger()
    assert win.settings.value(layouts.SETTINGS_KEY) == "painting"
    assert docks["influenceDock"].isVisible() and not docks["graphDock"].isVisible()
    # a saved layout round-trips, and the last one is restored on start
    layouts.apply_layout(win, "graph-analysis")
    saved = tmp_path / "mine.json"
    layouts.save_layout(win, saved)
    layouts.apply_layout(win, "painting")
    layouts.apply_layout(win, saved)
    assert docks["graphDock"].isVisible() and ctx_of(win).params.influence.colormap == "magma"
    assert layouts.restore_last_layout(win) == str(saved)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "appedit-viz-layout", "docks": {"nopeDock": {}}}))
    with pytest.raises(InputError, match="bad.json: no dock named nopeDock"):
        layouts.apply_layout(win, bad)
    bad.write_text(json.dumps({"format": "appedit-viz-layout",
                               "views": {"influence": {"colormap": "jet"}}}))
    with pytest.raises(InputError, match="bad.json: views: colormap must be one of"):
        layouts.apply_layout(win, bad)


def test_analysis_parameters_round_trip_through_the_session_view_state(qtbot, analysis):
    from appedit_viz.qt.analysis.docks import analysis_view_state, restore_analysis_view_state

    win, docks = analysis
    iv = docks["influenceDock"].widget()
    iv.cmap.setCurrentText("cividis")
    iv.link.setChecked(False)
    state = json.loads(json.dumps(analysis_view_state(win)))
    iv.cmap.setCurrentText("viridis")
    iv.link.setChecked(True)
    restore_analysis_view_state(win, state)
    assert iv.cmap.currentText() == "cividis" and not iv.link.isChecked()
    assert iv.plotter.renderer.GetActiveCamera() is not win.view.plotter.renderer.GetActiveCamera()
    with pytest.raises(ValueError, match="unknown key"):
        restore_analysis_view_state(win, {"analysis": {"influence": {"bogus": 1}}})


def test_embedding_follows_edit_values_only_when_it_shows_rendered_colours(qtbot, analysis):
    from appedit_viz.qt.analysis.embedding_view import rendered_colours

    win, docks = analysis
    doc, emb = win.doc, docks["embeddingDock"].widget()
    labels = doc.dataset.extras["labels"]
    solved = win.controller.solve_count
    c = paint(doc, np.flatnonzero(labels == 1)[::20], {"kd": {"scale": 0.5}})
    paint(doc, np.flatnonzero(labels == 0)[::150])
    wait_solved(qtbot, win, solved)
    redraws = []
    draw = emb.canvas.redraw
    emb.canvas.redraw = lambda: (redraws.append(1), draw())[1]
    shown = emb.canvas.colours.copy()
    doc.set_edit(c.cid, "kd", "scale", 0.2)  # coloured by constraint: nothing to redraw
    assert redraws == []
    np.testing.assert_array_equal(emb.canvas.colours, shown)
    emb.colour_by.setCurrentText("rendered")
    shown = emb.canvas.colours.copy()
    count = len(redraws)
    doc.set_edit(c.cid, "kd", "scale", 0.9)  # rendered colours change with the edit
    assert len(redraws) == count + 1
    np.testing.assert_array_equal(emb.canvas.colours, rendered_colours(doc))
    edited = labels == 1
    assert (np.abs(emb.canvas.colours[edited].astype(int) - shown[edited]).max(axis=1)
            > 0).mean() > 0.9


# -- embedding: axes, zoom, pan, hover, selection drawing -------------------------------
def wheel(widget, pos: QPoint, notches: int) -> None:
    from PyQt6.QtGui import QWheelEvent
    from PyQt6.QtWidgets import QApplication

    ev = QWheelEvent(QPointF(pos), QPointF(widget.mapToGlobal(pos)), QPoint(0, 0),
                     QPoint(0, 120 * notches), Qt.MouseButton.NoButton,
                     Qt.KeyboardModifier.NoModifier, Qt.ScrollPhase.NoScrollPhase, False)
    QApplication.sendEvent(widget, ev)


def test_embedding_axes_are_labelled_and_zoom_and_pan_move_the_range(qtbot, analysis):
    win, docks = analysis
    emb, doc = docks["embeddingDock"].widget(), win.doc
    canvas = emb.canvas
    xname, yname = canvas.axis_names
    assert xname.startswith("PC0 (") and "% of feature variance" in xname
    assert yname.startswith("PC1 (")
    xt, yt = canvas.ticks()
    assert len(xt) >= 2 and len(yt) >= 2
    assert all(float(label.replace("\u2212", "-")) == float(label.replace("\u2212", "-"))
               for _, label in xt + yt)
    # the two axes fill the frame each (robust limits), not one scale for both
    r = canvas.plot_rect()
    inside = ((canvas.screen[:, 0] >= r.left()) & (canvas.screen[:, 0] <= r.right())
              & (canvas.screen[:, 1] >= r.top()) & (canvas.screen[:, 1] <= r.bottom()))
    assert inside.mean() > 0.98
    assert np.ptp(canvas.screen[inside, 0]) > 0.7 * r.width()
    assert np.ptp(canvas.screen[inside, 1]) > 0.7 * r.height()
    # wheel: one notch in scales both spans by ZOOM_STEP about the cursor
    from appedit_viz.qt.analysis.embedding_view import ZOOM_STEP

    before = canvas.view_range.copy()
    at = QPoint(int(r.left() + 0.3 * r.width()), int(r.top() + 0.6 * r.height()))
    anchor = canvas.to_plot(QPointF(at))
    wheel(canvas, at, 1)
    spans = np.diff(canvas.view_range.reshape(2, 2), axis=1).ravel()
    np.testing.assert_allclose(spans, np.diff(before.reshape(2, 2), axis=1).ravel() * ZOOM_STEP)
    np.testing.assert_allclose(canvas.to_plot(QPointF(at)), anchor, atol=1e-9)
    wheel(canvas, at, -1)
    np.testing.assert_allclose(canvas.view_range, before, atol=1e-9)
    # right drag pans: the content follows the mouse by the dragged pixels
    i = int(np.argmin(np.abs(canvas.screen - [r.center().x(), r.center().y()]).sum(axis=1)))
    start = canvas.screen[i].copy()
    c = r.center().toPoint()
    qtbot.mousePress(canvas, Qt.MouseButton.RightButton, pos=c)
    QTest.mouseMove(canvas, c + QPoint(60, -25))
    qtbot.mouseRelease(canvas, Qt.MouseButton.RightButton, pos=c + QPoint(60, -25))
    np.testing.assert_allclose(canvas.screen[i] - start, [60, -25], atol=1e-6)
    np.testing.assert_allclose(np.diff(canvas.view_range.reshape(2, 2), axis=1),
                               np.diff(before.reshape(2, 2), axis=1))
    qtbot.mouseClick(emb.fit, Qt.MouseButton.LeftButton)
    np.testing.assert_allclose(canvas.view_range, before)
    # hover names the sample under the cursor and its parameters
    QTest.mouseMove(canvas, QPoint(*np.rint(canvas.screen[i]).astype(int)))
    assert emb.hover_text.startswith(f"sample {i}")
    assert doc.dataset.param_names[0] in emb.hover_text
    # spectral coordinates are labelled as such
    emb.method.setCurrentText("spectral")
    qtbot.waitUntil(lambda: canvas.axis_names[0].startswith("spectral coordinate"),
                    timeout=SOLVE_TIMEOUT)


def test_selection_keeps_the_constraint_tint_visible_and_clears(qtbot, analysis):
    win, docks = analysis
    emb, doc = docks["embeddingDock"].widget(), win.doc
    canvas = emb.canvas
    emb.colour_by.setCurrentText("constraint")
    labels = doc.dataset.extras["labels"]
    chosen = np.flatnonzero(labels == 1)[::5]
    doc.selection.update(chosen, "replace")
    qtbot.mouseClick(emb.to_new, Qt.MouseButton.LeftButton)
    tint = np.rint(np.array(doc.active_constraint.colour) * 255)
    x, y = np.floor(canvas.screen[chosen]).astype(int).T
    shown = canvas._buffer[y, x].astype(float)
    # the selected points keep their constraint's hue (not white) ...
    ratio = shown / np.maximum(shown.max(axis=1, keepdims=True), 1)
    np.testing.assert_allclose(np.median(ratio, axis=0), tint / tint.max(), atol=0.08)
    # ... with a white outline around them
    ring = canvas._buffer[y - 2, x].astype(int)
    assert (ring.min(axis=1) == 255).mean() > 0.3
    qtbot.mouseClick(emb.clear_selection, Qt.MouseButton.LeftButton)
    assert not doc.selection.mask.any()
    ring = canvas._buffer[y - 2, x].astype(int)
    assert (ring.min(axis=1) == 255).mean() < 0.05


def test_a_switch_back_cancels_a_graph_switch_still_waiting_for_jobs(qtbot, analysis, monkeypatch):
    from appedit_viz.qt.analysis.context import GRAPH_SWITCH_POLL_MS

    win, _ = analysis
    ctx, doc = ctx_of(win), win.doc
    original = doc.graph_settings
    busy = [True]
    monkeypatch.setattr(win.controller, "busy_now", lambda: busy[0])
    ctx.set_graph(0.3, original.neighbors, original.transfer)  # waits: a job "runs"
    assert doc.graph_settings == original
    ctx.set_graph(original.alpha, original.neighbors, original.transfer)
    busy[0] = False
    qtbot.wait(10 * GRAPH_SWITCH_POLL_MS)
    assert doc.graph_settings == original
    ctx.set_graph(0.3, original.neighbors, original.transfer)  # idle: switches at once
    assert doc.graph_settings.alpha == 0.3


def test_solver_switch_and_undo_of_a_graph_switch_wait_for_jobs_on_the_event_loop(
        qtbot, analysis, monkeypatch):
    """While a job runs, neither the solver combo nor undo of a graph switch blocks the
    GUI thread (``wait``): each cancels and switches once the jobs returned."""
    from appedit_viz.qt.analysis.context import GRAPH_SWITCH_POLL_MS

    win, _ = analysis
    ctx, doc = ctx_of(win), win.doc
    original, solver = doc.graph_settings, doc.solver
    ctx.set_graph(0.3, original.neighbors, original.transfer)
    qtbot.waitUntil(lambda: doc.graph_settings.alpha == 0.3 and win.idle(), timeout=60000)
    other = "jacobi" if solver != "jacobi" else "multigrid"
    busy, switched_while_busy = [True], []
    monkeypatch.setattr(win.controller, "busy_now", lambda: busy[0])
    doc.events.settings_changing.connect(lambda _c: switched_while_busy.append(busy[0]))
    ctx.set_solver(other)
    qtbot.wait(5 * GRAPH_SWITCH_POLL_MS)
    assert doc.solver == solver  # waiting for the "running" job
    busy[0] = False
    qtbot.waitUntil(lambda: doc.solver == other, timeout=5000)
    busy[0] = True
    win.undo()  # the solver switch
    win.undo()  # and the graph switch, back to alpha 0 (queued behind the first)
    qtbot.wait(5 * GRAPH_SWITCH_POLL_MS)
    assert doc.solver == other and doc.graph_settings.alpha == 0.3
    busy[0] = False
    qtbot.waitUntil(lambda: doc.graph_settings == original and doc.solver == solver,
                    timeout=5000)
    assert switched_while_busy == [False] * 3  # so the scheduler's wait had nothing to do
