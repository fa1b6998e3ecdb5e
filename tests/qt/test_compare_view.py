"""The compare layout: several methods on the same strokes, scored, cameras linked."""

from __future__ import annotations

import numpy as np
import pytest
from guihelpers import paint

pytestmark = pytest.mark.gui

SOLVE_TIMEOUT = 60000


def _compare_ready(view, names):
    return all(n in view.results for n in names)


def _painted_and_compared(qtbot, win):
    """The compare layout, a red stroke (kd halved) on patch 1 and a blue one on the
    background, once the solve and the compare panes' methods have finished."""
    doc = win.doc
    win.apply_layout("compare")
    view = win.analysis_docks["compareDock"].widget()
    labels = doc.dataset.extras["labels"]
    solved = win.controller.solve_count
    red = paint(doc, np.flatnonzero(labels == 1)[::40], {"kd": {"scale": 0.5}})
    blue = paint(doc, np.flatnonzero(labels == 0)[::300])
    qtbot.waitUntil(lambda: win.controller.solve_count > solved and win.idle(),
                    timeout=SOLVE_TIMEOUT)
    qtbot.waitUntil(lambda: _compare_ready(view, ["appwand", "kmeans", "image-space"]),
                    timeout=SOLVE_TIMEOUT)
    return view, red, blue


def test_compare_layout_shows_each_method_scored_and_switches_the_model_edit(qtbot, window):
    from appedit_viz.analysis.influence import dominant_colours
    from appedit_viz.core.methods.scoring import score

    win, doc = window, window.doc
    view, red, blue = _painted_and_compared(qtbot, win)
    dock = win.analysis_docks["compareDock"]
    assert dock.isVisible() and not win.analysis_docks["influenceDock"].isVisible()
    assert [p.method.currentText() for p in view.panes] == ["appwand", "kmeans", "image-space"]
    labels = doc.dataset.extras["labels"]
    cids = [red.cid, blue.cid]
    own = np.array([doc.influence_of(c) for c in cids])
    colours = np.array([red.colour, blue.colour])
    constraints = [doc.constraint(c).to_core(doc.model) for c in cids]
    for pane in view.panes:
        name = pane.method.currentText()
        values = view.results[name][0]
        expected = score(np.argmax(values, axis=0), labels, constraints)
        assert pane.title.text() == (f"{name}: worst class {expected['worst_class']} "
                                     f"{expected['worst_accuracy']:.3f}, overall "
                                     f"{expected['accuracy']:.3f}")
        np.testing.assert_array_equal(pane.colours, dominant_colours(values, colours))
        # every pane looks through the model view's camera
        assert pane.plotter.renderer.GetActiveCamera() is \
            win.view.plotter.renderer.GetActiveCamera()
    np.testing.assert_array_equal(view.results["appwand"][0], own)
    assert view.scores["appwand"]["worst_accuracy"] == 1.0
    assert view.scores["image-space"]["worst_accuracy"] < 0.9  # the patches are disjoint
    # the model view shows the chosen method's edit, and the own solve again after
    before = doc.displayed_params().copy()
    view.model_method.setCurrentText("image-space")
    qtbot.waitUntil(lambda: np.array_equal(doc.influence_of(red.cid),
                                           view.results["image-space"][0][0]),
                    timeout=SOLVE_TIMEOUT)
    changed = np.abs(doc.displayed_params() - before).max(axis=1) > 1e-9
    assert changed.sum() > 100
    view.model_method.setCurrentText("appwand")
    qtbot.waitUntil(lambda: np.array_equal(doc.influence_of(red.cid), own[0]),
                    timeout=SOLVE_TIMEOUT)
    np.testing.assert_allclose(doc.displayed_params(), before)


def test_compare_results_leave_the_documents_own_preview_alone(qtbot, window):
    """With AppWand chosen for the model view, results arriving from the compare
    pool never overwrite what the document shows (a preview of its next solve)."""
    win, doc = window, window.doc
    view, red, blue = _painted_and_compared(qtbot, win)
    preview = np.full((2, doc.n_samples), 0.25)
    assert doc.set_influence([red.cid, blue.cid], preview, doc.mask_revision, final=False)
    with qtbot.waitSignal(view.results_ready, timeout=SOLVE_TIMEOUT):
        view.recompute()  # the same strokes: the pool's results arrive again
    qtbot.wait(300)  # the queued delivery to the GUI thread
    np.testing.assert_array_equal(doc.influence_of(red.cid), preview[0])
