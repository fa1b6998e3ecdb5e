"""A texture set opened the user's way: the view shows the texture, a stroke paints it.

A generated 512 x 512 set (albedo, roughness and normal maps as 8-bit PNG: two
materials, left and right) is opened with ``open_in_background``; the window
shades it per appearance unit and the pixels on screen must be that shading.
"""

from __future__ import annotations

import numpy as np
import pytest
from guihelpers import close_window, grab, open_in_window, pixel, stroke, view_part
from PIL import Image

from appedit_viz.render.shading import Shader

SIZE = 512


@pytest.fixture
def texture_set(tmp_path):
    """Left half warm, right half cool; a normal-map bump in the left half."""
    folder = tmp_path / "set"
    folder.mkdir()
    rng = np.random.default_rng(5)
    left = np.arange(SIZE)[None, :] < SIZE // 2
    albedo = np.where(left[..., None], [200, 120, 60], [60, 110, 190]).astype(np.int64)
    albedo = albedo + rng.integers(-3, 4, (SIZE, SIZE, 3))  # JPEG-like codes, still 8-bit
    Image.fromarray(np.clip(albedo, 0, 255).astype(np.uint8)).save(folder / "albedo.png")
    rough = np.where(left, 90, 160).astype(np.uint8) * np.ones((SIZE, 1), np.uint8)
    Image.fromarray(rough).save(folder / "roughness.png")
    normal = np.zeros((SIZE, SIZE, 3), np.uint8)
    normal[...] = (128, 128, 255)
    normal[200:260, 60:120] = (50, 128, 210)  # tilted away from the light
    Image.fromarray(normal).save(folder / "normal.png")
    return folder


@pytest.fixture
def opened(qtbot, tmp_path, texture_set):
    win = open_in_window(qtbot, tmp_path, texture_set)
    yield win
    close_window(win)


def display_of(win, texels) -> np.ndarray:
    return win.view._grid_picker().display_of(np.asarray(texels))[:, :2]


def texel(r: int, c: int) -> int:
    return r * SIZE + c


def test_opening_shows_the_texture_shaded_once_per_appearance(opened):
    win = opened
    view, doc = win.view, win.doc
    assert doc.n_samples == SIZE * SIZE and view.geometry.kind == "grid"
    units = view.texel_shader.units
    assert units.n_units <= 2 * 7 * 7 * 7 * 2  # materials x codes x normals, not texels
    # what the view holds is every texel shaded from scratch (distant viewer, normal map)
    kept = view.texel_shader.shader
    normals = doc.dataset.extras["normals"]
    fresh = Shader(doc.model, np.zeros((doc.n_samples, 3)), normals, kept.intensity)
    fresh.set_light(kept.light)
    fresh.set_eye(kept.eye)
    expected = fresh.colours(doc.dataset.params)
    np.testing.assert_array_equal(view.actor.texel_rgb(), expected)
    # and the screen shows it: texel colours at their display positions
    image = grab(win)
    probes = [texel(100, 100), texel(400, 400), texel(230, 90), texel(300, 300)]
    for t, xy in zip(probes, display_of(win, probes), strict=True):
        assert np.abs(pixel(win, image, xy, r=1) - expected[t]).max() <= 6, t
    warm, cool = expected[texel(100, 100)].astype(int), expected[texel(100, 400)].astype(int)
    assert warm[0] - warm[2] > 40 and cool[2] - cool[0] > 40
    bump, flat = expected[texel(230, 90)].astype(int), expected[texel(300, 90)].astype(int)
    assert (flat - bump).min() > 20  # the normal map is applied


