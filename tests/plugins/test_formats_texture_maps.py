"""SVBRDF map folders: naming conventions, both workflows, precision, bad maps."""

from __future__ import annotations

import hashlib
import json
import zipfile
from dataclasses import replace
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from appedit_builtins.brdf.cook_torrance import CookTorranceModel
from appedit_builtins.formats._images import read_png16, srgb_to_linear, write_png16
from appedit_builtins.formats.texture_maps import (
    EXACT,
    LUMA,
    TextureMapFormat,
    map_role,
)
from appedit_viz.core.edits import Constraint, EditPlan, parse_edit
from appedit_viz.core.errors import InputError
from appedit_viz.materials import check_material, load_material
from appedit_viz.plugins import format_for

SHARED = Path(__file__).resolve().parents[2] / ".." / "shared"
METAL030 = SHARED / "data" / "ambientcg_metal030"
COOK = "cook_torrance"  # a metalness folder reads as metallic_roughness unless asked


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
    ds = TextureMapFormat().read(tmp_path, model=COOK)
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


def metal_set(folder: Path, rows: int = 5, cols: int = 7, seed: int = 0) -> None:
    """A metalness map set whose kd = base (1 - metal) is off the 16-bit grid."""
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True)
    write8(folder / "x_color.png", rng.integers(0, 256, (rows, cols, 3)))
    write8(folder / "x_metalness.png", rng.integers(0, 256, (rows, cols)))
    write8(folder / "x_roughness.png", rng.integers(0, 256, (rows, cols)))
    write8(folder / "x_normal.png", rng.integers(0, 256, (rows, cols, 3)))


def decoded(folder: Path):
    """What the maps alone give: the npz moved away for the read, then put back."""
    npz = folder / EXACT
    npz.rename(folder / "moved.bin")
    try:
        return TextureMapFormat().read(folder)
    finally:
        (folder / "moved.bin").rename(npz)


def test_round_trip_is_bit_exact_through_the_npz(tmp_path):
    metal_set(tmp_path / "src")
    fmt = TextureMapFormat()
    ds = fmt.read(tmp_path / "src", model=COOK)
    fmt.write(tmp_path / "out", ds)
    meta = json.loads((tmp_path / "out" / "appedit_maps.json").read_text())
    assert meta["shape"] == [5, 7] and meta["exact"] == EXACT
    back = fmt.read(tmp_path / "out")
    assert back.grid_shape == ds.grid_shape
    assert np.array_equal(back.params, ds.params)
    assert np.array_equal(back.extras["normals"], ds.extras["normals"])
    assert np.array_equal(back.uv, ds.uv) and np.array_equal(back.positions, ds.positions)
    with np.load(tmp_path / "out" / EXACT) as npz:  # one sha256 per map written
        digests = dict(zip(npz["map_names"], npz["map_sha256"], strict=True))
    assert sorted(digests) == sorted(meta["maps"].values())
    for name, digest in digests.items():
        assert hashlib.sha256((tmp_path / "out" / name).read_bytes()).hexdigest() == digest
    # the maps alone: 16-bit accurate, and the test data is not on that grid
    maps_only = decoded(tmp_path / "out")
    assert not np.array_equal(maps_only.params, ds.params)
    assert np.abs(maps_only.params - ds.params).max() < 2e-5
    assert np.abs(maps_only.extras["normals"] - ds.extras["normals"]).max() < 5e-5
    assert iio.imread(tmp_path / "out" / "roughness.png").dtype == np.uint16


def test_edited_round_trip_is_bit_exact_and_keeps_extras(tmp_path):
    metal_set(tmp_path / "src", rows=6, cols=6, seed=3)
    fmt = TextureMapFormat()
    ds = fmt.read(tmp_path / "src", model=COOK)
    model = CookTorranceModel()
    spec = {"kd": {"scale": 0.7}, "rough": {"scale": 1.3}}
    con = Constraint("c", [0, 1], parse_edit(model, spec))
    influence = np.zeros((1, ds.n_samples))
    influence[0, :20] = np.linspace(1.0, 0.05, 20)  # samples 20.. stay unedited
    edited = replace(ds, params=EditPlan(model, [con]).apply(ds.params, influence),
                     extras={**ds.extras, "labels": np.arange(ds.n_samples, dtype=np.int16)})
    assert not np.array_equal(edited.params[:20], ds.params[:20])
    fmt.write(tmp_path / "out", edited)
    back = fmt.read(tmp_path / "out")
    assert np.array_equal(back.params, edited.params)
    assert np.array_equal(back.params[20:], ds.params[20:])  # unedited: the source's bits
    assert np.array_equal(back.extras["normals"], ds.extras["normals"])
    assert back.extras["labels"].dtype == np.int16
    assert np.array_equal(back.extras["labels"], np.arange(36))


