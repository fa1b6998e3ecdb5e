"""Texture sets shaded per appearance unit and picked from the camera homography."""

from __future__ import annotations

import numpy as np

from appedit_builtins.brdf.cook_torrance import CookTorranceModel
from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.edits import EditPlan
from appedit_viz.core.reduction import distinct_rows
from appedit_viz.model.document import ConstraintState
from appedit_viz.render.geometry import grid_points
from appedit_viz.render.picking import GridPicker, ScreenIndex, project
from appedit_viz.render.shading import Shader
from appedit_viz.render.texel_shading import (
    ShownEdits,
    TexelShader,
    gather_rgb,
    refine_units,
    split_shader,
    texel_units,
)


def perspective(eye, centre, up=(0.0, 1.0, 0.0), fov=30.0, aspect=4 / 3, near=0.1, far=10.0):
    """A world -> clip matrix as VTK's composite projection (right-handed, -z forward)."""
    eye, centre, up = (np.asarray(v, dtype=np.float64) for v in (eye, centre, up))
    f = centre - eye
    f /= np.linalg.norm(f)
    s = np.cross(f, up)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = s, u, -f
    view[:3, 3] = -view[:3, :3] @ eye
    t = 1 / np.tan(np.radians(fov) / 2)
    proj = np.zeros((4, 4))
    proj[0, 0], proj[1, 1] = t / aspect, t
    proj[2, 2], proj[2, 3] = (far + near) / (near - far), 2 * far * near / (near - far)
    proj[3, 2] = -1.0
    return proj @ view


def test_grid_picker_agrees_with_projecting_every_texel():
    rng = np.random.default_rng(2)
    shape, extent, size = (90, 120), (1.0, 0.75), (400, 300)
    points = grid_points(shape, extent)
    for eye in ([0.5, 0.4, 2.2], [0.9, -0.3, 1.4], [0.1, 0.9, 0.8]):
        mat = perspective(eye, [0.5, 0.375, 0.0])
        picker = GridPicker(shape, extent, mat, size, facing=True)
        display = project(points, mat, size)
        valid = (display[:, 2] >= 0) & (display[:, 2] <= 1)
        index = ScreenIndex(display, valid, size, cell=10.0)
        for _ in range(40):
            a, b = tuple(rng.uniform(0, 400, 2) * [1, 0.75]), tuple(rng.uniform(0, 400, 2)
                                                                    * [1, 0.75])
            r = float(rng.uniform(1.5, 30))
            assert np.array_equal(picker.pick_segment(a, b, r), index.pick_segment(a, b, r))


def test_a_plane_seen_from_behind_is_never_painted():
    mat = perspective([0.5, 0.5, -2.0], [0.5, 0.5, 0.0])
    picker = GridPicker((10, 10), (1.0, 1.0), mat, (200, 200), facing=False)
    assert picker.pick_segment((100, 100), (100, 100), 50.0).size == 0


def texture(rng, rows=64, cols=80, materials=3) -> MaterialDataset:
    """A Cook-Torrance texture of a few materials with a few 8-bit-like codes each, and a
    normal map of a few tilts (a texture set's redundancy)."""
    n = rows * cols
    codes = rng.integers(0, 4, (n, 2))
    material = np.arange(n) * materials // n
    kd = (0.15 + 0.25 * material + 0.01 * codes[:, 0])[:, None] * np.array([1.0, 0.8, 0.5])
    params = np.column_stack([kd, np.full((n, 3), 0.04), 0.3 + 0.05 * codes[:, 1],
                              np.full(n, 0.05)])
    tilt = rng.integers(0, 3, n) * 0.2
    normals = np.column_stack([tilt, 0.1 * rng.integers(0, 2, n), np.ones(n)])
    return MaterialDataset(
        model="cook_torrance", param_names=CookTorranceModel().param_names, params=params,
        positions=grid_points((rows, cols), (1.0, rows / cols)), grid_shape=(rows, cols),
        extras={"normals": normals / np.linalg.norm(normals, axis=1, keepdims=True)})


