"""Previews kept per graph node, from the solver's worker up to the texture's texels.

With the appearance reduction a solve gives one value per node. The worker
compares previews on the nodes (``PreviewDiff``), the document keeps node
rows and says which nodes each preview changed (``node_history``), the texel
shader re-edits and re-shades only the units of those nodes, and the texels
are gathered from the units' colours. Every step is checked bit for bit
against a full application of the same influences.
"""

from __future__ import annotations

import numpy as np
from modelhelpers import paint
from test_texel_shading import lit, texture

from appedit_builtins.brdf.cook_torrance import CookTorranceModel
from appedit_viz.model.document import Document
from appedit_viz.model.painting import PreviewDiff
from appedit_viz.render.texel_shading import TexelShader, texel_units


def _textured_document(seed: int) -> tuple[Document, list[int]]:
    ds = texture(np.random.default_rng(seed))
    doc = Document(ds, CookTorranceModel())
    a = doc.add_constraint("a", edits={"kd": {"scale": [0.5, 0.5, 0.5]}})
    paint(doc, np.arange(0, 300))
    b = doc.add_constraint("b", edits={"rough": {"scale": 1.8}})
    paint(doc, np.arange(4000, 4300))
    doc.propagator.prepare()
    return doc, [a.cid, b.cid]


def _texel_shader(doc: Document):
    """The document's reduction, its node and sample counts, its texel units and a
    lit shader of them: what every test of the texture passes starts from."""
    red = doc.propagator.reduction()
    m, n = red.n_nodes, doc.n_samples
    units = texel_units(doc.dataset, doc.propagator.distinct().row_of, np.arange(n))
    return red, m, n, units, lit(TexelShader(doc.model, doc.dataset.params, units, 3.0))


def _start(m: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).random((2, m)) * 0.2


