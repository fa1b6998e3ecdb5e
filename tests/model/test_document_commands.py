"""Document, strokes and the undo stack: exact restore, no-op clicks, deltas only."""

from __future__ import annotations

import numpy as np
import pytest
from modelhelpers import paint

from appedit_viz.model.commands import MaskChange
from appedit_viz.model.events import Signal


def snapshot(doc):
    return [(c.cid, c.name, c.colour, c.samples.tolist(), repr(c.edits)) for c in doc.constraints]


def test_signal_block_replays_once():
    sig, calls = Signal(), []
    sig.connect(lambda v: calls.append(v))
    with sig.blocked():
        sig.emit(1)
        sig.emit(2)
    sig.emit(3)
    assert calls == [2, 3]


def test_stroke_is_one_undo_step_and_undo_redo_restore_exactly(doc):
    a = doc.add_constraint("paint")
    before = snapshot(doc)
    doc.begin_stroke()
    for chunk in (np.arange(0, 10), np.arange(5, 20), np.arange(30, 33)):
        doc.stroke_paint(chunk)
    assert doc.end_stroke()
    assert a.count == 23
    assert len(doc.undo) == 2  # add constraint + one stroke, not three
    after = snapshot(doc)
    doc.do_undo()
    assert snapshot(doc) == before
    doc.do_redo()
    assert snapshot(doc) == after


def test_noop_click_adds_no_undo_step(doc):
    doc.add_constraint()
    paint(doc, [1, 2, 3])
    n = len(doc.undo)
    assert not paint(doc, [1, 2])  # already painted
    assert not paint(doc, [50], erase=True)  # nothing to erase there
    assert len(doc.undo) == n


def test_undo_stores_only_changed_indices(doc):
    doc.add_constraint()
    paint(doc, np.arange(100))
    paint(doc, np.arange(90, 110))
    cmd = doc.undo.top
    assert isinstance(cmd, MaskChange)
    assert cmd.n_changed == 10
    assert all(idx.dtype == np.int64 for _, idx, _ in cmd.changes)


def test_paint_steals_from_other_constraints_and_undo_gives_back(doc):
    a = doc.add_constraint("a")
    paint(doc, np.arange(20))
    b = doc.add_constraint("b")
    paint(doc, np.arange(10, 30))
    assert a.count == 10 and b.count == 20
    assert not (a.mask & b.mask).any()
    doc.do_undo()
    assert a.samples.tolist() == list(range(20)) and b.count == 0


def test_erase_then_undo_restores(doc):
    doc.add_constraint()
    paint(doc, np.arange(40))
    before = snapshot(doc)
    paint(doc, np.arange(10, 20), erase=True)
    assert doc.constraints[0].count == 30
    doc.do_undo()
    assert snapshot(doc) == before


def test_cancelled_stroke_leaves_no_trace(doc):
    doc.add_constraint()
    paint(doc, [1, 2])
    before, steps, rev = snapshot(doc), len(doc.undo), doc.mask_revision
    doc.begin_stroke()
    doc.stroke_paint(np.arange(100, 140))
    doc.cancel_stroke()
    assert snapshot(doc) == before and len(doc.undo) == steps and doc.mask_revision > rev


def test_edit_slider_drag_merges_into_one_step(doc):
    a = doc.add_constraint()
    steps = len(doc.undo)
    for v in (1.1, 1.3, 1.6):
        doc.set_edit(a.cid, "kd", "scale", v, merge=True)
    doc.undo.seal()
    doc.set_edit(a.cid, "kd", "scale", 2.0, merge=True)
    assert len(doc.undo) == steps + 2
    assert a.edits == {"kd": {"scale": 2.0}}
    doc.do_undo()
    assert a.edits == {"kd": {"scale": 1.6}}
    doc.do_undo()
    assert a.edits == {}


def test_bad_edit_is_refused_without_undo_step(doc):
    a = doc.add_constraint()
    steps = len(doc.undo)
    try:
        doc.set_edit(a.cid, "kd", "scale", -1.0)
    except ValueError as err:
        assert "positive" in str(err)
    else:
        raise AssertionError("negative scale accepted")
    assert len(doc.undo) == steps and a.edits == {}


