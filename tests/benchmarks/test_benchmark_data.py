"""The benchmark's data: a clustered, shuffled stand-in; disjoint dabs; demo fallback."""

import numpy as np
import pytest

from appedit_viz.core.errors import InputError
from benchmarks import data
from benchmarks.data import added_stroke, clustered_standin, load_case


def test_standin_is_clustered_valid_and_reproducible(case):
    again = clustered_standin(2500, seed=4)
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
    more = added_stroke(case, strokes, ref)
    assert set(strokes[0]) < set(more[0]) and len(more[0]) == 20
    assert len(np.unique(np.concatenate(more))) == 40
    assert all(np.array_equal(a, b) for a, b in zip(more[1:], strokes[1:], strict=True))


def test_an_unknown_dataset_is_a_one_line_input_error():
    with pytest.raises(InputError, match="unknown dataset 'nope'"):
        load_case("nope")


def test_a_demo_that_fails_falls_back_to_the_standin(monkeypatch):
    import appedit_viz.plugins as plugins

    def broken(name):
        def make():
            raise RuntimeError("not written yet")
        return make

    monkeypatch.setattr(plugins, "demo_generator", broken)
    messages = []
    monkeypatch.setitem(data.PAPER_SIZES, "maple", 1500)
    case = load_case("maple", messages.append)
    assert case.dataset.n_samples == 1500
    assert "unavailable" in case.source and "not written yet" in messages[0]
