"""Strokes are strokes, and the window does nothing when nothing happens.

Real mouse events on the VTK widget (pytest-qt); the swath is checked in
texture space (one connected component) and the idle cost with the process
CPU clock and a count of VTK renders.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from guihelpers import display_of, to_qt, widget_of
from PyQt6.QtCore import Qt
from PyQt6.QtTest import QTest
from scipy import ndimage

pytestmark = pytest.mark.gui


def _path(window, steps: int = 60) -> np.ndarray:
    """A zigzag of four legs across the texture, in VTK display pixels."""
    corners = display_of(window, np.array([0, 64 * 64 - 1]))
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    t = np.linspace(0.0, 1.0, steps)
    u = 0.1 + 0.8 * np.abs(((4 * t + 1) % 2) - 1)  # 0.1 -> 0.9 -> 0.1 ... four times
    v = 0.15 + 0.7 * t
    return np.column_stack([lo[0] + u * (hi[0] - lo[0]), lo[1] + v * (hi[1] - lo[1])])


def test_fast_drag_paints_one_connected_swath_including_its_end(qtbot, window):
    view = window.view
    path = _path(window)
    pitch = np.linalg.norm(np.diff(display_of(window, np.array([0, 1])), axis=0))
    view.set_radius(1.1 * pitch)
    spacing = np.linalg.norm(np.diff(path, axis=0), axis=1)
    # stamps at the events alone would leave gaps between most of them
    assert (spacing > 2 * view.radius).mean() > 0.9
    w = widget_of(window)
    qtbot.mousePress(w, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier,
                     to_qt(window, path[0]))
    for p in path[1:-1]:
        QTest.mouseMove(w, to_qt(window, p))
    # released without a move event at the last point: the end must still be painted
    qtbot.mouseRelease(w, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier,
                       to_qt(window, path[-1]))
    mask = window.doc.constraints[0].mask.reshape(64, 64)
    _, components = ndimage.label(mask, structure=np.ones((3, 3)))
    assert components == 1, "\n".join("".join(".#"[int(v)] for v in row) for row in mask)
    display = display_of(window, np.arange(64 * 64))
    for p in (path[0], path[len(path) // 2], path[-1]):
        nearest = int(np.argmin(np.linalg.norm(display - p, axis=1)))
        assert mask.ravel()[nearest]
    # the swath is about two radii wide, not the whole texture
    texel = np.linalg.norm(display[1] - display[0])
    length = spacing[:-1].sum() / texel
    assert mask.sum() < 4 * length * (2 * view.radius / texel + 2)
    # and what was painted is what is shown: painted texels carry the tint
    shown = view.actor.texel_rgb().reshape(64, 64, 3).astype(int)
    view.doc.set_show_original(True)
    plain = view.actor.texel_rgb().reshape(64, 64, 3).astype(int)
    diff = np.abs(shown - plain).sum(axis=2) > 0
    assert np.array_equal(diff, mask)


def test_idle_window_neither_renders_nor_burns_cpu(qtbot, window):
    renders = []
    for plotter in (window.view.plotter, *[v.plotter for v in _influence_views(window)]):
        plotter.render_window.AddObserver("StartEvent", lambda *_: renders.append(1))
    qtbot.wait(500)  # let anything already queued settle
    renders.clear()
    cpu0, wall0 = time.process_time(), time.perf_counter()
    qtbot.wait(2000)
    cpu = (time.process_time() - cpu0) / (time.perf_counter() - wall0)
    assert renders == []
    assert cpu < 0.02, f"idle CPU {cpu:.1%} of a core"
    # and a change still renders
    window.view.set_radius(20.0)
    qtbot.waitUntil(lambda: len(renders) > 0, timeout=2000)


def _influence_views(window):
    from appedit_viz.qt.analysis.influence_view import InfluenceView

    return window.findChildren(InfluenceView)
