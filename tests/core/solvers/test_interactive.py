"""The starts of a solve after a stroke: the labelled warm start, the corrected start."""

import numpy as np
import pytest
from solverhelpers import direct, paint_of

from appedit_viz.core.solvers import LaplacianMultigrid
from appedit_viz.core.solvers.interactive import (
    COARSE_START_STEPS,
    START_OMEGA,
    START_SWEEPS,
    corrected_start,
)
from benchmarks.data import added_stroke


@pytest.fixture(scope="module")
def stroke_added(case, laplacian, strokes):
    """The exact influences before and after the bench's added stroke, the strokes
    after it and their paint and right-hand sides."""
    old = direct(laplacian, strokes)
    more = added_stroke(case, strokes, np.clip(old, 0, 1))
    paint, rhs = paint_of(laplacian.shape[0], more)
    return old, more, direct(laplacian, more), paint, rhs


def test_corrected_start_is_nearer_the_new_solution_and_leaves_the_result_unchanged(
        laplacian, strokes, stroke_added):
    """After a new dab, the coarse-corrected warm start is closer (max and A-norm) to the
    new exact solution than the old solution itself; the solve ends at the same result."""
    old, more, exact, paint, rhs = stroke_added
    mg = LaplacianMultigrid(laplacian, max_coarse=50)
    fine, levels, coarsest = mg.prepare(paint)
    below = mg.preconditioner(levels, coarsest).below_fine
    b, x0, want = mg.to_order(rhs), mg.to_order(old.T), mg.to_order(exact.T)
    x = corrected_start(fine, levels, below, b, x0)
    n = laplacian.shape[0]
    w, w_old = (mg.to_order(paint_of(n, s)[0][:, None])[:, 0] for s in (more, strokes))
    support = np.union1d(np.flatnonzero(w), np.flatnonzero(w != w_old))
    assert len(support) < 0.2 * len(w)
    # the residual of an exact old solution vanishes off the support: the same start
    np.testing.assert_allclose(corrected_start(fine, levels, below, b, x0, support=support),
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


def test_the_start_settings_reach_the_start_and_every_one_ends_at_the_solution(
        laplacian, stroke_added):
    old, _, exact, paint, rhs = stroke_added
    mg = LaplacianMultigrid(laplacian, max_coarse=50)
    fine, levels, coarsest = mg.prepare(paint)
    below = mg.preconditioner(levels, coarsest).below_fine
    b, x0 = mg.to_order(rhs), mg.to_order(old.T)
    default = corrected_start(fine, levels, below, b, x0)
    assert (mg.start_steps, mg.start_sweeps, mg.start_omega) == \
        (COARSE_START_STEPS, START_SWEEPS, START_OMEGA)
    np.testing.assert_array_equal(default, corrected_start(
        fine, levels, below, b, x0, None, None, mg.start_steps, mg.start_sweeps, mg.start_omega))
    assert np.abs(corrected_start(fine, levels, below, b, x0, smoothing=0) - default).max() \
        > 1e-6
    for steps, sweeps, omega in ((4, 1, 0.8), (3, 2, 0.8), (2, 0, 0.6)):
        mg.start_steps, mg.start_sweeps, mg.start_omega = steps, sweeps, omega
        result = mg.solve(paint, rhs, tol=1e-10, x0=old.T)
        np.testing.assert_allclose(result.solution.T, exact, atol=1e-7)


def test_warm_start_by_label_derives_the_exact_residual_without_a_product(
        case, laplacian, strokes):
    """Columns matched by label (any order, new ones at 0); the residual from the last
    solve's A x and the paint change equals b - A x0 computed directly."""
    mg = LaplacianMultigrid(laplacian, max_coarse=50)
    n = laplacian.shape[0]
    paint, rhs = paint_of(n, strokes)
    first, solved = mg.solve_labelled(paint, rhs, ["a", "b", "c"], tol=1e-10)
    assert solved.labels == ("a", "b", "c") and not solved.solution.flags.writeable
    more = added_stroke(case, strokes, np.clip(first.solution.T, 0, 1))
    paint2, rhs2 = paint_of(n, [more[2], strokes[1][:5], more[0]])  # b became "new"
    w, b = mg.to_order(paint2[:, None])[:, 0], mg.to_order(rhs2)
    x0, residual, changed = solved.start_for(["c", "new", "a"], w, b)
    w_first = mg.to_order(paint[:, None])[:, 0]
    np.testing.assert_array_equal(changed, np.flatnonzero(w != w_first))
    last = mg.to_order(first.solution)
    np.testing.assert_array_equal(x0[:, 0], last[:, 2])
    np.testing.assert_array_equal(x0[:, 1], 0.0)
    np.testing.assert_array_equal(x0[:, 2], last[:, 0])
    np.testing.assert_allclose(residual, b - mg.operator(paint2) @ x0, atol=1e-12)
    warm, _ = mg.solve_labelled(paint2, rhs2, ["c", "new", "a"], solved, tol=1e-10)
    cold = mg.solve(paint2, rhs2, tol=1e-10)
    np.testing.assert_allclose(warm.solution, cold.solution, atol=1e-7)
    assert warm.iterations[[0, 2]].max() < cold.iterations[[0, 2]].max()
    want = mg.to_order(cold.solution)[:, [0, 2]]  # matched columns start near their answer
    assert np.all(np.linalg.norm(x0[:, [0, 2]] - want, axis=0)
                  < 0.3 * np.linalg.norm(want, axis=0))
    assert solved.start_for(["other"], w, b) == (None, None, None)  # nothing in common: cold


@pytest.mark.parametrize("new_constraint", [False, True])
def test_first_preview_is_the_smoothed_start_sent_early_and_nearer_the_new_solution(
        case, laplacian, strokes, new_constraint):
    """A warm solve's first preview (iteration 0) is the coarse-corrected start, sent
    before CG formed its residual (NaN residuals): the same block the previous way
    sent after it, nearer the new direct solution than the old influences (max error
    and A-norm). The additive level-1 steps and the previous V-cycle end at the same
    solution as a direct solve, the additive in no more iterations than one extra."""
    n = laplacian.shape[0]
    mg = LaplacianMultigrid(laplacian, max_coarse=50)
    if new_constraint:  # the bench's case: a stroke on a new constraint
        before, after, labels = strokes[:2], strokes, ["a", "b", "new"]
    else:  # a stroke added to constraint "a"
        before = strokes
        after = added_stroke(case, strokes, np.clip(direct(laplacian, strokes), 0, 1))
        labels = ["a", "b", "c"]
    paint0, rhs0 = paint_of(n, before)
    _, last = mg.solve_labelled(paint0, rhs0, labels[:len(before)], tol=1e-10)
    paint, rhs = paint_of(n, after)
    exact = direct(laplacian, after).T
    old = np.zeros_like(exact)
    old[:, :len(before)] = direct(laplacian, before).T
    fine = mg.operator(paint)

    def energy(e):
        return np.einsum("ij,ij->j", e, fine @ e)

    firsts, results = {}, {}
    for cycle, steps, early in (("hybrid", 3, True), ("v", 2, True), ("v", 2, False)):
        mg.start_cycle, mg.start_steps, mg.early_preview = cycle, steps, early
        seen = []

        def preview(it, x, res, seen=seen):
            if not seen:
                seen.append((it, x.copy(), res.copy()))

        result, _ = mg.solve_labelled(paint, rhs, labels, last, tol=1e-10, preview=preview)
        it, first, res = seen[0]
        assert it == 0
        assert np.all(np.isnan(res)) == early and (early or np.all(res > 1e-10))
        firsts[cycle, early], results[cycle, early] = first, result
        np.testing.assert_allclose(result.solution, exact, atol=1e-7)
        assert np.abs(first - exact).max() < 0.8 * np.abs(old - exact).max()
        assert np.all(energy(first - exact) < 0.5 * energy(old - exact))
    np.testing.assert_array_equal(firsts["v", True], firsts["v", False])  # sent earlier only
    assert results["hybrid", True].iterations.max() <= \
        results["v", True].iterations.max() + 1


def test_residual_rows_equal_those_of_the_whole_residual(case, laplacian, strokes):
    """The warm start's residual formed on some rows equals those rows of the whole one,
    for matched, reordered and new columns."""
    mg = LaplacianMultigrid(laplacian, max_coarse=50)
    n = laplacian.shape[0]
    paint, rhs = paint_of(n, strokes)
    first, solved = mg.solve_labelled(paint, rhs, ["a", "b", "c"], tol=1e-10)
    more = added_stroke(case, strokes, np.clip(first.solution.T, 0, 1))
    for labels in (["a", "b", "c"], ["c", "new", "a"], ["a", "b", "c", "d"]):
        chosen = [more[0], more[1], more[2], strokes[0][:3]][:len(labels)]
        if labels[1] == "new":
            chosen = [more[2], more[1], more[0]]
        paint2, rhs2 = paint_of(n, [np.setdiff1d(s, strokes[0][:3]) if k < 3 else s
                                    for k, s in enumerate(chosen)])
        w, b = mg.to_order(paint2[:, None])[:, 0], mg.to_order(rhs2)
        x0, whole, changed = solved.start_for(labels, w, b)
        start, changed_too = solved.start(labels, w)
        np.testing.assert_array_equal(start, x0)
        np.testing.assert_array_equal(changed_too, changed)
        at = np.union1d(changed, np.arange(0, n, 5))
        np.testing.assert_allclose(solved.residual_rows(labels, w, b, x0, at), whole[at],
                                   rtol=0, atol=1e-14)


def test_a_given_start_is_never_written(laplacian, strokes):
    """``solve(x0=...)`` in the solver's order leaves the caller's block as it was."""
    mg = LaplacianMultigrid(laplacian, max_coarse=50)
    paint, rhs = paint_of(laplacian.shape[0], strokes)
    w, b = mg.to_order(paint[:, None])[:, 0], mg.to_order(rhs)
    x0 = np.full(b.shape, 0.25)
    mg.solve(w, b, tol=1e-8, x0=x0, ordered=True)
    np.testing.assert_array_equal(x0, 0.25)
