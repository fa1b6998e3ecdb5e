"""The one-shot solver ``auto``: Jacobi-CG where it is cheaper, the multigrid where not."""

import subprocess
import sys

import numpy as np
import pytest

from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.edits import Constraint, parse_edit
from appedit_viz.core.progress import as_progress
from appedit_viz.core.propagation import PropagationSettings, Propagator
from appedit_viz.core.reduction import ReductionSettings
from appedit_viz.core.solvers.adaptive import (
    MULTIGRID_PRODUCTS,
    PROBE_ITERATIONS,
    JacobiBudget,
    multigrid_budget,
)
from appedit_viz.core.solvers.pcg import block_pcg

TOL = 1e-8


@pytest.fixture(autouse=True)
def budget_without_fixed_costs(monkeypatch):
    """The budget then is ``MULTIGRID_PRODUCTS`` iterations whatever the machine's load."""
    from appedit_viz.core import propagation

    monkeypatch.setattr(propagation, "MULTIGRID_FIXED_SECONDS", 0.0)


def _constraints(model, strokes):
    group = next(iter(model.groups))
    return [Constraint(f"c{c}", s, parse_edit(model, {group: {"scale": 0.8}} if c == 0 else {}))
            for c, s in enumerate(strokes)]


def _influence(dataset, model, strokes, solver, **settings):
    prop = Propagator(dataset, model, PropagationSettings(solver=solver, tol=TOL, **settings))
    return prop, prop.influence(_constraints(model, strokes), warm_start=False)


def chain_case(n: int = 12_000):
    """Ward samples along one line of appearance (a diffuse ramp), painted at both ends:
    the kNN graph is a long chain, on which Jacobi-CG needs about n / k iterations."""
    from appedit_viz.materials import check_material
    from appedit_viz.plugins import brdf_model

    ward = brdf_model("ward").parameters()
    t = np.linspace(0.0, 1.0, n)
    params = np.empty((n, 7))
    params[:, :3] = 0.05 + 0.8 * t[:, None]
    params[:, 3:6] = 0.04
    params[:, 6] = 0.2
    ds = MaterialDataset(model="ward", param_names=tuple(p.name for p in ward), params=params,
                         positions=np.column_stack([t, np.zeros(n), np.zeros(n)]))
    strokes = [np.arange(0, 20), np.arange(n - 20, n)]
    return ds, check_material(ds), strokes


def patches_strokes(ds):
    patch = ds.extras["patch"]
    return [np.flatnonzero(patch == 0)[:10], np.flatnonzero(patch == -1)[::300]]


def test_auto_picks_jacobi_on_a_quickly_converging_graph_and_matches_a_direct_solve(
        patches_small):
    from appedit_viz.materials import check_material

    ds, model = patches_small, check_material(patches_small)
    strokes = patches_strokes(ds)
    prop, auto = _influence(ds, model, strokes, "auto")
    _, direct = _influence(ds, model, strokes, "direct")
    _, multigrid = _influence(ds, model, strokes, "multigrid")
    choice = prop.solver_choice
    assert choice.solver == "jacobi" and choice.reason == "converged"
    assert choice.jacobi_iterations == auto.result.iterations.max() < MULTIGRID_PRODUCTS
    assert "solver_setup" not in prop.timings  # no multigrid was built
    assert auto.result.converged and auto.result.residuals.max() <= TOL
    assert np.abs(auto.values - direct.values).max() < 1e-5
    assert np.abs(auto.values - multigrid.values).max() < 1e-5
    assert prop.report(auto)["solver_used"] == {"solver": "jacobi",
                                               "jacobi_iterations": choice.jacobi_iterations,
                                               "reason": "converged"}


