"""Radial scattering profiles: schema, pseudo-BRDF values, blur edit."""

import math

import numpy as np
import pytest

from appedit_builtins.brdf.radial_profile import (
    BETA,
    N_A,
    N_R,
    RING_BIN_AREA,
    RadialProfileModel,
    exponential_profile,
)
from appedit_viz.core.edits import Constraint, EditPlan, parse_edit
from appedit_viz.core.features import raw_features, sample_direction_pairs

MODEL = RadialProfileModel()


def sample(tint, profile):
    return np.concatenate([tint, profile])[None]


def test_schema():
    names = MODEL.param_names
    assert names[:3] == ("tint_r", "tint_g", "tint_b")
    assert names[3] == "p00_00" and names[4] == "p00_01" and names[-1] == "p19_19"
    assert len(names) == 3 + N_R * N_A == 403
    assert MODEL.interactive is False
    assert MODEL.total(MODEL.defaults[None])[0] == pytest.approx(0.6)


def test_a_uniform_density_profile_is_lambertian():
    # mass proportional to bin area: D(u) = A / pi everywhere on the unit disk
    area = np.repeat(RING_BIN_AREA, N_A)
    prof = 0.8 * area / area.sum()
    p = sample([1.0, 0.5, 0.25], prof)
    wi, wo = sample_direction_pairs(50, seed=1)
    rho = MODEL.evaluate(p, wi, wo)[0]
    grey = (1 - BETA) * 0.8 / math.pi + BETA * (0.8 / math.pi) / 4
    np.testing.assert_allclose(rho, grey * np.array([[1.0, 0.5, 0.25]]).repeat(50, 0), rtol=1e-12)


def test_bins_follow_the_offset_between_directions():
    # all mass in ring 3, sector 5: only pairs with |u| in [0.15, 0.2) at that angle see it
    prof = np.zeros(N_R * N_A)
    prof[3 * N_A + 5] = 0.5
    phi = (5.5 / N_A) * 2 * np.pi
    u = 0.175 * np.array([math.cos(phi), math.sin(phi)])
    wo_xy = np.array([0.1, -0.2])
    wi_xy = wo_xy + 2 * u
    wi = np.array([*wi_xy, math.sqrt(1 - wi_xy @ wi_xy)])
    wo = np.array([*wo_xy, math.sqrt(1 - wo_xy @ wo_xy)])
    rho = MODEL.evaluate(sample([1, 1, 1], prof), wi[None], wo[None])[0, 0, 0]
    density = 0.5 * 0.5 / RING_BIN_AREA[3]  # averaged with the (empty) opposite sector
    np.testing.assert_allclose(rho, (1 - BETA) * 0.5 / math.pi + BETA * density / 4, rtol=1e-12)
    swapped = MODEL.evaluate(sample([1, 1, 1], prof), wo[None], wi[None])[0, 0, 0]
    assert swapped == rho


def test_features_separate_narrow_from_broad_profiles_of_equal_albedo():
    narrow = sample([0.7, 0.7, 0.7], exponential_profile(0.6, 0.05))
    broad = sample([0.7, 0.7, 0.7], exponential_profile(0.6, 0.4))
    wi, wo = sample_direction_pairs(100)
    tinted = narrow.copy()
    tinted[0, 2] *= 1.02  # a 2 % colour change, for scale
    f = raw_features(MODEL, np.vstack([narrow, broad, tinted]), wi, wo)
    assert np.linalg.norm(f[0] - f[1]) > 20 * np.linalg.norm(f[0] - f[2])


def blur(params, width, u=1.0):
    con = Constraint("c", [0], parse_edit(MODEL, {"profile": {"blur": width}}))
    return EditPlan(MODEL, [con]).apply(params, np.full((1, len(params)), u))


def test_blur_keeps_the_total_and_spreads_the_peak():
    p = sample([0.9, 0.8, 0.7], exponential_profile(0.7, 0.05, anisotropy=0.8))
    out = blur(p, 2.0)
    np.testing.assert_allclose(MODEL.total(out), MODEL.total(p), rtol=1e-12)
    assert out[0, 3:].max() < 0.7 * p[0, 3:].max()
    np.testing.assert_array_equal(out[0, :3], p[0, :3])
    # the cos(phi) anisotropy is damped like a Gaussian's transfer exp(-(sigma k)^2 / 2)
    sectors = lambda q: q[0, 3:].reshape(N_R, N_A).sum(axis=0)  # noqa: E731
    damping = np.ptp(sectors(out)) / np.ptp(sectors(p))
    np.testing.assert_allclose(damping, math.exp(-0.5 * (2.0 * 2 * math.pi / N_A) ** 2), rtol=1e-2)


def test_blur_width_propagates_linearly_and_zero_is_identity():
    p = np.vstack([sample([0.5, 0.5, 0.5], exponential_profile(0.5, 0.1, 0.5))] * 2)
    half = blur(p, 3.0, u=0.5)
    np.testing.assert_allclose(half, blur(p, 1.5), rtol=1e-12)
    np.testing.assert_array_equal(blur(p, 0.0), p)


def test_blur_refuses_part_of_the_profile():
    with pytest.raises(ValueError, match="whole 'profile'"):
        con = Constraint("c", [0], parse_edit(MODEL, {"p00_00": {"blur": 1.0}}))
        EditPlan(MODEL, [con]).apply(MODEL.defaults[None], np.ones((1, 1)))
