"""Shading against the plugins' own evaluate(), tone mapping, picking, geometry."""

from __future__ import annotations

import numpy as np
import pytest

from appedit_viz.model.editschema import edit_schema
from appedit_viz.plugins import brdf_model
from appedit_viz.render.geometry import geometry_for, vertex_normals
from appedit_viz.render.picking import brush_pick, front_facing, project
from appedit_viz.render.shading import (
    Shader,
    column_runs,
    overlay,
    radiance,
    radiance_srgb8,
    srgb8,
    tangent_frames,
    to_local,
)


def test_radiance_is_rho_times_cosine_times_intensity():
    model = brdf_model("ward")
    rng = np.random.default_rng(1)
    params = model.clamp(model.defaults * rng.lognormal(0, 0.3, (20, 7)))
    wi = np.tile(np.array([0.3, 0.2, 0.9]) / np.linalg.norm([0.3, 0.2, 0.9]), (20, 1))
    wo = np.tile([0.0, 0.0, 1.0], (20, 1))
    rho = model.evaluate(params, wi[0:1], wo[0:1])[:, 0, :]
    np.testing.assert_allclose(radiance(model, params, wi, wo, 2.5), rho * wi[0, 2] * 2.5,
                               rtol=1e-6)
    below = wi * [1, 1, -1]
    assert np.all(radiance(model, params, below, wo) == 0)


@pytest.mark.parametrize("name, sharpness, sharpest", [("ward", 6, 0.005),
                                                     ("metallic_roughness", 4, 0.05),
                                                     ("cook_torrance", 6, 0.01)])
