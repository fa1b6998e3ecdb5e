"""Inputs users bring that the other tests do not build: exports' spellings, image modes
Pillow hands over in its own way, formats written back through Pillow, asset folders."""

from __future__ import annotations

import io
import json
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest
from gltf_assets import texture_codes, write_glb, write_gltf
from PIL import Image

from appedit_builtins.formats._images import encode_codes, read_codes, srgb_to_linear
from appedit_builtins.formats.gltf import GltfFormat
from appedit_builtins.formats.texture_maps import (
    PACKED_CHANNELS,
    TextureMapFormat,
    map_role,
    material_key,
)
from appedit_viz.core.errors import InputError

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data"
TEA_TEXTURES = DATA / "polyhaven_tea_set_gltf" / "textures"
BASE, METAL, ROUGH = slice(0, 3), 3, 4  # metallic_roughness columns
MR = "metallic_roughness"  # what a folder without a metalness map is read as on request


def codes(shape, channels, seed) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.integers(0, 256, shape + ((channels,) if channels > 1 else ())).astype(np.uint8)


def save(path: Path, array: np.ndarray, mode: str | None = None, **options) -> None:
    image = Image.fromarray(array)
    (image.convert(mode) if mode else image).save(path, **options)


# -- names ---------------------------------------------------------------------------------

@pytest.mark.parametrize(("name", "role", "convention"), [
    ("chair_Normal_DirectX.png", "normal", "dx"),  # Substance Painter's Unreal preset
    ("chair_Normal_OpenGL.png", "normal", "gl"),
    ("tea_set_01_nor_dx_1k.jpg", "normal", "dx"),  # Poly Haven
    ("tea_set_01_nor_gl_1k.exr", "normal", "gl"),
    ("Bricks_NRM_1K.jpg", "normal", "gl"),  # Poliigon
])
def test_normal_map_conventions_from_the_name(name, role, convention):
    assert map_role(Path(name)) == (role, convention)


@pytest.mark.parametrize(("name", "role"), [
    ("Bricks_COL_VAR1_1K.jpg", "base"), ("Bricks_REFL_1K.jpg", "specular"),  # Poliigon
    ("Bricks_GLOSS_1K.jpg", "gloss"), ("crate_Smoothness.png", "gloss"),
    ("crate_AlbedoTransparency.png", "base"), ("crate_BaseMap.png", "base"),  # Unity
    ("crate_MetallicSmoothness.png", "packed"), ("crate_MaskMap.png", "packed"),
])
def test_export_spellings_are_recognised(name, role):
    assert map_role(Path(name))[0] == role


@pytest.mark.parametrize(("name", "key"), [
    ("chair_Base_color.png", "chair"), ("chair_Roughness.png", "chair"),
    ("Wood_base_colour.jpg", "Wood"), ("rock_Ambient_Occlusion.png", "rock"),
    ("Metal030_1K_Color.jpg", "Metal030_1K"), ("tea_set_01_diff_1k.jpg", "tea_set_01"),
    ("Bricks_COL_VAR1_1K.jpg", "Bricks"),
])
def test_a_two_word_role_is_no_part_of_the_material_name(name, key):
    assert material_key(Path(name)) == key


def test_two_texture_sets_spelt_base_color_keep_their_own_maps(tmp_path):
    """Substance Painter's "Document channels" preset: <set>_Base_color.png beside
    <set>_Roughness.png; each set's roughness and metalness must be its own."""
    shape = (8, 6)
    expected = {}
    for k, name in enumerate(("chair", "table")):
        base, rough, metal = codes(shape, 3, k), codes(shape, 1, 10 + k), codes(shape, 1, 20 + k)
        save(tmp_path / f"{name}_Base_color.png", base)
        save(tmp_path / f"{name}_Roughness.png", rough)
        save(tmp_path / f"{name}_Metallic.png", metal)
        expected[name] = (base, rough, metal)
    ds = TextureMapFormat().read(tmp_path)
    assert ds.model == "metallic_roughness"
    assert ds.metadata["materials"] == ["chair", "table"]
    assert ds.metadata["unused_files"] == []
    grid = ds.params.reshape(shape[0], 2 * shape[1], -1)
    for k, (base, rough, metal) in enumerate(expected.values()):
        block = grid[:, k * shape[1]:(k + 1) * shape[1]]
        np.testing.assert_array_equal(block[..., BASE], srgb_to_linear(base / 255.0))
        np.testing.assert_array_equal(block[..., ROUGH], rough / 255.0)
        np.testing.assert_array_equal(block[..., METAL], metal / 255.0)


