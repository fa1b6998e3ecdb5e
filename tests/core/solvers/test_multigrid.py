"""The multigrid kept per graph: its set-up, levels and cycles, and its solves."""

import threading

import numpy as np
import pytest
import scipy.sparse as sp
from solverhelpers import direct, paint_of

from appedit_viz.core.graph import GraphSettings, graph_from_neighbors
from appedit_viz.core.knn import nearest_neighbors
from appedit_viz.core.solvers import LaplacianMultigrid
from appedit_viz.core.solvers.multigrid import (
    AGGREGATION_SHIFT,
    coarse_inverse,
    hybrid_cycle,
    smoothed_aggregation,
    v_cycle,
)


def test_multigrid_meets_tol_agrees_with_lu_and_reuses_its_setup(laplacian, strokes):
    mg = LaplacianMultigrid(laplacian, max_coarse=50)
    assert mg.levels >= 2
    for strokes_now in (strokes, strokes[:2]):  # two paints, one hierarchy
        r = mg.solve(*paint_of(laplacian.shape[0], strokes_now), tol=1e-9)
        assert np.all(r.residuals <= 1e-9) and r.converged
        np.testing.assert_allclose(r.solution.T, direct(laplacian, strokes_now), atol=1e-6)


@pytest.mark.parametrize("cycle", ["hybrid", "v"])
def test_each_cycle_is_a_symmetric_positive_preconditioner_and_solves(laplacian, strokes, cycle):
    """CG needs M symmetric positive definite: u.Mv = v.Mu and v.Mv > 0."""
    mg = LaplacianMultigrid(laplacian, max_coarse=50, cycle=cycle)
    assert mg.levels >= 3  # hybrid: additive fine level over a real V-cycle
    paint, rhs = paint_of(laplacian.shape[0], strokes)
    _, levels, coarsest = mg.prepare(paint)
    apply = hybrid_cycle if cycle == "hybrid" else v_cycle
    rng = np.random.default_rng(3)
    u, v = rng.normal(size=(2, laplacian.shape[0], 4))
    mu, mv = apply(levels, coarsest, u), apply(levels, coarsest, v)
    assert mu.dtype == np.float64 and mu.shape == u.shape
    uv, vu = np.einsum("ij,ij->j", u, mv), np.einsum("ij,ij->j", v, mu)
    np.testing.assert_allclose(uv, vu, rtol=1e-10)
    assert np.all(np.einsum("ij,ij->j", v, mv) > 0)
    r = mg.solve(paint, rhs, tol=1e-10)
    assert r.converged and np.all(r.residuals <= 1e-10)
    np.testing.assert_allclose(r.solution.T, direct(laplacian, strokes), atol=1e-7)


def test_coarse_smoothers_are_bounded_without_an_eigenvalue_estimate(laplacian, strokes):
    """l1-Jacobi on every coarse level of a painted hierarchy: the smoothed operator
    ``omega D_l1^-1 A`` has spectral radius below 2 (the smoother converges), with
    rho(D_l1^-1 A) <= 1 as the bound promises."""
    mg = LaplacianMultigrid(laplacian, max_coarse=50)
    paint, _ = paint_of(laplacian.shape[0], strokes)
    _, levels, _ = mg.prepare(paint * 3.0)  # strong paint: Galerkin terms dominate
    for level in levels[1:-1]:
        a = level.a.toarray()
        scale = np.sqrt(level.scaled_inv_diag[:, 0])
        rho = np.linalg.eigvalsh(scale[:, None] * a * scale[None, :]).max()
        assert 0.5 * level.omega < rho <= level.omega * (1 + 1e-12) < 2.0


def test_reused_operator_equals_a_fresh_one_and_concurrent_solves_stay_correct(
        laplacian, strokes):
    mg = LaplacianMultigrid(laplacian, max_coarse=50)
    n = laplacian.shape[0]
    paints = [paint_of(n, strokes), paint_of(n, strokes[:1])]
    for paint, _ in paints:
        assert (mg.operator(paint, reuse=True) != mg.operator(paint)).nnz == 0
    exact = [direct(laplacian, strokes), direct(laplacian, strokes[:1])]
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