def test_a_fused_srgb_pass_equals_the_numpy_shading_to_its_rounding(name, sharpness,
                                                                     sharpest):
    """A model's ``srgb8_rows`` (compiled, fused) gives the bytes of
    ``srgb8(radiance(...))``: lit from above and below, grazing, bright enough to
    clip, at several exposures, and through ``radiance_srgb8``. Its exp and power are
    libm's, numpy's may be its own vector ones (within an ulp), so a byte may differ
    by one where the colour lies within 1e-6 of a step between two bytes, nowhere
    else (and on at most 1 in 10^4 channels)."""
    model = brdf_model(name)
    rng = np.random.default_rng(5)
    n = 120_000  # more than SPLIT_ROWS: two halves at once
    params = model.sample_valid(rng, n)
    params[:50, sharpness] = sharpest  # the sharpest lobe: specular peaks that clip
    wi, wo = (rng.normal(size=(n, 3)) for _ in range(2))
    wi[: n // 2, 2] = np.abs(wi[: n // 2, 2])  # half lit, the rest from either side
    wo[: n // 2, 2] = np.abs(wo[: n // 2, 2])
    wo[:50] = wi[:50] * [-1, -1, 1]  # the mirror direction: on the lobe's peak
    wi[50:60, 2] = 1e-9  # grazing
    wi /= np.linalg.norm(wi, axis=1, keepdims=True)
    wo /= np.linalg.norm(wo, axis=1, keepdims=True)
    for intensity, exposure in ((3.0, 1.0), (1.0, 0.25), (7.5, 2.0)):
        lin = radiance(model, params, wi, wo, intensity)
        expected = srgb8(lin, exposure)
        fused = model.srgb8_rows(params, wi, wo, intensity, exposure)
        assert fused.dtype == np.uint8 and fused.shape == (n, 3)
        differs = fused != expected
        assert differs.mean() <= 1e-4
        low = srgb8(lin[differs] * np.float32(1 - 1e-6), exposure)
        high = srgb8(lin[differs] * np.float32(1 + 1e-6), exposure)
        assert np.all((low <= fused[differs]) & (fused[differs] <= high) & (high - low <= 1))
        np.testing.assert_array_equal(
            radiance_srgb8(model, params, wi, wo, intensity, exposure), fused)
        assert 0.3 < (expected > 0).any(axis=1).mean() < 0.9  # lit and unlit rows
        assert (expected == 255).any() and (expected[:50] == 255).any()


def test_srgb_curve_known_values():
    out = srgb8(np.array([[0.0, 0.0031308, 0.2140], [0.5, 1.0, 7.0]]))
    assert out.tolist() == [[0, 10, 127], [188, 255, 255]]


def test_shader_local_frame_on_a_tilted_normal_matches_evaluate():
    model = brdf_model("ward")
    n = np.array([[0.0, 1.0, 1.0]]) / np.sqrt(2)
    shader = Shader(model, np.zeros((1, 3)), n, intensity=1.0)
    light = np.array([0.0, 1.0, 0.2])
    shader.set_light(light)
    shader.set_eye(np.array([0.0, 3.0, 3.0]))  # eye along the normal
    frames = tangent_frames(n)
    wi = to_local(frames, light / np.linalg.norm(light))
    assert np.isclose(wi[0, 2], np.dot(n[0], light / np.linalg.norm(light)))
    expected = srgb8(radiance(model, model.defaults[None], wi, np.array([[0.0, 0.0, 1.0]])))
    np.testing.assert_array_equal(shader.colours(model.defaults[None]), expected)


def test_shader_reshades_only_changed_rows():
    model = brdf_model("ward")
    n = 1000
    params = np.tile(model.defaults, (n, 1))
    shader = Shader(model, np.random.default_rng(0).random((n, 3)), np.tile([0, 0, 1.0], (n, 1)))
    shader.set_light([0.2, 0.1, 1.0])
    shader.set_eye([0.5, 0.5, 3.0])
    first = shader.colours(params).copy()
    assert shader.last_shaded == n
    params[:10, 0] = 0.9
    second = shader.colours(params)
    assert shader.last_shaded == 10
    assert np.any(second[:10] != first[:10]) and np.array_equal(second[10:], first[10:])


@pytest.mark.parametrize("with_candidates", [False, True])
def test_shader_compares_only_the_hinted_columns(with_candidates):
    model = brdf_model("ward")
    n = 1000
    rng = np.random.default_rng(2)
    params = model.clamp(model.defaults * rng.lognormal(0, 0.2, (n, 7)))
    normals = np.tile([0, 0, 1.0], (n, 1))
    shader = Shader(model, rng.random((n, 3)), normals, intensity=0.5)
    shader.set_light([0.2, 0.1, 1.0])
    shader.set_eye([0.5, 0.5, 3.0])
    before = shader.colours(params).copy()
    params[:10, 0] *= 0.5  # kd red on 10 rows, specular on 10 others
    params[20:30, 3] *= 0.5
    candidates = np.arange(40) if with_candidates else None
    got = shader.colours(params, candidates, np.array([3, 0])).copy()
    assert shader.last_shaded == 20
    fresh = Shader(model, shader.positions, normals, intensity=0.5)
    fresh.set_light([0.2, 0.1, 1.0])
    fresh.set_eye([0.5, 0.5, 3.0])
    np.testing.assert_array_equal(got, fresh.colours(params))
    assert np.all(np.any(got[:10] != before[:10], axis=1))  # those pixels changed
    np.testing.assert_array_equal(got[40:], before[40:])
    shader.colours(params, candidates, np.array([], dtype=np.int64))
    assert shader.last_shaded == 0  # no column may differ: nothing to shade
    params[:5, 1] *= 0.5  # and the next hint names the column: those rows are found
    shader.colours(params, candidates, np.array([1]))
    assert shader.last_shaded == 5
    params[:5, 2] *= 0.5  # a camera move re-shades every row, and still keeps the change
    shader.set_eye([0.1, 0.9, 2.0])
    fresh.set_eye([0.1, 0.9, 2.0])
    moved = shader.colours(params, candidates, np.array([2])).copy()
    assert shader.last_shaded == n
    np.testing.assert_array_equal(moved, fresh.colours(params))
    shader.colours(params, None, np.array([2]))
    assert shader.last_shaded == 0  # the kept copy has the change


def test_column_runs_are_slices_of_consecutive_columns():
    assert column_runs(np.array([5, 0, 1, 2, 7, 6, 9])) == [slice(0, 3), slice(5, 8),
                                                              slice(9, 10)]
    assert column_runs(np.array([], dtype=np.int64)) == []


def test_overlay_blends_constraint_colours():
    rgb = np.full((3, 3), 100, dtype=np.uint8)
    out = overlay(rgb, np.array([-1, 0, 1]), np.array([[1.0, 0, 0], [0, 0, 1.0]]), 0.5)
    assert out.tolist() == [[100, 100, 100], [178, 50, 50], [50, 50, 178]]


def test_projection_and_brush_pick():
    pts = np.array([[0.0, 0, 0], [0.1, 0, 0], [1.0, 0, 0], [0.0, 0, 0]])
    disp = project(pts, np.eye(4), (200, 100))
    np.testing.assert_allclose(disp[:, :2], [[100, 50], [110, 50], [200, 50], [100, 50]])
    facing = np.array([True, True, True, False])
    assert brush_pick(disp, (100, 50), 15, facing).tolist() == [0, 1]
    zbuf = np.full((100, 200), 0.2)
    assert brush_pick(disp, (100, 50), 15, facing, zbuf).tolist() == []  # hidden behind
    assert brush_pick(disp, (130, 50), 5, facing).tolist() == []
    assert brush_pick(disp, (130, 50), 5, facing, pitch=20).tolist() == [1]  # big texels
    normals = np.array([[0, 0, 1.0], [0, 0, -1.0]])
    assert front_facing(np.zeros((2, 3)), normals, np.array([0, 0, 5.0])).tolist() == [True,
                                                                                         False]


def test_grid_geometry_is_image_convention(patches):
    g = geometry_for(patches)
    rows, cols = patches.grid_shape
    assert g.kind == "grid" and g.n == rows * cols
    assert g.points[0, 1] > g.points[cols, 1]  # row 0 at the top
    assert g.points[1, 0] > g.points[0, 0]


def test_vertex_normals_of_a_flat_mesh():
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.0]])
    faces = np.array([[0, 1, 2], [1, 3, 2]])
    np.testing.assert_allclose(vertex_normals(pts, faces), np.tile([0, 0, 1.0], (4, 1)))


