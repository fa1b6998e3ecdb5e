"""Appearance features (Eq. 1, 2): reproducible, model-independent, bounded memory."""

import threading

import numpy as np
import pytest

from appedit_builtins.brdf.lafortune import LafortuneModel
from appedit_builtins.brdf.ward import WardModel
from appedit_viz.core import features as feat
from appedit_viz.core.errors import Cancelled
from appedit_viz.core.progress import Progress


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


@pytest.fixture
def many_chunks(monkeypatch, patches_small):
    """4000 samples in chunks of 100, covariance from a 1000-sample subset."""
    monkeypatch.setattr(feat, "CHUNK_VALUES", 30_000)
    monkeypatch.setattr(feat, "PCA_SAMPLES", 1000)
    return patches_small.params[:4000]


@pytest.mark.parametrize("transform", ["sqrt", "linear"])
def test_worker_threads_give_the_serial_result_bit_for_bit(monkeypatch, many_chunks, transform):
    threaded = feat.compute_features(WardModel(), many_chunks, transform=transform)
    monkeypatch.setattr(feat, "WORKERS", 1)
    serial = feat.compute_features(WardModel(), many_chunks, transform=transform)
    assert threaded.vectors.tobytes() == serial.vectors.tobytes()
    assert threaded.basis.tobytes() == serial.basis.tobytes()


def test_rows_do_not_depend_on_how_samples_are_grouped(monkeypatch, patches_small):
    params = patches_small.params[:500]
    wi, wo = feat.sample_direction_pairs(30)
    grouped = feat.raw_features(LafortuneModel(), _lafortune(params), wi, wo)
    monkeypatch.setattr(feat, "EVAL_VALUES", 10**9)  # one model call
    whole = feat.raw_features(LafortuneModel(), _lafortune(params), wi, wo)
    assert grouped.shape == (500, 90) and grouped.tobytes() == whole.tobytes()


def _lafortune(ward_params):
    n = len(ward_params)
    return np.hstack([ward_params[:, :6], np.tile([-0.5, 0.6, 20.0], (n, 1))])


def test_cancelling_stops_the_workers(many_chunks):
    calls = []

    def report(stage, fraction, message):
        calls.append(fraction)
        if len(calls) == 3:
            progress.cancel()

    progress = Progress(report)
    with pytest.raises(Cancelled):
        feat.compute_features(WardModel(), many_chunks, progress=progress)
    assert len(calls) == 3
    assert not [t for t in threading.enumerate() if t.name.startswith("features")]


def test_a_failing_model_raises_in_the_caller(many_chunks):
    class Broken(WardModel):
        def evaluate(self, params, wi, wo):
            if params[0, 0] > 0.3:
                raise FloatingPointError("bad sample")
            return super().evaluate(params, wi, wo)

    with pytest.raises(FloatingPointError, match="bad sample"):
        feat.compute_features(Broken(), many_chunks)
    assert not [t for t in threading.enumerate() if t.name.startswith("features")]


class CountingWard(WardModel):
    """Ward, counting the sample rows it is evaluated on (from any thread)."""

    def __init__(self):
        super().__init__()
        self.rows = 0
        self._lock = threading.Lock()

    def evaluate(self, params, wi, wo):
        with self._lock:
            self.rows += len(params)
        return super().evaluate(params, wi, wo)


@pytest.mark.parametrize("transform", ["sqrt", "linear"])
def test_kept_covariance_blocks_give_the_features_of_evaluating_twice(
        monkeypatch, patches_small, transform):
    """Above PCA_SAMPLES the covariance subset's raw blocks are projected, not evaluated
    again: every row is evaluated once, and the features equal the two-pass result."""
    params = patches_small.params[:4000]
    monkeypatch.setattr(feat, "CHUNK_VALUES", 30_000)  # chunks of 100 samples
    monkeypatch.setattr(feat, "PCA_SAMPLES", 1000)
    monkeypatch.setattr(feat, "KEEP_CHUNKS", 10)  # the 1000 subset rows fit
    once_model = CountingWard()
    once = feat.compute_features(once_model, params, transform=transform)
    monkeypatch.setattr(feat, "KEEP_CHUNKS", 0)  # nothing kept: the two-pass path
    twice_model = CountingWard()
    twice = feat.compute_features(twice_model, params, transform=transform)
    assert once_model.rows == 4000 and twice_model.rows == 5000
    np.testing.assert_array_equal(once.basis, twice.basis)
    np.testing.assert_array_equal(once.mean, twice.mean)
    assert abs(once.scale - twice.scale) <= 1e-12 * twice.scale
    assert once.vectors.tobytes() == twice.vectors.tobytes()