def test_a_stroke_changes_pixels_in_the_painted_region_only(qtbot, opened):
    win = opened
    view, doc = win.view, win.doc
    view.set_radius(8.0)
    before = view_part(win, grab(win)).astype(int)
    ends = display_of(win, [texel(120, 60), texel(120, 180)])
    solves = win.controller.solve_count
    stroke(qtbot, win, [ends[0] + (ends[1] - ends[0]) * t for t in np.linspace(0, 1, 12)])
    painted = doc.constraints[0].samples
    assert painted.size > 0 and np.all(painted % SIZE < SIZE // 2)  # all in the left half
    qtbot.waitUntil(lambda: win.controller.solve_count > solves and win.idle(), timeout=60000)
    after = view_part(win, grab(win)).astype(int)
    changed = np.abs(after - before).max(axis=2) > 8
    # the tint: changed pixels lie on the painted texels (within a pixel of the swath)
    xy = display_of(win, painted)
    h = before.shape[0]
    rows, cols = np.nonzero(changed)
    assert rows.size > 0
    x0, x1 = xy[:, 0].min() - 2, xy[:, 0].max() + 2
    y0, y1 = h - 1 - xy[:, 1].max() - 2, h - 1 - xy[:, 1].min() + 2
    inside = (cols >= x0) & (cols <= x1) & (rows >= y0) & (rows <= y1)
    assert inside.mean() > 0.99
    # an edit then reaches the whole left material through the solve, never the right
    inf = doc.influence_of(doc.constraints[0].cid)
    assert inf[texel(400, 100)] > 0.5 and inf[texel(400, 400)] < 0.05
    image0 = grab(win)
    doc.set_edit(doc.constraints[0].cid, "base_color", "scale", [0.5, 0.5, 0.5])
    qtbot.waitUntil(win.idle, timeout=60000)
    image1 = grab(win)
    far_left, right = display_of(win, [texel(450, 100), texel(450, 400)])
    assert (pixel(win, image0, far_left) - pixel(win, image1, far_left)).min() > 10
    assert np.abs(pixel(win, image0, right) - pixel(win, image1, right)).max() <= 1


def test_passes_made_in_workers_end_as_one_full_shading_and_the_heatmap_as_its_nodes(
        qtbot, tmp_path, texture_set, monkeypatch):
    """Every texture pass in a worker (as on large sets): the GUI thread only puts the
    units' colours in the palette the texture is drawn through. After a stroke's solve
    the view shows exactly a fresh shading with the tint, and the influence view's
    texels are its node colours, drawn through the texels' nodes."""
    from appedit_viz.analysis.influence import map_scalars
    from appedit_viz.qt import model_view
    from appedit_viz.qt.analysis import influence_view
    from appedit_viz.render.shading import overlay

    monkeypatch.setattr(model_view, "PASS_UNITS_AT_ONCE", -1)
    win = open_in_window(qtbot, tmp_path, texture_set)
    try:
        view, doc = win.view, win.doc
        qtbot.waitUntil(lambda: not view.shading_pending(), timeout=30000)
        assert view.actor.shows_units  # drawn through its units: no texel gathered
        view.set_radius(8.0)
        doc.add_constraint(edits={"base_color": {"scale": [0.5, 0.5, 0.5]}})
        ends = display_of(win, [texel(120, 60), texel(120, 180)])
        solves = win.controller.solve_count
        stroke(qtbot, win, [ends[0] + (ends[1] - ends[0]) * t for t in np.linspace(0, 1, 12)])
        qtbot.waitUntil(lambda: win.controller.solve_count > solves and win.idle()
                        and not view.shading_pending(), timeout=60000)
        assert view.shown_token == doc.influence_token
        kept = view.texel_shader.shader
        normals = doc.dataset.extras["normals"]
        fresh = Shader(doc.model, np.zeros((doc.n_samples, 3)), normals, kept.intensity)
        fresh.set_light(kept.light)
        fresh.set_eye(kept.eye)
        base = fresh.colours(doc.displayed_params())
        labels = doc.labels()
        colours = np.array([c.colour for c in doc.constraints]).reshape(-1, 3)
        np.testing.assert_array_equal(view.actor.texel_rgb(), overlay(base, labels, colours))
        edited = np.abs(base.astype(int) - fresh.colours(doc.dataset.params)).max(axis=1)
        assert (edited > 10).mean() > 0.3  # the edit reached beyond the swath
        # texels painted while a pass runs in its worker keep their tint when the pass's
        # buffer is swapped in (the worker tinted the painted texels it knew of)
        late = np.arange(texel(300, 300), texel(300, 340))
        seen = []
        finish = view._finish_pass

        def paint_then_finish(done, generation, worker=None):
            if seen or worker is None:
                return finish(done, generation, worker)
            doc.begin_stroke()
            doc.stroke_paint(late)
            finish(done, generation, worker)
            seen.append((view.actor.texel_rgb()[late], view._base_rgb[late]))
            doc.end_stroke()

        view._finish_pass = paint_then_finish
        node_rows = np.array([doc.node_influence(c.cid) for c in doc.constraints])
        doc.set_influence([c.cid for c in doc.constraints], node_rows * 0.5, doc.mask_revision,
                          final=False, reduction=doc.influence_reduction)
        qtbot.waitUntil(lambda: bool(seen), timeout=30000)
        shown, base = seen[0]
        colours = np.array([c.colour for c in doc.constraints]).reshape(-1, 3)
        active = doc.index_of(doc.active_constraint.cid)
        np.testing.assert_array_equal(shown, overlay(base, np.full(late.size, active), colours))
        assert (shown != base).any(axis=1).all()
        qtbot.waitUntil(lambda: win.idle() and not view.shading_pending(), timeout=60000)
        # the influence view: one colour per node, gathered to every texel
        iv = win.findChild(influence_view.InfluenceView)
        iv.refresh()
        assert iv.actor.shows_units
        red = doc.influence_reduction
        u = doc.node_influence(doc.active_constraint.cid)
        p = iv.params
        np.testing.assert_array_equal(iv.actor.texel_rgb(),
                                      map_scalars(u, p.vmin, p.vmax, p.colormap)[red.node_of])
    finally:
        close_window(win)


def test_a_window_deleted_while_a_pass_runs_in_its_worker_goes_quietly(
        qtbot, tmp_path, texture_set, monkeypatch):
    """The pass's thread is not the view's child: deleting the window while it runs
    neither destroys a running thread (Qt would abort) nor shows the pass anywhere."""
    import threading

    from PyQt6 import sip
    from PyQt6.QtCore import QSettings

    from appedit_viz.model.autosave import Autosave
    from appedit_viz.qt import model_view
    from appedit_viz.qt.app import MainWindow
    from appedit_viz.render.texel_shading import UnitPass

    monkeypatch.setattr(model_view, "PASS_UNITS_AT_ONCE", -1)
    # not handed to qtbot, which would close it again after it was deleted
    settings = QSettings(str(tmp_path / "settings.ini"), QSettings.Format.IniFormat)
    win = MainWindow(settings=settings, autosave=Autosave(tmp_path / "autosave"))
    win.resize(1200, 800)
    win.show()
    qtbot.waitExposed(win)
    win.open_in_background(texture_set, remember=False)
    qtbot.waitUntil(lambda: win.doc is not None and win.idle(), timeout=120000)
    view = win.view
    qtbot.waitUntil(lambda: not view.shading_pending(), timeout=30000)
    hold, entered = threading.Event(), threading.Event()
    run = UnitPass.run

    def held(self, *args):
        entered.set()
        hold.wait(30)
        return run(self, *args)

    monkeypatch.setattr(UnitPass, "run", held)
    doc = win.doc
    cid = doc.add_constraint(edits={"base_color": {"scale": [0.5, 0.5, 0.5]}}).cid
    qtbot.waitUntil(lambda: not view.shading_pending(), timeout=30000)
    red = doc.propagator.reduction()
    rows = np.linspace(0.0, 1.0, red.n_nodes)[None]
    doc.set_influence([cid], rows, doc.mask_revision, final=False, reduction=red)
    qtbot.waitUntil(entered.is_set, timeout=30000)
    worker = view._pass_worker
    assert worker is not None and worker.isRunning()
    close_window(win)
    win.deleteLater()
    qtbot.wait(100)
    assert sip.isdeleted(view)
    hold.set()
    qtbot.waitUntil(lambda: sip.isdeleted(worker), timeout=30000)  # finished, then deleted


def test_light_moves_re_shade_every_unit_in_a_worker_and_the_latest_light_wins(
        qtbot, tmp_path, texture_set, monkeypatch):
    """On a large set a light move re-shades every unit in a worker; moves made while one
    runs make it stale (its colours are dropped) and the next one shades the latest
    light, so the view ends exactly as a fresh shading under it, tint included."""
    import threading

    from appedit_viz.qt import model_view
    from appedit_viz.render.shading import overlay
    from appedit_viz.render.texel_shading import FullPass

    monkeypatch.setattr(model_view, "PASS_UNITS_AT_ONCE", -1)
    win = open_in_window(qtbot, tmp_path, texture_set)
    try:
        view, doc = win.view, win.doc
        qtbot.waitUntil(lambda: not view.shading_pending(), timeout=30000)
        doc.add_constraint()
        doc.begin_stroke()
        doc.stroke_paint(np.arange(texel(100, 100), texel(100, 200)))
        doc.end_stroke()
        qtbot.waitUntil(lambda: win.idle() and not view.shading_pending(), timeout=60000)
        before = view.actor.texel_rgb()
        hold, entered, runs = threading.Event(), threading.Event(), []
        run = FullPass.run

        def held(self):
            runs.append(self)
            entered.set()
            hold.wait(30)
            return run(self)

        monkeypatch.setattr(FullPass, "run", held)
        doc.set_light(np.array([0.6, 0.2, 0.7]))
        qtbot.waitUntil(entered.is_set, timeout=30000)
        assert view.shading_pending()
        np.testing.assert_array_equal(view.actor.texel_rgb(), before)  # not yet re-shaded
        doc.set_light(np.array([-0.5, 0.3, 0.8]))  # while the first runs: it is stale
        hold.set()
        qtbot.waitUntil(lambda: not view.shading_pending(), timeout=30000)
        assert len(runs) == 2  # the stale one and the latest, nothing in between
        kept = view.texel_shader.shader
        np.testing.assert_allclose(kept.light, np.array([-0.5, 0.3, 0.8]) / np.linalg.norm(
            [-0.5, 0.3, 0.8]))
        fresh = Shader(doc.model, np.zeros((doc.n_samples, 3)), doc.dataset.extras["normals"],
                       kept.intensity)
        fresh.set_light(kept.light)
        fresh.set_eye(kept.eye)
        colours = np.array([c.colour for c in doc.constraints]).reshape(-1, 3)
        expected = overlay(fresh.colours(doc.displayed_params()), doc.labels(), colours)
        after = view.actor.texel_rgb()
        np.testing.assert_array_equal(after, expected)
        assert (np.abs(after.astype(int) - before).max(axis=1) > 3).mean() > 0.9
    finally:
        close_window(win)


def test_the_heatmap_draws_a_preview_after_the_model_view_drew_it(qtbot, opened, monkeypatch):
    """Where the model view reports its frames, the influence view redraws a solve's
    preview only once the model view drew that preview (or FRAME_HOLD_SECONDS passed), so
    the first preview's texture pass and frame run first; a result is drawn at once."""
    import time

    from appedit_viz.qt.analysis import influence_view

    win = opened
    view, doc = win.view, win.doc
    iv = win.findChild(influence_view.InfluenceView)
    c = doc.add_constraint(edits={"base_color": {"scale": [0.5, 0.5, 0.5]}})
    doc.set_active(doc.index_of(c.cid))
    qtbot.waitUntil(lambda: win.idle() and not view.shading_pending(), timeout=30000)
    qtbot.wait(300)
    order: list[tuple[str, int, float]] = []
    doc.events.drawn.connect(lambda token: order.append(("drawn", token, time.perf_counter())))
    label = iv._label  # every redraw ends there (the timer holds the bound refresh)

    def logged(*args) -> None:
        order.append(("heatmap", doc.influence_token, time.perf_counter()))
        label(*args)

    iv._label = logged
    red = doc.influence_reduction
    m = red.n_nodes if red is not None else doc.n_samples

    def preview(value: float) -> tuple[int, float]:
        assert doc.set_influence([c.cid], np.full((1, m), value), doc.mask_revision,
                                 final=False, reduction=red)
        token, sent = doc.influence_token, time.perf_counter()
        qtbot.waitUntil(lambda: any(k == "heatmap" and t == token for k, t, _ in order),
                        timeout=10000)
        return token, sent

    monkeypatch.setattr(influence_view, "FRAME_HOLD_SECONDS", 3.0)  # only a frame releases it
    token, sent = preview(0.25)
    shown = next(i for i, (k, t, _) in enumerate(order) if k == "heatmap" and t == token)
    assert any(k == "drawn" and t >= token for k, t, _ in order[:shown]), order
    assert order[shown][2] - sent < 2.0, order
    if red is not None:
        np.testing.assert_array_equal(iv._values[0], np.full(m, 0.25))
    # no frame reported: the preview is drawn once FRAME_HOLD_SECONDS passed, not before
    monkeypatch.setattr(influence_view, "FRAME_HOLD_SECONDS", 0.4)
    monkeypatch.setattr(view, "_report_drawn", lambda: None)
    qtbot.wait(500)
    token, sent = preview(0.5)
    at = next(a for k, t, a in order if k == "heatmap" and t == token)
    assert at - sent >= 0.4 - 0.02
    # a result is drawn at once
    qtbot.wait(500)
    order.clear()
    assert doc.set_influence([c.cid], np.full((1, m), 0.75), doc.mask_revision, reduction=red)
    sent = time.perf_counter()
    qtbot.waitUntil(lambda: any(k == "heatmap" for k, _t, _a in order), timeout=10000)
    assert order[-1][2] - sent < 0.4


def test_a_set_just_opened_shows_its_zero_heatmap_through_its_units(opened):
    """Before any constraint the heatmap is 0 everywhere: it is drawn through the
    texture's units with one palette colour, and no per-texel colours are made (at 4K
    they were a 16.7 M-texel colour map and upload on the GUI thread)."""
    from appedit_viz.analysis.influence import map_scalars
    from appedit_viz.qt.analysis import influence_view

    win = opened
    iv = win.findChild(influence_view.InfluenceView)
    assert iv.label.text().startswith("no constraint")
    assert iv.actor.shows_units and iv.actor._texels is None
    assert win.view.actor._texels is None  # nor in the model view, shown through units
    p = iv.params
    zero = map_scalars(np.zeros(1), p.vmin, p.vmax, p.colormap)[0]
    shown = iv.actor.texel_rgb()
    assert shown.shape == (SIZE * SIZE, 3)
    np.testing.assert_array_equal(shown, np.broadcast_to(zero, shown.shape))
    np.testing.assert_array_equal(iv.values, np.zeros(SIZE * SIZE))


def test_a_preview_starts_its_texture_pass_when_applied(qtbot, tmp_path, texture_set,
                                                        monkeypatch):
    """A solve's preview of a texture starts the view's pass in its worker while it is
    applied, not after the GUI thread's queued events (the refresh timer); a result
    still goes through the timer. Either way the view ends as a fresh shading."""
    from appedit_viz.qt import model_view

    monkeypatch.setattr(model_view, "PASS_UNITS_AT_ONCE", -1)
    win = open_in_window(qtbot, tmp_path, texture_set)
    try:
        view, doc = win.view, win.doc
        cid = doc.add_constraint(edits={"base_color": {"scale": [0.5, 0.5, 0.5]}}).cid
        qtbot.waitUntil(lambda: win.idle() and not view.shading_pending(), timeout=30000)
        red = doc.propagator.reduction()
        rows = np.linspace(0.0, 1.0, red.n_nodes)[None]
        started = []
        doc.events.influence.connect(lambda *_: started.append(view._pass_worker is not None))
        doc.set_influence([cid], rows, doc.mask_revision, final=False, reduction=red)
        assert started == [True]  # no event was processed in between
        assert not view._influence_timer.isActive()
        qtbot.waitUntil(lambda: not view.shading_pending(), timeout=30000)
        assert view.shown_token == doc.influence_token
        doc.set_influence([cid], rows * 0.5, doc.mask_revision, reduction=red)
        assert started == [True, False] and view._influence_timer.isActive()
        qtbot.waitUntil(lambda: not view.shading_pending() and view.shown_token
                        == doc.influence_token, timeout=30000)
        kept = view.texel_shader.shader
        fresh = Shader(doc.model, np.zeros((doc.n_samples, 3)), doc.dataset.extras["normals"],
                       kept.intensity)
        fresh.set_light(kept.light)
        fresh.set_eye(kept.eye)
        np.testing.assert_array_equal(view._base_rgb[np.arange(doc.n_samples)],
                                      fresh.colours(doc.displayed_params()))
    finally:
        close_window(win)
