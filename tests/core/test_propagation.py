"""End-to-end propagation on a material with known regions (the paper's Fig. 3, 6)."""

import numpy as np
import pytest

from appedit_builtins.brdf.ward import WardModel
from appedit_builtins.demos.patches import make_patches
from appedit_viz.core.edits import Constraint, parse_edit
from appedit_viz.core.graph import GraphSettings
from appedit_viz.core.propagation import PropagationSettings, Propagator
from appedit_viz.core.reduction import ReductionSettings

PER_SAMPLE = ReductionSettings(enabled=False)


@pytest.fixture(scope="module")
def material():
    return make_patches(size=80, seed=11, count=10, noise=0.04)


def strokes(ds, model):
    patch, labels = ds.extras["patch"], ds.extras["labels"]
    paint = np.flatnonzero(patch == 0)[::3][:20]
    background = np.flatnonzero(labels == 0)[::211][:20]
    edit = parse_edit(model, {"kd": {"scale": [1.5, 1.0, 0.5]}, "alpha": {"scale": 0.5}})
    return [Constraint("paint", paint, edit), Constraint("background", background, [])]


def test_painting_one_patch_reaches_every_patch_of_its_material(material):
    model = WardModel()
    prop = Propagator(material, model, PropagationSettings(tol=1e-10))
    cons = strokes(material, model)
    edited, inf, report = prop.run(cons)
    labels, patch = material.extras["labels"], material.extras["patch"]
    reached = inf.values[0] > 0.5
    for cls in (0, 1):
        accuracy = np.mean(reached[labels == cls] == (cls == 1))
        assert accuracy >= 0.98, (cls, accuracy)
    for k in range(patch.max() + 1):
        assert inf.values[0][patch == k].mean() > 0.9
    # The edit is applied through the influence: kd_r of paint samples grows, others keep.
    paint = labels == 1
    ratio = edited.params[:, 0] / material.params[:, 0]
    assert np.median(ratio[paint]) > 1.45
    np.testing.assert_allclose(np.median(ratio[~paint]), 1.0, atol=0.02)
    assert report["samples"] == material.n_samples
    assert all(c["relative_residual"] <= 1e-10 * 1.01 for c in report["constraints"])


def test_alpha_confines_the_edit_to_the_painted_patch():
    # Locality needs spatial gaps that outweigh appearance noise between neighbours
    # (the paper's alpha is set interactively for that reason): 2 % noise here.
    material = make_patches(size=80, seed=11, count=10, noise=0.02)
    model = WardModel()
    settings = PropagationSettings(graph=GraphSettings(alpha=0.3), tol=1e-10)
    prop = Propagator(material, model, settings)
    _, inf, _ = prop.run(strokes(material, model))
    patch = material.extras["patch"]
    u = inf.values[0]
    assert u[patch == 0].mean() > 0.9
    others = [u[patch == k].mean() for k in range(1, patch.max() + 1)]
    assert max(others) < 0.1, others


def test_unpainted_components_keep_their_parameters_exactly():
    ds = make_patches(size=48, seed=2, count=6, noise=0.0)  # two exact materials
    model = WardModel()
    # Per sample: the copies of one material form components of their own.
    prop = Propagator(ds, model, PropagationSettings(reduction=PER_SAMPLE))
    paint = np.flatnonzero(ds.extras["patch"] == 0)[:5]
    edit = parse_edit(model, {"kd": {"offset": 0.2}})
    edited, inf, report = prop.run([Constraint("paint", paint, edit)])
    assert report["components_without_constraints"] >= 1
    background = ds.extras["labels"] == 0
    assert np.array_equal(edited.params[background], ds.params[background])
    assert np.all(inf.values[0][background] == 0)


@pytest.mark.parametrize("alpha", [0.0, 0.1])
def test_one_appearance_is_one_node_and_each_constraint_gets_its_share_of_the_paint(alpha):
    """A material without textures: every sample one appearance, one node. Its energy
    is the data term alone, p_c (u_c - 1)^2 + sum of the others' p (u_c)^2."""
    n = 300
    ds = make_patches(size=8, seed=0)
    ds = ds.__class__(ds.model, ds.param_names, np.tile(ds.params[0], (n, 1)),
                      np.random.default_rng(0).random((n, 3)))
    model = WardModel()
    settings = PropagationSettings(graph=GraphSettings(alpha=alpha),
                                   reduction=ReductionSettings(tolerance=0.0))
    prop = Propagator(ds, model, settings)
    darker = parse_edit(model, {"kd": {"scale": 0.5}})
    edited, inf, report = prop.run([Constraint("dark", np.arange(3), darker)])
    if alpha == 0.0:
        assert prop.reduction().n_nodes == 1 and report["components"] == 1
        assert np.allclose(inf.values, 1.0)  # the whole material takes the edit
        assert np.allclose(edited.params[:, 0], 0.5 * ds.params[0, 0])
        _, shares, _ = Propagator(ds, model, settings).run(
            [Constraint("dark", np.arange(3), darker), Constraint("keep", np.arange(3, 5), {})])
        assert np.allclose(shares.values[:, 0], [0.6, 0.4], atol=1e-6)
    else:  # nodes split in space: the edit spreads from the paint, never refused
        assert inf.values[0, :3].min() > 0.5 and report["unchanged_samples"] == 0


