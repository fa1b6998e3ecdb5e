"""The appearance graph: symmetric, degree >= n, weights by Eq. 3, locality by Eq. 5."""

import numpy as np
import pytest
import scipy.sparse as sp

from appedit_viz.core.graph import GraphSettings, build_graph, joint_coordinates
from appedit_viz.core.knn import nearest_neighbors, recall


@pytest.fixture(scope="module")
def cloud():
    rng = np.random.default_rng(0)
    centres = rng.normal(size=(4, 15))
    pts = centres[rng.integers(0, 4, 3000)] + 0.05 * rng.normal(size=(3000, 15))
    return (pts / 3).astype(np.float32)


def test_graph_is_symmetric_and_every_degree_is_at_least_n(cloud):
    g = build_graph(cloud, GraphSettings(neighbors=10, knn="exact"))
    z = g.weights
    assert abs(z - z.T).max() == 0
    assert z.diagonal().max() == 0
    assert g.degree.min() >= 10
    assert np.array_equal(g.degree, np.diff(z.indptr))
    assert g.nnz_system == z.nnz + len(cloud)
    assert g.stats["degree_min"] >= 10 and g.stats["components"] == g.n_components


def test_weights_follow_the_transfer_function_over_the_max_degree(cloud):
    settings = GraphSettings(neighbors=8, knn="exact", sigma=0.7)
    g = build_graph(cloud, settings)
    coo = g.weights.tocoo()
    d = np.linalg.norm(cloud[coo.row].astype(float) - cloud[coo.col], axis=1)
    expected = np.exp(-(d**2) / (2 * 0.7**2)) / g.degree.max()
    np.testing.assert_allclose(coo.data, expected, rtol=1e-5)
    const = build_graph(cloud, GraphSettings(neighbors=8, knn="exact", transfer="constant"))
    np.testing.assert_allclose(const.weights.data, 1.0 / const.degree.max())


def test_neighbours_are_the_exact_nearest(cloud):
    idx, dist = nearest_neighbors(cloud, 5, "exact")
    full = np.linalg.norm(cloud[:200, None].astype(float) - cloud[None], axis=2)
    full[np.arange(200), np.arange(200)] = np.inf
    truth = np.argsort(full, axis=1)[:, :5]
    assert recall(idx[:200], truth) == 1.0
    np.testing.assert_allclose(dist[:200], np.sort(full, axis=1)[:, :5], rtol=1e-5)


def test_duplicate_samples_never_list_themselves():
    pts = np.repeat(np.arange(50, dtype=np.float32)[:, None], 3, axis=0)  # triples
    idx, _ = nearest_neighbors(np.hstack([pts, pts]), 4, "exact")
    assert not (idx == np.arange(len(idx))[:, None]).any()


def test_two_separated_clusters_make_two_components():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(300, 15)) * 0.01
    pts = np.vstack([a, a + 5.0]).astype(np.float32)
    g = build_graph(pts, GraphSettings(neighbors=10, knn="exact"))
    assert g.n_components == 2
    assert len(np.unique(g.components[:300])) == 1


def test_alpha_joins_scaled_positions_and_times():
    feats = np.ones((4, 2), dtype=np.float32)
    pos = np.array([[0, 0, 0], [3, 0, 0], [0, 4, 0], [3, 4, 0]], dtype=float)
    times = np.array([0.0, 1.0, 2.0, 4.0])
    j = joint_coordinates(feats, pos, times, alpha=0.25)
    np.testing.assert_allclose(j[:, :2], 0.75)
    np.testing.assert_allclose(j[3, 2:5], 0.25 * np.array([3, 4, 0]) / 5.0)
    np.testing.assert_allclose(j[:, 5], 0.25 * times / 4.0)
    assert np.array_equal(joint_coordinates(feats, pos, times, 0.0), feats)


def test_pynndescent_backend_has_high_recall(cloud):
    exact, _ = nearest_neighbors(cloud, 10, "exact")
    approx, _ = nearest_neighbors(cloud, 10, "pynndescent", seed=1)
    assert approx.shape == exact.shape
    assert recall(approx, exact) >= 0.98
    g = build_graph(cloud, GraphSettings(neighbors=10, knn="pynndescent"))
    assert g.degree.min() >= 10 and abs(g.weights - g.weights.T).max() == 0


def test_bad_settings_are_rejected():
    for kwargs in ({"neighbors": 0}, {"alpha": 1.5}, {"transfer": "cubic"}, {"sigma": 0}):
        with pytest.raises(ValueError):
            GraphSettings(**kwargs)
    assert isinstance(sp.csr_matrix((2, 2)), sp.csr_matrix)


def test_blocked_threaded_tree_query_equals_one_scipy_query(monkeypatch, cloud):
    """Queries split into blocks over threads answer exactly as one call."""
    from scipy.spatial import cKDTree

    from appedit_viz.core import knn

    monkeypatch.setattr(knn, "QUERY_BLOCK", 128)
    tree = cKDTree(cloud)
    for eps in (0.0, knn.APPROX_EPS):
        dist, idx = knn._tree_query(cloud, 6, tree, eps)
        ref_dist, ref_idx = tree.query(cloud, k=7, eps=eps)
        assert np.array_equal(idx, ref_idx) and np.array_equal(dist, ref_dist)


def test_self_entries_are_dropped_and_repeated_neighbours_merged():
    """The directed lists become CSR rows as they are: self-loops go, repeats add up."""
    from appedit_viz.core.graph import graph_from_neighbors

    idx = np.array([[1, 2, 0], [0, 2, 2], [1, 0, 1]])
    dist = np.full((3, 3), 0.5, dtype=np.float32)
    g = graph_from_neighbors(idx, dist, GraphSettings(transfer="constant"))
    dense = g.weights.toarray() * g.stats["max_degree"]
    assert np.array_equal(dense, [[0, 1, 1], [1, 0, 2], [1, 2, 0]])


def test_components_are_labelled_as_scipy_labels_undirected_ones():
    """Many islands: the strong-component search on the symmetric pattern gives the
    same labels, in first-node order, as scipy's undirected search."""
    from scipy.sparse.csgraph import connected_components

    from appedit_viz.core.graph import components_of

    rng = np.random.default_rng(4)
    centres = rng.permutation(np.repeat(rng.random((60, 3)) * 100, 10, axis=0))
    g = build_graph((centres + rng.random(centres.shape) * 0.01).astype(np.float32),
                    GraphSettings(neighbors=4))
    count, labels = connected_components(g.weights, directed=False)
    assert g.n_components == count == 60
    assert np.array_equal(g.components, labels)
    assert components_of(sp.csr_matrix((3, 3)))[0] == 3


def test_lists_led_by_their_own_sample_lose_only_that_entry():
    """The sliced common case and the masked general case drop the same entries."""
    from appedit_viz.core import knn

    idx = np.array([[0, 5, 3, 4], [1, 0, 2, 3], [2, 1, 0, 5]])
    dist = np.tile(np.float32([0.0, 0.1, 0.2, 0.3]), (3, 1))
    out_idx, out_dist = knn._drop_self(idx, dist, 3)
    assert np.array_equal(out_idx, idx[:, 1:]) and np.array_equal(out_dist, dist[:, 1:])
    copies = idx.copy()
    copies[1, :2] = [0, 1]  # a copy at distance 0 listed before the sample itself
    out_idx, _ = knn._drop_self(copies, dist, 3)
    assert out_idx[1].tolist() == [0, 2, 3] and np.array_equal(out_idx[[0, 2]], idx[[0, 2], 1:])
