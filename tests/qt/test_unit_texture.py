"""A texture drawn through its units: the fragment shader's picture, read back from GL.

``MaterialActor.show_units`` draws each texel as its unit's palette colour, tinted by
its label; the pixels rendered (software OpenGL under Xvfb, one texel per pixel) must
be that picture, and a palette or label change must change exactly its texels.
"""

from __future__ import annotations

import numpy as np
import pytest

from appedit_viz.render.shading import overlay

ROWS, COLS, UNITS = 96, 128, 700


@pytest.fixture
def plane():
    import pyvista as pv

    from appedit_viz.render.actors import MaterialActor
    from appedit_viz.render.geometry import SurfaceGeometry

    plotter = pv.Plotter(window_size=(COLS, ROWS), off_screen=False)
    geometry = SurfaceGeometry("grid", np.arange(ROWS * COLS), grid_shape=(ROWS, COLS),
                               extent=(float(COLS), float(ROWS)))
    actor = MaterialActor(plotter, geometry)
    cam = plotter.camera
    cam.ParallelProjectionOn()
    cam.SetFocalPoint(COLS / 2, ROWS / 2, 0.0)
    cam.SetPosition(COLS / 2, ROWS / 2, 500.0)
    cam.SetViewUp(0.0, 1.0, 0.0)
    cam.SetParallelScale(ROWS / 2)
    plotter.renderer.ResetCameraClippingRange()
    plotter.show(auto_close=False, interactive=False)
    yield plotter, actor
    plotter.close()


def drawn(plotter) -> np.ndarray:
    """(ROWS * COLS, 3) pixels, texture row 0 (the image's top) first."""
    plotter.render()
    return plotter.screenshot(return_img=True)[:, :, :3].reshape(-1, 3).astype(int)


def test_the_unit_drawn_texture_is_its_palette_through_the_index_with_the_tint(plane):
    from appedit_viz.render.texel_shading import TexelUnits

    plotter, actor = plane
    rng = np.random.default_rng(2)
    unit_of = rng.integers(0, UNITS, ROWS * COLS)
    unit_of[:3] = [UNITS - 1, 256, 65]  # the index's second byte is read too
    units = TexelUnits(unit_of=unit_of, sample=np.arange(UNITS), normals=np.zeros((UNITS, 3)))
    palette = rng.integers(0, 256, (UNITS, 3)).astype(np.uint8)
    labels = np.where(rng.random(ROWS * COLS) < 0.3, rng.integers(0, 3, ROWS * COLS), -1)
    colours = np.array([[1.0, 0.2, 0.1], [0.1, 0.9, 0.3], [0.25, 0.35, 1.0]])
    actor.show_units(units.index_words(), palette, labels, colours)
    expected = overlay(palette[unit_of], labels, colours)
    np.testing.assert_array_equal(actor.texel_rgb(), expected)
    first = drawn(plotter)
    # untinted texels exactly; the tint's blend (its colour held in bytes) within one level
    np.testing.assert_array_equal(first[labels < 0], expected[labels < 0])
    assert np.abs(first - expected).max() <= 1
    # a pass's new unit colours: exactly those units' texels change on screen
    moved = np.arange(0, UNITS, 7)
    palette = palette.copy()
    palette[moved] = 255 - palette[moved]
    actor.set_unit_colours(palette)
    second = drawn(plotter)
    hit = np.isin(unit_of, moved)
    assert (second[hit] != first[hit]).any(axis=1).mean() > 0.99
    np.testing.assert_array_equal(second[~hit], first[~hit])
    # a stroke's labels: exactly its texels change
    rows = np.arange(40 * COLS, 41 * COLS)
    fresh = np.full(rows.size, 1)
    keep = labels[rows] != 1
    actor.set_labels_rows(rows, fresh, colours)
    labels[rows] = fresh
    third = drawn(plotter)
    np.testing.assert_array_equal(actor.texel_rgb(), overlay(palette[unit_of], labels, colours))
    assert np.abs(third - actor.texel_rgb()).max() <= 1
    changed = (third != second).any(axis=1)
    assert changed[rows[keep]].mean() > 0.99 and not changed[np.setdiff1d(
        np.arange(ROWS * COLS), rows)].any()
    # per-texel colours again: drawn as given, exactly
    flat = rng.integers(0, 256, (ROWS * COLS, 3)).astype(np.uint8)
    actor.set_colours(flat)
    assert not actor.shows_units
    np.testing.assert_array_equal(drawn(plotter), flat)
