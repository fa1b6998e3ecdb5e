"""The benchmark tests' data: a small clustered stand-in with three dabs."""

import pytest

from benchmarks.data import make_strokes, standin_case


@pytest.fixture(scope="module")
def case():
    return standin_case("tiny", 2500, seed=4)


@pytest.fixture(scope="module")
def strokes(case):
    return make_strokes(case.dataset, count=3)