def test_units_are_the_distinct_pairs_of_row_and_normal():
    ds = texture(np.random.default_rng(0))
    rows = distinct_rows(ds.params)
    samples = np.arange(ds.n_samples)
    units = texel_units(ds, rows.row_of, samples)
    pairs = np.unique(np.column_stack([rows.row_of, distinct_rows(ds.extras["normals"]).row_of]),
                      axis=0)
    assert units.n_units == len(pairs) < ds.n_samples / 10
    # members of a unit share their parameters and their normal, exactly
    assert np.array_equal(ds.params[units.sample[units.unit_of]], ds.params)
    assert np.allclose(units.normals[units.unit_of], ds.extras["normals"], atol=1e-12)
    # split by nodes: no unit spans two nodes, units never merge, and each unit's
    # sample (where its influence is read) is one of its own members
    node_of = (samples // 7) % 5
    refined = refine_units(units, node_of, samples)
    assert refined.n_units >= units.n_units
    for u in range(refined.n_units):
        members = np.flatnonzero(refined.unit_of == u)
        assert len(np.unique(node_of[members])) == 1
        assert len(np.unique(units.unit_of[members])) == 1
        assert refined.sample[u] in samples[members]


class _Doc:
    """What ``TexelShader.unit_params`` reads of a document."""

    influence_reduction = None  # influences kept per sample

    def __init__(self, constraints, influences):
        self.constraints, self._inf, self.show_original = constraints, influences, False

    def influence_of(self, cid):
        return self._inf.get(cid)


LIGHT, VIEW = np.array([0.3, 0.4, 0.866]), np.array([0.1, -0.2, 1.0])


def lit(shader: TexelShader) -> TexelShader:
    shader.set_light(LIGHT)
    shader.set_view_direction(VIEW)
    return shader


def edited_texture(seed: int):
    """A texture, its units, a lit per-unit shader, and a document halving kd with an
    influence that is one value per unit (as the reduced solve gives it)."""
    model = CookTorranceModel()
    rng = np.random.default_rng(seed)
    ds = texture(rng)
    n = ds.n_samples
    units = texel_units(ds, distinct_rows(ds.params).row_of, np.arange(n))
    shader = lit(TexelShader(model, ds.params, units, 3.0))
    u = rng.random(units.n_units)[units.unit_of]
    c = ConstraintState(0, "e", (1, 0, 0), np.zeros(n, bool), {"kd": {"scale": [0.5, 0.5, 0.5]}})
    return model, ds, units, shader, c, u, _Doc([c], {0: u})


def test_per_unit_colours_equal_shading_every_texel():
    model, ds, units, shader, c, u, doc = edited_texture(1)
    n = ds.n_samples
    got = shader.colours(doc)
    assert shader.last_evaluated <= units.n_units < n / 10
    edited = EditPlan(model, [c.to_core(model)]).apply(ds.params, u[None, :])
    every = Shader(model, np.zeros((n, 3)), ds.extras["normals"], 3.0)
    every.set_light(LIGHT)
    every.set_eye(VIEW / np.linalg.norm(VIEW))
    np.testing.assert_array_equal(got, every.colours(edited))
    # only the units whose parameters changed are shaded again
    doc._inf = {0: np.where(units.unit_of == units.unit_of[0], 0.0, u)}
    shader.colours(doc)
    assert shader.shader.last_shaded == 1


def test_gather_rgb_is_fancy_indexing():
    rng = np.random.default_rng(3)
    rgb = rng.integers(0, 256, (50, 3), dtype=np.uint8)
    index = rng.integers(0, 50, 1000)
    np.testing.assert_array_equal(gather_rgb(rgb, index), rgb[index])


def test_a_split_shader_keeps_its_parents_colours_and_shades_only_what_differs():
    """A new graph with alpha > 0 splits units by node: the split shader starts from the
    parent's colours, shades only units whose displayed parameters differ, and ends
    exactly as a fresh shading of the refined units."""
    model, ds, units, parent, _c, u, doc = edited_texture(4)
    n = ds.n_samples
    parent.colours(doc)
    refined = refine_units(units, (np.arange(n) // 7) % 5, np.arange(n))
    child = parent.split(refined)
    np.testing.assert_array_equal(child.texel_rgb(), parent.texel_rgb())
    child.colours(doc)  # the same influences per texel: nothing to shade
    assert child.shader.last_shaded == 0
    # influences that now differ between the nodes of one old unit
    u2 = np.where(np.arange(n) % 2 == 0, u, 0.0)
    u2 = u2[refined.sample][refined.unit_of]  # one value per refined unit
    doc._inf = {0: u2}
    got = child.colours(doc)
    assert 0 < child.shader.last_shaded < refined.n_units
    fresh = lit(TexelShader(model, ds.params, refined, 3.0))
    np.testing.assert_array_equal(got, fresh.colours(doc))


def test_a_split_made_from_a_snapshot_equals_a_fresh_shading_and_knows_when_it_is_stale():
    """``split_shader`` (what the window runs in a worker after an alpha change) shades
    the split units for a ``ShownEdits`` snapshot exactly as a fresh shader does; the
    snapshot tells whether the document still shows it, and the parent's revision
    moves with every change a worker could have read half of."""
    model, ds, units, parent, c, u, doc = edited_texture(5)
    n = ds.n_samples
    parent.colours(doc)
    node_of = (np.arange(n) // 5) % 7
    u2 = (0.2 + node_of / 10.0)  # one value per node, as the new graph's solve gives it
    doc._inf = {0: u2}
    shown = ShownEdits.of(doc)
    revision = parent.revision
    child = split_shader(parent, node_of, np.arange(n), shown)
    assert parent.revision == revision  # the worker only read the parent
    fresh = lit(TexelShader(model, ds.params, child.units, 3.0))
    np.testing.assert_array_equal(child.texel_rgb(), fresh.colours(doc))
    assert shown.shows(doc)
    doc._inf = {0: u2.copy()}  # a new influence array (a preview) is another state
    assert not shown.shows(doc)
    doc._inf = {0: shown.influence_of(0)}
    c.edits = {"kd": {"scale": [0.4, 0.5, 0.5]}}
    assert not shown.shows(doc) and shown.constraints[0].edits["kd"]["scale"][0] == 0.5
    parent.set_light(LIGHT * [1, -1, 1])
    assert parent.revision > revision


def test_the_pass_compares_rows_as_numpy_does():
    """``rows_differ`` (the large pass's compiled comparison) is ``(a != b).any(axis=1)``:
    a NaN differs, -0.0 equals 0.0, one differing column is enough."""
    from appedit_viz.render.texel_shading import rows_differ

    rng = np.random.default_rng(3)
    a = rng.random((1000, 7))
    b = a.copy()
    changed = rng.random(1000) < 0.3
    b[changed, rng.integers(0, 7, changed.sum())] += 1e-12
    b[5:7] = a[5:7]
    a[5, 2], b[5, 2] = np.nan, np.nan
    a[6, 0], b[6, 0] = 0.0, -0.0
    changed[5], changed[6] = True, False
    want = (a != b).any(axis=1)
    np.testing.assert_array_equal(want, changed)
    np.testing.assert_array_equal(rows_differ(a, b), want)
    np.testing.assert_array_equal(rows_differ(a[::2], b[1::2]), (a[::2] != b[1::2]).any(axis=1))


def test_the_pass_gathers_and_scatters_rows_as_numpy_does():
    """``take_rows`` / ``put_rows`` (the large pass's compiled row copies) equal numpy's
    ``a[index]`` and ``a[index] = values``, for contiguous and strided values."""
    from appedit_viz.render.texel_shading import put_rows, take_rows

    rng = np.random.default_rng(8)
    a = rng.random((500, 6))
    index = np.flatnonzero(rng.random(500) < 0.4)
    np.testing.assert_array_equal(take_rows(a, index), a[index])
    np.testing.assert_array_equal(take_rows(a[:, :3], index), a[index, :3])  # not contiguous
    values = rng.random((len(index), 12))[:, ::2]
    want, got = a.copy(), a.copy()
    want[index] = values
    put_rows(got, index, values)
    np.testing.assert_array_equal(got, want)
