"""The metallic-roughness model: glTF's lobe at the peak, metal takes its colour from base."""

from __future__ import annotations

import numpy as np

from appedit_builtins.brdf.metallic_roughness import MetallicRoughnessModel

NORMAL = np.array([[0.0, 0.0, 1.0]])


def test_normal_incidence_peak_is_ggx_times_f0():
    model = MetallicRoughnessModel()
    rough = 0.5
    alpha = rough**2
    params = np.array([[0.9, 0.6, 0.2, 1.0, rough]])  # bare metal
    rho = model.evaluate(params, NORMAL, NORMAL)[0, 0]
    d = 1.0 / (np.pi * alpha**2)  # GGX at n.h = 1
    v = 0.25  # height-correlated Smith visibility at n.l = n.v = 1
    np.testing.assert_allclose(rho, np.array([0.9, 0.6, 0.2]) * d * v, rtol=1e-12)


def test_base_colour_edit_on_bare_metal_changes_its_reflection():
    model = MetallicRoughnessModel()
    wi = np.array([[0.3, 0.0, 0.954]]) / np.linalg.norm([0.3, 0.0, 0.954])
    wo = wi * [-1.0, 1.0, 1.0]
    metal = np.array([[0.8, 0.8, 0.8, 1.0, 0.3]])
    darker = metal * [0.5, 1.0, 1.0, 1.0, 1.0]
    before, after = model.evaluate(metal, wi, wo)[0, 0], model.evaluate(darker, wi, wo)[0, 0]
    assert after[0] < 0.7 * before[0]  # red reflection follows the base colour
    np.testing.assert_allclose(after[1:], before[1:], rtol=1e-12)


def test_dielectric_diffuse_is_base_colour_through_two_fresnel_transmissions():
    model = MetallicRoughnessModel()
    params = np.array([[0.5, 0.5, 0.5, 0.0, 1.0]])
    wi = np.array([[0.0, 0.6, 0.8]])
    wo = np.array([[0.6, 0.0, 0.8]])
    rho = model.evaluate(params, wi, wo)[0, 0]
    black = model.evaluate(np.array([[0.0, 0.0, 0.0, 0.0, 1.0]]), wi, wo)[0, 0]  # lobe only
    t = 1.0 - (0.04 + 0.96 * 0.2**5)  # 1 - F at cos 0.8 for F0 = 0.04
    np.testing.assert_allclose(rho - black, 0.5 * t * t / np.pi, rtol=1e-12)
