"""A solve's previews applied incrementally give exactly what a full application gives.

The worker sends only the samples whose influence moved (``PreviewDiff``); the
document re-edits those rows alone (``set_influence(rows=, base=)``) and the
shader re-shades them in slices (``Shader.update_rows``). Each step is checked
bit for bit against a fresh document / shader fed the same influences whole.
"""

from __future__ import annotations

import numpy as np
import pytest
from modelhelpers import paint

from appedit_viz.model.document import Document
from appedit_viz.model.painting import PREVIEW_TOLERANCE, PreviewDiff
from appedit_viz.render.geometry import geometry_for
from appedit_viz.render.shading import Shader


def _two_edited_constraints(doc: Document) -> list[int]:
    a = doc.add_constraint("a", edits={"kd": {"scale": 1.6}, "alpha": {"scale": 0.5}})
    paint(doc, np.arange(0, 40))
    b = doc.add_constraint("b", edits={"ks": {"scale": 2.0}})
    paint(doc, np.arange(600, 640))
    return [a.cid, b.cid]


def _smooth(n: int, phase: float) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)
    return np.clip(np.vstack([np.sin(3 * t + phase) ** 2, np.cos(2 * t - phase) ** 2]), 0, 1)


def _fresh_edited(doc: Document, cids: list[int], values: np.ndarray) -> np.ndarray:
    """The parameters a document that never saw a preview shows for ``values``."""
    other = Document(doc.dataset, doc.model)
    for c in doc.constraints:
        state = other.add_constraint(c.name, edits=c.edits)
        paint(other, c.samples)
        assert state.count == c.count
    other.set_influence(cids, values, final=False)
    return other.edited_params().copy()


def test_preview_diff_sends_only_samples_that_moved_and_keeps_the_rest(patches):
    n = patches.n_samples
    start = _smooth(n, 0.0)
    diff = PreviewDiff([start[0], None], n)
    values = start.copy()
    values[1] = 0.0  # the second constraint had no influence yet: unchanged
    values[0, 10:20] += 0.5  # moved a lot
    values[0, 30:40] += PREVIEW_TOLERANCE / 2  # moved too little to be sent
    shown, rows = diff.update(values)
    np.testing.assert_array_equal(rows, np.arange(10, 20))
    np.testing.assert_array_equal(shown[:, rows], values[:, rows])
    outside = np.setdiff1d(np.arange(n), rows)
    np.testing.assert_array_equal(shown[0, outside], start[0, outside])
    assert np.abs(shown - values).max() <= PREVIEW_TOLERANCE
    shown2, rows2 = diff.update(values)  # nothing moved since
    assert rows2.size == 0 and np.array_equal(shown2, shown)


def test_incremental_previews_edit_exactly_as_a_full_application(doc):
    cids = _two_edited_constraints(doc)
    n = doc.n_samples
    doc.set_influence(cids, _smooth(n, 0.0))  # a finished solve
    announced = []
    doc.events.params.connect(announced.append)
    diff = PreviewDiff([doc.influence_of(c) for c in cids], n)
    for step in range(1, 6):  # a solve's previews, each moving part of the surface
        target = _smooth(n, 0.0)
        target[:, : n * step // 6] = _smooth(n, 0.3 * step)[:, : n * step // 6]
        shown, rows = diff.update(target)
        base = doc.influence_token
        doc.edited_params()  # the shown result, as a view would have read it
        assert doc.set_influence(cids, shown, doc.mask_revision, final=False, rows=rows,
                                 base=base)
        change = announced[-1]
        np.testing.assert_array_equal(change.rows, rows)  # only the moved rows announced
        assert 0 < rows.size < n
        np.testing.assert_array_equal(doc.edited_params(), _fresh_edited(doc, cids, shown))
        np.testing.assert_array_equal(doc.influence_matrix(), shown)


def test_a_preview_against_another_base_is_applied_whole(doc):
    cids = _two_edited_constraints(doc)
    n = doc.n_samples
    doc.set_influence(cids, _smooth(n, 0.0))
    stale = doc.influence_token
    doc.set_influence(cids, _smooth(n, 1.0), final=False)  # something else came between
    values = _smooth(n, 2.0)
    announced = []
    doc.events.params.connect(announced.append)
    assert doc.set_influence(cids, values, doc.mask_revision, final=False,
                             rows=np.arange(5), base=stale)
    assert announced[-1].rows.size > 5  # a full update: every influenced row may change
    np.testing.assert_array_equal(doc.edited_params(), _fresh_edited(doc, cids, values))


@pytest.mark.parametrize("slice_rows", [7, 100, 1000])
def test_shading_in_slices_gives_the_colours_of_one_full_pass(doc, slice_rows):
    cids = _two_edited_constraints(doc)
    n = doc.n_samples
    g = geometry_for(doc.dataset, 0)
    shader = Shader(doc.model, g.points, g.normals)
    shader.set_light(doc.light)
    shader.set_eye(np.array([0.5, 0.5, 3.0]))
    doc.set_influence(cids, _smooth(n, 0.0))
    shader.colours(doc.edited_params())
    doc.set_influence(cids, _smooth(n, 0.8))
    params = doc.edited_params()
    assert shader.shaded_for(n)
    queued = np.arange(n)
    changed = []
    for start in range(0, n, slice_rows):
        rows = queued[start: start + slice_rows]
        changed.append(shader.update_rows(rows, params[rows], doc.edited_columns()))
    changed = np.concatenate(changed)
    full = Shader(doc.model, g.points, g.normals)
    full.set_light(doc.light)
    full.set_eye(np.array([0.5, 0.5, 3.0]))
    np.testing.assert_array_equal(shader.rgb, full.colours(params))
    assert 0 < changed.size <= n  # only rows whose parameters changed were re-shaded
    # and the kept parameters are the new ones: nothing is left to re-shade
    assert shader.update_rows(np.arange(n), params).size == 0