def test_levels_of_added_paint_equal_those_formed_from_scratch(laplacian, strokes):
    """A reused solve adds the coarse terms of the paint a stroke added to the kept
    ones in place; after more paint, less paint (an erase) and the same paint again,
    every level equals the one formed from all painted rows."""
    mg = LaplacianMultigrid(laplacian, max_coarse=50)
    assert mg.levels >= 3
    n = laplacian.shape[0]
    grown = paint_of(n, strokes)[0]
    grown[::7] += 0.5  # more paint on rows that had some, too
    paints = [paint_of(n, strokes[:1])[0], paint_of(n, strokes)[0], grown,
              paint_of(n, strokes[:2])[0], paint_of(n, strokes[:2])[0]]
    before = None
    for k, paint in enumerate(paints):
        _, reused, coarsest = mg.prepare(paint, reuse=True)
        _, fresh, fresh_coarsest = mg.prepare(paint)
        if before is not None:  # added paint, or none, is written in the kept values
            assert np.shares_memory(before.a.data, reused[1].a.data) == (k in (1, 2, 4))
        before = reused[1]
        for a, b in zip(reused[1:], fresh[1:], strict=True):
            assert abs(a.a - b.a).max() <= 1e-12 * abs(b.a).max()
            np.testing.assert_allclose(a.scaled_inv_diag, b.scaled_inv_diag, rtol=1e-12)
        np.testing.assert_allclose(coarsest, fresh_coarsest, rtol=1e-9, atol=1e-12)


def test_a_solve_never_waits_for_another_on_the_same_multigrid(laplacian, strokes):
    """A solve held inside its preview (as a cancelled one is until its next check) does
    not keep a second solve on the same hierarchy from running to its end."""
    mg = LaplacianMultigrid(laplacian, max_coarse=50)
    paint, rhs = paint_of(laplacian.shape[0], strokes)
    inside, release = threading.Event(), threading.Event()

    def held(it, x, res):
        inside.set()
        release.wait(30)

    first = threading.Thread(target=lambda: mg.solve(paint, rhs, tol=1e-10, preview=held))
    first.start()
    assert inside.wait(30)
    second: list = []
    other = threading.Thread(target=lambda: second.append(mg.solve(paint, rhs, tol=1e-10)))
    other.start()
    other.join(30)
    held_still = first.is_alive()
    release.set()
    first.join(30)
    assert held_still and second and second[0].converged
    np.testing.assert_allclose(second[0].solution.T, direct(laplacian, strokes), atol=1e-7)


def test_unknown_cycle_is_refused(laplacian):
    with pytest.raises(ValueError, match="unknown cycle"):
        LaplacianMultigrid(laplacian, cycle="w")


def test_multigrid_keeps_an_unpainted_component_at_zero():
    """Two disjoint blobs, paint in one: the other stays exactly 0 and the solve converges."""
    rng = np.random.default_rng(0)
    pts = np.vstack([rng.normal(size=(400, 3)), 50 + rng.normal(size=(400, 3))])
    idx, dist = nearest_neighbors(pts.astype(np.float32), 8, "exact")
    g = graph_from_neighbors(idx, dist.astype(np.float32), GraphSettings(sigma=2.0))
    assert g.n_components == 2
    paint, rhs = np.zeros(800), np.zeros((800, 1))
    paint[:5], rhs[:5, 0] = 1.0, 1.0
    r = LaplacianMultigrid(g.laplacian(), max_coarse=20).solve(paint, rhs, tol=1e-10)
    assert np.all(r.solution[400:] == 0.0)
    np.testing.assert_allclose(r.solution[:400, 0], 1.0, atol=1e-6)  # one constraint: u = 1


def test_coarse_inverse_handles_a_singular_block():
    lap = np.array([[1.0, -1.0], [-1.0, 1.0]])
    spd = np.array([[2.0, -1.0], [-1.0, 2.0]])
    block = np.block([[spd, np.zeros((2, 2))], [np.zeros((2, 2)), lap]])
    inv = coarse_inverse(block)
    np.testing.assert_allclose(inv[:2, :2], np.linalg.inv(spd), atol=1e-6)
    assert np.all(np.isfinite(inv))


def test_smoothed_aggregation_matches_pyamg_and_gives_the_galerkin_laplacians(laplacian):
    """Our assembly of pyamg's pieces: pyamg's aggregates and P up to its rho estimate."""
    import pyamg

    lap = laplacian.tocsr()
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
