"""The appearance reduction: the reduced solve against the per-sample one, with numbers."""

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

from appedit_builtins.brdf.ward import WardModel
from appedit_builtins.demos.patches import make_patches
from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.edits import Constraint
from appedit_viz.core.errors import InputError
from appedit_viz.core.propagation import PropagationSettings, Propagator
from appedit_viz.core.reduction import (
    ReductionSettings,
    check_memory,
    distinct_rows,
)

PER_SAMPLE = ReductionSettings(enabled=False)
EXACT = ReductionSettings(tolerance=0.0)
TIGHT = 1e-10


def _paint(ds, fraction=0.02, label=0, seed=0):
    rng = np.random.default_rng(seed)
    pool = np.flatnonzero(ds.extras["patch"] == label)
    return np.sort(rng.choice(pool, max(1, int(fraction * len(pool))), replace=False))


def _copied(ds: MaterialDataset, copies: np.ndarray, seed: int = 1):
    """Every sample repeated copies[i] times, shuffled; returns (dataset, source index)."""
    source = np.repeat(np.arange(ds.n_samples), copies)
    source = source[np.random.default_rng(seed).permutation(len(source))]
    out = MaterialDataset(model=ds.model, param_names=ds.param_names,
                          params=ds.params[source], positions=ds.positions[source])
    return out, source


def test_distinct_rows_keep_first_occurrence_order():
    params = np.array([[1.0, 2.0], [0.0, 1.0], [1.0, 2.0], [3.0, 3.0], [0.0, 1.0]])
    rows = distinct_rows(params)
    assert rows.first.tolist() == [0, 1, 3]
    assert rows.row_of.tolist() == [0, 1, 0, 2, 1]
    assert rows.counts.tolist() == [2, 2, 1]


