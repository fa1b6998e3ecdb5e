"""Every propagation method behind the one interface: shapes, sums, edits, exact cases."""

from __future__ import annotations

import numpy as np
import pytest

from appedit_viz.core.edits import Constraint
from appedit_viz.core.errors import InputError
from appedit_viz.core.methods.appprop import AppPropMethod, nystrom_factor
from appedit_viz.core.methods.base import PropagationMethod
from appedit_viz.core.methods.clustering import CMeansMethod, KMeansMethod
from appedit_viz.core.methods.factorisation import FactorisationMethod
from appedit_viz.core.methods.image_space import lumabrush
from appedit_viz.core.methods.scoring import claimed_labels, score
from appedit_viz.core.propagation import Propagator
from appedit_viz.plugins import REGISTRY, brdf_model, propagation_method

BUILT_IN = {"appwand", "kmeans", "cmeans", "factorisation", "image-space", "appprop"}


@pytest.fixture(scope="module")
def patches():
    from appedit_builtins.demos.patches import make_patches

    data = make_patches(size=48, seed=3, count=6)
    model = brdf_model(data.model, data.param_names)
    labels = data.extras["labels"]
    rng = np.random.default_rng(1)
    constraints = [Constraint(f"m{k}", rng.choice(np.flatnonzero(labels == k), 6, replace=False))
                   for k in (0, 1)]
    return data, model, labels, constraints


@pytest.fixture(scope="module")
def propagator(patches):
    data, model, _, _ = patches
    return Propagator(data, model)


def test_built_in_methods_are_registered_through_entry_points():
    assert set(REGISTRY.names("method")) >= BUILT_IN
    for name in BUILT_IN:
        method = propagation_method(name)
        assert isinstance(method, PropagationMethod) and method.name == name


@pytest.mark.parametrize("name", sorted(BUILT_IN))
def test_influences_have_the_interface_shape_and_sum_to_one_where_promised(
        name, patches, propagator):
    data, _, _, constraints = patches
    inf = propagation_method(name).influence(propagator, constraints)
    assert inf.values.shape == (2, data.n_samples)
    assert inf.values.dtype == np.float64
    assert np.isfinite(inf.values).all()
    assert inf.values.min() >= 0.0 and inf.values.max() <= 1.0
    assert inf.names == ["m0", "m1"] and inf.method == name
    if type(propagation_method(name)).sums_to_one:
        reached = inf.values.max(axis=0) > 0
        assert reached.mean() > 0.99
        np.testing.assert_allclose(inf.values[:, reached].sum(axis=0), 1.0, atol=1e-5)
    # every edit path takes it unchanged: (N, P) edited parameters
    edited = propagator.apply([Constraint(c.name, c.samples) for c in constraints], inf)
    assert edited.shape == data.params.shape


def test_appwand_method_is_the_propagators_own_solve(patches):
    data, model, _, constraints = patches
    direct = Propagator(data, model).influence(constraints)
    inf = propagation_method("appwand").influence(Propagator(data, model), constraints)
    np.testing.assert_array_equal(inf.values, direct.values)
    assert inf.native is not None and inf.details["converged"]


def test_kmeans_recovers_two_well_separated_materials_exactly(patches, propagator):
    _, _, labels, constraints = patches
    inf = KMeansMethod().influence(propagator, constraints)
    np.testing.assert_array_equal(inf.assignment(), labels)
    assert set(np.unique(inf.values)) == {0.0, 1.0}


def test_cmeans_memberships_sum_to_one_and_harden_towards_kmeans(patches, propagator):
    _, _, labels, constraints = patches
    soft = CMeansMethod(m=2.0).influence(propagator, constraints)
    np.testing.assert_allclose(soft.values.sum(axis=0), 1.0, atol=1e-12)
    assert soft.values.min() > 0.0 and soft.values.max() < 1.0  # fuzzy, not hard
    hard = CMeansMethod(m=1.05).influence(propagator, constraints)
    np.testing.assert_array_equal(hard.assignment(), labels)


def test_factorisation_keeps_painted_samples_in_their_constraint(patches, propagator):
    _, _, _, constraints = patches
    inf = FactorisationMethod(iterations=4).influence(propagator, constraints)
    for c, con in enumerate(constraints):
        np.testing.assert_allclose(inf.values[c, con.samples], 1.0)
    assert inf.details["relative_residual"] < 0.5


def test_appprop_woodbury_solve_equals_a_dense_solve_of_its_system(patches, propagator):
    _, _, _, constraints = patches
    method = AppPropMethod(samples=40, seed=2)
    inf = method.influence(propagator, constraints)
    f = np.asarray(propagator.features().vectors, dtype=np.float64)
    n = len(f)
    columns = np.sort(np.random.default_rng(2).choice(n, size=40, replace=False))
    g = nystrom_factor(f, None, columns, 0.1, 0.0)
    z = g @ g.T
    w = np.zeros(n)
    rhs_w = np.zeros((n, 2))
    for c, con in enumerate(constraints):
        w[con.samples] = 1.0
        rhs_w[con.samples, c] = 1.0
    lam = w.sum() / n
    a = np.diag(z @ w + 2 * lam * z.sum(axis=1)) - 2 * lam * z
    dense = np.clip(np.linalg.solve(a, z @ rhs_w).T, 0, 1)
    np.testing.assert_allclose(inf.values, dense, atol=1e-6)


def test_lumabrush_adds_exactly_the_samples_within_the_threshold():
    log_l = np.array([0.0, 0.05, 0.2, 1.0, 1.04, 2.0])
    grown, added = lumabrush(log_l, [np.array([0]), np.array([3])], 0.1)
    np.testing.assert_array_equal(grown[0], [0, 1])
    np.testing.assert_array_equal(grown[1], [3, 4])
    assert added == 2


def test_options_are_validated_strictly():
    with pytest.raises(InputError, match="must be an integer"):
        AppPropMethod(samples=True)
    with pytest.raises(InputError, match=r"must be in \[2, 100000\]"):
        AppPropMethod(samples=1)
    with pytest.raises(InputError, match="no option 'sample'"):
        AppPropMethod.from_strings(["sample=3"])
    with pytest.raises(InputError, match="must be a number"):
        CMeansMethod.from_strings(["m=soft"])
    assert CMeansMethod.from_strings(["m=1.5"]).settings["m"] == 1.5
    with pytest.raises(InputError, match="exceeds the number of samples"):
        AppPropMethod(samples=500).check(100, [Constraint("a", [1])])


def test_scoring_lets_one_constraint_claim_several_regions():
    labels = np.array([0, 0, 1, 1, 2, 2])
    cons = [Constraint("one", [0, 2]), Constraint("two", [4])]
    assert claimed_labels(labels, cons) == {0: 0, 1: 0, 2: 1}
    result = score(np.array([0, 0, 0, 1, 1, -1]), labels, cons)
    assert result["per_class"]["1"]["accuracy"] == 0.5
    assert result["per_class"]["2"]["accuracy"] == 0.5
    assert result["worst_accuracy"] == 0.5 and result["accuracy"] == pytest.approx(4 / 6)