# -- image modes -----------------------------------------------------------------------------

def test_one_bit_metalness_mask_reads_as_zero_and_one_and_writes_back(tmp_path):
    src, out = tmp_path / "src", tmp_path / "out"
    src.mkdir()
    mask = np.zeros((8, 8), bool)
    mask[:, 4:] = True
    save(src / "plate_BaseColor.png", codes((8, 8), 3, 0))
    save(src / "plate_Metallic.png", np.where(mask, 255, 0).astype(np.uint8), "1")
    assert Image.open(src / "plate_Metallic.png").mode == "1"
    fmt = TextureMapFormat()
    ds = fmt.read(src)
    np.testing.assert_array_equal(ds.params[:, METAL], mask.reshape(-1).astype(float))
    params = ds.params.copy()
    params[:8, METAL] = 0.5  # the top row: a value one bit cannot hold
    fmt.write(out, ds.with_params(params))
    back = read_codes(out / "plate_Metallic.png")
    assert back.dtype == np.uint8 and back.ndim == 2  # grey, 8 bits
    np.testing.assert_array_equal(back[0], np.full(8, 128))
    np.testing.assert_array_equal(back[1:], np.where(mask[1:], 255, 0))


def test_cmyk_jpeg_colour_map_reads_as_its_rgb(tmp_path):
    save(tmp_path / "brick_Color.jpg", codes((16, 16), 3, 1), "CMYK", quality=95)
    rgb = np.asarray(Image.open(tmp_path / "brick_Color.jpg").convert("RGB"))
    ds = TextureMapFormat().read(tmp_path)
    np.testing.assert_allclose(ds.params.reshape(16, 16, -1)[..., BASE],
                               srgb_to_linear(rgb / 255.0), atol=1e-12)


@pytest.mark.parametrize("suffix, options", [(".jpg", {"quality": 100}), (".tif", {})])
def test_exif_orientation_is_named_and_the_map_used_as_stored(tmp_path, suffix, options):
    rough = codes((8, 16), 1, 2)
    exif = Image.Exif()
    exif[0x0112] = 6  # "rotate 90 clockwise to view"
    save(tmp_path / "s_BaseColor.png", codes((8, 16), 3, 3))
    save(tmp_path / f"s_Roughness{suffix}", rough, exif=exif.tobytes(), **options)
    ds = TextureMapFormat().read(tmp_path, model=MR)
    assert ds.grid_shape == (8, 16)
    # as stored: the JPEG's decoded codes; the TIFF's are lossless (Pillow would turn it)
    stored = rough if suffix == ".tif" else np.asarray(Image.open(tmp_path / "s_Roughness.jpg"))
    np.testing.assert_array_equal(ds.params[:, ROUGH], stored.reshape(-1) / 255.0)
    assert ds.metadata["warnings"] == [
        f"s_Roughness{suffix}: its EXIF orientation (rotated 90) is ignored: maps are used "
        "as stored, as renderers sample them"]


# -- writing back through Pillow ---------------------------------------------------------------

def test_tiff_and_tga_maps_are_written_back_in_their_format(tmp_path):
    src, out = tmp_path / "src", tmp_path / "out"
    src.mkdir()
    base, rough = codes((8, 8), 3, 4), codes((8, 8), 1, 5)
    save(src / "t_BaseColor.tga", base)
    save(src / "t_Roughness.tif", rough)
    save(src / "t_Metallic.tga", codes((8, 8), 1, 6))
    fmt = TextureMapFormat()
    ds = fmt.read(src)
    params = ds.params.copy()
    params[:16, ROUGH] = 1.0  # two rows of roughness
    params[:16, BASE] = 0.0
    fmt.write(out, ds.with_params(params))
    assert (out / "t_Metallic.tga").read_bytes() == (src / "t_Metallic.tga").read_bytes()
    new_rough = np.asarray(Image.open(out / "t_Roughness.tif"))
    np.testing.assert_array_equal(new_rough[:2], 255)
    np.testing.assert_array_equal(new_rough[2:], rough[2:])
    new_base = np.asarray(Image.open(out / "t_BaseColor.tga"))
    assert Image.open(out / "t_BaseColor.tga").format == "TGA"
    np.testing.assert_array_equal(new_base[:2], 0)
    np.testing.assert_array_equal(new_base[2:], base[2:])


