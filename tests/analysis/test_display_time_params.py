"""Influence colours, the timeline and the typed parameters."""

from __future__ import annotations

import json

import numpy as np
import pytest

from appedit_viz.analysis.influence import (
    UNREACHED,
    categorical_colours,
    colormap_lut,
    dominant,
    dominant_colours,
    map_scalars,
    normalise,
)
from appedit_viz.analysis.params import AnalysisParams
from appedit_viz.analysis.timeline import Timeline, frame_mask


def test_colormap_ends_are_the_published_viridis_values():
    lut = colormap_lut("viridis")
    np.testing.assert_array_equal(lut[0], [68, 1, 84])
    np.testing.assert_array_equal(lut[-1], [253, 231, 37])
    # perceptually uniform maps increase monotonically in lightness
    lum = lut.astype(float) @ [0.2126, 0.7152, 0.0722]
    assert np.all(np.diff(lum) > -1.0)


def test_map_scalars_honours_limits():
    lut = colormap_lut("magma")
    out = map_scalars(np.array([-1.0, 0.2, 0.6, 2.0]), 0.2, 0.6, "magma")
    np.testing.assert_array_equal(out, lut[[0, 0, -1, -1]])
    with pytest.raises(ValueError, match="vmax > vmin"):
        map_scalars(np.zeros(2), 1.0, 1.0, "magma")
    with pytest.raises(ValueError, match="unknown colour map"):
        colormap_lut("jet")


def test_map_scalars_picks_the_nearest_table_entry_of_the_normalised_value():
    """The in-place, word-gather mapping equals the definition: the table row nearest to
    ``normalise(v) * (entries - 1)``, for float32 and float64 input and any limits."""
    rng = np.random.default_rng(5)
    lut = colormap_lut("viridis")
    for dtype in (np.float32, np.float64):
        v = rng.normal(0.4, 0.5, 50_000).astype(dtype)
        for lo, hi in ((0.0, 1.0), (0.2, 0.7), (-1.0, 3.0), (0.0, 1e-3)):
            expected = lut[np.rint(normalise(v, lo, hi) * (len(lut) - 1)).astype(np.int64)]
            out = map_scalars(v, lo, hi, "viridis")
            assert out.shape == (len(v), 3) and out.flags.c_contiguous
            np.testing.assert_array_equal(out, expected)


def test_dominant_picks_the_largest_influence_and_marks_unreached():
    u = np.array([[0.9, 0.1, 0.0], [0.2, 0.7, 0.0]])
    arg, best = dominant(u)
    np.testing.assert_array_equal(arg, [0, 1, -1])
    np.testing.assert_allclose(best, [0.9, 0.7, 0.0])
    rgb = dominant_colours(u, np.array([[1.0, 0, 0], [0, 1.0, 0]]), floor=0.0)
    np.testing.assert_array_equal(rgb, [[230, 0, 0], [0, 178, 0], UNREACHED])


def test_categorical_colours_are_distinct_and_stable():
    lab = np.array([0, 1, 2, 1, -1])
    c = categorical_colours(lab)
    assert len({tuple(v) for v in c[:3]}) == 3
    np.testing.assert_array_equal(c[1], c[3])
    np.testing.assert_array_equal(c[4], UNREACHED)
    np.testing.assert_array_equal(categorical_colours(lab), c)


def test_timeline_steps_loops_and_stops():
    t = Timeline(3)
    assert [t.step(1), t.step(1), t.step(1)] == [1, 2, 0]
    assert t.step(-1) == 2
    t.loop = False
    assert t.step(5) == 2 and t.step(-9) == 0
    t.frame, t.playing = 1, True
    assert t.tick() == 2 and t.tick() == 2 and not t.playing
    t.set_fps(25)
    assert t.interval_ms == 40
    with pytest.raises(ValueError):
        t.set_fps(0)
    assert not Timeline(1).toggle()


def test_frame_mask_selects_one_frame(patches_small):
    from appedit_viz.core.dataset import MaterialDataset

    ds = patches_small
    n = ds.n_samples
    stacked = MaterialDataset(
        ds.model, ds.param_names, np.vstack([ds.params] * 2), np.vstack([ds.positions] * 2),
        frame=np.repeat([0, 1], n), frame_times=np.array([0.0, 1.0]), grid_shape=ds.grid_shape,
    )
    m = frame_mask(stacked, 1)
    assert m.sum() == n and m[n:].all() and not m[:n].any()


def test_params_round_trip_and_reject_unknown_keys():
    p = AnalysisParams.from_json({"influence": {"colormap": "magma", "camera_link": False},
                                  "embedding": {"dims": 3, "axes": [0, 2, 4]}})
    assert p.influence.colormap == "magma" and p.embedding.axes == [0, 2, 4]
    again = AnalysisParams.from_json(json.loads(json.dumps(p.to_json())))
    assert again == p
    with pytest.raises(ValueError, match="unknown key 'colourmap'"):
        AnalysisParams.from_json({"influence": {"colourmap": "magma"}})
    with pytest.raises(ValueError, match="colormap must be one of"):
        AnalysisParams.from_json({"influence": {"colormap": "jet"}})
    with pytest.raises(ValueError, match="bad value"):
        AnalysisParams.from_json({"influence": {"camera_link": "yes"}})
    with pytest.raises(ValueError, match="vmax must exceed"):
        p.merged({"influence": {"vmin": 2.0}})