def test_constraint_add_remove_rename_recolour_undo(doc):
    a = doc.add_constraint("a")
    paint(doc, np.arange(5))
    b = doc.add_constraint("b")
    doc.rename_constraint(a.cid, "renamed")
    doc.recolour_constraint(b.cid, (0.1, 0.2, 0.3))
    doc.remove_constraint(a.cid)
    assert [c.name for c in doc.constraints] == ["b"]
    doc.do_undo()
    assert [c.name for c in doc.constraints] == ["renamed", "b"]
    assert doc.constraints[0].samples.tolist() == [0, 1, 2, 3, 4]
    doc.do_undo()
    assert b.colour != (0.1, 0.2, 0.3)
    doc.do_undo()
    assert a.name == "a"


def test_undo_stack_is_bounded(patches):
    from appedit_viz.model.document import Document
    from appedit_viz.plugins import brdf_model

    d = Document(patches, brdf_model("ward", patches.param_names), undo_limit=5)
    d.add_constraint()
    for i in range(12):
        paint(d, [i])
    assert len(d.undo) == 5


def _solved_kd_edit(doc):
    """A constraint scaling kd by 0.5 on ten samples of the paint, solved."""
    labels = doc.dataset.extras["labels"]
    a = doc.add_constraint("paint", {"kd": {"scale": 0.5}})
    paint(doc, np.flatnonzero(labels == 1)[:10])
    req = doc.solve_request()
    values = doc.propagator.influence(req.constraints).values
    assert doc.set_influence(req.cids, values, req.revision)
    return a, labels


def test_edits_reapply_without_solving(doc):
    a, labels = _solved_kd_edit(doc)
    solves = doc.propagator.timings["solve"]
    edited = doc.edited_params()
    paint_rows = labels == 1
    np.testing.assert_allclose(edited[paint_rows, :3], doc.dataset.params[paint_rows, :3] * 0.5,
                               rtol=1e-6)
    np.testing.assert_array_equal(edited[~paint_rows], doc.dataset.params[~paint_rows])
    doc.set_edit(a.cid, "kd", "scale", 0.25)
    np.testing.assert_allclose(doc.edited_params()[paint_rows, :3],
                               doc.dataset.params[paint_rows, :3] * 0.25, rtol=1e-6)
    assert doc.propagator.timings["solve"] == solves  # no new solve
    # what the model view compares after an edit change: kd only, where all changes are
    assert doc.edited_columns().tolist() == [0, 1, 2]
    rest = np.setdiff1d(np.arange(doc.dataset.params.shape[1]), doc.edited_columns())
    np.testing.assert_array_equal(doc.edited_params()[:, rest], doc.dataset.params[:, rest])


def test_stale_solve_result_is_dropped(doc):
    doc.add_constraint()
    paint(doc, [0, 1])
    req = doc.solve_request()
    paint(doc, [2, 3])  # newer stroke
    assert not doc.set_influence(req.cids, np.ones((1, doc.n_samples)), req.revision)
    assert doc.influence_matrix() is None


def test_selection_modes(doc):
    sel = doc.selection
    hits = []
    sel.changed.connect(lambda: hits.append(1))
    sel.update([1, 2, 3])
    sel.update([3, 4], "add")
    sel.update([1], "remove")
    sel.update([1], "remove")  # no change, no event
    assert sel.indices.tolist() == [2, 3, 4] and len(hits) == 3


def test_revert_preview_restores_the_last_finished_solve(doc):
    doc.add_constraint()
    paint(doc, [0, 1])
    req = doc.solve_request()
    final = np.full((1, doc.n_samples), 0.25)
    doc.set_influence(req.cids, final, req.revision)
    doc.set_influence(req.cids, np.full((1, doc.n_samples), 0.9), req.revision, final=False)
    assert doc.influence_matrix()[0, 5] == 0.9
    doc.revert_preview()
    np.testing.assert_array_equal(doc.influence_matrix(), final)


def test_edit_changes_restore_columns_no_longer_edited_and_snapshots_stay(doc):
    a, _ = _solved_kd_edit(doc)
    snapshot = doc.edited_dataset()
    first = snapshot.params.copy()
    doc.set_edit(a.cid, "kd", "scale", 1.0)  # kd no longer changes anything
    np.testing.assert_array_equal(doc.edited_params(), doc.dataset.params)
    np.testing.assert_array_equal(snapshot.params, first)  # the export snapshot is its own
    assert not doc.edited_params().flags.writeable


