"""The solver tests' Laplacian: of the stand-in ``case`` (tests/conftest.py)."""

import pytest

from appedit_viz.core.propagation import Propagator


@pytest.fixture(scope="module")
def laplacian(case):
    """The Laplacian of the case's appearance graph (default settings)."""
    return Propagator(case.dataset, case.model).graph().laplacian()
