"""User-term edits: hue, chroma, lightness, specular, glossiness (colour_edits)."""

import numpy as np
import pytest

from appedit_builtins.brdf.colour_edits import oklab_to_rgb, rgb_to_oklab
from appedit_builtins.brdf.cook_torrance import CookTorranceModel
from appedit_builtins.brdf.lafortune import LafortuneModel
from appedit_builtins.brdf.ward import WardModel
from appedit_viz.core.edits import Constraint, EditPlan, parse_edit

WARD = WardModel()


def ward(kd, ks=(0.05, 0.05, 0.05), alpha=0.15):
    return np.array([[*kd, *ks, alpha]], dtype=float)


def edit(model, params, spec, u=1.0):
    con = Constraint("c", [0], parse_edit(model, spec))
    return EditPlan(model, [con]).apply(params, np.full((1, len(params)), u))


def lch(rgb):
    lab = rgb_to_oklab(np.atleast_2d(rgb))
    return lab[:, 0], np.hypot(lab[:, 1], lab[:, 2]), np.degrees(np.arctan2(lab[:, 2], lab[:, 1]))


def hue_difference(a, b):
    return (b - a + 180.0) % 360.0 - 180.0


def test_oklab_round_trip():
    rgb = np.random.default_rng(0).random((50, 3))
    np.testing.assert_allclose(oklab_to_rgb(rgb_to_oklab(rgb)), rgb, atol=1e-12)


def test_hue_rotates_by_the_propagated_angle_and_keeps_l_and_c():
    p = ward([0.25, 0.2, 0.18])
    out = edit(WARD, p, {"kd": {"hue": 80.0}}, u=0.5)  # e = 0.5 * 80 = 40 degrees
    l0, c0, h0 = lch(p[0, :3])
    l1, c1, h1 = lch(out[0, :3])
    np.testing.assert_allclose(hue_difference(h0, h1), 40.0, atol=1e-9)
    np.testing.assert_allclose([l1[0], c1[0]], [l0[0], c0[0]], rtol=1e-9)
    np.testing.assert_array_equal(out[0, 3:], p[0, 3:])


def test_full_turn_returns_the_colour():
    p = ward([0.6, 0.3, 0.1])
    np.testing.assert_allclose(edit(WARD, p, {"kd": {"hue": 360.0}}), p, atol=1e-12)


def test_two_constraints_add_their_hues():
    p = np.repeat(ward([0.25, 0.2, 0.18]), 2, axis=0)
    cons = [Constraint("a", [0], parse_edit(WARD, {"kd": {"hue": 30.0}})),
            Constraint("b", [1], parse_edit(WARD, {"kd": {"hue": 60.0}}))]
    u = np.array([[0.5, 1.0], [0.5, 0.0]])  # sample 0: 15 + 30 = 45, sample 1: 30
    out = EditPlan(WARD, cons).apply(p, u)
    h0 = lch(p[0, :3])[2]
    np.testing.assert_allclose(hue_difference(h0, lch(out[:, :3])[2]), [45.0, 30.0], atol=1e-9)


def test_out_of_gamut_hue_loses_chroma_not_hue():
    p = ward([0.9, 0.05, 0.02])  # saturated red; rotated it leaves the sRGB gamut
    out = edit(WARD, p, {"kd": {"hue": 150.0}})
    assert WARD.check_params(out) is None
    l0, c0, h0 = lch(p[0, :3])
    l1, c1, h1 = lch(out[0, :3])
    np.testing.assert_allclose(hue_difference(h0, h1), 150.0, atol=0.5)
    np.testing.assert_allclose(l1, l0, rtol=1e-3)
    assert c1[0] < 0.9 * c0[0]


def test_chroma_scales_saturation():
    p = ward([0.3, 0.2, 0.15])
    _, c0, h0 = lch(p[0, :3])
    _, c1, h1 = lch(edit(WARD, p, {"kd": {"chroma": 0.5}})[0, :3])
    np.testing.assert_allclose(c1, 0.5 * c0, rtol=1e-9)
    np.testing.assert_allclose(h1, h0, atol=1e-9)
    grey = edit(WARD, p, {"kd": {"chroma": 1e-9}})[0, :3]
    assert np.ptp(grey) < 1e-3


def test_lightness_scales_oklab_l():
    p = ward([0.1, 0.1, 0.1])
    out = edit(WARD, p, {"kd": {"lightness": 2.0}})
    np.testing.assert_allclose(out[0, :3], 0.8, rtol=1e-3)  # (2 L)^3 = 8 Y for a grey
    bright = edit(WARD, ward([0.5, 0.6, 0.7]), {"kd": {"lightness": 10.0}})
    assert WARD.check_params(bright) is None and bright[0, :3].max() == pytest.approx(1.0)


def test_specular_scales_ks_and_keeps_its_colour_at_the_cap():
    p = ward([0.2, 0.2, 0.2], ks=(0.5, 0.2, 0.1))
    np.testing.assert_allclose(edit(WARD, p, {"ks": {"specular": 1.5}})[0, 3:6],
                               [0.75, 0.3, 0.15], rtol=1e-12)
    np.testing.assert_allclose(edit(WARD, p, {"ks": {"specular": 3.0}})[0, 3:6],
                               [1.0, 0.4, 0.2], rtol=1e-12)


@pytest.mark.parametrize(("model", "key", "column", "factor"), [
    (WardModel(), "alpha", 6, 0.5),
    (CookTorranceModel(), "rough", 6, 0.5),
    (LafortuneModel(), "n", 8, 4.0),
])
def test_glossiness_narrows_the_lobe_width(model, key, column, factor):
    p = model.defaults[None]
    out = edit(model, p, {key: {"glossiness": 2.0}})
    np.testing.assert_allclose(out[0, column], p[0, column] * factor, rtol=1e-12)
    np.testing.assert_array_equal(np.delete(out, column), np.delete(p, column))


def test_colour_operations_refuse_non_rgb_keys():
    with pytest.raises(ValueError, match="r, g, b"):
        edit(WARD, ward([0.2, 0.2, 0.2]), {"alpha": {"hue": 10.0}})
    with pytest.raises(ValueError, match="lobe width"):
        edit(WARD, ward([0.2, 0.2, 0.2]), {"kd": {"glossiness": 2.0}})


def test_lafortune_second_lobe_is_an_rgb_group():
    model = LafortuneModel(2)
    p = model.defaults[None].copy()
    p[0, 9:12] = [2.0, 1.0, 0.5]
    out = edit(model, p, {"ks2": {"hue": 90.0}})
    np.testing.assert_allclose(hue_difference(lch(p[0, 9:12])[2], lch(out[0, 9:12])[2]), 90.0,
                               atol=1e-6)
    np.testing.assert_array_equal(out[0, :9], p[0, :9])


def test_oklab_matches_colour_science():
    import colour

    rgb = np.random.default_rng(1).random((20, 3)) * 2
    xyz = rgb @ np.asarray(colour.RGB_COLOURSPACES["sRGB"].matrix_RGB_to_XYZ).T
    np.testing.assert_allclose(rgb_to_oklab(rgb), colour.XYZ_to_Oklab(xyz), atol=1e-12)
