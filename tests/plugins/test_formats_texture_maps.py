"""SVBRDF map folders: naming conventions, both workflows, precision, bad maps."""

from __future__ import annotations

import json
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from appedit_builtins.texture_maps import (
    LUMA,
    TextureMapFormat,
    map_role,
    read_png16,
    srgb_to_linear,
    write_png16,
)
from appedit_viz.core.errors import InputError
from appedit_viz.materials import check_material, load_material
from appedit_viz.plugins import format_for

SHARED = Path(__file__).resolve().parents[2] / ".." / "shared"
METAL030 = SHARED / "data" / "ambientcg_metal030"


def write8(path: Path, values) -> None:
    iio.imwrite(path, np.asarray(values, dtype=np.uint8))


@pytest.mark.parametrize(("name", "role"), [
    ("Metal030_1K_Color.jpg", "base"), ("Metal030_1K_Metalness.jpg", "metal"),
    ("Metal030_1K_Roughness.jpg", "rough"), ("Metal030_1K_NormalGL.jpg", "normal"),
    ("Metal030_1K_Displacement.jpg", "ignored"), ("Metal030_1K_AmbientOcclusion.jpg", "ignored"),
    ("rock_BaseColor.png", "base"), ("T_Brick_Albedo.PNG", "base"), ("wood_metallic.png", "metal"),
    ("paint_Glossiness.tif", "gloss"), ("diffuse.png", "diffuse"), ("specular.png", "specular"),
    ("normals.png", "normal"), ("metal_plate_roughness.png", "rough"), ("frame_001.png", None),
])
def test_map_names_are_recognised(name, role):
    assert map_role(Path(name))[0] == role


def test_directx_normals_are_recognised():
    assert map_role(Path("x_NormalDX.png")) == ("normal", "dx")
    assert map_role(Path("x_normal_dx.png")) == ("normal", "dx")
    assert map_role(Path("x_NormalGL.png")) == ("normal", "gl")


def test_metalness_workflow_values(tmp_path):
    base = np.array([[[200, 100, 50], [10, 20, 30]]], dtype=np.uint8)  # 1 x 2 texels
    write8(tmp_path / "m_basecolor.png", base)
    write8(tmp_path / "m_metallic.png", [[255, 0]])
    write8(tmp_path / "m_roughness.png", [[128, 255]])
    ds = TextureMapFormat().read(tmp_path)
    lin = srgb_to_linear(base[0] / 255.0)
    # texel 0: metal -> kd 0, F0 = base colour
    f0 = lin[0] @ LUMA
    ks = np.clip(lin[0] / f0, 0, 1)
    np.testing.assert_allclose(ds.params[0], [0, 0, 0, *ks, (128 / 255) ** 2, f0], atol=1e-12)
    # texel 1: dielectric -> kd = base, F0 = 0.04 grey, rough clipped to 1
    np.testing.assert_allclose(ds.params[1], [*lin[1], 1, 1, 1, 1.0, 0.04], atol=1e-12)
    assert ds.grid_shape == (1, 2) and ds.model == "cook_torrance"
    np.testing.assert_allclose(ds.uv, [[0.25, 0.5], [0.75, 0.5]])
    np.testing.assert_allclose(ds.positions, [[0.25, 0.25, 0], [0.75, 0.25, 0]])


def test_specular_workflow_with_gloss_and_dx_normals(tmp_path):
    write8(tmp_path / "Diffuse.PNG", [[[255, 0, 0]]])
    write8(tmp_path / "specular.png", [[[60, 60, 60]]])
    write8(tmp_path / "gloss.png", [[204]])
    write8(tmp_path / "normal_dx.png", [[[128, 64, 255]]])
    ds = TextureMapFormat().read(tmp_path)
    spec = srgb_to_linear(60 / 255.0)
    np.testing.assert_allclose(ds.params[0], [1, 0, 0, 1, 1, 1, (1 - 0.8) ** 2, spec],
                               atol=1e-12)
    n = np.array([128, 64, 255]) / 255.0 * 2 - 1
    n[1] = -n[1]
    np.testing.assert_allclose(ds.extras["normals"][0], n / np.linalg.norm(n), atol=1e-12)


