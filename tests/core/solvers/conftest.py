"""The solver tests' data: the benchmark's clustered stand-in, small, with three dabs."""

import pytest

from appedit_viz.core.propagation import Propagator
from benchmarks.data import make_strokes, standin_case


@pytest.fixture(scope="module")
def case():
    return standin_case("tiny", 2500, seed=4)


@pytest.fixture(scope="module")
def strokes(case):
    return make_strokes(case.dataset, count=3)


@pytest.fixture(scope="module")
def laplacian(case):
    """The Laplacian of the case's appearance graph (default settings)."""
    return Propagator(case.dataset, case.model).graph().laplacian()
