"""Eq. 4: the system is SPD on the painted components; bad constraints are refused."""

import numpy as np
import pytest

from appedit_viz.core.system import build_system


def test_the_system_is_spd_on_the_painted_components(graph, constraints_on):
    assert graph.n_components == 3
    system = build_system(graph, constraints_on(graph))
    a = system.matrix.toarray()
    assert np.allclose(a, a.T)
    assert np.linalg.eigvalsh(a).min() > 1e-10
    assert len(system.kept) == 800
    assert list(system.unconstrained_components) == [2]
    assert system.unconstrained_samples == 400


def test_overlapping_or_empty_constraints_are_rejected(graph):
    with pytest.raises(ValueError, match="sample 3 is in constraints 0 and 1"):
        build_system(graph, [np.array([1, 2, 3]), np.array([3, 4])])
    with pytest.raises(ValueError):
        build_system(graph, [])
    with pytest.raises(ValueError, match="outside"):
        build_system(graph, [np.array([graph.n_samples])])


def test_the_painted_size_check_rejects_exactly_what_the_per_sample_check_rejects():
    from appedit_viz.core.system import check_disjoint, check_disjoint_painted

    rng = np.random.default_rng(4)
    n = 200
    for _ in range(200):
        sets = [np.unique(rng.integers(-2 if rng.random() < 0.1 else 0, n + 1, rng.integers(0, 9)))
                for _ in range(rng.integers(1, 4))]
        try:
            check_disjoint(sets, n)
            expected = None
        except ValueError as err:
            expected = str(err).split(" is in ")[-1] if " is in " in str(err) else str(err)
        try:
            check_disjoint_painted(sets, n)
            got = None
        except ValueError as err:
            got = str(err).split(" is in ")[-1] if " is in " in str(err) else str(err)
        assert (got is None) == (expected is None), (sets, got, expected)
        if expected is not None and "outside" in expected:
            assert got == expected
