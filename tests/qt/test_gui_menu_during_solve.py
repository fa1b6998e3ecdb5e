"""A menu opens at once while a solve of a 1M-texel texture set runs.

A generated 1024 x 1024 set (two materials, 8-bit maps with code noise, as
real sets are) is opened the user's way; a stroke starts a solve, and while
it runs a click on the View menu is posted to the event loop, as a user's
click is. Clicks keep coming while the solve runs, and each menu must be on screen
within the bound: the worker solves, and what the GUI thread does per preview
is cut into slices (the changed nodes' appearance units re-shaded, the texels
gathered from their colours, a block at a time, then one frame). Strong code
noise makes most texels an appearance of their own, so a preview re-shades a
large share of the million texels' units. A click then waits for at most the
slice or the frame being drawn: the bound, 0.3 s on a quiet machine (gauge
about 3 ms, scaled by the gauge below), is three times the issue's 100 ms,
for the software-rendered frames of the whole window that a menu waits
behind.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from guihelpers import close_window, display_of, machine_gauge, open_in_window, stroke
from PIL import Image
from PyQt6.QtCore import QTimer

pytestmark = pytest.mark.gui
SIZE = 1024  # 1,048,576 texels
BOUND_SECONDS = 0.3  # on a quiet machine (gauge about 3 ms); scaled by the gauge below


@pytest.fixture
def big_set(tmp_path):
    folder = tmp_path / "set"
    folder.mkdir()
    rng = np.random.default_rng(11)
    left = np.arange(SIZE)[None, :] < SIZE // 2
    albedo = np.where(left[..., None], [200, 120, 60], [60, 110, 190]).astype(np.int64)
    albedo = albedo + rng.integers(-20, 21, (SIZE, SIZE, 3))
    Image.fromarray(np.clip(albedo, 0, 255).astype(np.uint8)).save(folder / "albedo.png")
    rough = (np.where(left, 90, 160) + rng.integers(-10, 11, (SIZE, SIZE))).astype(np.uint8)
    Image.fromarray(rough).save(folder / "roughness.png")
    return folder


def test_the_view_menu_opens_within_the_bound_while_a_solve_runs(qtbot, tmp_path, big_set):
    win = open_in_window(qtbot, tmp_path, big_set, timeout_ms=180000)
    try:
        doc = win.doc
        assert doc.n_samples == SIZE * SIZE
        # Jacobi-CG: many cheap iterations, so the solve is still running when the click comes
        doc.set_settings(solver="jacobi")
        qtbot.waitUntil(win.idle, timeout=180000)
        doc.add_constraint(edits={"base_color": {"scale": 0.5}})
        texels = [r * SIZE + c for r, c in [(500, 100), (520, 200), (540, 300), (560, 380)]]
        stroke(qtbot, win, display_of(win, np.asarray(texels))[:, :2])
        sched = win.controller.scheduler
        qtbot.waitUntil(lambda: sched.solve_job is not None and sched.solve_job.is_running(),
                        timeout=60000)
        menu = next(a.menu() for a in win.menuBar().actions() if a.text().strip("&") == "View")
        pos = win.menuBar().mapToGlobal(win.menuBar().actionGeometry(menu.menuAction())
                                        .bottomLeft())
        latencies, posted = [], [0.0]

        def shown() -> None:
            latencies.append(time.perf_counter() - posted[0])
            QTimer.singleShot(0, menu.hide)
            if sched.solve_job is not None and sched.solve_job.is_running():
                QTimer.singleShot(20, click)

        def click() -> None:  # queued, as a user's click is: it waits for the event loop
            posted[0] = time.perf_counter()
            QTimer.singleShot(0, lambda: menu.popup(pos))

        menu.aboutToShow.connect(shown)
        gauge = machine_gauge()  # before and after: the load may change while it runs
        click()
        qtbot.waitUntil(lambda: win.idle() and not menu.isVisible(), timeout=180000)
        # clicks kept coming while the solve ran, its previews included
        assert len(latencies) >= 5
        gauge = max(gauge, machine_gauge())
        bound = BOUND_SECONDS * max(1.0, gauge / 0.003)
        print(f"menu waits over {len(latencies)} clicks: worst "
              f"{', '.join(f'{w * 1000:.0f}' for w in sorted(latencies)[-3:])} ms, median "
              f"{np.median(latencies) * 1000:.0f} ms; gauge {gauge * 1000:.1f} ms, "
              f"bound {bound * 1000:.0f} ms")
        assert max(latencies) < bound, (
            f"the menu took {max(latencies) * 1000:.0f} ms (bound {bound * 1e3:.0f})")
    finally:
        close_window(win)