def test_default_sizes_evaluate_the_covariance_subset_once():
    """The defaults keep the 50k-sample subset (300 floats a row): at 65,536 samples,
    the BRDFs are evaluated 65,536 times, not 115,536."""
    dim = 3 * feat.DEFAULT_DIRECTIONS
    plan = feat._RawPlan.of(65_536, dim, feat.CHUNK_VALUES // dim, feat.DEFAULT_SEED)
    assert plan.keep and plan.pca_rows == feat.PCA_SAMPLES
    evaluated = np.concatenate([np.arange(65_536)[b] for b in plan.pca_blocks + plan.rest_blocks])
    assert np.array_equal(np.sort(evaluated), np.arange(65_536))


def _compiled_models():
    from appedit_viz.plugins import REGISTRY

    models = [REGISTRY.get("brdf", name)() for name in REGISTRY.names("brdf")]
    return [m for m in models if feat.has_compiled_rows(m)]


def test_the_builtin_curve_and_ward_models_have_compiled_feature_rows():
    assert {m.name for m in _compiled_models()} >= {"curves", "ward"}


@pytest.mark.parametrize("transform", ["linear", "sqrt"])
@pytest.mark.parametrize("model", _compiled_models(), ids=lambda m: m.name)
def test_compiled_feature_rows_equal_the_numpy_evaluation(model, transform):
    """On random valid parameters and random (uniform, not the default) parameters in
    the schema's ranges: within 1e-6 of the largest value, 1e-9 relative per entry."""
    rng = np.random.default_rng(7)
    valid = model.sample_valid(rng, 300)
    anywhere = rng.uniform(model.lows, model.highs, (300, model.n_params))
    params = np.vstack([p for p in (valid, anywhere) if p is not None])
    wi, wo = feat.sample_direction_pairs(64, seed=3)
    reference = feat.raw_features(model, params, wi, wo, transform)
    compiled = feat.raw_features(model, params, wi, wo, transform, compiled=True)
    assert compiled.shape == reference.shape == (len(params), 3 * 64)
    scale = np.abs(reference).max()
    assert scale > 0
    np.testing.assert_allclose(compiled, reference, rtol=1e-9, atol=1e-6 * scale)
    out = np.full_like(reference, np.nan)  # written in place, every entry
    assert feat.raw_features(model, params, wi, wo, transform, out, compiled=True) is out
    np.testing.assert_array_equal(out, compiled)


@pytest.mark.parametrize("model", _compiled_models(), ids=lambda m: m.name)
def test_compiled_features_give_the_numpy_features(model):
    """The whole Eq. 2 pipeline (subset PCA, projection, scale): the same vectors."""
    params = model.sample_valid(np.random.default_rng(11), 4000)
    fast = feat.compute_features(model, params, n_directions=50)
    plain = feat.compute_features(model, params, n_directions=50, compiled=False)
    np.testing.assert_allclose(fast.vectors, plain.vectors, rtol=0, atol=1e-5)
    np.testing.assert_allclose(fast.scale, plain.scale, rtol=1e-9)
    np.testing.assert_allclose(fast.explained, plain.explained, rtol=1e-9)


class _Brighter(WardModel):
    """A model that changes Ward's ``evaluate``: the inherited kernel is not its BRDF."""

    def evaluate(self, params, wi, wo):
        return 2.0 * super().evaluate(params, wi, wo)


@pytest.mark.parametrize("model", [LafortuneModel(), _Brighter()], ids=["none", "overridden"])
def test_a_model_without_its_own_compiled_rows_uses_evaluate(model):
    params = model.sample_valid(np.random.default_rng(2), 50)
    wi, wo = feat.sample_direction_pairs(16)
    assert not feat.has_compiled_rows(model)
    np.testing.assert_array_equal(feat.raw_features(model, params, wi, wo, compiled=True),
                                  feat.raw_features(model, params, wi, wo))
