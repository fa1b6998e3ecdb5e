"""Shared fixtures of the core's tests: a small graph with three components."""

import numpy as np
import pytest

from appedit_viz.core.graph import GraphSettings, build_graph


@pytest.fixture(scope="module")
def graph():
    """Three well-separated clusters of 400 points: three components."""
    rng = np.random.default_rng(4)
    centres = np.array([[0, 0, 0], [10, 0, 0], [0, 10, 0]], dtype=float)
    pts = np.vstack([c + rng.normal(size=(400, 3)) for c in centres]).astype(np.float32)
    return build_graph(pts, GraphSettings(neighbors=10, knn="exact"))


def _constraints_on(graph, per_component=(0, 1)):
    """Two constraints in each listed component (cluster), disjoint samples."""
    out = [[], []]
    for comp in per_component:
        members = np.flatnonzero(graph.components == comp)
        out[0].extend(members[:5])
        out[1].extend(members[-5:])
    return [np.array(c) for c in out]


@pytest.fixture
def constraints_on():
    return _constraints_on
