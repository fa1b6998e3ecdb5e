"""The screen-space brush index agrees with a brute-force swept-brush test."""

from __future__ import annotations

import numpy as np

from appedit_viz.render.picking import ScreenIndex, segment_distance2


def test_swept_brush_from_the_index_matches_brute_force():
    rng = np.random.default_rng(4)
    display = np.column_stack([rng.uniform(-20, 420, 20000), rng.uniform(-20, 320, 20000),
                               rng.uniform(0, 1, 20000)])
    valid = rng.random(20000) > 0.2
    index = ScreenIndex(display, valid, (400, 300), cell=12.0)
    for _ in range(50):
        a, b = tuple(rng.uniform(0, 400, 2)), tuple(rng.uniform(0, 300, 2))
        r = float(rng.uniform(2, 40))
        got = index.pick_segment(a, b, r)
        inside = (display[:, 0] >= 0) & (display[:, 0] < 400) & (display[:, 1] >= 0) \
            & (display[:, 1] < 300)
        want = np.flatnonzero(valid & inside & (segment_distance2(display, a, b) <= r * r))
        assert np.array_equal(got, want)


def test_segment_distance_is_the_distance_to_the_nearest_point_of_the_segment():
    pts = np.array([[0.0, 5.0], [10.0, 0.0], [-3.0, 4.0], [15.0, 0.0]])
    d2 = segment_distance2(pts, (0.0, 0.0), (10.0, 0.0))
    assert np.allclose(d2, [25.0, 0.0, 25.0, 25.0])
    assert np.allclose(segment_distance2(pts, (1.0, 1.0), (1.0, 1.0))[0], 1 + 16)


def test_a_short_brush_on_big_texels_picks_the_texel_under_the_end():
    display = np.array([[10.0, 10.0, 0.5], [40.0, 10.0, 0.5]])
    index = ScreenIndex(display, np.ones(2, bool), (50, 20), cell=8.0)
    assert index.pick_segment((36.0, 12.0), (36.0, 12.0), 2.0, pitch=30.0).tolist() == [1]
    assert index.pick_segment((25.0, 10.0), (25.0, 10.0), 2.0).tolist() == []
