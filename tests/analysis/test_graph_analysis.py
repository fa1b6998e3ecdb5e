"""Graph inspection, Table-1 statistics, the graph cache and embeddings on real demos."""

from __future__ import annotations

import time

import numpy as np
import pytest

from appedit_viz.analysis.embedding import (
    normalise_coordinates,
    pca_coordinates,
    project,
    spectral_embedding,
)
from appedit_viz.analysis.graph_tools import (
    GraphCache,
    component_samples,
    degree_histogram,
    neighbourhood,
    stage_timings,
    table1_stats,
    unconstrained_components,
    unconstrained_samples,
)
from appedit_viz.analysis.inspection import Inspection
from appedit_viz.core.edits import Constraint
from appedit_viz.core.graph import GraphSettings, build_graph
from appedit_viz.core.propagation import PropagationSettings, Propagator


@pytest.fixture(scope="module")
def exact_patches():
    """Two noiseless materials: the graph falls into (at least) two components."""
    from appedit_builtins.demos.patches import make_patches

    return make_patches(size=40, seed=2, count=5, noise=0.0)


@pytest.fixture(scope="module")
def propagator(patches_small):
    from appedit_builtins.brdf.ward import WardModel

    return Propagator(patches_small, WardModel(), PropagationSettings(solver="direct"))


def test_neighbourhood_is_the_graph_row_sorted_by_weight(propagator):
    g = propagator.graph()
    nb = neighbourhood(g, 123)
    row = g.weights.getrow(123).toarray().ravel()
    assert set(nb.indices) == set(np.flatnonzero(row))
    np.testing.assert_allclose(nb.weights, row[nb.indices])
    assert np.all(np.diff(nb.weights) <= 0)
    assert len(nb.indices) >= g.settings.neighbors - 1  # undirected: degree >= k (minus self)
    with pytest.raises(ValueError, match="outside"):
        neighbourhood(g, g.n_samples)


def test_inspection_signals_and_masks(propagator):
    g = propagator.graph()
    seen = []
    ins = Inspection()
    ins.changed.connect(lambda: seen.append(ins.sample))
    ins.probe(g, 7)
    mask = ins.neighbour_mask(g.n_samples)
    assert seen == [7] and mask.sum() == g.degree[7] and not mask[7]
    ins.clear()
    assert seen == [7, None]


def test_unconstrained_components_are_the_unpainted_material(exact_patches):
    from appedit_builtins.brdf.ward import WardModel
    from appedit_viz.core.reduction import ReductionSettings

    # Per sample, the copies of each exact material form components of their own
    # (reduced, the two appearances are two neighbouring nodes of one component).
    per_sample = PropagationSettings(reduction=ReductionSettings(enabled=False))
    prop = Propagator(exact_patches, WardModel(), per_sample)
    g = prop.graph()
    labels = exact_patches.extras["labels"]
    assert g.n_components >= 2
    painted = np.zeros(g.n_samples, bool)
    painted[np.flatnonzero(labels == 1)[:3]] = True
    free = unconstrained_components(g, painted)
    assert len(free) == g.n_components - len(np.unique(g.components[painted]))
    # with only paint painted, every background sample is unreachable
    assert unconstrained_samples(g, painted)[labels == 0].all()
    comp = int(g.components[np.flatnonzero(labels == 0)[0]])
    assert comp in free
    np.testing.assert_array_equal(component_samples(g, comp), np.flatnonzero(g.components == comp))
    stats = table1_stats(g, painted)
    assert stats["unconstrained_components"] == len(free)
    assert stats["nnz_A"] == g.weights.nnz + g.n_samples
    assert sum(stats["degree_histogram"].values()) == g.n_samples
    d, c = degree_histogram(g)
    assert d[0] == g.degree.min() and d[-1] == g.degree.max() and c.sum() == g.n_samples


