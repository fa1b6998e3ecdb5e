"""The paper's workflow with real mouse events on the model view (pytest-qt, Xvfb)."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from guihelpers import centre_of, display_of, grab, pixel, stroke, to_qt, view_part, widget_of
from PyQt6.QtCore import QPoint, QPointF, Qt
from PyQt6.QtGui import QWheelEvent
from PyQt6.QtWidgets import QApplication, QMessageBox

from appedit_viz.qt.panels import CENTRE

pytestmark = pytest.mark.gui


def labels_of(win):
    return win.doc.dataset.extras["patch"]


def two_patches(win):
    """The two paint patches farthest apart, and a background point far from both."""
    patch = labels_of(win)
    ids = [k for k in np.unique(patch) if k >= 0]
    centres = {k: centre_of(win, patch == k) for k in ids}
    a, b = max(((i, j) for i in ids for j in ids if i < j),
               key=lambda ij: np.linalg.norm(centres[ij[0]] - centres[ij[1]]))
    bg = np.flatnonzero(patch == -1)
    far = display_of(win, bg)
    dist = np.minimum(*(np.linalg.norm(far - centres[k], axis=1) for k in (a, b)))
    for k in ids:  # stay away from every patch, not only a and b
        dist = np.minimum(dist, np.linalg.norm(far - centres[k], axis=1))
    return centres[a], centres[b], far[np.argmax(dist)], a, b


def paint_edit_and_keep(qtbot, win):
    """Red constraint with a kd edit painted in patch a; 'keep' painted on background."""
    ca, cb, cbg, a, b = two_patches(win)
    win.constraints_panel.add_button.click()
    doc = win.doc
    red = doc.active_constraint
    doc.set_edit(red.cid, "kd", "scale", [0.15, 1.0, 3.0])
    stroke(qtbot, win, [ca + [-3, 0], ca, ca + [3, 0]])
    win.constraints_panel.add_button.click()
    stroke(qtbot, win, [cbg])
    qtbot.waitUntil(lambda: win.controller.solve_count >= 1 and win.idle(), timeout=30000)
    return ca, cb, cbg, a, b, red


def test_stroke_paints_samples_under_brush_and_propagates(qtbot, window):
    before = grab(window)
    ca, cb, cbg, a, b, red = paint_edit_and_keep(qtbot, window)
    doc, view = window.doc, window.view
    # the brush picked every sample it swept over along the path, not one
    from appedit_viz.render.picking import segment_distance2

    disp = display_of(window, np.arange(doc.n_samples))
    path = [to_display(window, p) for p in (ca + [-3, 0], ca, ca + [3, 0])]
    expect = np.zeros(doc.n_samples, bool)
    for p, q in zip(path[:-1], path[1:], strict=True):
        expect |= segment_distance2(disp, tuple(p), tuple(q)) <= view.radius ** 2
    np.testing.assert_array_equal(red.mask, expect)
    assert red.count > 5  # many samples, not just the one under the cursor
    assert set(labels_of(window)[red.samples]) == {a}
    assert window.constraints_panel.counts_label.text().startswith(f"{red.name}: {red.count}")
    # influence: 1 on the paint material, 0 on the background
    inf = doc.influence_of(red.cid)
    assert inf[labels_of(window) == b].min() > 0.9
    assert inf[labels_of(window) == -1].max() < 0.1
    after = grab(window)
    assert np.abs(pixel(window, after, ca) - pixel(window, before, ca)).max() > 20
    far_before, far_after = pixel(window, before, cb), pixel(window, after, cb)
    assert far_after[2] - far_before[2] > 20 and far_before[0] - far_after[0] > 20  # bluer
    bg = np.abs(pixel(window, after, cbg + [40, 0]) - pixel(window, before, cbg + [40, 0]))
    assert bg.max() <= 2


def to_display(win, p):
    q = to_qt(win, p)
    w = widget_of(win)
    return np.array([q.x(), w.height() - 1 - q.y()], float) * w.devicePixelRatioF()


def test_erase_and_undo_restore_exactly(qtbot, window):
    ca, *_ = two_patches(window)
    window.constraints_panel.add_button.click()
    red = window.doc.active_constraint
    img0 = grab(window)
    stroke(qtbot, window, [ca, ca + [4, 4]])
    painted = red.samples.copy()
    steps = len(window.doc.undo)
    stroke(qtbot, window, [ca, ca + [4, 4]], button=Qt.MouseButton.RightButton)
    assert red.count == 0 and len(window.doc.undo) == steps + 1
    window.undo_action.trigger()
    np.testing.assert_array_equal(red.samples, painted)
    window.undo_action.trigger()
    assert red.count == 0
    qtbot.waitUntil(window.idle, timeout=30000)
    np.testing.assert_array_equal(view_part(window, grab(window)), view_part(window, img0))


def test_click_that_changes_nothing_makes_no_undo_step(qtbot, window):
    ca, *_ = two_patches(window)
    window.constraints_panel.add_button.click()
    stroke(qtbot, window, [ca])
    steps = len(window.doc.undo)
    stroke(qtbot, window, [ca])
    assert len(window.doc.undo) == steps


def test_escape_cancels_the_stroke_in_progress(qtbot, window):
    ca, *_ = two_patches(window)
    window.constraints_panel.add_button.click()
    steps = len(window.doc.undo)
    stroke(qtbot, window, [ca, ca + [5, 0]], release=False)
    assert window.doc.active_constraint.count > 0
    qtbot.keyClick(widget_of(window), Qt.Key.Key_Escape)
    qtbot.mouseRelease(widget_of(window), Qt.MouseButton.LeftButton, pos=to_qt(window, ca))
    assert window.doc.active_constraint.count == 0 and len(window.doc.undo) == steps


def test_brush_resize_with_brackets_and_ctrl_wheel(qtbot, window):
    view = window.view
    r0 = view.radius
    window.larger_action.trigger()
    assert view.radius == pytest.approx(r0 * 1.25)
    window.smaller_action.trigger()
    assert view.radius == pytest.approx(r0)
    w = widget_of(window)
    pos = QPointF(100, 100)
    ev = QWheelEvent(pos, w.mapToGlobal(pos), QPoint(0, 0), QPoint(0, 240),
                     Qt.MouseButton.NoButton, Qt.KeyboardModifier.ControlModifier,
                     Qt.ScrollPhase.NoScrollPhase, False)
    QApplication.sendEvent(w, ev)
    assert view.radius == pytest.approx(r0 * 1.15 ** 2)


def test_edit_slider_changes_picture_without_solve(qtbot, window):
    ca, cb, cbg, *_ = paint_edit_and_keep(qtbot, window)
    window.constraints_panel.list.setCurrentRow(0)  # the red constraint
    assert window.doc.active == 0
    solves = window.controller.solve_count
    img0 = grab(window)
    slider = window.edit_panel.sliders[("alpha", "scale")]
    t0 = time.perf_counter()
    slider.setValue(CENTRE - 140)  # alpha * 2 ** -1.4: sharper highlights
    window.edit_panel.sliders[("kd", "lightness")].setValue(CENTRE + 140)
    elapsed = time.perf_counter() - t0
    img1 = grab(window)
    assert window.controller.solve_count == solves and not window.controller.busy_now()
    assert np.abs(pixel(window, img1, cb) - pixel(window, img0, cb)).max() > 5
    assert np.abs(pixel(window, img1, cbg + [40, 0]) - pixel(window, img0, cbg + [40, 0])).max() \
        <= 2
    assert elapsed < 1.0
    red = window.doc.constraints[0]
    assert red.edits["alpha"]["scale"] == pytest.approx(2 ** -1.4)
    assert_view_colours_are_a_fresh_shading(window)
    window.original_action.setChecked(True)  # before/after: compared in edited columns only
    assert_view_colours_are_a_fresh_shading(window)
    window.original_action.setChecked(False)
    assert_view_colours_are_a_fresh_shading(window)


def assert_view_colours_are_a_fresh_shading(window):
    """The view re-shades only rows and columns that may have changed: the colours it
    shows must still equal shading every sample from scratch (with the paint overlay)."""
    from appedit_viz.render.shading import Shader, overlay

    view, doc = window.view, window.doc
    samples = view.geometry.samples
    per_unit = view._unit_shader()
    if per_unit is not None:  # a texture: shaded per appearance, seen by a distant viewer
        kept = per_unit.shader
        normals = per_unit.units.normals[per_unit.units.unit_of]
        fresh = Shader(doc.model, np.zeros_like(normals), normals, kept.intensity,
                       kept.exposure)
    else:
        kept = view.shader
        fresh = Shader(doc.model, kept.positions, kept.frames[2], kept.intensity, kept.exposure)
    fresh.set_light(kept.light)
    fresh.set_eye(kept.eye)
    expected = fresh.colours(doc.displayed_params()[samples])
    if not doc.show_original:
        colours = np.array([c.colour for c in doc.constraints]).reshape(-1, 3)
        expected = overlay(expected, doc.labels()[samples], colours)
    np.testing.assert_array_equal(view.actor.texel_rgb(), expected)


def test_light_moves_with_shift_drag(qtbot, window):
    ca, *_ = two_patches(window)
    img0 = grab(window)
    light0 = window.doc.light.copy()
    stroke(qtbot, window, [ca, ca + [60, 0], ca + [120, 30]],
           modifier=Qt.KeyboardModifier.ShiftModifier)
    assert np.linalg.norm(window.doc.light - light0) > 0.3
    assert window.doc.constraints == []  # moving the light paints nothing
    assert np.abs(grab(window).astype(int) - img0).max() > 10


def test_before_after_toggle(qtbot, window):
    ca, cb, *_ = paint_edit_and_keep(qtbot, window)
    edited = grab(window)
    window.original_action.setChecked(True)
    original = grab(window)
    window.original_action.setChecked(False)
    assert np.abs(pixel(window, edited, cb) - pixel(window, original, cb)).max() > 20
    np.testing.assert_array_equal(view_part(window, grab(window)), view_part(window, edited))


def test_session_save_then_open_reproduces_influences(qtbot, window, tmp_path):
    paint_edit_and_keep(qtbot, window)
    inf = window.doc.influence_matrix().copy()
    path = tmp_path / "session.json"
    assert window.save_session(path)
    data = json.loads(path.read_text())
    assert data["view"]["camera"]["position"] and len(data["constraints"]) == 2
    camera = window.view.camera_state()
    window.open_path(path)
    qtbot.waitUntil(lambda: window.idle() and window.doc.influence_matrix() is not None,
                    timeout=30000)
    np.testing.assert_allclose(window.doc.influence_matrix(), inf, atol=1e-6)
    np.testing.assert_allclose(window.view.camera_state()["position"], camera["position"])
    assert str(path.resolve()) in window.recent_files()


def slow_influence(doc, seconds: float = 20.0):
    """Wrap the core solve so it runs long, checking cancellation like the real one."""
    real = doc.propagator.influence

    def influence(constraints, progress=None, **options):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            progress.report("solve", 0.0, "slow test solve")
            time.sleep(0.01)
        return real(constraints, progress=progress, **options)

    doc.propagator.influence = influence


def test_cancel_during_long_solve_leaves_a_consistent_state(qtbot, window):
    ca, cb, cbg, a, b, red = paint_edit_and_keep(qtbot, window)
    inf = window.doc.influence_matrix().copy()
    edited = window.doc.edited_params().copy()
    slow_influence(window.doc)
    stroke(qtbot, window, [cb])  # a new stroke starts a (slow) solve
    qtbot.waitUntil(lambda: window.controller.solve_worker.isRunning(), timeout=5000)
    assert window.cancel_button.isVisible()
    window.cancel_button.click()
    qtbot.waitUntil(lambda: "cancelled" in window.status_label.text(), timeout=5000)
    assert not window.controller.busy_now()
    assert not window.progress.isVisible()
    np.testing.assert_array_equal(window.doc.influence_matrix(), inf)
    np.testing.assert_array_equal(window.doc.edited_params(), edited)
    assert red.count > 0 and window.doc.constraints[1].count > 0
    window.doc.propagator.influence = type(window.doc.propagator).influence.__get__(
        window.doc.propagator)
    window.propagate_action.trigger()
    qtbot.waitUntil(lambda: window.idle() and window.controller.solve_count >= 2,
                    timeout=30000)


def test_newer_stroke_cancels_older_solve(qtbot, window):
    ca, cb, cbg, *_ = paint_edit_and_keep(qtbot, window)
    slow_influence(window.doc, seconds=5.0)
    stroke(qtbot, window, [cb])
    qtbot.waitUntil(lambda: window.controller.solve_worker.isRunning(), timeout=5000)
    first = window.controller.solve_worker
    stroke(qtbot, window, [cb + [6, 0]])
    qtbot.waitUntil(lambda: window.controller.solve_worker is not first, timeout=5000)
    assert first.control.cancelled
    qtbot.waitUntil(lambda: not first.isRunning(), timeout=5000)


def test_autosave_is_offered_for_recovery(qtbot, window, tmp_path, monkeypatch, material):
    import subprocess
    import sys

    from appedit_viz.model.autosave import Autosave
    from appedit_viz.model.session import save_session

    paint_edit_and_keep(qtbot, window)
    window.write_autosave()  # copied here, written on the autosave's thread
    window.autosave.flush()
    assert window.autosave.path.exists()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    orphan = window.autosave.folder / f"autosave-{dead.pid}.json"
    save_session(orphan, window.doc)
    monkeypatch.setattr(QMessageBox, "question",
                        lambda *a, **k: QMessageBox.StandardButton.Yes)
    names = [c.name for c in window.doc.constraints]
    counts = [c.count for c in window.doc.constraints]
    window.doc.remove_constraint(window.doc.constraints[0].cid)
    assert window.offer_recovery()
    assert [c.name for c in window.doc.constraints] == names
    assert [c.count for c in window.doc.constraints] == counts
    assert not orphan.exists() and Autosave(window.autosave.folder).orphans() == []
    window.close()
    assert not window.autosave.path.exists()  # clean exit: nothing left to recover


def test_recovery_keeps_an_autosave_it_could_not_open(qtbot, window, tmp_path, monkeypatch,
                                                     material):
    """Newest orphan's dataset moved: it stays on disk; the older one is recovered."""
    import os
    import shutil
    import subprocess
    import sys

    from appedit_viz.model.autosave import Autosave
    from appedit_viz.model.session import open_source, save_session

    moved = tmp_path / "moved.npz"
    shutil.copy(material, moved)
    doc = open_source(str(moved))
    doc.add_constraint("lost")
    orphans = []
    for i, source in enumerate((material, moved)):  # oldest first
        dead = subprocess.Popen([sys.executable, "-c", "pass"])
        dead.wait()
        orphans.append(window.autosave.folder / f"autosave-{dead.pid}.json")
        save_session(orphans[-1], doc if source == moved else open_source(str(material)))
        os.utime(orphans[-1], (1_000_000 + i, 1_000_000 + i))
    old, new = orphans
    moved.unlink()
    asked, warned = [], []
    yes = QMessageBox.StandardButton.Yes
    monkeypatch.setattr(QMessageBox, "question", lambda _w, _t, text, *a: asked.append(text) or yes)
    monkeypatch.setattr(QMessageBox, "warning", lambda _w, _t, text: warned.append(text))
    assert window.offer_recovery()
    assert len(asked) == 2 and "moved.npz, 1 constraint" in asked[0] and "patches.npz" in asked[1]
    assert len(warned) == 1 and "moved.npz" in warned[0]
    assert new.exists() and not old.exists()
    assert window.doc.source == str(material.resolve()) and window.session_path is None
    assert window.autosave.path.exists()  # the recovered work is autosaved under our pid
    monkeypatch.setattr(QMessageBox, "question", lambda *a: QMessageBox.StandardButton.No)
    assert not window.offer_recovery() and new.exists()  # No keeps it for the next start
    monkeypatch.setattr(QMessageBox, "question", lambda *a: QMessageBox.StandardButton.Discard)
    assert not window.offer_recovery() and not new.exists()
    assert Autosave(window.autosave.folder).orphans() == []


