"""Quantised data: copies of one appearance split the graph, and the user is told."""

from __future__ import annotations

import numpy as np

from appedit_viz.core.duplicates import copies_hint, copy_counts
from appedit_viz.core.graph import GraphSettings, build_graph


def quantised_line(levels: int = 40, copies: int = 60, seed: int = 0) -> np.ndarray:
    """``levels`` appearances along a curve in 15-D, each repeated about ``copies``
    times, in random sample order: an 8-bit texture in miniature."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, levels)
    basis = rng.normal(size=(2, 15))
    values = np.outer(np.cos(2 * t), basis[0]) + np.outer(np.sin(3 * t), basis[1])
    counts = rng.integers(copies // 2, 2 * copies, levels)
    points = np.repeat(values, counts, axis=0).astype(np.float32)
    return points[rng.permutation(len(points))]


def test_copy_counts_are_exact_on_repeated_rows():
    points = quantised_line(levels=7, copies=20)
    _, exact = np.unique(points, axis=0, return_counts=True)
    assert copy_counts(points) == (7, int(exact.max()))
    rng = np.random.default_rng(1)
    assert copy_counts(rng.random((500, 4))) == (500, 1)
    assert copy_counts(np.zeros((3, 5), dtype=np.float32)) == (1, 3)


def test_copies_split_the_graph_and_the_hint_says_why():
    points = quantised_line()
    g = build_graph(points, GraphSettings(neighbors=10, knn="exact"))
    assert g.n_components >= 40  # each appearance's copies find only each other
    assert g.stats["distinct"] == 40 and g.stats["most_copies"] > 10
    hint = g.hint()
    assert "only 40 distinct appearances" in hint and "larger alpha" in hint
    assert f"{g.n_components} components" in hint
    positions = np.random.default_rng(2).random((len(points), 3))
    joined = build_graph(points, GraphSettings(neighbors=10, knn="exact", alpha=0.9),
                         positions=positions)
    assert joined.n_components == 1 and joined.hint() == ""  # the way out it names


def test_no_hint_for_data_without_crowds_of_copies():
    rng = np.random.default_rng(3)
    g = build_graph(rng.random((800, 6)).astype(np.float32), GraphSettings(knn="exact"))
    assert g.hint() == "" and g.stats["most_copies"] == 1
    assert copies_hint(100, 3, 90, 2, 10) == ""  # split, but not by copies