def test_auto_hands_a_slow_jacobi_solve_to_the_multigrid_at_the_same_tolerance():
    ds, model, strokes = chain_case()
    per_sample = {"reduction": ReductionSettings(enabled=False)}
    prop, auto = _influence(ds, model, strokes, "auto", **per_sample)
    _, direct = _influence(ds, model, strokes, "direct", **per_sample)
    _, jacobi = _influence(ds, model, strokes, "jacobi", **per_sample)
    choice = prop.solver_choice
    assert choice.solver == "multigrid" and choice.jacobi_iterations == MULTIGRID_PRODUCTS
    assert "budget of 130 iterations" in choice.reason and "solver_setup" in prop.timings
    # Jacobi alone stops unconverged at its cap, several times the budget; the
    # multigrid finishes in far fewer iterations.
    assert not jacobi.result.converged and jacobi.result.iterations.max() > 1000
    assert auto.result.iterations.max() < MULTIGRID_PRODUCTS / 2
    assert auto.result.converged and auto.result.residuals.max() <= TOL
    assert np.abs(auto.values - direct.values).max() < 1e-5
    assert prop.report(auto)["solver_used"]["solver"] == "multigrid"


def test_large_systems_go_to_the_multigrid_directly(case, strokes, monkeypatch):
    """(``case``: the benchmark's stand-in, 2500 samples.)"""
    from appedit_viz.core import propagation

    monkeypatch.setattr(propagation, "JACOBI_MAX_NODES", case.dataset.n_samples // 2)
    prop, auto = _influence(case.dataset, case.model, strokes, "auto")
    assert prop.solver_choice.solver == "multigrid" and prop.solver_choice.jacobi_iterations == 0
    assert "nodes >" in prop.solver_choice.reason and auto.result.converged


def test_the_budget_is_the_multigrids_cost_in_measured_iterations():
    assert multigrid_budget(0.01, 0.3) == pytest.approx(MULTIGRID_PRODUCTS + 30)
    assert multigrid_budget(0.01, 0.0) == MULTIGRID_PRODUCTS
    rule = JacobiBudget(fixed_seconds=0.0)
    stops = [rule(it, np.array([1.0])) for it in range(1, 200)]
    assert stops.index(True) + 1 == MULTIGRID_PRODUCTS > PROBE_ITERATIONS
    assert rule.budget == MULTIGRID_PRODUCTS


def test_block_pcg_stops_when_the_rule_says_and_keeps_its_iterate():
    import scipy.sparse as sp

    n = 200
    a = sp.diags([np.full(n - 1, -1.0), np.full(n, 2.01), np.full(n - 1, -1.0)],
                 [-1, 0, 1], format="csr")
    b = np.ones((n, 2))
    def jacobi(r):
        return r / 2.01

    x, its = block_pcg(a, b, jacobi, 1e-12, 1000, None, None, as_progress(None),
                       stop=lambda it, res: it == 7)
    assert list(its) == [7, 7]
    capped, _ = block_pcg(a, b, jacobi, 1e-12, 7, None, None, as_progress(None))
    np.testing.assert_array_equal(x, capped)  # the iterate after 7 steps, as a cap leaves it
    r = np.linalg.norm(b - a @ x, axis=0) / np.linalg.norm(b, axis=0)
    assert np.all(r > 1e-6)  # not converged: the rule stopped it


ONE_SHOT = """
import sys
from appedit_viz.cli import main
main(sys.argv[1:])
from appedit_viz.core import _jit
interactive = (_jit.spmm_jacobi_dot, _jit.spmm_sweep, _jit.gather_rows)
print(sum(len(f.signatures) for f in interactive), "pyamg" in sys.modules)
"""


@pytest.mark.parametrize("solver, loaded", [("auto", "0 False"), ("multigrid", None)])
def test_a_one_shot_run_loads_no_multigrid_kernel_nor_pyamg(tmp_path, patches_small, solver,
                                                            loaded):
    from appedit_viz.core.interchange import write_npz
    from tests.core.test_cli import edits_file

    material = tmp_path / "in.npz"
    write_npz(material, patches_small)
    edits, _ = edits_file(tmp_path, patches_small)
    r = subprocess.run([sys.executable, "-c", ONE_SHOT, "-q", "propagate", str(material),
                        "--edits", str(edits), "--out", str(tmp_path / "o.npz"),
                        "--solver", solver], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    out = r.stdout.strip().splitlines()[-1]
    if loaded is not None:
        assert out == loaded
    else:  # the check can fail: the multigrid loads them
        count, pyamg = out.split()
        assert int(count) >= 3 and pyamg == "True"
