"""Shared fixtures: small real datasets and the location of ../shared."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = (REPO / ".." / "shared").resolve()


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data`` beside the checkout; tests that need it skip without it."""
    path = SHARED / "data"
    if not path.is_dir():
        pytest.skip("../shared/data is not present")
    return path


@pytest.fixture(scope="session")
def patches_small():
    """The two-material patches demo at 64 x 64 with its ground truth."""
    from appedit_builtins.demos.patches import make_patches

    return make_patches(size=64, seed=3, count=8)


@pytest.fixture(scope="module")
def case():
    """The benchmark's clustered Ward stand-in, small (the solver and benchmark tests)."""
    from benchmarks.data import standin_case

    return standin_case("tiny", 2500, seed=4)


@pytest.fixture(scope="module")
def strokes(case):
    """Three disjoint dabs on ``case``, as the benchmark paints them."""
    from benchmarks.data import make_strokes

    return make_strokes(case.dataset, count=3)
