"""Appearance features (Eq. 1, 2): reproducible, model-independent, bounded memory."""

import numpy as np
import pytest

from appedit_builtins.lafortune import LafortuneModel
from appedit_builtins.ward import WardModel
from appedit_viz.core import features as feat


def test_directions_are_seeded_unit_and_uniform_over_the_hemisphere():
    wi, wo = feat.sample_direction_pairs(20000, seed=5)
    wi2, _ = feat.sample_direction_pairs(20000, seed=5)
    assert np.array_equal(wi, wi2)
    np.testing.assert_allclose(np.linalg.norm(wi, axis=1), 1.0)
    assert (wi[:, 2] >= 0).all() and (wo[:, 2] >= 0).all()
    # Uniform by solid angle: cos(theta) is uniform on [0, 1], mean 1/2, and the
    # azimuth has no preferred direction.
    assert abs(wi[:, 2].mean() - 0.5) < 0.01
    assert abs(wo[:, 0].mean()) < 0.01 and abs(wo[:, 1].mean()) < 0.01


def test_linear_features_of_lambertian_samples_are_proportional_to_albedo_differences():
    """Lambertian rho = kd / pi: linear distances scale with |delta kd|, sqrt ones do not."""
    kd = np.array([0.1, 0.2, 0.7, 0.8])
    params = np.column_stack([np.repeat(kd[:, None], 3, 1), np.zeros((4, 3)), np.full(4, 0.2)])
    wi, wo = feat.sample_direction_pairs()
    lin = feat.raw_features(WardModel(), params, wi, wo, "linear")
    dark, light = np.linalg.norm(lin[1] - lin[0]), np.linalg.norm(lin[3] - lin[2])
    np.testing.assert_allclose(dark, light, rtol=1e-12)
    root = feat.raw_features(WardModel(), params, wi, wo, "sqrt")
    assert np.linalg.norm(root[1] - root[0]) > 2 * np.linalg.norm(root[3] - root[2])
    with pytest.raises(ValueError, match="unknown feature transform"):
        feat.raw_features(WardModel(), params, wi, wo, "log")


def test_features_are_identical_for_two_models_with_the_same_rho():
    rng = np.random.default_rng(0)
    kd = rng.uniform(0.05, 0.9, size=(300, 3))
    ward = np.hstack([kd, np.zeros((300, 3)), np.full((300, 1), 0.2)])
    lafortune = np.hstack([kd, np.zeros((300, 3)), np.tile([-0.5, 0.6, 20.0], (300, 1))])
    a = feat.compute_features(WardModel(), ward)
    b = feat.compute_features(LafortuneModel(), lafortune)
    np.testing.assert_allclose(a.vectors, b.vectors, atol=1e-6)


@pytest.mark.parametrize("transform", ["sqrt", "linear"])
def test_feature_distance_is_the_monte_carlo_brdf_distance(transform):
    """With no truncation, ||a_i - a_j|| * scale is the distance of Eq. 1, by hand."""
    rng = np.random.default_rng(1)
    params = np.hstack([rng.uniform(0.05, 0.9, (40, 6)), rng.uniform(0.05, 0.5, (40, 1))])
    model = WardModel()
    f = feat.compute_features(model, params, n_directions=10, n_components=30,
                              transform=transform)
    wi, wo = feat.sample_direction_pairs(10, f.seed)
    rho = model.evaluate(params, wi, wo)  # (N, S, 3)
    cos = wi[:, 2][None, :, None]
    if transform == "linear":  # the paper's sum_s (rho_i - rho_j)^2 cos
        diff = rho[:, None] - rho[None]
        d_raw = np.sqrt((diff**2 * cos[None]).sum(axis=(2, 3)))
    else:  # the work order's sqrt(rho cos) features
        root = np.sqrt(rho * cos)
        d_raw = np.sqrt(((root[:, None] - root[None]) ** 2).sum(axis=(2, 3)))
    d_feat = np.linalg.norm(f.vectors[:, None] - f.vectors[None], axis=2) * f.scale
    np.testing.assert_allclose(d_feat, d_raw, rtol=1e-4, atol=1e-5)


def test_features_are_normalised_to_a_largest_distance_of_about_one(patches_small):
    f = feat.compute_features(WardModel(), patches_small.params)
    assert f.vectors.shape == (patches_small.n_samples, 15)
    assert f.vectors.dtype == np.float32
    sub = f.vectors[::7].astype(np.float64)
    d = np.sqrt(((sub[:, None] - sub[None]) ** 2).sum(-1)).max()
    assert 0.9 <= d <= 1.0 + 1e-5


def test_diameter_estimate_is_a_tight_lower_bound():
    rng = np.random.default_rng(2)
    for _ in range(5):
        pts = rng.normal(size=(400, 6)) * rng.uniform(0.2, 3, size=6)
        true = np.sqrt(((pts[:, None] - pts[None]) ** 2).sum(-1)).max()
        est = feat.estimate_diameter(pts)
        assert true / 2 <= est <= true + 1e-12
        assert est >= 0.9 * true


def test_chunked_computation_matches_one_chunk(monkeypatch, patches_small):
    """Bounded memory: forcing tiny chunks (no cache) changes nothing."""
    params = patches_small.params[:2000]
    whole = feat.compute_features(WardModel(), params)
    monkeypatch.setattr(feat, "CHUNK_VALUES", 3000)  # 10 samples per chunk, never cached
    chunked = feat.compute_features(WardModel(), params)
    np.testing.assert_allclose(np.abs(chunked.vectors), np.abs(whole.vectors), atol=1e-5)
