"""Ward and Lafortune against values computed by hand."""

import numpy as np
import pytest

from appedit_builtins.brdf.lafortune import LafortuneModel
from appedit_builtins.brdf.ward import WardModel
from appedit_viz.core.errors import InputError


def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def test_ward_at_the_mirror_direction_equals_the_formula_by_hand():
    # theta_i = theta_o = 30 degrees in the mirror configuration: theta_h = 0, tan = 0.
    s, c = np.sin(np.pi / 6), np.cos(np.pi / 6)
    wi, wo = np.array([[s, 0, c]]), np.array([[-s, 0, c]])
    params = np.array([[0.5, 0.4, 0.3, 0.2, 0.1, 0.05, 0.2]])
    rho = WardModel().evaluate(params, wi, wo)[0, 0]
    lobe = 1.0 / (4 * np.pi * 0.2**2 * np.sqrt(c * c))
    expected = np.array([0.5, 0.4, 0.3]) / np.pi + np.array([0.2, 0.1, 0.05]) * lobe
    np.testing.assert_allclose(rho, expected, rtol=1e-12)


def test_ward_off_specular_uses_tan_squared_of_the_half_angle():
    wi = unit([0.3, 0.1, 0.9])
    wo = unit([-0.1, 0.4, 0.8])
    h = unit(wi + wo)
    tan2 = (1 - h[2] ** 2) / h[2] ** 2
    a = 0.35
    lobe = np.exp(-tan2 / a**2) / (4 * np.pi * a**2 * np.sqrt(wi[2] * wo[2]))
    expected = 0.1 / np.pi + 0.6 * lobe
    params = np.array([[0.1, 0.1, 0.1, 0.6, 0.6, 0.6, a]])
    rho = WardModel().evaluate(params, wi[None], wo[None])[0, 0]
    np.testing.assert_allclose(rho, expected, rtol=1e-12)


def test_below_the_surface_is_black():
    params = np.array([[0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.1]])
    wi, wo = np.array([[0, 0, 1.0]]), np.array([[0.6, 0, -0.8]])
    assert np.all(WardModel().evaluate(params, wi, wo) == 0)


def test_lafortune_single_lobe_by_hand():
    model = LafortuneModel()
    params = np.array([[0.2, 0.3, 0.4, 0.5, 0.6, 0.7, -0.6, 0.8, 10.0]])
    wi = unit([0.4, 0.2, 0.8])
    wo = unit([-0.3, -0.1, 0.9])
    d = (-0.6 * (wi[0] * wo[0] + wi[1] * wo[1]) + 0.8 * wi[2] * wo[2]) / 0.8
    lobe = 12.0 / (2 * np.pi) * d**10
    expected = np.array([0.2, 0.3, 0.4]) / np.pi + np.array([0.5, 0.6, 0.7]) * lobe
    rho = model.evaluate(params, wi[None], wo[None])[0, 0]
    np.testing.assert_allclose(rho, expected, rtol=1e-12)


def test_lafortune_two_lobes_add_up():
    one = LafortuneModel(1)
    two = LafortuneModel(2)
    kd = [0.1, 0.1, 0.1]
    lobe_a = [0.3, 0.2, 0.1, -0.57, 0.58, 40.0]
    lobe_b = [0.1, 0.2, 0.3, 0.5, 0.7, 3.0]
    rng = np.random.default_rng(1)
    wi = np.abs(rng.normal(size=(20, 3)))
    wo = np.abs(rng.normal(size=(20, 3)))
    wi /= np.linalg.norm(wi, axis=1, keepdims=True)
    wo /= np.linalg.norm(wo, axis=1, keepdims=True)
    both = two.evaluate(np.array([kd + lobe_a + lobe_b]), wi, wo)
    a = one.evaluate(np.array([kd + lobe_a]), wi, wo)
    b = one.evaluate(np.array([[0, 0, 0] + lobe_b]), wi, wo)
    np.testing.assert_allclose(both, a + b, rtol=1e-12)


def test_lafortune_layout_is_inferred_from_param_names():
    two = LafortuneModel(2)
    assert LafortuneModel.for_param_names(two.param_names).lobes == 2
    assert two.param_names[9:12] == ("ks2_r", "ks2_g", "ks2_b")
    with pytest.raises(InputError, match="do not match model 'lafortune'"):
        LafortuneModel.for_param_names(("kd_r", "kd_g", "kd_b", "x"))


def test_merl_fits_evaluate_finite_and_reciprocal(shared_data):
    rows = np.genfromtxt(shared_data / "merl_lafortune_fits.csv", delimiter=",",
                         skip_header=3, usecols=range(1, 10))
    assert rows.shape == (100, 9)
    model = LafortuneModel()
    assert model.check_params(rows) is None
    rng = np.random.default_rng(0)
    wi = np.abs(rng.normal(size=(50, 3)))
    wo = np.abs(rng.normal(size=(50, 3)))
    wi /= np.linalg.norm(wi, axis=1, keepdims=True)
    wo /= np.linalg.norm(wo, axis=1, keepdims=True)
    a = model.evaluate(rows, wi, wo)
    assert np.isfinite(a).all() and (a >= 0).all()
    np.testing.assert_allclose(a, model.evaluate(rows, wo, wi), rtol=1e-12)
