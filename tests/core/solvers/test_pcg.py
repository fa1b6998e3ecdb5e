"""Block PCG on a given matrix: tolerances met, agreement with LU, previews, cancelling."""

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from appedit_viz.core.errors import Cancelled
from appedit_viz.core.progress import Progress
from appedit_viz.core.solvers import SOLVERS, solve, solver_name
from appedit_viz.core.system import build_system


@pytest.mark.parametrize("method", ["jacobi", "pyamg"])
def test_cg_meets_its_tolerance_and_agrees_with_a_direct_solve(graph, constraints_on, method):
    system = build_system(graph, constraints_on(graph))
    direct = spla.spsolve(system.matrix.tocsc(), system.rhs)
    for tol in (1e-6, 1e-10):
        res = solve(system.matrix, system.rhs, method, tol=tol)
        true = np.linalg.norm(system.rhs - system.matrix @ res.solution, axis=0)
        assert (true / np.linalg.norm(system.rhs, axis=0) <= tol * 1.01).all()
        assert res.converged
        cond_bound = 1e4  # error <= cond(A) * residual; A's condition number here
        assert np.abs(res.solution - direct).max() <= cond_bound * tol


def test_partition_of_unity_when_every_component_is_painted(graph, constraints_on):
    system = build_system(graph, constraints_on(graph, per_component=(0, 1, 2)))
    assert len(system.kept) == graph.n_samples
    res = solve(system.matrix, system.rhs, "pyamg", tol=1e-10)
    total = res.solution.sum(axis=1)
    np.testing.assert_allclose(total, 1.0, atol=1e-8)
    assert res.solution.min() > -1e-8 and res.solution.max() < 1 + 1e-8


def test_direct_solve_has_a_tiny_residual_and_no_iterations(graph, constraints_on):
    system = build_system(graph, constraints_on(graph))
    res = solve(system.matrix, system.rhs, "direct")
    assert np.all(res.residuals < 1e-12) and np.all(res.iterations == 0)


def test_warm_start_from_the_solution_needs_no_iterations_and_previews_arrive(
        graph, constraints_on):
    system = build_system(graph, constraints_on(graph))
    seen = []
    res = solve(system.matrix, system.rhs, "jacobi", tol=1e-8,
                preview=lambda it, x, r: seen.append((it, r.max())))
    assert len(seen) == res.iterations.max() >= 2
    assert seen[-1][1] <= 1e-8 < seen[0][1]
    again = solve(system.matrix, system.rhs, "jacobi", tol=1e-8, x0=res.solution)
    assert again.iterations.max() <= 1


def test_cancelling_stops_the_solve(graph, constraints_on):
    system = build_system(graph, constraints_on(graph))
    prog = Progress()

    def stop_after_three(it, x, r):
        if it == 3:
            prog.cancel()

    with pytest.raises(Cancelled):
        solve(system.matrix, system.rhs, "jacobi", tol=1e-12, preview=stop_after_three,
              progress=prog)


def test_solver_names_old_names_map_and_unknown_ones_are_refused(graph, constraints_on):
    assert SOLVERS == ("multigrid", "pyamg", "jacobi", "direct", "auto")
    assert [solver_name(n) for n in ("amg", "cg", "pyamg", "direct")] == \
        ["multigrid", "jacobi", "pyamg", "direct"]
    with pytest.raises(ValueError, match="unknown solver 'gmres' \\(choose multigrid, pyamg"):
        solver_name("gmres")
    system = build_system(graph, constraints_on(graph))
    with pytest.raises(ValueError, match="unknown method 'multigrid'"):
        solve(system.matrix, system.rhs, "multigrid")  # that one needs the Laplacian