def test_edit_schema_offers_operations_only_where_they_act():
    schema = {g.group: [o.op for o in g.ops] for g in edit_schema(brdf_model("ward"))}
    assert schema["kd"][:2] == ["scale", "offset"]
    assert "glossiness" in schema["alpha"] and "glossiness" not in schema["kd"]


def test_shader_evaluates_each_distinct_appearance_once_and_matches_per_row_shading():
    """A texture on a plane under a distant eye: 4 appearances x 2 normals, 2000 texels."""
    model = brdf_model("ward")
    rng = np.random.default_rng(3)
    looks = model.clamp(model.defaults * rng.lognormal(0, 0.3, (4, 7)))
    n = 2000
    params = looks[rng.integers(0, 4, n)]
    tilted = np.array([0.0, 0.3, 1.0]) / np.linalg.norm([0.0, 0.3, 1.0])
    normals = np.where(rng.random((n, 1)) < 0.5, [[0.0, 0.0, 1.0]], tilted)
    shader = Shader(model, np.zeros((n, 3)), normals)  # one position: equal view directions
    shader.set_light([0.2, 0.1, 1.0])
    shader.set_eye([0.5, 0.5, 3.0])
    rgb = shader.colours(params).copy()
    assert shader.last_shaded == n and shader.last_evaluated == 8
    frames = tangent_frames(normals)
    light = np.array([0.2, 0.1, 1.0]) / np.linalg.norm([0.2, 0.1, 1.0])
    eye = np.array([0.5, 0.5, 3.0]) / np.linalg.norm([0.5, 0.5, 3.0])
    expected = srgb8(radiance(model, params, to_local(frames, light), to_local(frames, eye), 3.0))
    np.testing.assert_array_equal(rgb, expected)
    params[:300] = looks[0]  # an edit: only changed rows, each appearance once
    shader.colours(params)
    assert shader.last_evaluated <= 2 and shader.last_shaded <= 300


def test_shader_skips_grouping_when_every_texel_has_its_own_view():
    model = brdf_model("ward")
    n = 500
    shader = Shader(model, np.random.default_rng(0).random((n, 3)), np.tile([0, 0, 1.0], (n, 1)))
    shader.set_light([0.2, 0.1, 1.0])
    shader.set_eye([0.5, 0.5, 3.0])
    shader.colours(np.tile(model.defaults, (n, 1)))
    assert shader.last_evaluated == n
