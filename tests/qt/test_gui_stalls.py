"""The GUI thread stays free while a solve runs: previews in slices, shown right at the end.

A 40k-sample texture (more rows than one shading slice): a solve's previews
and result are re-shaded a slice per event-loop turn, and what the window ends
showing is exactly one full shading of the document. A 10 ms probe timer
measures how late the event loop answers while the solve runs.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from guihelpers import (
    bound_window,
    close_window,
    display_of,
    machine_gauge,
    open_in_window,
    paint,
    stroke,
)
from PyQt6.QtCore import QTimer

from appedit_viz.core.interchange import write_npz
from appedit_viz.qt import model_view
from appedit_viz.render.shading import Shader, overlay

pytestmark = pytest.mark.gui
SIZE = 200  # 40,000 samples: a change of every row takes several slices


@pytest.fixture
def big_window(qtbot, tmp_path, monkeypatch):
    from appedit_builtins.demos.patches import make_patches
    # the per-sample shading meshes and point sets use (a texture shades per appearance)
    monkeypatch.setattr(model_view.ModelView, "per_appearance", False)

    path = tmp_path / "patches.npz"
    write_npz(path, make_patches(size=SIZE, seed=3, count=8))
    win = bound_window(qtbot, tmp_path, path, timeout_ms=120000)
    yield win
    close_window(win)


def _settled(win) -> bool:
    return win.idle() and not win.view.shading_pending()


def test_a_solve_is_reshaded_in_slices_and_ends_as_one_full_shading(qtbot, big_window):
    win, view = big_window, big_window.view
    slices = []
    shade = view._shade_slice

    def counted():
        before = int(view._queued.sum())
        shade()
        slices.append(before - int(view._queued.sum()))

    view._shade_timer.timeout.disconnect()
    view._shade_timer.timeout.connect(counted)
    labels = win.doc.dataset.extras["labels"]
    solved = win.controller.solve_count
    paint(win.doc, np.flatnonzero(labels == 1)[::50], {"kd": {"scale": 0.3}})
    paint(win.doc, np.flatnonzero(labels == 0)[::500], {"ks": {"scale": 3.0}})
    qtbot.waitUntil(lambda: win.controller.solve_count > solved and _settled(win),
                    timeout=120000)
    n = win.doc.n_samples
    # the solve changed most of the surface, a slice at a time, each bounded
    assert len(slices) >= 2 and sum(slices) >= n // 2
    assert max(slices) <= 16 * model_view.SHADE_CHUNK_ROWS
    # and what is shown is exactly a fresh full shading with the tint on top
    fresh = Shader(win.doc.model, view.geometry.points, view.geometry.normals,
                   win.doc.light_intensity)
    fresh.set_light(win.doc.light)
    fresh.set_eye(view.shader.eye)
    rgb = fresh.colours(win.doc.displayed_params()).copy()
    colours = np.array([c.colour for c in win.doc.constraints])
    np.testing.assert_array_equal(view.actor.texel_rgb(),
                                  overlay(rgb, win.doc.labels(), colours))
    # the edit is visible where the influence reached, not only where it was painted
    influenced = (win.doc.influence_matrix()[0] > 0.5) & (win.doc.labels() < 0)  # paint
    plain = fresh.colours(win.doc.dataset.params.copy())
    assert influenced.sum() > 1000
    assert (np.abs(rgb[influenced].astype(int) - plain[influenced]).max(axis=1) > 5).mean() > 0.9


def test_the_event_loop_answers_while_a_stroke_is_solved(qtbot, big_window):
    win = big_window
    labels = win.doc.dataset.extras["labels"]
    win.doc.add_constraint(edits={"kd": {"scale": 0.3}})
    pts = display_of(win, np.flatnonzero(labels == 1)[::400][:8])
    probe, late, last = _probe()
    solved = win.controller.solve_count
    stroke(qtbot, win, pts)
    last[0] = time.perf_counter()
    probe.start()
    qtbot.waitUntil(lambda: win.controller.solve_count > solved and _settled(win),
                    timeout=120000)
    qtbot.wait(100)  # a solve and its previews may settle within a few ticks
    probe.stop()
    assert len(late) > 5
    # a quiet machine's gauge is about 3 ms; on a loaded one everything is slower
    bound = 0.15 * max(1.0, machine_gauge() / 0.003)
    assert max(late) < bound, f"event loop stalled {max(late) * 1000:.0f} ms"


def _probe():
    """A 10 ms timer whose lateness at each tick is how long the event loop stalled."""
    late, last = [], [time.perf_counter()]

    def tick():
        now = time.perf_counter()
        late.append(now - last[0] - 0.01)
        last[0] = now

    timer = QTimer()
    timer.setInterval(10)
    timer.timeout.connect(tick)
    return timer, late, last


def test_an_alpha_change_on_a_1k_texture_set_leaves_the_event_loop_answering(
        qtbot, tmp_path, shared_data):
    """A new graph with alpha > 0 splits a million texels' shading units by node: the
    split and its first shading run in a worker, and the window then shows exactly a
    fresh shading of the split units (the edit confined by the new influences)."""
    from appedit_viz.qt.analysis.docks import analysis_context

    metal = shared_data / "ambientcg_metal030"
    if not metal.is_dir():
        pytest.skip("../shared/data/ambientcg_metal030 is not present")
    win = open_in_window(qtbot, tmp_path, metal)
    try:
        doc, view = win.doc, win.view
        rows, cols = view.geometry.grid_shape
        block = (np.arange(rows)[:, None] // 64 % 4 == 1) & (np.arange(cols)[None, :] < 300)
        solved = win.controller.solve_count
        paint(doc, np.flatnonzero(block.ravel())[::7], {"base_color": {"scale": 0.3}})
        qtbot.waitUntil(lambda: win.controller.solve_count > solved and _settled(win),
                        timeout=120000)
        qtbot.wait(200)  # the solve's last refresh and frame are not the rebuild's
        ctx, timer, late, last = analysis_context(win), *_probe()
        g = ctx.params.graph
        solved = win.controller.solve_count
        last[0] = time.perf_counter()
        timer.start()
        ctx.set_graph(0.05, g.neighbors, g.transfer)
        qtbot.waitUntil(lambda: doc.graph_settings.alpha == 0.05, timeout=5000)
        qtbot.waitUntil(lambda: win.controller.solve_count > solved and _settled(win),
                        timeout=120000)
        timer.stop()
        assert len(late) > 10
        # issue 18's bound on a quiet machine (gauge about 3 ms), scaled on a loaded one
        bound = 0.1 * max(1.0, machine_gauge() / 0.003)
        assert max(late) < bound, f"event loop stalled {max(late) * 1000:.0f} ms (bound " \
            f"{bound * 1000:.0f} ms)"
        _assert_split_and_freshly_shaded(win)
    finally:
        close_window(win)


def _assert_split_and_freshly_shaded(win, more_units: bool = True) -> None:
    """The split shader is in use (with more units than before, when ``more_units``), no
    unit spans two of the new graph's nodes, and the window shows a fresh shading of
    the displayed parameters, tint on top."""
    doc, view = win.doc, win.view
    shader = view._unit_shader()
    assert shader is not view.texel_shader
    assert shader.units.n_units > view.texel_shader.units.n_units or not more_units
    node_of = doc.propagator.reduction().node_of[view.geometry.samples]
    first = np.full(shader.units.n_units, -1)
    first[shader.units.unit_of] = node_of
    np.testing.assert_array_equal(first[shader.units.unit_of], node_of)
    kept = shader.shader
    normals = shader.units.normals[shader.units.unit_of]
    fresh = Shader(doc.model, np.zeros_like(normals), normals, kept.intensity, kept.exposure)
    fresh.set_light(kept.light)
    fresh.set_eye(kept.eye)
    samples = view.geometry.samples
    expected = fresh.colours(doc.displayed_params()[samples])
    colours = np.array([c.colour for c in doc.constraints])
    np.testing.assert_array_equal(view.actor.texel_rgb(),
                                  overlay(expected, doc.labels()[samples], colours))


def test_a_split_shaded_for_edits_no_longer_shown_is_reshaded_off_the_gui_thread(
        qtbot, tmp_path, monkeypatch):
    """The new graph's split is held in its worker while the edit changes: the shading
    it brings is stale, and its units are then re-shaded by a texture pass in a worker
    (no GUI-thread re-shade covers a third of them; re-shading the stale split at once
    covers all), ending equal to a fresh shading."""
    import threading

    from appedit_builtins.demos.patches import make_patches
    from appedit_viz.qt.analysis.docks import analysis_context
    from appedit_viz.render.texel_shading import TexelShader

    path = tmp_path / "patches.npz"
    write_npz(path, make_patches(size=300, seed=3, count=8))  # 90,000 texels
    win = bound_window(qtbot, tmp_path, path, timeout_ms=120000)
    release = threading.Event()
    split = model_view.split_shader
    monkeypatch.setattr(model_view, "split_shader",
                        lambda *a: (release.wait(60), split(*a))[1])
    calls: list[tuple[int, float]] = []  # (units re-shaded, CPU seconds) per update
    update = TexelShader.update

    def timed_update(shader, doc, units=None):
        c0 = time.thread_time()
        try:
            return update(shader, doc, units)
        finally:
            if threading.current_thread() is threading.main_thread():
                calls.append((shader.units.n_units if units is None else len(units),
                              time.thread_time() - c0))

    monkeypatch.setattr(TexelShader, "update", timed_update)
    try:
        doc, view = win.doc, win.view
        c = paint(doc, np.arange(0, 90_000, 37), {"kd": {"scale": [0.3, 0.6, 1.0]}})
        qtbot.waitUntil(lambda: _settled(win) and win.controller.solve_count > 0,
                        timeout=120000)
        ctx, timer, late, last = analysis_context(win), *_probe()
        g = ctx.params.graph
        ctx.set_graph(0.05, g.neighbors, g.transfer)
        qtbot.waitUntil(lambda: view._split_job is not None, timeout=60000)
        doc.set_edit(c.cid, "kd", "scale", [0.3, 1.5, 0.6])  # the held split's snapshot is old
        calls.clear()
        last[0] = time.perf_counter()
        timer.start()
        release.set()
        qtbot.waitUntil(lambda: _settled(win) and view._split_job is None, timeout=120000)
        timer.stop()
        n_units = view._unit_shader().units.n_units
        assert all(n < n_units / 3 for n, _ in calls), calls
        bound = 0.1 * max(1.0, machine_gauge() / 0.003)
        assert max(late) < bound, f"event loop stalled {max(late) * 1000:.0f} ms (bound " \
            f"{bound * 1000:.0f} ms)"
        _assert_split_and_freshly_shaded(win, more_units=False)  # a texel a unit already
    finally:
        release.set()
        close_window(win)
