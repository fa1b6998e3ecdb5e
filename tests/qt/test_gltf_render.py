"""An edited glTF renders differently where the edit was, in VTK's own glTF importer."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "plugins"))
from gltf_assets import texture_codes, write_gltf  # noqa: E402

from appedit_viz.materials import load_material, save_material  # noqa: E402

pytestmark = pytest.mark.gui


def render(path: Path) -> np.ndarray:
    import pyvista as pv

    plotter = pv.Plotter(off_screen=True, window_size=(200, 200))
    plotter.import_gltf(str(path))
    plotter.render()  # the importer adds its actors on the first render
    plotter.view_xy()
    image = np.asarray(plotter.screenshot(return_img=True))[..., :3].astype(int)
    plotter.close()
    return image


def test_edited_texels_change_the_rendered_pixels_on_their_side(tmp_path):
    codes = texture_codes(16)
    codes["base"][...] = (180, 180, 180, 255)  # a plain grey quad
    codes["orm"][..., 1:] = (200, 0)  # rough dielectric: the base colour shows
    src = write_gltf(tmp_path / "in", codes, factor_triangle=False)
    ds, _ = load_material(src)
    rows = np.flatnonzero((ds.extras["material"] == 0) & (ds.positions[:, 0] < 0.5))
    params = ds.params.copy()
    params[rows, 1:3] *= 0.2  # the left half turns red
    out = tmp_path / "out" / "red.gltf"
    save_material(out, ds.with_params(params))
    before, after = render(src), render(out)
    changed = np.abs(after - before).sum(axis=2) > 30
    assert changed.sum() > 500, changed.sum()
    cols = np.nonzero(changed)[1]
    width = before.shape[1]
    assert (cols < width // 2).mean() > 0.95  # where the edit was: the quad's left half
    shift = (after - before)[changed].astype(float)
    assert (shift[:, 1] < 0).all() and (shift[:, 2] < 0).all()  # green and blue fell
    assert shift[:, 1].mean() < -15 and abs(shift[:, 0].mean()) < abs(shift[:, 1].mean()) / 3


def test_the_window_lists_a_gltf_assets_materials_and_selects_one(window, tmp_path, qtbot):
    from appedit_viz.model.session import open_source

    src = write_gltf(tmp_path / "in", texture_codes(8))
    window.set_document(open_source(str(src)))
    qtbot.waitUntil(window.idle, timeout=60000)
    panel = window.materials_panel
    assert window.materials_dock.isVisibleTo(window)
    assert [panel.list.item(k).text() for k in range(panel.list.count())] == \
        ["painted  (64 samples)", "plain  (4 samples)"]
    assert "orm.png (G)" in panel.list.item(0).toolTip()
    panel.list.setCurrentRow(1)
    material = window.doc.dataset.extras["material"]
    assert np.array_equal(window.doc.selection.indices, np.flatnonzero(material == 1))
    groups = {box.title() for box in window.edit_panel.findChildren(type(
        window.edit_panel.findChild(object, "group_base_color")))}
    assert {"base_color", "metalness", "roughness"} <= groups
