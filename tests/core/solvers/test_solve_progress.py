"""A solve reports its iteration and residual, with a fraction from log(residual)/log(tol)."""

import re

import numpy as np
import pytest

from appedit_viz.core.progress import Progress
from appedit_viz.core.solvers import convergence, solve
from appedit_viz.core.solvers.convergence import convergence_fraction
from appedit_viz.core.system import build_system

REPORT = re.compile(r"iteration (\d+), residual (\S+) \(tolerance (\S+)\)")


def test_the_fraction_counts_orders_of_magnitude_down_to_the_tolerance():
    assert convergence_fraction(1.0, 1e-8) == 0.0
    assert convergence_fraction(1e-4, 1e-8) == pytest.approx(0.5)
    assert convergence_fraction(1e-6, 1e-8) == pytest.approx(0.75)
    assert convergence_fraction(1e-9, 1e-8) == 1.0
    assert convergence_fraction(3.0, 1e-8) == 0.0 and convergence_fraction(np.nan, 1e-8) == 0.0


@pytest.mark.parametrize("method", ["jacobi", "pyamg"])
def test_reports_follow_the_iterations_and_end_converged(graph, constraints_on, method,
                                                         monkeypatch):
    monkeypatch.setattr(convergence, "PROGRESS_SECONDS", 0.0)  # every iteration, not ten a second
    system = build_system(graph, constraints_on(graph))
    reports = []
    tol = 1e-8
    result = solve(system.matrix, system.rhs, method, tol=tol,
                   progress=Progress(lambda s, f, m: reports.append((s, f, m))))
    assert {s for s, _, _ in reports} == {"solve"}
    parsed = [(f, *REPORT.fullmatch(m).groups()) for _, f, m in reports]
    iterations = [int(it) for _, it, _, _ in parsed]
    fractions = [f for f, *_ in parsed]
    assert iterations == list(range(1, result.iterations.max() + 1)) and len(iterations) >= 3
    assert all(b >= a for a, b in zip(fractions, fractions[1:], strict=False))
    assert fractions[-1] == 1.0 and 0.0 < fractions[0] < 1.0
    assert {t for *_, t in parsed} == {f"{tol:.0e}"}
    residuals = [float(r) for _, _, r, _ in parsed]
    assert residuals[-1] <= tol < residuals[0]
    # each report's fraction is its own residual's, or an earlier larger one's
    for f, r in zip(fractions, residuals, strict=True):
        assert f >= convergence_fraction(r, tol) - 0.02  # the message rounds to 2 digits


def test_reports_are_throttled(graph, constraints_on, monkeypatch):
    """At most one report per PROGRESS_SECONDS, besides the last: a GUI gets a bounded rate."""
    monkeypatch.setattr(convergence, "PROGRESS_SECONDS", 60.0)
    system = build_system(graph, constraints_on(graph))
    reports = []
    result = solve(system.matrix, system.rhs, "jacobi", tol=1e-10,
                   progress=Progress(lambda s, f, m: reports.append((f, m))))
    assert result.iterations.max() > 2 and len(reports) == 2
    assert reports[0][1].startswith("iteration 1,") and reports[1][0] == 1.0


def test_a_propagation_reports_its_stages_then_the_multigrid_iterations(monkeypatch):
    """The default path: graph and multigrid set-up by stage, then CG iterations to 100 %."""
    from appedit_builtins.brdf.ward import WardModel
    from appedit_builtins.demos.patches import make_patches
    from appedit_viz.core.edits import Constraint
    from appedit_viz.core.propagation import PropagationSettings, Propagator

    monkeypatch.setattr(convergence, "PROGRESS_SECONDS", 0.0)
    ds = make_patches(size=48, seed=2, count=6)
    prop = Propagator(ds, WardModel(), PropagationSettings(solver="multigrid", tol=1e-9))
    reports = []
    paint = np.flatnonzero(ds.extras["patch"] == 0)[:5]
    background = np.flatnonzero(ds.extras["patch"] == -1)[:5]
    inf = prop.influence([Constraint("paint", paint, []), Constraint("keep", background, [])],
                         progress=Progress(lambda s, f, m: reports.append((s, f, m))))
    stages = [s for s, _, _ in reports]
    assert stages.index("graph") < stages.index("multigrid set-up") < stages.index("solve")
    assert any("aggregating" in m for s, _, m in reports if s == "multigrid set-up")
    solve_reports = [(f, m) for s, f, m in reports if s == "solve"]
    iterations = [(f, REPORT.fullmatch(m)) for f, m in solve_reports if m.startswith("iter")]
    assert len(iterations) == inf.result.iterations.max() >= 2
    fractions = [f for f, _ in solve_reports]
    assert all(b >= a for a, b in zip(fractions, fractions[1:], strict=False))
    assert fractions[-1] == 1.0 and float(iterations[-1][1].group(2)) <= 1e-9