def test_changing_edit_values_does_not_resolve(material):
    model = WardModel()
    prop = Propagator(material, model)
    cons = strokes(material, model)
    inf = prop.influence(cons)
    solve_time = prop.timings["solve"]
    first = prop.apply(cons, inf)
    cons[0].edits = parse_edit(model, {"kd": {"scale": 0.5}})
    second = prop.apply(cons, inf)
    assert prop.timings["solve"] == solve_time
    paint = material.extras["labels"] == 1
    assert np.median(second[paint, 1] / material.params[paint, 1]) < 0.55
    assert not np.allclose(first, second)


def test_a_new_stroke_warm_starts_from_the_previous_solution(material):
    model = WardModel()
    prop = Propagator(material, model, PropagationSettings(solver="jacobi", tol=1e-8))
    cons = strokes(material, model)
    cold = prop.influence(cons).result.iterations.sum()
    more = np.flatnonzero(material.extras["patch"] == 1)[:10]
    cons[0] = Constraint("paint", np.concatenate([cons[0].samples, more]), cons[0].edits)
    warm = prop.influence(cons).result.iterations.sum()
    fresh = prop.influence(cons, warm_start=False).result.iterations.sum()
    assert warm < fresh and cold > 0


def test_a_solve_cancelled_at_the_end_leaves_the_propagator_unchanged(material):
    from appedit_viz.core.errors import Cancelled
    from appedit_viz.core.progress import Progress

    model = WardModel()
    prop = Propagator(material, model)
    cons = strokes(material, model)
    first = prop.influence(cons)
    before = dict(prop.timings)
    prog = Progress()
    with pytest.raises(Cancelled):
        prop.influence([Constraint("other", cons[0].samples[:3], [])],
                       preview=lambda it, x, r: prog.cancel(), progress=prog)
    assert prop.last_influence() is first and prop.timings == before
    cold = prop.influence(cons, warm_start=False).result.iterations.max()
    # the warm start is still the first solve's: the same constraints need (almost) nothing
    assert prop.influence(cons).result.iterations.max() <= 1 < cold


def test_the_sqrt_alternative_also_recovers_the_regions(material):
    model = WardModel()
    prop = Propagator(material, model, PropagationSettings(feature_transform="sqrt"))
    _, inf, _ = prop.run(strokes(material, model))
    labels = material.extras["labels"]
    assert np.mean((inf.values[0] > 0.5) == (labels == 1)) >= 0.98


def test_the_default_features_are_the_papers_distance():
    """Sec. 4: the integrand is (rho_i - rho_j)^2 cos, so the feature is rho sqrt(cos)."""
    assert PropagationSettings().feature_transform == "linear"


def test_multigrid_warm_start_follows_constraint_names_and_matches_a_cold_solve(material):
    """The solver-ordered warm start picks columns by name, in any order."""
    model = WardModel()
    prop = Propagator(material, model, PropagationSettings(solver="multigrid", tol=1e-9))
    cons = strokes(material, model)
    prop.influence(cons)
    more = np.flatnonzero(material.extras["patch"] == 1)[:10]
    swapped = [cons[1], Constraint("paint", np.concatenate([cons[0].samples, more]),
                                   cons[0].edits)]
    warm = prop.influence(swapped)
    cold = prop.influence(swapped, warm_start=False)
    assert warm.result.iterations.sum() < cold.result.iterations.sum()
    np.testing.assert_allclose(warm.values, cold.values, atol=1e-6)
    np.testing.assert_allclose(warm.values.sum(axis=0), 1.0, atol=1e-6)  # partition of unity


@pytest.mark.parametrize("solver", ["multigrid", "jacobi"])
def test_previews_show_the_iterates_on_kept_and_all_samples(solver):
    ds = make_patches(size=48, seed=2, count=6, noise=0.0)  # an unpainted component
    model = WardModel()
    prop = Propagator(ds, model, PropagationSettings(solver=solver, tol=1e-9,
                                                     reduction=PER_SAMPLE))
    paint = np.flatnonzero(ds.extras["patch"] == 0)[:5]
    kept_iterates, shown, numbers = [], [], []
    inf = prop.influence([Constraint("paint", paint, [])],
                         preview=lambda it, x, res: kept_iterates.append(x.copy()),
                         preview_values=lambda it, v: (shown.append(v.copy()),
                                                       numbers.append(it)))
    kept = inf.system.kept
    assert 0 < len(kept) < ds.n_samples
    first = 0 if solver == "multigrid" else 1  # the multigrid's coarse-corrected start is shown
    iterations = int(inf.result.iterations.max())
    assert numbers == list(range(first, iterations + 1))
    assert len(shown) == len(kept_iterates) == iterations + 1 - first
    assert kept_iterates[-1].shape == (len(kept), 1)
    np.testing.assert_allclose(np.clip(kept_iterates[-1][:, 0], 0, 1), inf.values[0, kept])
    np.testing.assert_array_equal(shown[-1], inf.values)
    assert np.all(shown[0][:, np.setdiff1d(np.arange(ds.n_samples), kept)] == 0)
    # the first iterate is not the end (tol 1e-9), though clipped to [0, 1] it may look so
    assert np.abs(kept_iterates[0] - kept_iterates[-1]).max() > 1e-7


def test_solver_settings_take_the_current_names_map_old_ones_and_refuse_unknown_ones():
    assert PropagationSettings().solver == "multigrid"
    assert PropagationSettings(solver="amg").solver == "multigrid"  # its name before
    assert PropagationSettings(solver="cg").solver == "jacobi"  # the CLI's old flag value
    with pytest.raises(ValueError, match="^unknown solver 'gauss' \\(choose multigrid, pyamg, "
                                         "jacobi, direct, auto\\)$"):
        PropagationSettings(solver="gauss")
