"""Cook-Torrance against values computed by hand, term by term."""

import math

import numpy as np

from appedit_builtins.brdf.cook_torrance import CookTorranceModel

MODEL = CookTorranceModel()


def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def by_hand(p, wi, wo):
    """Scalar re-derivation of the documented formula, for one channel set."""
    kd, ks, m, f0 = np.array(p[0:3]), np.array(p[3:6]), p[6], p[7]
    h = unit(wi + wo)
    ci, co, ch, cd = wi[2], wo[2], h[2], float(wi @ h)
    tan2 = (1 - ch * ch) / (ch * ch)
    d = math.exp(-tan2 / m**2) / (math.pi * m**2 * ch**4)
    g = min(1.0, 2 * ch * co / cd, 2 * ch * ci / cd)
    f = f0 + (1 - f0) * (1 - cd) ** 5
    return kd / math.pi + ks * d * g * f / (4 * ci * co)


def test_mirror_direction():
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    wi, wo = np.array([s, 0, c]), np.array([-s, 0, c])
    p = [0.4, 0.3, 0.2, 0.5, 0.4, 0.3, 0.25, 0.1]
    rho = MODEL.evaluate(np.array([p]), wi[None], wo[None])[0, 0]
    # theta_h = 0: D = 1 / (pi m^2), G = 1, cos_d = cos 30.
    spec = 1 / (math.pi * 0.25**2) * (0.1 + 0.9 * (1 - c) ** 5) / (4 * c * c)
    np.testing.assert_allclose(rho, np.array(p[:3]) / math.pi + np.array(p[3:6]) * spec,
                               rtol=1e-12)


def test_off_specular_value():
    wi, wo = unit([0.3, 0.1, 0.9]), unit([-0.1, 0.4, 0.8])
    p = [0.1, 0.2, 0.3, 0.6, 0.5, 0.4, 0.4, 0.8]
    rho = MODEL.evaluate(np.array([p]), wi[None], wo[None])[0, 0]
    np.testing.assert_allclose(rho, by_hand(p, wi, wo), rtol=1e-12)


def test_grazing_uses_the_shadowing_branch():
    t = math.radians(85)
    wi, wo = np.array([math.sin(t), 0, math.cos(t)]), np.array([0, math.sin(t), math.cos(t)])
    co = math.cos(t)
    g_expected = 4 * co * co / (1 + co * co)  # 2 cos_h cos_o / (wo.h) for this pair
    assert g_expected < 0.05
    p = [0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 0.9, 0.5]
    rho = MODEL.evaluate(np.array([p]), wi[None], wo[None])[0, 0]
    np.testing.assert_allclose(rho, by_hand(p, wi, wo), rtol=1e-12)
    h = unit(wi + wo)
    np.testing.assert_allclose(2 * h[2] * co / (wo @ h), g_expected, rtol=1e-12)


def test_fresnel_at_normal_incidence_is_f0():
    n = np.array([[0.0, 0.0, 1.0]])
    lo = MODEL.evaluate(np.array([[0, 0, 0, 1, 1, 1, 0.3, 0.05]]), n, n)[0, 0, 0]
    hi = MODEL.evaluate(np.array([[0, 0, 0, 1, 1, 1, 0.3, 0.5]]), n, n)[0, 0, 0]
    np.testing.assert_allclose(hi / lo, 10.0, rtol=1e-12)
    np.testing.assert_allclose(lo, 0.05 / (math.pi * 0.09) / 4, rtol=1e-12)


def test_glossiness_divides_roughness_in_log_space():
    from appedit_viz.core.edits import Constraint, EditPlan, ParamEdit

    p = np.array([[0.5, 0.5, 0.5, 0.2, 0.2, 0.2, 0.4, 0.04]] * 2)
    con = Constraint("c", [0], [ParamEdit("rough", "glossiness", np.array([4.0]))])
    out = EditPlan(MODEL, [con]).apply(p, np.array([[1.0, 0.5]]))
    np.testing.assert_allclose(out[:, 6], [0.1, 0.2], rtol=1e-12)
    np.testing.assert_array_equal(np.delete(out, 6, axis=1), np.delete(p, 6, axis=1))