def _node_steps(m: int, steps: int, seed: int) -> list[np.ndarray]:
    """Influences a solve might preview after ``_start``: each step moves another part
    of the nodes."""
    rng = np.random.default_rng(seed + 100)
    out, values = [], _start(m, seed)
    for k in range(steps):
        values = values.copy()
        part = slice(k * m // steps, (k + 1) * m // steps)
        values[:, part] = rng.random((2, len(range(m)[part])))
        out.append(values)
    return out


def _fresh(doc: Document, cids: list[int], sample_values: np.ndarray) -> Document:
    """A document that never saw a preview, given the same influences per sample."""
    other = Document(doc.dataset, doc.model)
    for c in doc.constraints:
        other.add_constraint(c.name, edits=c.edits)
        paint(other, c.samples)
    other.set_influence(cids, sample_values, final=False)
    return other


def test_node_previews_are_kept_per_node_and_equal_a_full_application():
    doc, cids = _textured_document(5)
    red = doc.propagator.reduction()
    m = red.n_nodes
    assert m < doc.n_samples / 10  # a texture's copies: far fewer nodes than texels
    doc.set_influence(cids, _start(m, 1), reduction=red)  # a finished solve, per node
    assert doc.influence_reduction is red
    diff = PreviewDiff([doc.node_influence(c) for c in cids], m)
    announced = []
    for k, target in enumerate(_node_steps(m, 4, 1)):
        if k == 2:  # from now on someone holds per-sample results and listens
            doc.edited_params()
            doc.events.params.connect(announced.append)
        shown, nodes = diff.update(target)
        base = doc.influence_token
        assert doc.set_influence(cids, shown, doc.mask_revision, final=False, rows=nodes,
                                 base=base, reduction=red)
        assert doc.influence_token == base + 1
        np.testing.assert_array_equal(doc.node_history.since(base, red), nodes)
        samples = red.scatter(shown)
        np.testing.assert_array_equal(doc.influence_matrix(), samples)
        fresh = _fresh(doc, cids, samples)
        np.testing.assert_array_equal(doc.edited_params(), fresh.edited_params())
        if k >= 2:  # the samples of the changed nodes, exactly, were announced
            members = np.flatnonzero(np.isin(red.node_of, nodes))
            np.testing.assert_array_equal(announced[-1].rows, members)
    # the finished solve on the same nodes: the nodes that differ, exactly, are kept
    last = doc.influence_token
    result = np.array([doc.node_influence(c) for c in cids])
    result[1, 5:9] += 1e-15
    doc.set_influence(cids, result, doc.mask_revision, reduction=red)
    np.testing.assert_array_equal(doc.node_history.since(last, red), np.arange(5, 9))
    np.testing.assert_array_equal(doc.node_history.since(doc.influence_token, red), [])
    # influences of unknown extent (per sample): views that drew before must redraw all
    stale = doc.influence_token
    doc.set_influence(cids, red.scatter(result), final=False)
    assert doc.influence_reduction is None
    assert doc.node_history.since(stale, red) is None


def test_the_texel_shader_reshades_only_the_changed_nodes_units_as_a_full_pass_would():
    doc, cids = _textured_document(6)
    red, m, n, units, shader = _texel_shader(doc)
    doc.set_influence(cids, _start(m, 2), reduction=red)
    shader.update(doc)
    drawn = doc.influence_token
    diff = PreviewDiff([doc.node_influence(c) for c in cids], m)
    for target in _node_steps(m, 3, 2):
        shown, nodes = diff.update(target)
        before = shader.unit_rgb.copy()
        doc.set_influence(cids, shown, doc.mask_revision, final=False, rows=nodes,
                          base=doc.influence_token, reduction=red)
        changed_nodes = doc.node_history.since(drawn, red)
        drawn = doc.influence_token
        touched = shader.units_of_nodes(changed_nodes, red)
        assert 0 < touched.size < units.n_units
        changed = shader.update(doc, touched)
        fresh = lit(TexelShader(doc.model, doc.dataset.params, units, 3.0))
        fresh.update(doc)
        np.testing.assert_array_equal(shader.unit_rgb, fresh.unit_rgb)
        np.testing.assert_array_equal(
            changed, np.flatnonzero((fresh.unit_rgb != before).any(axis=1)))
        # the per-sample route of the same influences gives the same colours
        per_sample = _fresh(doc, cids, red.scatter(shown))
        other = lit(TexelShader(doc.model, doc.dataset.params, units, 3.0))
        np.testing.assert_array_equal(other.colours(per_sample), shader.texel_rgb())


def test_a_pass_made_off_the_shader_equals_a_full_reshade_and_a_stale_one_is_dropped():
    """What a worker runs: begun from snapshots, the document moving on meanwhile; kept,
    its unit colours and gathered texels equal a fresh shading of what it snapshot."""
    from appedit_viz.render.texel_shading import ShownEdits

    doc, cids = _textured_document(7)
    red, m, n, units, shader = _texel_shader(doc)
    doc.set_influence(cids, _start(m, 3), reduction=red)
    shader.update(doc)
    assert shader.current
    drawn = doc.influence_token
    words = np.zeros(n, dtype=np.uint32)
    steps = _node_steps(m, 4, 3)
    for k, target in enumerate(steps[:3]):
        base = doc.influence_token
        doc.set_influence(cids, target, doc.mask_revision, final=False, reduction=red,
                          rows=np.arange(k * m // 4, (k + 1) * m // 4), base=base)
        touched = shader.units_of_nodes(doc.node_history.since(drawn, red), red)
        drawn = doc.influence_token
        shown = ShownEdits.of(doc)
        job = shader.begin_pass(touched, shown)
        expected = lit(TexelShader(doc.model, doc.dataset.params, units, 3.0))
        expected.update(shown)
        # the document moves on while the pass runs: the pass shows its snapshot
        doc.set_influence(cids, steps[3], doc.mask_revision, final=False, reduction=red)
        doc.set_influence(cids, target, doc.mask_revision, final=False, reduction=red)
        drawn = doc.influence_token
        before = shader.unit_rgb.copy()
        job.run(words)
        np.testing.assert_array_equal(shader.unit_rgb, before)  # nothing written yet
        changed = shader.apply_pass(job)
        np.testing.assert_array_equal(shader.unit_rgb, expected.unit_rgb)
        np.testing.assert_array_equal(changed,
                                      np.flatnonzero((expected.unit_rgb != before).any(axis=1)))
        assert 0 < changed.size < units.n_units
        np.testing.assert_array_equal(words.view(np.uint8).reshape(-1, 4)[:, :3],
                                      expected.texel_rgb())
        # and the next partial update starts from what the pass kept
        np.testing.assert_array_equal(shader.unit_params(shown), expected.unit_params(shown))
    # a pass of every unit (a preview of unknown extent), kept like one of some
    doc.set_influence(cids, steps[3], doc.mask_revision, final=False, reduction=red)
    job = shader.begin_pass(np.arange(units.n_units), ShownEdits.of(doc))
    assert shader.apply_pass(job.run(words)) is not None
    fresh = lit(TexelShader(doc.model, doc.dataset.params, units, 3.0))
    fresh.update(doc)
    np.testing.assert_array_equal(shader.unit_rgb, fresh.unit_rgb)
    # a pass begun before the light moved holds colours of the old light: dropped
    job = shader.begin_pass(np.arange(units.n_units), ShownEdits.of(doc))
    shader.set_light(np.array([0.3, -0.2, 0.9]))
    kept = shader.unit_rgb.copy()
    assert shader.apply_pass(job.run(words)) is None
    np.testing.assert_array_equal(shader.unit_rgb, kept)
    assert not shader.current  # the view re-shades every unit at once instead


def test_a_large_pass_hands_over_whole_arrays_that_later_updates_write_safely(monkeypatch):
    """A pass over many units replaces the shader's parameter arrays with ones built in
    its worker; kept that way or row by row, the shader then answers every later
    update (a pass, a partial re-shade in place) exactly as a fresh shading does."""
    import appedit_viz.render.texel_shading as texel_shading
    from appedit_viz.render.texel_shading import ShownEdits

    results = {}
    for share in (0, 10**9):  # never replaced, always replaced
        monkeypatch.setattr(texel_shading, "REPLACED_SHARE", share)
        doc, cids = _textured_document(11)
        red, m, n, units, shader = _texel_shader(doc)
        base = shader.base.copy()
        doc.set_influence(cids, _start(m, 5), reduction=red)
        shader.update(doc)
        steps = _node_steps(m, 3, 5)
        doc.set_influence(cids, steps[0], doc.mask_revision, final=False, reduction=red)
        job = shader.begin_pass(np.arange(units.n_units), ShownEdits.of(doc))
        assert shader.apply_pass(job.run()) is not None
        assert (job.displayed is not None) == (share > 0)
        assert not np.shares_memory(shader._params, shader.shader._params)
        after_pass = shader.unit_rgb.copy()
        # a partial re-shade in place, then a pass of some units, from what was kept
        some = np.arange(0, units.n_units, 3)
        for step, by_pass in ((steps[1], False), (steps[2], True)):
            doc.set_influence(cids, step, doc.mask_revision, final=False, reduction=red)
            if by_pass:
                assert shader.apply_pass(
                    shader.begin_pass(some, ShownEdits.of(doc)).run()) is not None
            else:
                shader.update(doc, some)
            expected = lit(TexelShader(doc.model, doc.dataset.params, units, 3.0))
            expected.update(doc)
            np.testing.assert_array_equal(shader.unit_rgb[some], expected.unit_rgb[some])
        assert (shader.unit_rgb[some] != after_pass[some]).any()
        np.testing.assert_array_equal(shader.base, base)  # the base is never written
        results[share] = shader.unit_rgb.copy()
    np.testing.assert_array_equal(results[0], results[10**9])


def test_large_passes_write_the_pair_they_replaced_and_equal_a_fresh_shading():
    """A large pass writes the shader's new parameter arrays into the pair the previous
    one replaced (no fresh (U, P) arrays, whose pages a window maps anew every pass):
    the colours still equal a fresh shading (every unit, or the units a partial pass
    touches), the kept arrays never alias, the base is never written, and a dropped
    pass gives its pair back."""
    from appedit_viz.render.texel_shading import ShownEdits

    doc, cids = _textured_document(13)
    red, m, n, units, shader = _texel_shader(doc)
    base = shader.base.copy()
    doc.set_influence(cids, _start(m, 5), reduction=red)
    shader.update(doc)
    rng = np.random.default_rng(2)
    steps = _node_steps(m, 5, 13)
    for k, step in enumerate(steps[:4]):
        doc.set_influence(cids, step, doc.mask_revision, final=False, reduction=red)
        queued = (np.arange(units.n_units) if k % 2 == 0
                  else np.flatnonzero(rng.random(units.n_units) < 0.6))
        replaced = (shader._params, shader.shader._params)
        job = shader.begin_pass(queued, ShownEdits.of(doc))
        spare = job.spare
        assert shader.apply_pass(job.run()) is not None
        assert job.displayed is shader._params and job.shaded is shader.shader._params
        if k > 0:  # the pair the previous pass replaced, written again
            assert spare[0] is shader._params and spare[1] is shader.shader._params
        assert shader._spare[0] is replaced[0] and shader._spare[1] is replaced[1]
        kept = [shader._params, shader.shader._params, *shader._spare]
        assert not any(np.shares_memory(a, b) for i, a in enumerate(kept) for b in kept[i + 1:])
        expected = lit(TexelShader(doc.model, doc.dataset.params, units, 3.0))
        expected.update(doc)
        np.testing.assert_array_equal(shader.unit_rgb[queued], expected.unit_rgb[queued])
        np.testing.assert_array_equal(shader._params[queued], expected._params[queued])
        np.testing.assert_array_equal(shader.unit_params(doc, queued),
                                      expected.unit_params(doc)[queued])
        np.testing.assert_array_equal(shader.base, base)  # edited in place: a gathered copy
    # every unit shaded now: equal to a fresh shading everywhere
    doc.set_influence(cids, steps[4], doc.mask_revision, final=False, reduction=red)
    assert shader.apply_pass(shader.begin_pass(np.arange(units.n_units),
                                               ShownEdits.of(doc)).run()) is not None
    expected = lit(TexelShader(doc.model, doc.dataset.params, units, 3.0))
    expected.update(doc)
    np.testing.assert_array_equal(shader.unit_rgb, expected.unit_rgb)
    # a pass dropped (the light moved meanwhile) gives its pair back, unread
    pair = shader._spare
    job = shader.begin_pass(np.arange(units.n_units), ShownEdits.of(doc))
    assert shader._spare is None and job.spare is pair
    shader.set_light(np.array([0.3, -0.2, 0.9]))
    assert shader.apply_pass(job.run()) is None
    assert shader._spare is pair
    # released for a log, a pass holds no row array
    done = job.released()
    assert all(getattr(done, name) is None for name in
               ("params", "displayed", "shaded", "table", "spare", "_kept", "_displayed"))


def test_a_blocked_pass_on_two_threads_equals_one_pass_and_a_fresh_shading(monkeypatch):
    """A large pass runs in blocks of consecutive units taken by two threads: with
    blocks of a few units (some with no queued unit, some wholly queued, some partly),
    every pass leaves exactly the colours, kept parameters and changed units that the
    whole-array pass leaves, and equals a fresh shading of the units it touched."""
    import appedit_viz.render.texel_shading as texel_shading
    from appedit_viz.render.texel_shading import ShownEdits
    from benchmarks.gui_textures import previous_pass

    doc, cids = _textured_document(17)
    red, m, n, units, blocked = _texel_shader(doc)
    serial = _texel_shader(doc)[4]
    doc.set_influence(cids, _start(m, 7), reduction=red)
    blocked.update(doc)
    serial.update(doc)
    monkeypatch.setattr(texel_shading, "PASS_BLOCK_UNITS", 5)
    assert units.n_units > 40 * 5  # many blocks
    rng = np.random.default_rng(4)
    for k, step in enumerate(_node_steps(m, 4, 21)):
        doc.set_influence(cids, step, doc.mask_revision, final=False, reduction=red)
        if k == 0:
            queued = np.arange(units.n_units)
        else:  # whole, partial and empty blocks
            keep = rng.random(units.n_units) < 0.5
            keep[:20] = True
            keep[20:40] = False
            queued = np.flatnonzero(keep)
        job = blocked.begin_pass(queued, ShownEdits.of(doc))
        job.run()
        assert job.stages["threads"] == 2 and job.params is None
        with previous_pass():
            old = serial.begin_pass(queued, ShownEdits.of(doc)).run()
        np.testing.assert_array_equal(job.changed, old.changed)
        np.testing.assert_array_equal(job.moved, old.moved)
        np.testing.assert_array_equal(job.table, old.table)
        np.testing.assert_array_equal(job.displayed, old.displayed)
        np.testing.assert_array_equal(job.shaded, old.shaded)
        assert job.changed.size > 0
        assert blocked.apply_pass(job) is not None and serial.apply_pass(old) is not None
        expected = lit(TexelShader(doc.model, doc.dataset.params, units, 3.0))
        expected.update(doc)
        np.testing.assert_array_equal(blocked.unit_rgb[queued], expected.unit_rgb[queued])
        np.testing.assert_array_equal(blocked._params[queued], expected._params[queued])
        assert not np.shares_memory(blocked._params, blocked.shader._params)


def test_a_mapped_spare_pair_is_written_by_the_first_large_pass():
    """A pair made ahead (``mapped_pair``, in a worker) is what the first large pass
    writes its arrays into; it is kept only while no pass holds or replaced a pair, and
    the colours equal a fresh shading."""
    from appedit_viz.render.texel_shading import ShownEdits

    doc, cids = _textured_document(19)
    red, m, n, units, shader = _texel_shader(doc)
    doc.set_influence(cids, _start(m, 3), reduction=red)
    shader.update(doc)
    pair = shader.mapped_pair()
    assert pair[0].shape == shader.base.shape and not np.shares_memory(*pair)
    assert shader.keep_spare(pair) and not shader.keep_spare(shader.mapped_pair())
    doc.set_influence(cids, _node_steps(m, 2, 3)[0], doc.mask_revision, final=False,
                      reduction=red)
    job = shader.begin_pass(np.arange(units.n_units), ShownEdits.of(doc))
    assert job.spare is pair and not shader.keep_spare(shader.mapped_pair())  # handed out
    assert shader.apply_pass(job.run()) is not None
    assert shader._params is pair[0] and shader.shader._params is pair[1]
    expected = lit(TexelShader(doc.model, doc.dataset.params, units, 3.0))
    expected.update(doc)
    np.testing.assert_array_equal(shader.unit_rgb, expected.unit_rgb)
    assert not shader.keep_spare(shader.mapped_pair())  # the replaced pair is kept
