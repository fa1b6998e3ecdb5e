"""Lasso/box geometry and combine modes, against hand-checked cases."""

from __future__ import annotations

import numpy as np
import pytest

from appedit_viz.analysis.selecting import (
    combine,
    mode_for_modifiers,
    nearest_point,
    points_in_box,
    points_in_polygon,
)


def test_polygon_even_odd_on_a_concave_lasso():
    # an L shape: the notch (1.5, 1.5) is outside, the arms are inside
    poly = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], float)
    pts = np.array([[0.5, 0.5], [1.5, 0.5], [0.5, 1.5], [1.5, 1.5], [3, 3], [-0.1, 0.5]])
    np.testing.assert_array_equal(points_in_polygon(pts, poly),
                                  [True, True, True, False, False, False])


def test_polygon_matches_the_disc_area_on_random_points():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-1, 1, (200_000, 2))
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    circle = np.column_stack([np.cos(t), np.sin(t)]) * 0.8
    inside = points_in_polygon(pts, circle)
    exact = np.hypot(pts[:, 0], pts[:, 1]) < 0.8
    assert np.mean(inside != exact) < 1e-3  # only points on the polygon's chords differ


def test_degenerate_polygon_selects_nothing():
    assert not points_in_polygon(np.zeros((5, 2)), np.array([[0, 0], [1, 1]])).any()


def test_box_uses_any_two_corners():
    pts = np.array([[0, 0], [1, 1], [2, 2], [0.5, 1.5]])
    np.testing.assert_array_equal(points_in_box(pts, (1.5, 2), (0, 0.5)),
                                  [False, True, False, True])


@pytest.mark.parametrize(
    ("mode", "expected"),
    [("replace", [0, 1, 1, 0]), ("add", [1, 1, 1, 0]), ("subtract", [1, 0, 0, 0]),
     ("remove", [1, 0, 0, 0]), ("intersect", [0, 1, 0, 0])],
)
def test_combine_modes(mode, expected):
    cur = np.array([1, 1, 0, 0], bool)
    pick = np.array([0, 1, 1, 0], bool)
    np.testing.assert_array_equal(combine(cur, pick, mode), np.array(expected, bool))


def test_unknown_mode_is_an_error():
    with pytest.raises(ValueError, match="unknown selection mode 'xor'"):
        combine(np.zeros(2, bool), np.zeros(2, bool), "xor")


def test_modifiers_follow_the_convention():
    assert mode_for_modifiers(False, False) == "replace"
    assert mode_for_modifiers(True, False) == "add"
    assert mode_for_modifiers(False, True) == "remove"
    assert mode_for_modifiers(True, True) == "intersect"


def test_nearest_point_respects_the_pick_radius():
    pts = np.array([[0, 0], [10, 0], [10, 10]], float)
    assert nearest_point(pts, (9, 1), 3) == 1
    assert nearest_point(pts, (5, 5), 3) is None
