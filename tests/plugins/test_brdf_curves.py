"""The curve model against values computed by hand, and its falloff edit."""

import math

import numpy as np
import pytest

from appedit_builtins.brdf.curves import N_D, N_H, THETA_D, THETA_H, CurveModel
from appedit_viz.core.edits import Constraint, EditPlan, ParamEdit, parse_edit

MODEL = CurveModel()
KD, KS = [0.2, 0.3, 0.4], [0.5, 0.25, 0.1]


def params():
    h = 1.0 + np.arange(N_H, dtype=float)  # h_k = k + 1
    d = 1.0 + np.arange(N_D) / 10.0  # d_j = 1 + j / 10
    return np.concatenate([KD, KS, h, d])[None]


def pair(theta_h, theta_d):
    """wi, wo whose half vector is at theta_h from the normal and theta_d from wi."""
    h = np.array([math.sin(theta_h), 0.0, math.cos(theta_h)])
    t = np.array([0.0, 1.0, 0.0])  # perpendicular to h
    wi = math.cos(theta_d) * h + math.sin(theta_d) * t
    wo = math.cos(theta_d) * h - math.sin(theta_d) * t
    return wi[None], wo[None]


def rho_at(theta_h, theta_d):
    return MODEL.evaluate(params(), *pair(theta_h, theta_d))[0, 0]


def expected(hv, dv):
    return np.array(KD) / math.pi + np.array(KS) * hv * dv


def test_schema_names_and_sample_angles():
    names = MODEL.param_names
    assert names[:6] == ("kd_r", "kd_g", "kd_b", "ks_r", "ks_g", "ks_b")
    assert names[6] == "h000" and names[105] == "h099" and names[106] == "d00"
    assert names[-1] == "d15" and len(names) == 122
    assert THETA_H[0] == pytest.approx(0.5 / 100 * math.pi / 2)
    assert THETA_D[15] == pytest.approx(15.5 / 16 * math.pi / 2)


def test_at_the_samples():
    np.testing.assert_allclose(rho_at(THETA_H[7], THETA_D[3]), expected(8.0, 1.3), rtol=1e-10)
    np.testing.assert_allclose(rho_at(THETA_H[42], THETA_D[11]), expected(43.0, 2.1), rtol=1e-10)


def test_linear_between_samples():
    th = 0.25 * THETA_H[20] + 0.75 * THETA_H[21]  # h = 0.25 * 21 + 0.75 * 22
    td = 0.5 * (THETA_D[4] + THETA_D[5])  # d = 1.45
    np.testing.assert_allclose(rho_at(th, td), expected(21.75, 1.45), rtol=1e-10)


def test_clamped_outside_the_first_and_last_samples():
    np.testing.assert_allclose(rho_at(0.1 * THETA_H[0], math.radians(89.5)),
                               expected(1.0, 2.5), rtol=1e-10)


def test_glossiness_resamples_the_half_angle_curve_in_log_space():
    p = params()
    p = np.vstack([p, p])
    con = Constraint("c", [0], parse_edit(MODEL, {"h": {"glossiness": 4.0}}))
    out = EditPlan(MODEL, [con]).apply(p, np.array([[1.0, 0.5]]))
    h = out[:, 6 : 6 + N_H]
    # s = 4: h'(theta_k) = h(4 theta_k) = h at index 4k + 1.5 -> 4k + 2.5, clamped at 100.
    np.testing.assert_allclose(h[0, :24], 4 * np.arange(24) + 2.5, rtol=1e-12)
    assert np.all(h[0, 25:] == 100.0)
    # u = 0.5 gives s = 4 ** 0.5 = 2: index 2k + 0.5 -> value 2k + 1.5.
    np.testing.assert_allclose(h[1, :49], 2 * np.arange(49) + 1.5, rtol=1e-12)
    np.testing.assert_array_equal(np.delete(out, range(6, 106), axis=1),
                                  np.delete(p, range(6, 106), axis=1))


def test_glossiness_sharpens_the_rendered_highlight():
    base = CurveModel().defaults[None]
    con = Constraint("c", [0], [ParamEdit("h", "glossiness", np.full(N_H, 2.0))])
    sharp = EditPlan(MODEL, [con]).apply(base, np.ones((1, 1)))
    at = math.radians(10)
    before = MODEL.evaluate(base, *pair(at, 0.3))[0, 0, 0]
    after = MODEL.evaluate(sharp, *pair(at, 0.3))[0, 0, 0]
    peak = MODEL.evaluate(sharp, *pair(0.0, 0.3))[0, 0, 0]
    assert after < 0.5 * before
    np.testing.assert_allclose(peak, MODEL.evaluate(base, *pair(0.0, 0.3))[0, 0, 0], rtol=1e-2)


def test_glossiness_refuses_other_keys():
    # Refused when the edit is parsed, long before a solve.
    with pytest.raises(ValueError, match="half-angle curve"):
        parse_edit(MODEL, {"d": {"glossiness": 2.0}})


@pytest.mark.parametrize("theta_shape", [(7, 1), (5,), (7, 5), (1, 5)])
def test_flat_interpolation_matches_take_along_axis(theta_shape):
    from appedit_builtins.brdf.curves import H0, interpolate, interpolate_columns

    rng = np.random.default_rng(3)
    params = CurveModel.sample_valid(rng, 7)
    theta = rng.uniform(-0.1, math.pi / 2 + 0.1, theta_shape)  # beyond both ends too
    expected = interpolate(params[:, H0 : H0 + N_H], theta, N_H)
    np.testing.assert_array_equal(interpolate_columns(params, H0, theta, N_H), expected)