def test_export_writes_the_edited_material(qtbot, window, tmp_path):
    from appedit_viz.materials import load_material

    paint_edit_and_keep(qtbot, window)
    out = tmp_path / "edited.npz"
    window.export(out)
    ds, _ = load_material(out)
    np.testing.assert_allclose(ds.params, window.doc.edited_params())
    assert not np.allclose(ds.params, window.doc.dataset.params)


def test_docks_have_stable_names_and_layouts_round_trip(window, tmp_path):
    from appedit_viz.core.atomic import write_text_atomic

    names = {d.objectName() for d in window.findChildren(type(window.findChild(
        __import__("PyQt6.QtWidgets", fromlist=["QDockWidget"]).QDockWidget)))}
    assert {"constraintsDock", "editDock"} <= names
    path = tmp_path / "layout.json"
    write_text_atomic(path, json.dumps(window.layout_state()))
    window.apply_layout(str(path))
    from appedit_viz.core.errors import InputError

    with pytest.raises(InputError, match="no such layout"):
        window.apply_layout(str(tmp_path / "missing"))


def test_drop_a_file_opens_it_and_standard_shortcuts(qtbot, window, tmp_path):
    from PyQt6.QtCore import QMimeData, QUrl
    from PyQt6.QtGui import QDropEvent, QKeySequence

    from appedit_builtins.demos.patches import make_patches
    from appedit_viz.core.interchange import write_npz

    other = tmp_path / "other.npz"
    write_npz(other, make_patches(size=40, seed=1, count=3))
    mime = QMimeData()
    mime.setUrls([QUrl.fromLocalFile(str(other))])
    ev = QDropEvent(QPointF(50, 50), Qt.DropAction.CopyAction, mime,
                    Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier)
    window.dropEvent(ev)
    assert window.status_label.text().startswith("opening")  # read in the background
    qtbot.waitUntil(lambda: window.doc.n_samples == 1600, timeout=30000)
    assert window.recent_files()[0] == str(other.resolve())
    qtbot.waitUntil(window.idle, timeout=30000)
    sk = QKeySequence.StandardKey
    for action, key in ((window.open_action, sk.Open), (window.save_action, sk.Save),
                        (window.undo_action, sk.Undo), (window.redo_action, sk.Redo),
                        (window.quit_action, sk.Quit)):
        assert action.shortcut() == QKeySequence(key)