def test_max_size_box_filters_in_linear_space(tmp_path):
    colour = np.zeros((8, 6, 3), dtype=np.uint8)
    colour[::2] = 255  # alternate white and black rows
    write8(tmp_path / "albedo.png", colour)
    ds = TextureMapFormat().read(tmp_path, max_size=4)
    assert ds.grid_shape == (4, 3)
    np.testing.assert_allclose(ds.params[:, :3], 0.5, atol=1e-12)  # linear mean, not sRGB


def test_bad_options_are_input_errors(tmp_path):
    write8(tmp_path / "albedo.png", np.zeros((2, 2, 3)))
    with pytest.raises(InputError, match=rf"{tmp_path.name}: max_size must be a positive"):
        TextureMapFormat().read(tmp_path, max_size=0)
    with pytest.raises(InputError, match=r"unknown option\(s\) size"):
        TextureMapFormat().read(tmp_path, size=4)


def test_round_trip_through_16bit_pngs_and_sidecar(tmp_path):
    rng = np.random.default_rng(0)
    rows, cols = 5, 7
    (tmp_path / "src").mkdir()
    write8(tmp_path / "src" / "x_color.png", rng.integers(0, 256, (rows, cols, 3)))
    write8(tmp_path / "src" / "x_metalness.png", rng.integers(0, 256, (rows, cols)))
    write8(tmp_path / "src" / "x_roughness.png", rng.integers(0, 256, (rows, cols)))
    write8(tmp_path / "src" / "x_normal.png", rng.integers(0, 256, (rows, cols, 3)))
    fmt = TextureMapFormat()
    ds = fmt.read(tmp_path / "src")
    fmt.write(tmp_path / "out", ds)
    meta = json.loads((tmp_path / "out" / "appedit_maps.json").read_text())
    assert meta["shape"] == [rows, cols]
    back = fmt.read(tmp_path / "out")
    assert back.grid_shape == ds.grid_shape
    err = np.abs(back.params - ds.params).max(axis=0)
    assert err.max() < 2e-5, err
    assert np.abs(back.extras["normals"] - ds.extras["normals"]).max() < 5e-5
    assert np.array_equal(back.uv, ds.uv) and np.array_equal(back.positions, ds.positions)
    assert iio.imread(tmp_path / "out" / "roughness.png").dtype == np.uint16


def test_png16_reader_undoes_every_filter(tmp_path):
    vtk_png = pytest.importorskip("vtkmodules.vtkIOImage")
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonDataModel import vtkImageData

    rng = np.random.default_rng(1)
    img = np.cumsum(rng.integers(0, 900, (9, 11, 3)), axis=1).astype(np.uint16)  # smooth-ish
    data = vtkImageData()
    data.SetDimensions(11, 9, 1)
    data.GetPointData().SetScalars(numpy_to_vtk(img[::-1].reshape(-1, 3), deep=True))
    writer = vtk_png.vtkPNGWriter()  # libpng: adaptive Sub/Up/Average/Paeth filters
    writer.SetFileName(str(tmp_path / "f.png"))
    writer.SetInputData(data)
    writer.Write()
    assert np.array_equal(read_png16(tmp_path / "f.png"), img)
    write_png16(tmp_path / "own.png", img / 65535.0)
    assert np.array_equal(read_png16(tmp_path / "own.png"), img)


def test_exr_maps_are_linear(tmp_path):
    exr = pytest.importorskip("OpenEXR")
    pixels = np.array([[[0.5, 0.25, 0.125]]], dtype=np.float32)
    header = {"compression": exr.ZIP_COMPRESSION, "type": exr.scanlineimage}
    exr.File(header, {"RGB": pixels}).write(str(tmp_path / "albedo.exr"))
    ds = TextureMapFormat().read(tmp_path)
    np.testing.assert_allclose(ds.params[0, :3], [0.5, 0.25, 0.125])
    bad = pixels.copy()
    bad[0, 0, 1] = np.nan
    exr.File(header, {"RGB": bad}).write(str(tmp_path / "albedo.exr"))
    with pytest.raises(InputError, match=r"albedo\.exr: the image has non-finite values"):
        TextureMapFormat().read(tmp_path)