def test_graph_cache_makes_returning_to_an_alpha_instant(patches_small):
    from appedit_builtins.brdf.ward import WardModel

    prop = Propagator(patches_small, WardModel())
    cache = GraphCache(prop, capacity=8)
    a0 = cache.settings_for(0.0, 10, "gaussian")
    first = cache.build(a0)
    g0 = prop.graph()
    # build more graphs than the core keeps by default (4), then go back to alpha 0
    for alpha in (0.1, 0.2, 0.3, 0.4, 0.5):
        cache.build(cache.settings_for(alpha, 10, "gaussian"))
    assert len(cache.entries) == 6
    t0 = time.perf_counter()
    assert cache.select(a0)
    back = time.perf_counter() - t0
    assert prop.graph() is g0 and back < 0.01 and back < first / 10
    assert prop.settings.graph == a0
    assert not cache.select(cache.settings_for(0.9, 12, "constant"))
    # past the capacity the least recently used graph goes (a0 was just used: it stays)
    for alpha in (0.6, 0.7, 0.8):
        cache.build(cache.settings_for(alpha, 10, "gaussian"))
    assert len(cache.entries) == 8 and a0 in cache.entries
    assert cache.settings_for(0.1, 10, "gaussian") not in cache.entries


def test_stage_timings_follow_the_pipeline(propagator, patches_small):
    cons = [Constraint("a", np.arange(10))]
    propagator.influence(cons)
    t = stage_timings(propagator)
    assert list(t)[:4] == ["distinct", "features", "reduction", "graph"] and "solve" in t
    assert all(v >= 0 for v in t.values())


def test_pca_axes_are_feature_columns(propagator):
    v = propagator.features().vectors
    xy = pca_coordinates(v, (0, 2))
    np.testing.assert_array_equal(xy, v[:, [0, 2]])
    # the first PCA axis separates the two materials of the patches demo
    lab = propagator.dataset.extras["labels"]
    gap = abs(np.median(xy[lab == 1, 0]) - np.median(xy[lab == 0, 0]))
    assert gap > 5 * max(xy[lab == 1, 0].std(), xy[lab == 0, 0].std())
    with pytest.raises(ValueError, match="outside"):
        pca_coordinates(v, (0, v.shape[1]))


def _two_clusters(n=3000, seed=0):
    rng = np.random.default_rng(seed)
    a = rng.normal(0, 0.05, (n // 2, 4))
    b = rng.normal(0, 0.05, (n // 2, 4)) + [0.3, 0, 0, 0]
    return np.vstack([a, b]).astype(np.float32)


def test_spectral_embedding_separates_weakly_joined_clusters():
    feats = _two_clusters()
    g = build_graph(feats, GraphSettings(neighbors=10, sigma=0.05))
    coords, vals = spectral_embedding(g, dims=2)
    assert coords.shape == (3000, 2) and np.all(vals >= -1e-6) and np.all(np.diff(vals) >= -1e-6)
    first = coords[:, 0]
    side = np.r_[np.zeros(1500), np.ones(1500)].astype(bool)
    # the Fiedler-like axis splits the two clusters
    acc = max(np.mean((first > np.median(first)) == side),
              np.mean((first < np.median(first)) == side))
    assert acc > 0.97


def test_spectral_dense_and_lobpcg_paths_agree():
    feats = _two_clusters(1200, seed=1)
    g = build_graph(feats, GraphSettings(neighbors=8, sigma=0.05))
    import appedit_viz.analysis.embedding as emb

    dense, vals_d = spectral_embedding(g, dims=2)
    old = emb.DENSE_LIMIT
    emb.DENSE_LIMIT = 10
    try:
        iterative, vals_i = spectral_embedding(g, dims=2, tol=1e-6)
    finally:
        emb.DENSE_LIMIT = old
    np.testing.assert_allclose(vals_i, vals_d, rtol=1e-2, atol=1e-5)
    c = abs(np.corrcoef(dense[:, 0], iterative[:, 0])[0, 1])
    assert c > 0.99


def test_projection_2d_is_identity_and_3d_rotates_rigidly():
    rng = np.random.default_rng(3)
    c2 = rng.normal(size=(50, 2))
    xy, z = project(c2)
    np.testing.assert_array_equal(xy, c2)
    np.testing.assert_array_equal(z, 0)
    c3 = rng.normal(size=(50, 3))
    xy, z = project(c3, 0.7, -0.3)
    np.testing.assert_allclose(np.linalg.norm(np.column_stack([xy, z]), axis=1),
                               np.linalg.norm(c3, axis=1))
    n = normalise_coordinates(c3 * 100 + 5)
    assert np.abs(np.median(n, axis=0)).max() < 1e-6 and np.abs(n).max() < 2
