"""A stroke's solve waits, after its first preview, until the window has drawn it."""

from __future__ import annotations

import time

import numpy as np
import pytest
from guihelpers import bound_window, close_window, paint

from appedit_viz.core.interchange import write_npz
from appedit_viz.model import painting

pytestmark = pytest.mark.gui


def _stroke_events(qtbot, win, rows: np.ndarray, edit: dict) -> list[tuple[str, int, float]]:
    """Paint ``rows`` with ``edit`` and wait for the solve and its last frame; the
    previews, the result and the frames reported meanwhile, in order."""
    doc = win.doc
    events: list[tuple[str, int, float]] = []

    def influence(final: bool) -> None:
        events.append(("final" if final else "preview", doc.influence_token, time.perf_counter()))

    def drawn(token: int) -> None:
        events.append(("drawn", token, time.perf_counter()))

    doc.events.influence.connect(influence)
    doc.events.drawn.connect(drawn)
    try:
        solved = win.controller.solve_count
        paint(doc, rows, edit)
        qtbot.waitUntil(lambda: win.idle() and win.controller.solve_count > solved
                        and win.view.shown_token == doc.influence_token
                        and events[-1][:2] == ("drawn", doc.influence_token), timeout=120000)
    finally:
        doc.events.influence.disconnect(influence)
        doc.events.drawn.disconnect(drawn)
    return events


def _assert_waited_for_first_frame(events: list[tuple[str, int, float]], token: int) -> None:
    """Nothing but frames between the first preview and the frame that showed it."""
    kinds = [kind for kind, _, _ in events]
    first = kinds.index("preview")
    shown = events[first][1]
    drawn = next(i for i, (kind, t, _) in enumerate(events) if kind == "drawn" and t >= shown)
    later = [i for i, kind in enumerate(kinds) if i > first and kind != "drawn"]
    assert later and all(i > drawn for i in later), events  # the final result too
    assert kinds[-1] == "drawn" and events[-1][1] == token


def test_a_strokes_solve_sends_nothing_more_until_its_first_preview_is_on_screen(
        qtbot, tmp_path, monkeypatch):
    """The model view reports each frame's influences (``Document.events.drawn``); the
    solve of a stroke, the window's first included, sends its next preview, and ends,
    only after the frame of its first preview was reported (the bound is lifted, so
    only the frame can end the wait), and the window ends showing the finished solve."""
    from appedit_builtins.demos.patches import make_patches

    monkeypatch.setattr(painting, "FRAME_WAIT_SECONDS", 60.0)
    path = tmp_path / "patches.npz"
    write_npz(path, make_patches(size=160, seed=3, count=8))  # a texture: a pass per preview
    win = bound_window(qtbot, tmp_path, path, timeout_ms=120000)
    try:
        for rows, edit in ((np.arange(0, 4000, 7), {"kd": {"scale": [0.3, 0.6, 1.0]}}),
                           (np.arange(20_000, 24_000, 5), {"kd": {"scale": [1.0, 0.4, 0.2]}})):
            events = _stroke_events(qtbot, win, rows, edit)
            _assert_waited_for_first_frame(events, win.doc.influence_token)
    finally:
        close_window(win)
