"""The benchmark's correctness: the optimised path agrees with the plain baseline.

No timed assertions: speed is what the benchmark itself reports.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from appedit_viz import bench
from appedit_viz.core import baseline, kernels
from appedit_viz.core.errors import InputError
from appedit_viz.core.graph import GraphSettings, graph_from_neighbors
from appedit_viz.core.kernels import block_product
from appedit_viz.core.propagation import PropagationSettings, Propagator
from appedit_viz.core.solve import (
    LaplacianMultigrid,
    StartSettings,
    coarse_inverse,
    corrected_start,
    hybrid_cycle,
    v_cycle,
)
from appedit_viz.materials import check_material


@pytest.fixture(scope="module")
def case():
    ds = bench.clustered_standin(2500, seed=4)
    return bench.Case("tiny", "stand-in", ds, check_material(ds))


@pytest.fixture(scope="module")
def strokes(case):
    return bench.make_strokes(case.dataset, count=3)


def direct(laplacian, strokes):
    """Exact influences (C, N) by sparse LU, every component painted."""
    n = laplacian.shape[0]
    paint, rhs = np.zeros(n), np.zeros((n, len(strokes)))
    for c, s in enumerate(strokes):
        paint[s], rhs[s, c] = 1.0, 1.0
    return spla.splu((laplacian + sp.diags(paint)).tocsc()).solve(rhs).T


def test_standin_is_clustered_valid_and_reproducible(case):
    again = bench.clustered_standin(2500, seed=4)
    np.testing.assert_array_equal(case.dataset.params, again.params)
    assert case.model.check_params(case.dataset.params) is None
    # Voronoi cells of the texture are shuffled in file order, not contiguous.
    cells = case.dataset.extras["cell"]
    assert np.mean(cells[1:] == cells[:-1]) < 0.2
    assert len(np.unique(cells)) >= 30


def test_strokes_are_disjoint_dabs_and_the_added_stroke_extends_constraint_0(case, strokes):
    assert [len(s) for s in strokes] == [10, 10, 10]
    assert len(np.unique(np.concatenate(strokes))) == 30
    ref = np.ones((3, case.dataset.n_samples))
    more = bench.added_stroke(case, strokes, ref)
    assert set(strokes[0]) < set(more[0]) and len(more[0]) == 20
    assert len(np.unique(np.concatenate(more))) == 40
    assert all(np.array_equal(a, b) for a, b in zip(more[1:], strokes[1:], strict=True))


def test_baseline_solves_the_papers_system(case, strokes):
    feats = baseline.features(case.model, case.dataset.params)
    z = baseline.weights(*baseline.neighbors(feats, 10))
    assert abs(z - z.T).max() == 0 and np.diff(z.indptr).min() >= 10
    u, iterations = baseline.solve(z, strokes, tol=1e-12)
    exact = direct(bench.baseline_laplacian(z), strokes)
    np.testing.assert_allclose(u, exact, atol=1e-8)
    assert min(iterations) > 5


def test_optimised_propagation_matches_the_baseline(case, strokes):
    """Same features, graph and influences as the plain algorithm, to 1e-6."""
    ds, model = case.dataset, case.model
    prop = Propagator(ds, model, PropagationSettings(solver="amg", tol=1e-10))
    inf = prop.influence(bench.make_constraints(model, strokes))
    feats = baseline.features(model, ds.params)
    u, _ = baseline.solve(baseline.weights(*baseline.neighbors(feats, 10)), strokes, tol=1e-10)
    assert np.abs(inf.values - np.clip(u, 0, 1)).max() < 1e-6
    assert np.all(inf.result.residuals <= 1e-10)


def test_multigrid_meets_tol_agrees_with_lu_and_reuses_its_setup(case, strokes):
    prop = Propagator(case.dataset, case.model)
    lap = prop.graph().laplacian()
    mg = LaplacianMultigrid(lap, max_coarse=50)
    assert len(mg.prolongators) >= 1
    exact = direct(lap, strokes)
    for strokes_now in (strokes, strokes[:2]):  # two paints, one hierarchy
        n = lap.shape[0]
        paint, rhs = np.zeros(n), np.zeros((n, len(strokes_now)))
        for c, s in enumerate(strokes_now):
            paint[s], rhs[s, c] = 1.0, 1.0
        r = mg.solve(paint, rhs, tol=1e-9)
        assert np.all(r.residuals <= 1e-9) and r.converged
        want = exact if len(strokes_now) == 3 else direct(lap, strokes_now)
        np.testing.assert_allclose(r.solution.T, want, atol=1e-6)


def _paint(n, strokes):
    paint, rhs = np.zeros(n), np.zeros((n, len(strokes)))
    for c, s in enumerate(strokes):
        paint[s], rhs[s, c] = 1.0, 1.0
    return paint, rhs


@pytest.mark.parametrize("cycle", ["hybrid", "v"])
def test_each_cycle_is_a_symmetric_positive_preconditioner_and_solves(case, strokes, cycle):
    """CG needs M symmetric positive definite: u.Mv = v.Mu and v.Mv > 0."""
    lap = Propagator(case.dataset, case.model).graph().laplacian()
    mg = LaplacianMultigrid(lap, max_coarse=50, cycle=cycle)
    assert len(mg.prolongators) >= 2  # hybrid: additive fine level over a real V-cycle
    paint, rhs = _paint(lap.shape[0], strokes)
    _, levels, coarsest = mg.prepare(paint)
    apply = hybrid_cycle if cycle == "hybrid" else v_cycle
    rng = np.random.default_rng(3)
    u, v = rng.normal(size=(2, lap.shape[0], 4))
    mu, mv = apply(levels, coarsest, u), apply(levels, coarsest, v)
    assert mu.dtype == np.float64 and mu.shape == u.shape
    uv, vu = np.einsum("ij,ij->j", u, mv), np.einsum("ij,ij->j", v, mu)
    np.testing.assert_allclose(uv, vu, rtol=1e-10)
    assert np.all(np.einsum("ij,ij->j", v, mv) > 0)
    r = mg.solve(paint, rhs, tol=1e-10)
    assert r.converged and np.all(r.residuals <= 1e-10)
    np.testing.assert_allclose(r.solution.T, direct(lap, strokes), atol=1e-7)


def test_coarse_smoothers_are_bounded_without_an_eigenvalue_estimate(case, strokes):
    """l1-Jacobi on every coarse level of a painted hierarchy: the smoothed operator
    ``omega D_l1^-1 A`` has spectral radius below 2 (the smoother converges), with
    rho(D_l1^-1 A) <= 1 as the bound promises."""
    lap = Propagator(case.dataset, case.model).graph().laplacian()
    mg = LaplacianMultigrid(lap, max_coarse=50)
    paint, _ = _paint(lap.shape[0], strokes)
    _, levels, _ = mg.prepare(paint * 3.0)  # strong paint: Galerkin terms dominate
    for level in levels[1:-1]:
        a = level.a.toarray()
        scale = np.sqrt(level.scaled_inv_diag[:, 0])
        rho = np.linalg.eigvalsh(scale[:, None] * a * scale[None, :]).max()
        assert 0.5 * level.omega < rho <= level.omega * (1 + 1e-12) < 2.0


def added_stroke_system(case, strokes):
    """The Laplacian, the exact influences before and after the bench's added stroke,
    the strokes after it and their paint and right-hand sides."""
    lap = Propagator(case.dataset, case.model).graph().laplacian()
    old = direct(lap, strokes)
    more = bench.added_stroke(case, strokes, np.clip(old, 0, 1))
    paint, rhs = _paint(lap.shape[0], more)
    return lap, old, more, direct(lap, more), paint, rhs


def test_corrected_start_is_nearer_the_new_solution_and_leaves_the_result_unchanged(
        case, strokes):
    """After a new dab, the coarse-corrected warm start is closer (max and A-norm) to the
    new exact solution than the old solution itself; the solve ends at the same result."""
    lap, old, more, exact, paint, rhs = added_stroke_system(case, strokes)
    mg = LaplacianMultigrid(lap, max_coarse=50)
    fine, levels, coarsest = mg.prepare(paint)
    b, x0, want = mg.to_order(rhs), mg.to_order(old.T), mg.to_order(exact.T)
    x = corrected_start(fine, levels, coarsest, b, x0)
    w, w_old = (mg.to_order(_paint(lap.shape[0], s)[0][:, None])[:, 0] for s in (more, strokes))
    support = np.union1d(np.flatnonzero(w), np.flatnonzero(w != w_old))
    assert len(support) < 0.2 * len(w)
    # the residual of an exact old solution vanishes off the support: the same start
    np.testing.assert_allclose(corrected_start(fine, levels, coarsest, b, x0, support=support),
                               x, atol=1e-9)

    def energy(e):
        return np.einsum("ij,ij->j", e, fine @ e)

    assert np.abs(x - want).max() < 0.7 * np.abs(x0 - want).max()
    assert np.all(energy(x - want) < 0.5 * energy(x0 - want))
    results = {}
    for flag in (False, True):
        mg.coarse_start = flag
        results[flag] = mg.solve(paint, rhs, tol=1e-10, x0=old.T)
        np.testing.assert_allclose(results[flag].solution.T, exact, atol=1e-7)
    assert results[True].iterations.max() <= results[False].iterations.max()


def test_every_start_setting_the_bench_compares_is_applied_and_ends_at_the_solution(
        case, strokes):
    lap, old, more, exact, paint, rhs = added_stroke_system(case, strokes)
    mg = LaplacianMultigrid(lap, max_coarse=50)
    fine, levels, coarsest = mg.prepare(paint)
    b, x0 = mg.to_order(rhs), mg.to_order(old.T)
    default = corrected_start(fine, levels, coarsest, b, x0)
    np.testing.assert_array_equal(default, corrected_start(
        fine, levels, coarsest, b, x0, 1, None, None, StartSettings().steps,
        StartSettings().sweeps, StartSettings().omega))
    assert np.abs(corrected_start(fine, levels, coarsest, b, x0, smoothing=0) - default).max() \
        > 1e-6  # the settings reach the start
    for label, sweeps, start in bench.START_SETTINGS:
        mg.sweeps, mg.coarse_start = sweeps, start is not None
        mg.start = start or StartSettings()
        result = mg.solve(paint, rhs, tol=1e-10, x0=old.T)
        np.testing.assert_allclose(result.solution.T, exact, atol=1e-7, err_msg=label)


def test_warm_start_by_label_derives_the_exact_residual_without_a_product(case, strokes):
    """Columns matched by label (any order, new ones at 0); the residual from the last
    solve's A x and the paint change equals b - A x0 computed directly."""
    lap = Propagator(case.dataset, case.model).graph().laplacian()
    mg = LaplacianMultigrid(lap, max_coarse=50)
    paint, rhs = _paint(lap.shape[0], strokes)
    first = mg.solve(paint, rhs, tol=1e-10, labels=["a", "b", "c"])
    more = bench.added_stroke(case, strokes, np.clip(first.solution.T, 0, 1))
    paint2, rhs2 = _paint(lap.shape[0], [more[2], strokes[1][:5], more[0]])  # b became "new"
    w, b = mg.to_order(paint2[:, None])[:, 0], mg.to_order(rhs2)
    x0, residual, changed = mg._warm_start(["c", "new", "a"], w, b)
    w_first = mg.to_order(_paint(lap.shape[0], strokes)[0][:, None])[:, 0]
    np.testing.assert_array_equal(changed, np.flatnonzero(w != w_first))
    last = mg.to_order(first.solution)
    np.testing.assert_array_equal(x0[:, 0], last[:, 2])
    np.testing.assert_array_equal(x0[:, 1], 0.0)
    np.testing.assert_array_equal(x0[:, 2], last[:, 0])
    direct_residual = b - mg.operator(paint2) @ x0
    np.testing.assert_allclose(residual, direct_residual, atol=1e-12)
    warm = mg.solve(paint2, rhs2, tol=1e-10, labels=["c", "new", "a"], warm=True)
    cold = mg.solve(paint2, rhs2, tol=1e-10)
    np.testing.assert_allclose(warm.solution, cold.solution, atol=1e-7)
    want = mg.to_order(cold.solution)[:, [0, 2]]  # matched columns start near their answer
    assert np.all(np.linalg.norm(x0[:, [0, 2]] - want, axis=0)
                  < 0.3 * np.linalg.norm(want, axis=0))
    assert mg._warm_start(["other"], w, b) == (None, None, None)  # nothing in common: cold


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_compiled_products_split_over_two_threads_equal_scipy(monkeypatch, dtype):
    rng = np.random.default_rng(8)
    m = sp.random(3000, 2000, density=0.01, random_state=9, format="csr", dtype=dtype)
    x = rng.normal(size=(2000, 5)).astype(dtype)
    tol = 1e-4 if dtype == np.float32 else 1e-12
    for split in (10**9, 100):  # one call, then halves (the second in the helper thread)
        monkeypatch.setattr(kernels, "SPLIT_NNZ", split)
        np.testing.assert_allclose(block_product(m, x), m @ x, rtol=tol, atol=tol)
        out = np.ones((3000, 5), dtype)
        block_product(m, x, out=out, accumulate=True)
        np.testing.assert_allclose(out, 1 + m @ x, rtol=tol, atol=tol)
        assert block_product(m, x, out=out) is out  # overwritten, not added to
        np.testing.assert_allclose(out, m @ x, rtol=tol, atol=tol)
    mixed = block_product(m, x.astype(np.float64 if dtype == np.float32 else np.float32))
    np.testing.assert_allclose(mixed, m @ x, rtol=1e-4, atol=1e-4)  # scipy fallback