def test_graph_and_solver_settings_are_undoable_document_state(doc):
    from dataclasses import replace

    first, solver = doc.graph_settings, doc.solver
    changing, changed = [], []
    doc.events.settings_changing.connect(lambda c: changing.append((c, doc.graph_settings)))
    doc.events.settings.connect(changed.append)
    rev = doc.mask_revision
    assert doc.set_settings(graph=replace(first, alpha=0.5, neighbors=7))
    assert not doc.set_settings(graph=doc.graph_settings)  # no change, no step
    assert doc.set_settings(solver="direct")
    assert (doc.graph_settings.alpha, doc.graph_settings.neighbors, doc.solver) == (0.5, 7,
                                                                                   "direct")
    assert doc.propagator.settings.graph == doc.graph_settings  # what the solves read
    assert [(c.graph, c.solver) for c in changed] == [(True, False), (False, True)]
    assert changing[0][1] == first  # announced before the switch, while jobs can stop
    assert doc.mask_revision == rev + 2  # results of the old settings are stale
    assert doc.undo.undo_label == "solver"
    doc.do_undo()
    doc.do_undo()
    assert (doc.graph_settings, doc.solver) == (first, solver) and len(changed) == 4
    doc.do_redo()
    assert doc.graph_settings.alpha == 0.5 and doc.solver == solver


def test_params_events_cover_every_change_of_the_displayed_parameters(doc):
    """Each change's announced rows x columns hold every entry of ``displayed_params()``
    that changed, so a view re-shading only there draws what a full re-shade would."""
    announced = []
    doc.events.params.connect(announced.append)
    labels = doc.dataset.extras["labels"]
    shown = doc.displayed_params().copy()
    a = doc.add_constraint("kd", {"kd": {"scale": 0.5}})
    paint(doc, np.flatnonzero(labels == 1)[:10])
    b = doc.add_constraint("rest")
    paint(doc, np.flatnonzero(labels == 0)[:10])

    def solve():
        req = doc.solve_request()
        doc.set_influence(req.cids, doc.propagator.influence(req.constraints).values,
                          req.revision)

    steps = [
        solve,
        lambda: doc.set_edit(a.cid, "alpha", "scale", 0.5),
        lambda: doc.set_edit(a.cid, "kd", "scale", None),
        lambda: doc.set_show_original(True),
        lambda: doc.set_show_original(False),
        lambda: doc.set_edit(b.cid, "ks", "scale", 2.0),
        lambda: doc.remove_constraint(a.cid),
        doc.do_undo,
        doc.clear_influence,
    ]
    changed_somewhere = 0
    for step in steps:
        announced.clear()
        step()
        now = doc.displayed_params()
        rows, cols = np.nonzero(now != shown)
        covered = np.zeros(now.shape, dtype=bool)
        for change in announced:
            covered[np.ix_(change.rows, change.columns)] = True
        assert covered[rows, cols].all(), step
        changed_somewhere += rows.size > 0
        shown = now.copy()
    assert changed_somewhere >= 7
    # a rename changes nothing shown and announces nothing
    announced.clear()
    doc.rename_constraint(b.cid, "renamed")
    assert announced == []


def test_restore_takes_a_session_with_a_fresh_history(doc):
    from appedit_viz.core.errors import InputError
    from appedit_viz.model.session import parse_session

    doc.add_constraint("old")
    paint(doc, [1, 2])
    raw = {"format": "appedit-viz-session", "version": 1, "dataset": "demo:patches",
           "graph": {"neighbors": 6}, "light": [0, 0, 2], "light_intensity": 2.0,
           "active": 1, "constraints": [
               {"name": "a", "samples": [3, 4, 5], "edits": {"kd": {"scale": 0.5}}},
               {"name": "b", "colour": [0, 0, 1], "samples": [9]}]}
    doc.restore(parse_session(raw))
    assert [(c.name, c.count) for c in doc.constraints] == [("a", 3), ("b", 1)]
    assert doc.constraints[1].colour == (0.0, 0.0, 1.0) and doc.active == 1
    assert doc.graph_settings.neighbors == 6 and doc.light.tolist() == [0.0, 0.0, 1.0]
    assert doc.light_intensity == 2.0 and not doc.undo.can_undo and len(doc.undo) == 0
    assert doc.solve_request().cids == [c.cid for c in doc.constraints]
    raw["constraints"][0]["samples"] = [doc.n_samples]
    with pytest.raises(InputError, match="constraint 0: sample index"):
        doc.restore(parse_session(raw))