def test_map_edited_in_another_tool_wins(tmp_path):
    metal_set(tmp_path / "src")
    fmt = TextureMapFormat()
    ds = fmt.read(tmp_path / "src", model=COOK)
    fmt.write(tmp_path / "out", ds)
    write8(tmp_path / "out" / "roughness.png", np.full((5, 7), 128))  # 8-bit, other pixels
    back = fmt.read(tmp_path / "out")
    np.testing.assert_allclose(back.params[:, 6], (128 / 255) ** 2, atol=1e-12)
    assert np.abs(back.params[:, :6] - ds.params[:, :6]).max() < 2e-5  # decoded, not exact
    assert not np.array_equal(back.params[:, :6], ds.params[:, :6])
    assert "labels" not in back.extras and back.extras["normals"].shape == (35, 3)


def _truncate(npz: Path) -> None:
    npz.write_bytes(npz.read_bytes()[:300])


def _garble(npz: Path) -> None:
    """One flipped bit inside the compressed params: a zip CRC (or deflate) error."""
    with zipfile.ZipFile(npz) as z:
        info = z.getinfo("params.npy")
    blob = bytearray(npz.read_bytes())
    at = info.header_offset  # the local header's own name and extra lengths
    data = at + 30 + int.from_bytes(blob[at + 26:at + 28], "little") + int.from_bytes(
        blob[at + 28:at + 30], "little")
    blob[data + info.compress_size // 2] ^= 0x01
    npz.write_bytes(bytes(blob))


def _other_shape(npz: Path) -> None:
    with np.load(npz) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["params"] = arrays["params"][:4]
    np.savez(npz, **arrays)


def _pickled(npz: Path) -> None:
    with np.load(npz) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["params"] = np.array([object()], dtype=object)
    np.savez(npz, **arrays)


@pytest.mark.parametrize("damage", [_truncate, _garble, _other_shape, _pickled])
def test_damaged_npz_falls_back_to_the_maps(tmp_path, damage):
    metal_set(tmp_path / "src")
    fmt = TextureMapFormat()
    ds = fmt.read(tmp_path / "src", model=COOK)
    fmt.write(tmp_path / "out", ds)
    expected = decoded(tmp_path / "out")
    damage(tmp_path / "out" / EXACT)
    back = fmt.read(tmp_path / "out")
    assert np.array_equal(back.params, expected.params)
    assert np.array_equal(back.extras["normals"], expected.extras["normals"])


def test_max_size_uses_the_npz_only_when_nothing_shrinks(tmp_path):
    metal_set(tmp_path / "src", rows=4, cols=6)
    fmt = TextureMapFormat()
    ds = fmt.read(tmp_path / "src", model=COOK)
    fmt.write(tmp_path / "out", ds)
    assert np.array_equal(fmt.read(tmp_path / "out", max_size=6).params, ds.params)
    small = fmt.read(tmp_path / "out", max_size=3)
    assert small.grid_shape == (2, 3)
    kd = ds.params[:, :3].reshape(2, 2, 3, 2, 3).mean(axis=(1, 3)).reshape(-1, 3)
    assert np.abs(small.params[:, :3] - kd).max() < 2e-5  # box filter of the decoded maps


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


def test_a_map_of_another_size_is_read_at_the_nearest_texel_and_named(tmp_path):
    write8(tmp_path / "a_color.png", np.zeros((4, 4, 3)))
    rough = np.arange(2 * 8).reshape(2, 8) * 10  # half the rows, twice the columns
    write8(tmp_path / "a_roughness.png", rough)
    ds = TextureMapFormat().read(tmp_path, model="metallic_roughness")
    assert ds.grid_shape == (4, 4)
    expected = rough[[0, 0, 1, 1]][:, [1, 3, 5, 7]] / 255.0  # the texel under each centre
    np.testing.assert_array_equal(ds.params[:, 4].reshape(4, 4), expected)
    assert ds.metadata["warnings"] == ["a_roughness.png is 8x2, the colour map 4x4: read at "
                                       "the nearest texel (an edit writes it at 4x4)"]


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
def test_ambientcg_metal030_through_the_real_reader(tmp_path):
    assert format_for(METAL030).name == "texture_maps"
    ds, model = load_material(METAL030, model=COOK)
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
    small = TextureMapFormat().read(METAL030, max_size=100, model=COOK)
    assert small.grid_shape == (93, 93)  # 1024 / ceil(1024 / 100) = 93 blocks of 11
    assert check_material(small).name == "cook_torrance"
    TextureMapFormat().write(tmp_path / "out", small)  # bit-exact through the npz
    back = TextureMapFormat().read(tmp_path / "out")
    assert np.array_equal(back.params, small.params)
    assert np.array_equal(back.extras["normals"], small.extras["normals"])