def test_a_map_pillow_cannot_encode_is_a_one_line_error():
    with pytest.raises(InputError) as err:
        encode_codes(np.zeros((4, 4, 3), np.uint16), ".tga")
    assert "16-bit 3-channel .tga image cannot be written" in str(err.value)
    assert "\n" not in str(err.value)


@pytest.mark.slow
def test_real_arm_jpeg_keeps_its_occlusion_within_a_few_codes(tmp_path):
    """Only roughness is edited; the occlusion channel of the re-encoded JPEG must stay
    where an artist's AO was (JPEG cannot keep it bit for bit)."""
    if not TEA_TEXTURES.is_dir():
        pytest.skip(f"{TEA_TEXTURES} is not present")
    fmt = TextureMapFormat()
    ds = fmt.read(TEA_TEXTURES)
    rows, cols = ds.grid_shape
    params = ds.params.copy()
    mask = np.zeros((rows, cols), bool)
    mask[: rows // 4] = True
    params[mask.reshape(-1), ROUGH] *= 0.5
    fmt.write(tmp_path / "out", ds.with_params(params))
    arm = "tea_set_01_arm_1k.jpg"
    occ = PACKED_CHANNELS["arm"].index("occlusion")
    moved = np.abs(read_codes(tmp_path / "out" / arm)[..., occ].astype(int)
                   - read_codes(TEA_TEXTURES / arm)[..., occ])
    assert moved.max() <= 4 and moved.mean() <= 0.25


# -- glTF asset folders ---------------------------------------------------------------------------

def test_a_glb_in_a_downloads_folder_names_no_unused_file(tmp_path):
    src = write_glb(tmp_path, texture_codes(4))
    (tmp_path / "other_asset.glb").write_bytes(src.read_bytes())
    (tmp_path / "notes.pdf").write_bytes(b"%PDF-1.4")
    assert GltfFormat().read(src).metadata["unused_files"] == []


def test_a_gltf_names_only_images_and_buffers_it_does_not_use(tmp_path):
    src = write_gltf(tmp_path, texture_codes(4))
    (tmp_path / "spare_roughness.png").write_bytes((tmp_path / "orm.png").read_bytes())
    (tmp_path / "licence.txt").write_text("CC0")
    (tmp_path / "scene.blend").write_bytes(b"BLENDER")
    assert GltfFormat().read(src).metadata["unused_files"] == ["spare_roughness.png"]


def test_data_uri_images_round_trip_as_data_uris(tmp_path):
    """A .gltf whose images are base64 data URIs (Blender's "glTF Embedded")."""
    src = write_gltf(tmp_path / "in", texture_codes(8))
    doc = json.loads(src.read_text())
    for image in doc["images"]:
        blob = (src.parent / image["uri"]).read_bytes()
        import base64

        image["uri"] = "data:image/png;base64," + base64.b64encode(blob).decode("ascii")
    (src.parent / "base.png").unlink()
    (src.parent / "orm.png").unlink()
    src.write_text(json.dumps(doc))
    fmt = GltfFormat()
    ds = fmt.read(src)
    rows = np.flatnonzero(ds.extras["material"] == 0)
    params = ds.params.copy()
    params[rows[:4], ROUGH] = 0.25
    fmt.write(tmp_path / "out" / "edited.gltf", ds.with_params(params))
    written = json.loads((tmp_path / "out" / "edited.gltf").read_text())
    assert all(i["uri"].startswith("data:image/png;base64,") for i in written["images"])
    back = fmt.read(tmp_path / "out" / "edited.gltf")
    np.testing.assert_allclose(back.params[rows[:4], ROUGH], 0.25, atol=0.5 / 255 / 0.5)
    np.testing.assert_array_equal(back.params[rows[4:]], ds.params[rows[4:]])
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["edited.gltf", "quad.bin"]


def test_png_written_back_opens_in_pillow_with_its_mode(tmp_path):
    """An RGBA base colour keeps its alpha and mode; a palette map is written as RGB."""
    src, out = tmp_path / "src", tmp_path / "out"
    src.mkdir()
    rgba = codes((8, 8), 4, 7)
    save(src / "leaf_BaseColor.png", rgba)
    save(src / "leaf_Roughness.png", codes((8, 8), 3, 8), "P")
    fmt = TextureMapFormat()
    ds = fmt.read(src, model=MR)
    params = ds.params.copy()
    params[:8, BASE] = 1.0
    params[:8, ROUGH] = 0.0
    fmt.write(out, ds.with_params(params))
    base = Image.open(out / "leaf_BaseColor.png")
    assert base.mode == "RGBA"
    np.testing.assert_array_equal(np.asarray(base)[..., 3], rgba[..., 3])
    np.testing.assert_array_equal(np.asarray(base)[0, :, :3], 255)
    np.testing.assert_array_equal(np.asarray(base)[1:], rgba[1:])
    rough = Image.open(io.BytesIO((out / "leaf_Roughness.png").read_bytes()))
    rough.load()
    stored = iio.imread(src / "leaf_Roughness.png")  # the palette's colours
    np.testing.assert_array_equal(np.asarray(rough)[0], 0)
    np.testing.assert_array_equal(np.asarray(rough.convert("RGB"))[1:], stored[1:])


# -- Unity's packed maps (smoothness in alpha) ---------------------------------------------

@pytest.mark.parametrize("word", ["MetallicSmoothness", "MaskMap"])
def test_unity_packed_maps_hold_metalness_and_smoothness(tmp_path, word):
    """R metalness, A smoothness; G and B (MaskMap: occlusion, detail mask) are kept."""
    src, out = tmp_path / "src", tmp_path / "out"
    src.mkdir()
    packed = codes((8, 8), 4, 9)
    save(src / "crate_AlbedoTransparency.png", codes((8, 8), 4, 10))
    save(src / f"crate_{word}.png", packed)
    fmt = TextureMapFormat()
    ds = fmt.read(src)
    assert ds.model == MR
    np.testing.assert_array_equal(ds.params[:, METAL], packed[..., 0].reshape(-1) / 255.0)
    np.testing.assert_allclose(ds.params[:, ROUGH], 1.0 - packed[..., 3].reshape(-1) / 255.0,
                               atol=1e-15)
    params = ds.params.copy()
    params[:8, ROUGH] = 0.25  # the top row
    fmt.write(out, ds.with_params(params))
    back = np.asarray(Image.open(out / f"crate_{word}.png"))
    np.testing.assert_array_equal(back[0, :, 3], np.full(8, 191))  # smoothness 0.75
    np.testing.assert_array_equal(back[1:], packed[1:])
    np.testing.assert_array_equal(back[..., :3], packed[..., :3])


def test_a_unity_packed_map_without_alpha_is_named(tmp_path):
    save(tmp_path / "crate_BaseMap.png", codes((4, 4), 3, 11))
    save(tmp_path / "crate_MetallicSmoothness.png", codes((4, 4), 3, 12))
    with pytest.raises(InputError) as err:
        TextureMapFormat().read(tmp_path)
    assert str(err.value).endswith("crate_MetallicSmoothness.png: a packed "
                                   "'metallicsmoothness' map needs 4 channels (RGBA), it has 3")


def test_a_set_whose_colour_map_is_not_understood_is_refused_not_read_as_frames(tmp_path):
    """Before, any image without a role word made the folder a one-image-per-frame
    sequence, so a set named in an unknown way opened as a diffuse-only animation."""
    from appedit_viz.materials import load_material

    save(tmp_path / "crate_Tint.png", codes((4, 4), 3, 13))
    save(tmp_path / "crate_Roughness.png", codes((4, 4), 1, 14))
    with pytest.raises(InputError) as err:
        load_material(tmp_path)
    assert "no base colour or diffuse map" in str(err.value)
    assert str(tmp_path) in str(err.value)


# -- maps of different sizes ------------------------------------------------------------------

def test_a_smaller_map_is_copied_unless_edited_then_written_at_the_grid_size(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    base, rough, metal = codes((8, 8), 3, 15), codes((4, 4), 1, 16), codes((2, 2), 1, 17)
    save(src / "w_BaseColor.png", base)
    save(src / "w_Roughness.png", rough)
    save(src / "w_Metallic.jpg", metal, quality=100)
    fmt = TextureMapFormat()
    ds = fmt.read(src)
    assert ds.grid_shape == (8, 8)
    up = np.repeat(np.repeat(rough, 2, axis=0), 2, axis=1)  # nearest, factor 2
    np.testing.assert_array_equal(ds.params[:, ROUGH].reshape(8, 8), up / 255.0)
    params = ds.params.copy()
    params[:8, BASE] = 1.0  # only the base colour: the small maps stay as they are
    fmt.write(tmp_path / "base_only", ds.with_params(params))
    for name in ("w_Roughness.png", "w_Metallic.jpg"):
        assert (tmp_path / "base_only" / name).read_bytes() == (src / name).read_bytes()
    params[:8, ROUGH] = 0.0  # the top row of roughness
    fmt.write(tmp_path / "rough_too", ds.with_params(params))
    written = np.asarray(Image.open(tmp_path / "rough_too" / "w_Roughness.png"))
    assert written.shape == (8, 8)
    np.testing.assert_array_equal(written[0], 0)
    np.testing.assert_array_equal(written[1:], up[1:])
    back = fmt.read(tmp_path / "rough_too")
    assert back.metadata["warnings"] == ["w_Metallic.jpg is 2x2, the colour map 8x8: read at "
                                         "the nearest texel (an edit writes it at 8x8)"]
    np.testing.assert_array_equal(back.params[8:, ROUGH], ds.params[8:, ROUGH])
    np.testing.assert_array_equal(back.params[:, METAL], ds.params[:, METAL])


def test_a_ktx2_only_texture_is_named_as_not_read(tmp_path):
    """KHR_texture_basisu assets (gltf-transform, Sketchfab) give a texture no PNG/JPEG."""
    src = write_gltf(tmp_path, texture_codes(4))
    doc = json.loads(src.read_text())
    doc["images"].append({"uri": "base.ktx2", "mimeType": "image/ktx2"})
    doc["textures"][0] = {"extensions": {"KHR_texture_basisu": {"source": 2}}}
    doc["extensionsRequired"] = doc["extensionsUsed"] = ["KHR_texture_basisu"]
    src.write_text(json.dumps(doc))
    with pytest.raises(InputError) as err:
        GltfFormat().read(src)
    assert str(err.value) == (f"{src}: texture 0 has no PNG or JPEG image source (only "
                              "KHR_texture_basisu: KTX2, WebP and DDS textures are not read)")


def test_a_colour_and_roughness_set_reads_as_metalness_and_is_saved_into_its_own_files(
        tmp_path):
    """A dielectric PBR export (no metalness map): metalness 0, and a roughness edit
    goes back into its own roughness file, the colour file copied byte for byte."""
    from appedit_viz.core.edits import Constraint, EditPlan, parse_edit
    from appedit_viz.materials import load_material, save_material

    src = tmp_path / "wood"
    src.mkdir()
    rng = np.random.default_rng(4)
    Image.fromarray(rng.integers(0, 256, (24, 32, 3), dtype=np.uint8)).save(
        src / "wood_color.png")
    rough = rng.integers(40, 256, (24, 32), dtype=np.uint8)
    Image.fromarray(rough).save(src / "wood_roughness.png")
    ds, model = load_material(src)
    assert ds.model == "metallic_roughness" and not ds.params[:, 3].any()
    halve = Constraint("smoother", np.arange(ds.n_samples),
                       parse_edit(model, {"roughness": {"scale": 0.5}}))
    edited = ds.with_params(EditPlan(model, [halve]).apply(ds.params,
                                                           np.ones((1, ds.n_samples))))
    save_material(tmp_path / "out", edited)
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir()) == ["wood_color.png", "wood_roughness.png"]
    assert (out / "wood_color.png").read_bytes() == (src / "wood_color.png").read_bytes()
    written = np.asarray(Image.open(out / "wood_roughness.png")).astype(int)
    assert np.abs(written - rough / 2.0).max() <= 0.5 + 1e-9