def test_missing_colour_map_names_the_folder(tmp_path):
    write8(tmp_path / "x_roughness.png", [[1, 2]])
    with pytest.raises(InputError, match=rf"{tmp_path.name}: no base colour or diffuse map"):
        TextureMapFormat().read(tmp_path)


def test_mismatched_sizes_name_the_odd_map(tmp_path):
    write8(tmp_path / "a_color.png", np.zeros((4, 4, 3)))
    write8(tmp_path / "a_roughness.png", np.zeros((4, 5)))
    with pytest.raises(InputError, match=r"a_roughness\.png: map is 5x4 but a_color\.png is 4x4"):
        TextureMapFormat().read(tmp_path)


def test_truncated_map_names_the_file(tmp_path):
    write8(tmp_path / "a_color.png", np.random.default_rng(2).integers(0, 255, (32, 32, 3)))
    blob = (tmp_path / "a_color.png").read_bytes()
    (tmp_path / "a_color.png").write_bytes(blob[: len(blob) // 2])
    with pytest.raises(InputError, match=r"a_color\.png: cannot be read as an image"):
        load_material(tmp_path)


def test_two_maps_for_one_role_is_an_error_but_gl_beats_dx(tmp_path):
    write8(tmp_path / "a_color.png", np.zeros((2, 2, 3)))
    write8(tmp_path / "a_NormalGL.png", np.full((2, 2, 3), 128))
    write8(tmp_path / "a_NormalDX.png", np.full((2, 2, 3), 128))
    assert TextureMapFormat().read(tmp_path).extras["normals"].shape == (4, 3)
    write8(tmp_path / "a_albedo.png", np.zeros((2, 2, 3)))
    with pytest.raises(InputError, match="two base maps"):
        TextureMapFormat().read(tmp_path)


def test_writing_another_model_is_an_input_error(tmp_path):
    from appedit_viz.core.dataset import MaterialDataset

    ds = MaterialDataset("ward", ["kd_r", "kd_g", "kd_b", "ks_r", "ks_g", "ks_b", "alpha"],
                         np.full((4, 7), 0.1), np.zeros((4, 3)), grid_shape=(2, 2))
    with pytest.raises(InputError, match="texture maps hold cook_torrance"):
        TextureMapFormat().write(tmp_path / "out", ds)


@pytest.mark.skipif(not METAL030.is_dir(), reason="shared ambientCG data not available")
def test_ambientcg_metal030_through_the_real_reader():
    assert format_for(METAL030).name == "texture_maps"
    ds, model = load_material(METAL030)
    assert model.name == "cook_torrance" and ds.grid_shape == (1024, 1024)
    assert ds.n_samples == 1024 * 1024 and ds.extras["normals"].shape == (ds.n_samples, 3)
    # recompute one texel from the JPEGs with the documented formulas
    r, c = 300, 700
    base = srgb_to_linear(iio.imread(METAL030 / "Metal030_1K_Color.jpg")[r, c, :3] / 255.0)
    metal = np.mean(np.atleast_1d(iio.imread(METAL030 / "Metal030_1K_Metalness.jpg")[r, c])
                    [:3]) / 255.0
    rough = np.mean(np.atleast_1d(iio.imread(METAL030 / "Metal030_1K_Roughness.jpg")[r, c])
                    [:3]) / 255.0
    f0c = 0.04 + (base - 0.04) * metal
    f0 = max(f0c @ LUMA, 0.01)
    expected = [*(base * (1 - metal)), *np.clip(f0c / f0, 0, 1), max(rough**2, 0.01), f0]
    np.testing.assert_allclose(ds.params[r * 1024 + c], expected, atol=1e-12)
    # a metal all over: (almost) no diffuse, Fresnel reflectance above the dielectric 0.04
    assert ds.params[:, :3].max() < 0.01 and ds.params[:, 7].min() > 0.04
    small = TextureMapFormat().read(METAL030, max_size=100)
    assert small.grid_shape == (93, 93)  # 1024 / ceil(1024 / 100) = 93 blocks of 11
    assert check_material(small).name == "cook_torrance"
