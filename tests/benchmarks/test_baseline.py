"""The baseline is the paper's algorithm, and the optimised path agrees with it."""

import numpy as np

from appedit_viz.core.propagation import PropagationSettings, Propagator
from benchmarks import baseline
from benchmarks.data import make_constraints


def test_baseline_solves_the_papers_system(case, strokes):
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    feats = baseline.features(case.model, case.dataset.params)
    z = baseline.weights(*baseline.neighbors(feats, 10))
    assert abs(z - z.T).max() == 0 and np.diff(z.indptr).min() >= 10
    u, iterations = baseline.solve(z, strokes, tol=1e-12)
    n = z.shape[0]
    paint, rhs = np.zeros(n), np.zeros((n, len(strokes)))
    for c, s in enumerate(strokes):
        paint[s], rhs[s, c] = 1.0, 1.0
    exact = spla.splu((baseline.laplacian(z) + sp.diags(paint)).tocsc()).solve(rhs).T
    np.testing.assert_allclose(u, exact, atol=1e-8)
    assert min(iterations) > 5


def test_optimised_propagation_matches_the_baseline(case, strokes):
    """Same features, graph and influences as the plain algorithm, to 1e-6."""
    ds, model = case.dataset, case.model
    prop = Propagator(ds, model, PropagationSettings(solver="multigrid", tol=1e-10))
    inf = prop.influence(make_constraints(model, strokes))
    feats = baseline.features(model, ds.params)
    u, _ = baseline.solve(baseline.weights(*baseline.neighbors(feats, 10)), strokes, tol=1e-10)
    assert np.abs(inf.values - np.clip(u, 0, 1)).max() < 1e-6
    assert np.all(inf.result.residuals <= 1e-10)


def test_the_products_defaults_match_the_baseline_on_a_dense_continuum():
    """``propagate``'s defaults (appearance reduction with its capped tolerance, ``auto``
    solver) against the plain algorithm on the dove at 24,450 samples, whose rows lie
    closer than the uncapped tolerance (docs/algorithm.md, "Merging on a dense
    continuum"): measured influence max 0.0065 (p99 2.5e-4), edited parameters 9.2e-4;
    the uncapped 1e-3 gave 0.34 and 5.1e-2."""
    from appedit_builtins.demos.dove import make_dove
    from appedit_viz.core.edits import EditPlan
    from appedit_viz.materials import check_material
    from benchmarks.data import make_strokes

    ds = make_dove(150)
    model = check_material(ds)
    strokes = make_strokes(ds)
    cons = make_constraints(model, strokes)
    feats = baseline.features(model, ds.params)
    u, _ = baseline.solve(baseline.weights(*baseline.neighbors(feats, 10)), strokes)
    u = np.clip(u, 0, 1)
    ours = Propagator(ds, model, PropagationSettings(solver="auto")).influence(cons).values
    du = np.abs(ours - u)
    assert du.max() < 0.02 and np.quantile(du, 0.99) < 0.002
    plan = EditPlan(model, cons)
    assert np.abs(plan.apply(ds.params, ours) - plan.apply(ds.params, u)).max() < 3e-3