def test_reused_operator_equals_a_fresh_one_and_concurrent_solves_stay_correct(case, strokes):
    import threading

    lap = Propagator(case.dataset, case.model).graph().laplacian()
    mg = LaplacianMultigrid(lap, max_coarse=50)
    paints = [_paint(lap.shape[0], strokes), _paint(lap.shape[0], strokes[:1])]
    for paint, _ in paints:
        assert (mg.operator(paint, reuse=True) != mg.operator(paint)).nnz == 0
    exact = [direct(lap, strokes), direct(lap, strokes[:1])]
    out: dict[int, np.ndarray] = {}

    def run(k):
        for _ in range(3):
            out[k] = mg.solve(*paints[k], tol=1e-10).solution.T

    threads = [threading.Thread(target=run, args=(k,)) for k in (0, 1)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for k in (0, 1):
        np.testing.assert_allclose(out[k], exact[k], atol=1e-7)


def test_unknown_cycle_is_refused(case):
    lap = Propagator(case.dataset, case.model).graph().laplacian()
    with pytest.raises(ValueError, match="unknown cycle"):
        LaplacianMultigrid(lap, cycle="w")


@pytest.mark.parametrize("columns", [3, 5])
@pytest.mark.parametrize("split", [False, True])
def test_fused_kernels_match_numpy_in_one_call_and_in_halves(monkeypatch, columns, split):
    """Every fused kernel against its numpy meaning; ``split`` forces the two
    row halves (the second in the helper thread), where row offsets can go wrong."""
    monkeypatch.setattr(kernels, "_cores", lambda: 2)
    monkeypatch.setattr(kernels, "SPLIT_NNZ", 100 if split else 10**9)
    monkeypatch.setattr(kernels, "SPLIT_ELEMENTS", 100 if split else 10**9)
    rng = np.random.default_rng(5)
    n = 1500
    m = sp.random(n, n, density=0.01, random_state=3, format="csr")
    m = (m + m.T + sp.identity(n)).tocsr()
    x, r, p, ap, z = rng.normal(size=(5, n, columns))
    step, beta = rng.normal(size=(2, columns))
    scale = rng.random((n, 1)).astype(np.float32)
    x1, r1, p1 = x.copy(), r.copy(), p.copy()
    rr = kernels.cg_update(x1, r1, p1, ap, step)
    np.testing.assert_allclose(x1, x + p * step)
    np.testing.assert_allclose(r1, r - ap * step)
    np.testing.assert_allclose(rr, ((r - ap * step) ** 2).sum(axis=0))
    kernels.new_direction(p1, z, beta)
    np.testing.assert_allclose(p1, z + beta * p)
    product, dots = kernels.product_and_dot(m, x)
    np.testing.assert_allclose(product, m @ x, atol=1e-12)
    np.testing.assert_allclose(dots, (x * (m @ x)).sum(axis=0), rtol=1e-10)
    res, squares = kernels.residual(m, x, r)
    np.testing.assert_allclose(res, r - m @ x, atol=1e-12)
    np.testing.assert_allclose(squares, ((r - m @ x) ** 2).sum(axis=0), rtol=1e-10)
    weight = scale.astype(np.float64)
    np.testing.assert_allclose(kernels.jacobi_sweep(m, x, r, weight),
                               x + weight * (r - m @ x), atol=1e-12)
    prolong = sp.random(n, 200, density=0.02, random_state=4, format="csr", dtype=np.float32)
    coarse = rng.normal(size=(200, columns)).astype(np.float32)
    zz, rz = kernels.jacobi_plus_product(prolong, coarse, scale, r)
    expected = scale * r + (prolong @ coarse).astype(np.float64)
    np.testing.assert_allclose(zz, expected, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(rz, (r * zz).sum(axis=0), rtol=1e-10)
    index = rng.permutation(n)[: n - 7]
    np.testing.assert_array_equal(kernels.gather_rows(x, index), x[index])
    np.testing.assert_allclose(kernels.column_dots(x, r), (x * r).sum(axis=0),
                               rtol=1e-10, atol=1e-10)


def test_multigrid_keeps_an_unpainted_component_at_zero():
    """Two disjoint blobs, paint in one: the other stays exactly 0 and the solve converges."""
    rng = np.random.default_rng(0)
    pts = np.vstack([rng.normal(size=(400, 3)), 50 + rng.normal(size=(400, 3))])
    idx, dist = baseline.neighbors(pts.astype(np.float32), 8)
    g = graph_from_neighbors(idx, dist.astype(np.float32), GraphSettings(sigma=2.0))
    assert g.n_components == 2
    lap = g.laplacian()
    paint, rhs = np.zeros(800), np.zeros((800, 1))
    paint[:5], rhs[:5, 0] = 1.0, 1.0
    r = LaplacianMultigrid(lap, max_coarse=20).solve(paint, rhs, tol=1e-10)
    assert np.all(r.solution[400:] == 0.0)
    np.testing.assert_allclose(r.solution[:400, 0], 1.0, atol=1e-6)  # one constraint: u = 1


def test_coarse_inverse_handles_a_singular_block():
    lap = np.array([[1.0, -1.0], [-1.0, 1.0]])
    spd = np.array([[2.0, -1.0], [-1.0, 2.0]])
    block = np.block([[spd, np.zeros((2, 2))], [np.zeros((2, 2)), lap]])
    inv = coarse_inverse(block)
    np.testing.assert_allclose(inv[:2, :2], np.linalg.inv(spd), atol=1e-6)
    assert np.all(np.isfinite(inv))


@pytest.fixture(scope="module")
def measured(case):
    """The real measurement of the tiny case, minus the two propagate subprocesses."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(bench, "run_process", lambda code, argv, folder: (1.0, 100.0))
        mp.setattr(bench, "_param_difference", lambda a, b: 0.0)
        return bench.bench_case(case, 1, lambda msg: None)


def test_bench_case_figures_are_complete_and_accurate(case, measured):
    m = measured["median"]
    for key in ("ours.features", "ours.graph", "ours.solver_setup", "ours.solve", "ours.added",
                "ours.edit_value", "ours.alpha_graph", "base.features", "base.graph",
                "base.solve", "ours.e2e", "base.e2e", "knn.exact", "knn.descent16",
                "solver.jacobi", "solver.pyamg", "solver.mg5", "solver.mg8", "base.matvec"):
        assert key in m and np.isfinite(m[key]) and m[key] >= 0, key
    assert m["ours.solve.error"] < 1e-3 and m["ours.added.error"] < 1e-3
    assert m["solver.mg8.error"] < 1e-6
    assert m["knn.descent16.recall"] > 0.95
    assert np.isfinite(m["ours.added.visual"]) and m["ours.added.visual"] <= m["ours.added"]
    assert measured["info"]["nnz_A"] > case.dataset.n_samples * 10
    for i in range(len(bench.START_SETTINGS)):  # the added stroke under every start setting
        assert 0 <= m[f"start.{i}.e2"] <= m[f"start.{i}.e1"] < 1, i
        assert 0 < m[f"start.{i}.t1"] < m[f"start.{i}.t2"] <= m[f"start.{i}.visual"], i
    assert m["start.0.e1"] < m["start.1.e1"]  # the corrected start is what makes it close


def test_bench_report_has_every_field_and_is_written(tmp_path, monkeypatch, measured):
    monkeypatch.setattr(bench, "bench_case", lambda case, repeats, log: measured)
    out = tmp_path / "perf.md"
    args = SimpleNamespace(sizes=["1200"], large=False, repeats=1, out=str(out), quiet=True)
    assert bench.run_bench(args) == 0
    text = out.read_text()
    for heading in ("## Data", "## Table 1", "## The interactive loop", "## kNN backends",
                    "## Solvers", "## First preview after a stroke"):
        assert heading in text
    assert "cores" in text and "Command: `appedit-viz bench --sizes 1200 --repeats 1" in text
    assert "| tiny | stand-in | 2500 |" in text
    gauge = f"| {measured['median']['base.matvec'] * 1000:.1f} ms |"
    assert [line for line in text.splitlines() if line.startswith("| tiny | stand-in")][0] \
        .endswith(gauge)  # the machine's speed gauge closes the data row
    assert text.count("| tiny |") == 30 + len(bench.START_SETTINGS)  # one row per figure


def test_child_process_peak_is_its_own_not_the_parents(tmp_path):
    ballast = np.ones(64 * 2**20 // 8)  # make this process visibly larger than a bare python
    seconds, mb = bench.run_process("x = bytearray(40 * 2**20); x[::4096] = b'1' * len(x[::4096])",
                                    [], tmp_path)
    assert seconds > 0 and 40 <= mb < 40 + 200 and ballast.sum() > 0
    with pytest.raises(RuntimeError, match="failed"):
        bench.run_process("raise SystemExit(3)", ["x"], tmp_path)


def test_peak_memory_of_a_block_sees_a_short_peak_and_not_the_earlier_ones():
    big = np.ones(300 * 2**20 // 8)  # an earlier peak the next block must not report
    del big
    with bench.PeakRSS() as quiet:
        np.ones(8)
    with bench.PeakRSS() as spike:
        short = np.ones(120 * 2**20 // 8)  # touched, then freed inside the block
        del short
    assert spike.mb - quiet.mb >= 110
    assert quiet.mb < spike.mb < quiet.mb + 200


def test_bad_arguments_are_one_line_input_errors():
    with pytest.raises(InputError, match="repeats"):
        bench.run_bench(SimpleNamespace(sizes=["1000"], large=False, repeats=0, out=None,
                                        quiet=True))
    with pytest.raises(InputError, match="unknown dataset 'nope'"):
        bench.load_case("nope")


def test_a_demo_that_fails_falls_back_to_the_standin(monkeypatch):
    import appedit_viz.plugins as plugins

    def broken(name):
        def make():
            raise RuntimeError("not written yet")
        return make

    monkeypatch.setattr(plugins, "demo_generator", broken)
    messages = []
    monkeypatch.setitem(bench.PAPER_SIZES, "maple", 1500)
    case = bench.load_case("maple", messages.append)
    assert case.dataset.n_samples == 1500
    assert "unavailable" in case.source and "not written yet" in messages[0]


def test_smoothed_aggregation_matches_pyamg_and_gives_the_galerkin_laplacians(case):
    """Our assembly of pyamg's pieces: pyamg's aggregates and P up to its rho estimate."""
    import pyamg
    import scipy.sparse as sp

    from appedit_viz.core.solve import AGGREGATION_SHIFT, smoothed_aggregation

    lap = Propagator(case.dataset, case.model).graph().laplacian().tocsr()
    prolongators, laplacians = smoothed_aggregation(lap, max_coarse=50)
    assert len(prolongators) >= 1
    current = lap
    for p, coarse in zip(prolongators, laplacians, strict=True):
        current = (p.T @ current @ p).tocsr()
        assert abs(current - coarse).max() <= 1e-12 * abs(current).max()
    shift = AGGREGATION_SHIFT * lap.diagonal().mean()
    ml = pyamg.smoothed_aggregation_solver(
        (lap + sp.diags(np.full(lap.shape[0], shift))).tocsr(), symmetry="hermitian",
        max_coarse=50, keep=False, improve_candidates=None)
    theirs = ml.levels[0].P.tocsr()
    ours = prolongators[0]
    assert ours.shape == theirs.shape
    assert ((abs(ours) > 0) != (abs(theirs) > 0)).nnz == 0  # same pattern, same aggregates
    assert abs(ours - theirs).max() <= 0.1 * abs(theirs).max()