def _reference_rows(params):
    """distinct_rows by np.unique: (first, row_of) in first-occurrence order."""
    _, first, inverse = np.unique(params, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return first[order], rank[inverse.ravel()]


@pytest.mark.parametrize("n_rows", [1, 7, 5000])
def test_distinct_rows_match_np_unique_on_quantised_rows(n_rows):
    rng = np.random.default_rng(n_rows)
    params = np.round(rng.random((n_rows * 3, 5)) * 3) / 3  # few values: many copies
    rows = distinct_rows(params)
    first, row_of = _reference_rows(params)
    assert rows.first.tolist() == first.tolist()
    assert np.array_equal(rows.row_of, row_of)
    assert np.array_equal(params[rows.first[rows.row_of]], params)


def test_distinct_rows_resolve_hash_collisions_exactly(monkeypatch):
    """Every row hashing alike (the worst collision) still gives the exact groups."""
    import appedit_viz.core.reduction as reduction

    rng = np.random.default_rng(4)
    params = rng.integers(0, 4, (3000, 3)).astype(np.float64)
    monkeypatch.setattr(reduction, "row_hashes",
                        lambda rows, columns=None: np.full(len(rows), 12345, dtype=np.uint64))
    rows = distinct_rows(params)
    first, row_of = _reference_rows(params)
    assert rows.n_rows == 64
    assert rows.first.tolist() == first.tolist()
    assert np.array_equal(rows.row_of, row_of)
    assert rows.counts.sum() == len(params)


@pytest.mark.parametrize("collide", [False, True])
def test_wide_rows_screened_by_their_leading_columns_match_np_unique(monkeypatch, collide):
    """Rows wider than twice the screen: copies, rows equal in the screened columns but
    not after them, and rows alone there all get np.unique's exact groups (also when
    every full hash collides)."""
    import appedit_viz.core.reduction as reduction

    rng = np.random.default_rng(9)
    width = 2 * reduction.SCREEN_WORDS + 5
    base = rng.random((400, width))
    base[100:200, : reduction.SCREEN_WORDS] = base[100, : reduction.SCREEN_WORDS]  # same screen
    params = base[rng.integers(0, len(base), 3000)]  # copies of some, in random order
    params = np.vstack([params, rng.random((50, width))])  # rows alone in the screen
    if collide:
        real = reduction.row_hashes
        monkeypatch.setattr(reduction, "row_hashes", lambda rows, columns=None: (
            real(rows, columns) if columns else np.full(len(rows), 7, dtype=np.uint64)))
    rows = distinct_rows(params)
    first, row_of = _reference_rows(params)
    assert rows.first.tolist() == first.tolist()
    assert np.array_equal(rows.row_of, row_of)
    assert np.array_equal(rows.counts, np.bincount(row_of))


def test_wide_rows_without_copies_are_every_row_in_order():
    params = np.random.default_rng(2).random((1000, 40))
    rows = distinct_rows(params)
    assert np.array_equal(rows.first, np.arange(1000))
    assert np.array_equal(rows.row_of, np.arange(1000))
    assert np.all(rows.counts == 1)


def test_without_copies_the_reduced_pipeline_is_the_per_sample_one():
    ds = make_patches(size=40, seed=3)
    model = WardModel()
    con = [Constraint("a", _paint(ds), [])]
    plain = Propagator(ds, model, PropagationSettings(tol=TIGHT, reduction=PER_SAMPLE))
    reduced = Propagator(ds, model, PropagationSettings(tol=TIGHT, reduction=EXACT))
    assert reduced.reduction().n_nodes == ds.n_samples
    u0 = plain.influence(con).values
    u1 = reduced.influence(con).values
    assert np.abs(u0 - u1).max() < 1e-8


@pytest.mark.parametrize("solver", ["amg", "direct"])
def test_uniform_exact_copies_equal_the_unreduced_solve_on_the_distinct_rows(solver):
    """Each row copied 3 times: counts scale A and b alike, so u is the same."""
    ds = make_patches(size=40, seed=4)
    model = WardModel()
    paint = _paint(ds, 0.03)
    plain = Propagator(ds, model, PropagationSettings(tol=TIGHT, solver=solver,
                                                      reduction=PER_SAMPLE))
    u_plain = plain.influence([Constraint("a", paint, [])]).values[0]
    big, source = _copied(ds, np.full(ds.n_samples, 3))
    painted_copies = np.flatnonzero(np.isin(source, paint))
    reduced = Propagator(big, model, PropagationSettings(tol=TIGHT, solver=solver,
                                                         reduction=EXACT))
    inf = reduced.influence([Constraint("a", painted_copies, [])])
    assert reduced.reduction().n_nodes == ds.n_samples
    assert inf.result.residuals.max() < 1e-9
    err = np.abs(inf.values[0] - u_plain[source]).max()
    assert err < 1e-6, err


def test_reduced_solution_minimises_the_member_level_energy_restricted_to_nodes():
    """Non-uniform copies: the node system is P^T A* P for the sample graph G* of
    docs/algorithm.md (min(n_a, n_b) member pairs per node edge, t / max degree each)."""
    ds = make_patches(size=24, seed=5)
    model = WardModel()
    copies = np.random.default_rng(2).integers(1, 6, ds.n_samples)
    big, source = _copied(ds, copies)
    paint = np.flatnonzero(np.isin(source, _paint(ds, 0.05)))[::2]  # nodes partly painted
    prop = Propagator(big, model, PropagationSettings(tol=TIGHT, solver="direct",
                                                      reduction=EXACT))
    inf = prop.influence([Constraint("a", paint, [])])
    red, graph = prop.reduction(), prop.graph()
    # G*: the unscaled node edge weights, each repeated on min(n_a, n_b) member pairs.
    members = [np.flatnonzero(red.node_of == a) for a in range(red.n_nodes)]
    w = sp.triu(graph.weights, 1).tocoo()
    scale = np.minimum(red.counts[w.row], red.counts[w.col])
    rows, cols, vals = [], [], []
    for a, b, z in zip(w.row, w.col, w.data / scale, strict=True):
        m = min(len(members[a]), len(members[b]))
        rows += list(members[a][:m])
        cols += list(members[b][:m])
        vals += [z] * m
    z_star = sp.coo_matrix((vals, (rows, cols)), shape=(big.n_samples,) * 2).tocsr()
    z_star = z_star + z_star.T
    weights = np.zeros(big.n_samples)
    weights[paint] = 1.0
    a_star = sp.diags(weights + np.asarray(z_star.sum(axis=1)).ravel()) - z_star
    p = red.members.T.tocsr()  # (N, M)
    restricted = spsolve((p.T @ a_star @ p).tocsc(), p.T @ weights)
    assert np.abs(restricted - inf.node_values[0]).max() < 1e-8


@pytest.mark.parametrize("noise", [0.003, 0.006])
def test_merging_stays_within_two_hundredths_of_the_exact_solve(noise):
    """A tolerance of 1e-3, set by the user (no spacing cap), on noise clouds around a few
    materials, against exact de-duplication: 99th percentile of |du| < 0.02."""
    ds = make_patches(size=64, seed=6, noise=noise)
    model = WardModel()
    # Two strokes on one material (its left and right ends) and one on another.
    first = _paint(ds, 0.05)
    x = ds.positions[first, 0]
    con = [Constraint("a", first[x < np.quantile(x, 0.3)], []),
           Constraint("b", first[x > np.quantile(x, 0.7)], []),
           Constraint("c", _paint(ds, 0.05, 1), [])]
    exact = Propagator(ds, model, PropagationSettings(reduction=EXACT)).influence(con).values
    merged_prop = Propagator(ds, model, PropagationSettings(
        reduction=ReductionSettings(tolerance=1e-3, spacing_cap=False)))
    merged = merged_prop.influence(con).values
    assert merged_prop.reduction().ratio < 0.97  # the tolerance really merged samples
    assert np.quantile(np.abs(merged - exact), 0.99) < 0.02


def _model_of(ds):
    from appedit_viz.plugins import brdf_model

    return brdf_model(ds.model, ds.param_names)


def test_partition_of_unity_holds_on_nodes_painted_by_two_constraints():
    ds, _ = _copied(make_patches(size=24, seed=7), np.full(576, 4))
    model = WardModel()
    half = np.arange(ds.n_samples)
    con = [Constraint("a", half[::3], []), Constraint("b", half[1::3], [])]
    inf = Propagator(ds, model, PropagationSettings(tol=TIGHT)).influence(con)
    assert np.abs(inf.values.sum(axis=0) - 1.0).max() < 1e-6


def test_alpha_splits_nodes_by_position_so_copies_far_apart_differ():
    ds, _ = _copied(make_patches(size=32, seed=8), np.full(1024, 2))
    ds.positions = np.random.default_rng(3).random((ds.n_samples, 3)) * [1, 1, 0]
    model = WardModel()
    n_plain = Propagator(ds, model).reduction().n_nodes
    local = Propagator(ds, model, PropagationSettings(graph=_alpha(0.5)))
    assert local.reduction().n_nodes > n_plain
    cells = local.reduction()
    spread = [np.ptp(ds.positions[cells.node_of == a], axis=0).max()
              for a in range(0, cells.n_nodes, 97)]
    assert max(spread) < 0.05 * np.ptp(ds.positions, axis=0).max()


def _alpha(a):
    from appedit_viz.core.graph import GraphSettings

    return GraphSettings(alpha=a)


def test_tolerance_out_of_range_is_refused():
    with pytest.raises(ValueError, match="tolerance"):
        ReductionSettings(tolerance=-1e-3)
    with pytest.raises(ValueError, match="tolerance"):
        ReductionSettings(tolerance=0.5)


def test_a_set_too_large_for_memory_says_how_much_it_needs():
    with pytest.raises(InputError, match=r"16777216 samples need about [0-9.]+ GB"):
        check_memory(16_777_216, 8, available=2**30)
    check_memory(1000, 8, available=2**30)


def test_cli_reports_the_reduction_and_refuses_a_bad_tolerance(tmp_path, capsys):
    from appedit_viz.cli import main
    from appedit_viz.core.interchange import write_npz

    ds, _ = _copied(make_patches(size=24, seed=9), np.full(576, 3))
    path = tmp_path / "copies.npz"
    write_npz(path, ds)
    assert main(["-q", "graph", str(path), "--tolerance", "0"]) == 0
    out = capsys.readouterr().out
    assert "1728 samples, 576 distinct appearances, 576 nodes (ratio 0.3333, tolerance 0)" in out
    assert main(["-q", "info", str(path), "--tolerance", "0.5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "tolerance must be in [0, 0.05], got 0.5" in err[0]


def test_default_tolerance_is_capped_by_the_spacing_of_a_dense_continuum():
    """The dove (a measured material's continuum of appearances, no two samples alike):
    its rows lie closer than the default 1e-3 (24,450 samples: median 10th-neighbour
    distance 1.4e-3), so cells of 1e-3 would replace the per-sample neighbourhoods, and
    two constraints that compete along the continuum move by up to 0.34 (p99 0.019).
    Capped at a fifth of the spacing, the influences stay within 0.02 everywhere of
    exact de-duplication (measured: max 0.006, p99 3e-4)."""
    from appedit_builtins.demos.dove import make_dove
    from appedit_viz.materials import check_material
    from benchmarks.data import make_constraints, make_strokes

    ds = make_dove(150)
    model = check_material(ds)
    con = make_constraints(model, make_strokes(ds))
    exact = Propagator(ds, model, PropagationSettings(reduction=EXACT))
    u_exact = exact.influence(con).values

    def influences(settings: ReductionSettings):
        prop = Propagator(ds, model, PropagationSettings(reduction=settings))
        return prop, np.abs(prop.influence(con).values - u_exact)

    capped, du = influences(ReductionSettings())
    red = capped.reduction()
    assert red.requested_tolerance == 1e-3 and 1e-4 < red.tolerance < 0.5e-3  # 2.7e-4
    assert du.max() < 0.02 and np.quantile(du, 0.99) < 0.002
    uncapped, du_uncapped = influences(ReductionSettings(tolerance=1e-3, spacing_cap=False))
    assert uncapped.reduction().n_nodes < 0.95 * ds.n_samples  # 1e-3 merges 8 % of the rows
    assert du_uncapped.max() > 0.2  # what the cap prevents


@pytest.mark.parametrize("shared", [0, 40, 400])
def test_node_means_are_the_count_weighted_member_means(shared):
    """Nodes of one row keep its vector bit for bit; merged nodes average their rows by
    the samples each stands for (as an explicit loop computes), and the per-sample form
    (``row_of``) averages over samples."""
    from appedit_viz.core.reduction import _node_means

    rng = np.random.default_rng(shared)
    rows = 500
    vectors = rng.random((rows, 6)).astype(np.float32)
    labels = np.arange(rows)
    labels[rng.choice(rows, shared, replace=False)] = rng.integers(0, 20, shared)
    labels = np.unique(labels, return_inverse=True)[1].ravel()
    weights = rng.integers(1, 9, rows).astype(np.float64)
    counts = np.bincount(labels, weights)
    means = _node_means(labels, None, vectors, counts, weights)
    for node in range(len(counts)):
        members = labels == node
        expected = (vectors[members].astype(np.float64) * weights[members, None]).sum(axis=0)
        np.testing.assert_allclose(means[node], expected / counts[node], rtol=1e-6)
    alone = np.bincount(labels)[labels] == 1
    assert np.array_equal(means[labels[alone]], vectors[alone])
    samples_row = rng.integers(0, rows, 3000)
    node_of = np.unique(rng.integers(0, 2500, 3000), return_inverse=True)[1].ravel()
    counts = np.bincount(node_of).astype(np.float64)
    means = _node_means(node_of, samples_row, vectors, counts)
    for node in rng.choice(len(counts), 50, replace=False):
        expected = vectors[samples_row[node_of == node]].astype(np.float64).mean(axis=0)
        np.testing.assert_allclose(means[node], expected, rtol=1e-6)


@pytest.mark.parametrize("heavy_fraction", [0.0, 0.01, 0.5])
def test_node_graph_edges_weigh_the_smaller_member_count(heavy_fraction):
    """Edge (a, b) of the node graph is t / max degree * min(n_a, n_b), whether no node,
    a few or most nodes stand for several samples."""
    from appedit_viz.core.graph import AppearanceGraph, GraphSettings
    from appedit_viz.core.reduction import Reduction

    rng = np.random.default_rng(3)
    n = 2000
    z = sp.random(n, n, density=0.004, random_state=2, format="csr")
    z = (z + z.T).tocsr()
    counts = np.where(rng.random(n) < heavy_fraction, rng.integers(2, 9, n), 1).astype(float)
    red = Reduction(node_of=np.arange(n), counts=counts, vectors=np.zeros((n, 2), np.float32),
                    positions=None, times=None, rows=distinct_rows(np.arange(n)),
                    tolerance=0.0, alpha=0.0)
    graph = AppearanceGraph(weights=z, degree=np.diff(z.indptr), components=np.zeros(n, int),
                            n_components=1, settings=GraphSettings())
    weighted = red.weight_graph(graph).weights
    dense, expected = weighted.toarray(), z.toarray() * np.minimum.outer(counts, counts)
    np.testing.assert_array_equal(dense, expected)
    np.testing.assert_array_equal(z.toarray() != 0, dense != 0)