def test_opening_another_file_says_so_and_hides_the_old_files_state(qtbot, window, tmp_path):
    from appedit_builtins.demos.patches import make_patches
    from appedit_viz.core.interchange import write_npz

    other = tmp_path / "other.npz"
    write_npz(other, make_patches(size=48, seed=2, count=3))
    old = window.doc
    window.open_in_background(other)
    assert window.status_label.text().startswith("opening") and window.loading()
    assert window.progress.isVisible() and window.progress.maximum() == 0  # a busy bar
    window.controller.status.emit("graph ready: the old file")  # late news of the old one
    window.controller.busy.emit("multigrid ready", 0.0)
    assert window.status_label.text().startswith("opening")
    assert window.doc is old and not window.idle()
    qtbot.waitUntil(window.idle, timeout=60000)
    assert window.doc.n_samples == 48 * 48 and window.doc is not old
    assert "2304 samples" in window.status_label.toolTip() + window.status_label.text()


def test_a_bad_file_opened_from_the_window_keeps_the_current_one(qtbot, window, tmp_path,
                                                                  monkeypatch):
    bad = tmp_path / "bad.npz"
    bad.write_text("not a zip")
    warned = []
    monkeypatch.setattr(QMessageBox, "warning", lambda *a: warned.append(a[2]))
    old = window.doc
    window.open_in_background(bad)
    qtbot.waitUntil(lambda: not window.loading(), timeout=30000)
    assert window.doc is old and len(warned) == 1 and str(bad) in warned[0]
