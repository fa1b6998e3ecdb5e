"""Eq. 4 and its solvers: SPD, residuals, a direct solve, partition of unity."""

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from appedit_viz.core.errors import Cancelled
from appedit_viz.core.graph import GraphSettings, build_graph
from appedit_viz.core.progress import Progress
from appedit_viz.core.solve import solve
from appedit_viz.core.system import build_system


@pytest.fixture(scope="module")
def graph():
    """Three well-separated clusters of 400 points: three components."""
    rng = np.random.default_rng(4)
    centres = np.array([[0, 0, 0], [10, 0, 0], [0, 10, 0]], dtype=float)
    pts = np.vstack([c + rng.normal(size=(400, 3)) for c in centres]).astype(np.float32)
    return build_graph(pts, GraphSettings(neighbors=10, knn="exact"))


def constraints_on(graph, per_component=(0, 1)):
    """Two constraints in each listed component (cluster), disjoint samples."""
    out = [[], []]
    for comp in per_component:
        members = np.flatnonzero(graph.components == comp)
        out[0].extend(members[:5])
        out[1].extend(members[-5:])
    return [np.array(c) for c in out]


def test_the_system_is_spd_on_the_painted_components(graph):
    assert graph.n_components == 3
    system = build_system(graph, constraints_on(graph))
    a = system.matrix.toarray()
    assert np.allclose(a, a.T)
    assert np.linalg.eigvalsh(a).min() > 1e-10
    assert len(system.kept) == 800
    assert list(system.unconstrained_components) == [2]
    assert system.unconstrained_samples == 400


@pytest.mark.parametrize("method", ["jacobi", "amg"])
def test_cg_meets_its_tolerance_and_agrees_with_a_direct_solve(graph, method):
    system = build_system(graph, constraints_on(graph))
    direct = spla.spsolve(system.matrix.tocsc(), system.rhs)
    for tol in (1e-6, 1e-10):
        res = solve(system.matrix, system.rhs, method, tol=tol)
        true = np.linalg.norm(system.rhs - system.matrix @ res.solution, axis=0)
        assert (true / np.linalg.norm(system.rhs, axis=0) <= tol * 1.01).all()
        assert res.converged
        cond_bound = 1e4  # error <= cond(A) * residual; A's condition number here
        assert np.abs(res.solution - direct).max() <= cond_bound * tol


def test_partition_of_unity_when_every_component_is_painted(graph):
    system = build_system(graph, constraints_on(graph, per_component=(0, 1, 2)))
    assert len(system.kept) == graph.n_samples
    res = solve(system.matrix, system.rhs, "amg", tol=1e-10)
    total = res.solution.sum(axis=1)
    np.testing.assert_allclose(total, 1.0, atol=1e-8)
    assert res.solution.min() > -1e-8 and res.solution.max() < 1 + 1e-8


def test_warm_start_from_the_solution_needs_no_iterations_and_previews_arrive(graph):
    system = build_system(graph, constraints_on(graph))
    seen = []
    res = solve(system.matrix, system.rhs, "jacobi", tol=1e-8,
                preview=lambda it, x, r: seen.append((it, r.max())))
    assert len(seen) == res.iterations.max() >= 2
    assert seen[-1][1] <= 1e-8 < seen[0][1]
    again = solve(system.matrix, system.rhs, "jacobi", tol=1e-8, x0=res.solution)
    assert again.iterations.max() <= 1


def test_cancelling_stops_the_solve(graph):
    system = build_system(graph, constraints_on(graph))
    prog = Progress()

    def stop_after_three(it, x, r):
        if it == 3:
            prog.cancel()

    with pytest.raises(Cancelled):
        solve(system.matrix, system.rhs, "jacobi", tol=1e-12, preview=stop_after_three,
              progress=prog)


def test_overlapping_or_empty_constraints_are_rejected(graph):
    with pytest.raises(ValueError, match="sample 3 is in constraints 0 and 1"):
        build_system(graph, [np.array([1, 2, 3]), np.array([3, 4])])
    with pytest.raises(ValueError):
        build_system(graph, [])
    with pytest.raises(ValueError, match="outside"):
        build_system(graph, [np.array([graph.n_samples])])
