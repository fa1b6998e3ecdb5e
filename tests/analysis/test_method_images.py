"""Influence pictures of ``appedit-viz compare``: grids as themselves, meshes through uv."""

from __future__ import annotations

import numpy as np

from appedit_viz.analysis.influence import colormap_lut
from appedit_viz.analysis.method_images import influence_image, raster_side
from appedit_viz.core.dataset import MaterialDataset


def _dataset(**layout) -> MaterialDataset:
    n = len(layout.get("uv", np.zeros((12, 2))))
    return MaterialDataset(model="ward", param_names=("kd_r", "kd_g", "kd_b", "ks", "alpha"),
                           params=np.tile([0.5, 0.5, 0.5, 0.1, 0.2], (n, 1)),
                           positions=np.random.default_rng(0).random((n, 3)), **layout)


def test_grid_pixels_are_the_samples_through_the_colour_map():
    data = _dataset(grid_shape=(3, 4))
    values = np.linspace(0, 1, 12)
    img = influence_image(data, values)
    lut = colormap_lut("viridis")
    assert img.shape == (3, 4, 3)
    np.testing.assert_array_equal(img.reshape(-1, 3), lut[np.rint(values * 255).astype(int)])


def test_mesh_is_drawn_through_uv_with_v_up_and_empty_pixels_black():
    side = raster_side(12)
    assert side == 64
    uv = np.array([[0.0, 0.0], [1.0, 1.0]] * 6)
    values = np.array([0.0, 1.0] * 6)
    img = influence_image(_dataset(uv=uv, faces=np.array([[0, 1, 2]])), values)
    lut = colormap_lut("viridis")
    assert img.shape == (side, side, 3)
    np.testing.assert_array_equal(img[side - 1, 0], lut[0])  # uv (0, 0): bottom left
    np.testing.assert_array_equal(img[0, side - 1], lut[255])  # uv (1, 1): top right
    assert (img.reshape(-1, 3).sum(axis=1) == 0).sum() == side * side - 2
