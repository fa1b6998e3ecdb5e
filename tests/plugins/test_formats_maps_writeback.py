"""Metallic-roughness map folders written back in their own layout: packed maps stay packed,
each material keeps its files, unedited files and texels keep their bytes."""

from __future__ import annotations

import hashlib
import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from appedit_builtins.formats._images import (
    encode_codes,
    linear_to_srgb,
    read_codes,
    write_bytes_atomic,
)
from appedit_builtins.formats.texture_maps import PACKED_CHANNELS, TextureMapFormat
from appedit_viz.core.errors import InputError
from appedit_viz.materials import load_material

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data"
TEA_TEXTURES = DATA / "polyhaven_tea_set_gltf" / "textures"
METAL030 = DATA / "ambientcg_metal030"
EXT = {"png8": ".png", "png16": ".png", "jpg": ".jpg"}


def smooth_codes(shape, channels, seed, dtype=np.uint8) -> np.ndarray:
    """Low-frequency patterns (a JPEG encodes them as tools' maps are encoded)."""
    rng = np.random.default_rng(seed)
    r, c = np.meshgrid(np.linspace(0, 1, shape[0]), np.linspace(0, 1, shape[1]), indexing="ij")
    planes = [0.5 + 0.4 * np.sin(2 * np.pi * (rng.uniform(0.5, 2) * r + rng.uniform(0.5, 2) * c)
                                 + rng.uniform(0, 6)) for _ in range(channels)]
    top = np.iinfo(dtype).max
    return np.round(np.stack(planes, axis=-1) * top).astype(dtype)


def write_map(path: Path, codes: np.ndarray) -> None:
    write_bytes_atomic(path, encode_codes(codes, path.suffix))


def packed_folder(folder: Path, stem: str, word: str, kind: str, seed: int = 0,
                  shape=(24, 32)) -> dict[str, Path]:
    """BaseColor + packed + Normal maps of one material, and a height map no role uses."""
    folder.mkdir(exist_ok=True)
    dtype = np.uint16 if kind == "png16" else np.uint8
    ext = EXT[kind]
    files = {"base": folder / f"{stem}_BaseColor{ext}", "packed": folder / f"{stem}_{word}{ext}",
             "normal": folder / f"{stem}_Normal{ext}", "height": folder / f"{stem}_Height.png"}
    for k, role in enumerate(files):
        codes = smooth_codes(shape, 1 if role == "height" else 3, seed + k, dtype)
        write_map(files[role], codes[..., 0] if role == "height" else codes)
    return files


def digests(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def edit(ds, mask: np.ndarray) -> np.ndarray:
    """Base colour x 0.7, roughness x 1.3 (clipped) on the masked samples."""
    params = ds.params.copy()
    params[mask, :3] *= 0.7
    params[mask, 4] = np.clip(params[mask, 4] * 1.3, 0, 1)
    return params


def srgb_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(linear_to_srgb(a) - linear_to_srgb(b))


@pytest.mark.parametrize("word", ["arm", "ORM", "rma"])
@pytest.mark.parametrize("kind", ["png8", "png16"])
def test_packed_png_folder_round_trips_with_only_the_edited_texels_changed(tmp_path, word, kind):
    src, out = tmp_path / "src", tmp_path / "out"
    files = packed_folder(src, "rock", word, kind)
    (src / "notes.txt").write_text("from the capture rig\n")
    before = digests(src)
    fmt = TextureMapFormat()
    ds = fmt.read(src)
    assert ds.model == "metallic_roughness"
    mask = np.zeros(ds.grid_shape, bool)
    mask[3:9, 4:20] = True
    mask = mask.reshape(-1)
    fmt.write(out, ds.with_params(edit(ds, mask)))
    assert digests(src) == before  # the input is never modified
    after = digests(out)
    assert sorted(after) == sorted(before)  # the same files, the same names
    for unedited in ("rock_Normal.png", "rock_Height.png", "notes.txt"):
        assert after[unedited] == before[unedited]
    assert after[files["base"].name] != before[files["base"].name]
    back = fmt.read(out)
    assert back.model == "metallic_roughness" and back.grid_shape == ds.grid_shape
    assert np.array_equal(back.params[~mask], ds.params[~mask])  # unedited: bit-exact
    step = 0.5 / (65535 if kind == "png16" else 255) + 1e-12
    target = edit(ds, mask)
    assert srgb_error(back.params[mask, :3], target[mask, :3]).max() <= step
    assert np.abs(back.params[mask, 4] - target[mask, 4]).max() <= step
    assert not np.allclose(back.params[mask, :3], ds.params[mask, :3], atol=0.01)
    old, new = read_codes(files["packed"]), read_codes(out / files["packed"].name)
    assert new.dtype == old.dtype == (np.uint16 if kind == "png16" else np.uint8)
    order = PACKED_CHANNELS[word.lower()]
    for name in ("occlusion", "metal"):  # not edited: every code as stored
        k = order.index(name)
        assert np.array_equal(new[..., k], old[..., k])
    k = order.index("rough")
    assert (new[..., k] != old[..., k]).reshape(-1)[~mask].sum() == 0


def test_packed_jpeg_folder_stays_jpeg_within_the_jpeg_step(tmp_path):
    from PIL import Image, JpegImagePlugin

    src, out = tmp_path / "src", tmp_path / "out"
    files = packed_folder(src, "tea", "arm", "jpg", shape=(64, 64))
    fmt = TextureMapFormat()
    ds = fmt.read(src)
    mask = np.zeros(ds.grid_shape, bool)
    mask[16:32, :] = True
    mask = mask.reshape(-1)
    target = edit(ds, mask)
    fmt.write(out, ds.with_params(target))
    assert (out / files["normal"].name).read_bytes() == files["normal"].read_bytes()
    blob = (out / files["packed"].name).read_bytes()
    assert blob[:2] == b"\xff\xd8"  # still a JPEG
    assert JpegImagePlugin.get_sampling(Image.open(io.BytesIO(blob))) == 0  # 4:4:4
    back = fmt.read(out)
    base_err = srgb_error(back.params[:, :3], target[:, :3]) * 255
    rough_err = np.abs(back.params[:, 4] - target[:, 4]) * 255
    # re-encoding moves codes by about one; the edit itself is tens of codes
    assert np.median(base_err) <= 1.0 and base_err.max() <= 6
    assert np.median(rough_err) <= 1.0 and rough_err.max() <= 6
    assert (srgb_error(ds.params[mask, :3], target[mask, :3]) * 255).mean() > 15
    occ = PACKED_CHANNELS["arm"].index("occlusion")
    moved = np.abs(read_codes(out / files["packed"].name)[..., occ].astype(int)
                   - read_codes(files["packed"])[..., occ])
    assert np.median(moved) <= 1 and moved.max() <= 6


def test_each_material_goes_back_into_its_own_files(tmp_path):
    src, out = tmp_path / "src", tmp_path / "out"
    chair = packed_folder(src, "Chair", "arm", "png8", seed=1)
    table = packed_folder(src, "Table", "ORM", "png16", seed=7)
    before = digests(src)
    fmt = TextureMapFormat()
    ds = fmt.read(src)
    assert ds.metadata["materials"] == ["Chair", "Table"] and ds.grid_shape == (24, 64)
    mask = (ds.extras["material"] == 0) & (np.arange(ds.n_samples) % 3 == 0)  # Chair only
    fmt.write(out, ds.with_params(edit(ds, mask)))
    after = digests(out)
    assert sorted(after) == sorted(before)
    for path in table.values():  # the unedited material: identical files
        assert after[path.name] == before[path.name]
    assert after[chair["base"].name] != before[chair["base"].name]
    assert after[chair["packed"].name] != before[chair["packed"].name]
    back = fmt.read(out)
    assert back.metadata["materials"] == ["Chair", "Table"]
    assert np.array_equal(back.params[~mask], ds.params[~mask])
    assert np.abs(back.params[mask, 4] - edit(ds, mask)[mask, 4]).max() <= 0.5 / 255 + 1e-12


def test_separate_maps_keep_their_files_and_a_missing_map_is_added(tmp_path):
    src, out = tmp_path / "src", tmp_path / "out"
    src.mkdir()
    write_map(src / "x_basecolor.png", smooth_codes((8, 8), 3, 0))
    write_map(src / "x_roughness.png", smooth_codes((8, 8), 1, 1)[..., 0])
    fmt = TextureMapFormat()
    ds = fmt.read(src, model="metallic_roughness")
    params = ds.params.copy()
    params[:10, 3] = 1.0  # metal where no map held metalness
    fmt.write(out, ds.with_params(params))
    assert sorted(p.name for p in out.iterdir()) == ["x_Metalness.png", "x_basecolor.png",
                                                     "x_roughness.png"]
    assert (out / "x_roughness.png").read_bytes() == (src / "x_roughness.png").read_bytes()
    back = fmt.read(out)
    assert np.array_equal(back.params, params)


def test_refusals_name_the_folder_and_leave_it_alone(tmp_path):
    src = tmp_path / "src"
    packed_folder(src, "rock", "arm", "png8")
    before = digests(src)
    fmt = TextureMapFormat()
    ds = fmt.read(src)
    with pytest.raises(InputError, match=r"src: is the folder the maps were read from"):
        fmt.write(src, ds)
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "other_BaseColor.png").write_bytes(b"x")
    with pytest.raises(InputError, match=r"busy: holds other files \(other_BaseColor\.png\)"):
        fmt.write(busy, ds)
    small = fmt.read(src, max_size=10)
    with pytest.raises(InputError, match=r"read with max_size"):
        fmt.write(tmp_path / "small", small)
    assert digests(src) == before and not (tmp_path / "small").exists()


def test_cook_torrance_folders_keep_their_written_layout(tmp_path):
    src = tmp_path / "src"
    packed_folder(src, "rock", "arm", "png8")
    ds, _ = load_material(src, model="cook_torrance")
    TextureMapFormat().write(tmp_path / "ct", ds)
    assert (tmp_path / "ct" / "appedit_maps.json").is_file()
    assert np.array_equal(TextureMapFormat().read(tmp_path / "ct").params, ds.params)


def test_cli_propagate_writes_the_folder_in_its_layout(tmp_path):
    src, out = tmp_path / "src", tmp_path / "out"
    files = packed_folder(src, "rock", "arm", "png8", shape=(16, 16))
    before = digests(src)
    samples = [int(i) for i in np.arange(0, 256, 37)]
    edits = tmp_path / "edits.json"
    edits.write_text(json.dumps({"alpha": 0.0, "neighbors": 8, "constraints": [
        {"name": "darker", "samples": samples, "edit": {"base_color": {"scale": 0.5}}}]}))
    r = subprocess.run([sys.executable, "-m", "appedit_viz.cli", "-q", "propagate", str(src),
                        "--edits", str(edits), "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert digests(src) == before
    after = digests(out)
    assert sorted(after) == sorted(before)
    assert after[files["normal"].name] == before[files["normal"].name]
    assert after[files["packed"].name] == before[files["packed"].name]  # only colour edited
    ds, back = TextureMapFormat().read(src), TextureMapFormat().read(out)
    ratio = back.params[samples, :3] / ds.params[samples, :3]
    np.testing.assert_allclose(np.median(ratio), 0.5, atol=0.05)
    np.testing.assert_array_equal(back.params[:, 3:], ds.params[:, 3:])


@pytest.mark.slow
@pytest.mark.parametrize("folder, changed, kept, metal_kept", [
    (TEA_TEXTURES, ("tea_set_01_diff_1k.jpg", "tea_set_01_arm_1k.jpg"),
     ("tea_set_01_nor_gl_1k.jpg",), False),  # metalness shares the re-encoded arm JPEG
    (METAL030, ("Metal030_1K_Color.jpg", "Metal030_1K_Roughness.jpg"),
     ("Metal030_1K_Metalness.jpg", "Metal030_1K_NormalGL.jpg"), True),
], ids=["tea_set", "metal030"])
def test_real_sets_round_trip(tmp_path, folder, changed, kept, metal_kept):
    if not folder.is_dir():
        pytest.skip(f"{folder} is not present")
    fmt = TextureMapFormat()
    ds = fmt.read(folder)
    assert ds.model == "metallic_roughness"
    rows, cols = ds.grid_shape
    mask = np.zeros((rows, cols), bool)
    mask[rows // 4: rows // 2, cols // 4: 3 * cols // 4] = True
    mask = mask.reshape(-1)
    target = edit(ds, mask)
    fmt.write(tmp_path / "out", ds.with_params(target))
    before, after = digests(folder), digests(tmp_path / "out")
    assert sorted(after) == sorted(before)
    for name in kept:
        assert after[name] == before[name]
    for name in changed:
        assert after[name] != before[name]
        assert (tmp_path / "out" / name).read_bytes()[:2] == b"\xff\xd8"
    back = fmt.read(tmp_path / "out")
    base_err = srgb_error(back.params[:, :3], target[:, :3]) * 255
    rough_err = np.abs(back.params[:, 4] - target[:, 4]) * 255
    # JPEG re-encoding: about a code in the median, a few at sharp edges
    assert np.median(base_err) <= 1.0 + 1e-9 and np.percentile(base_err, 99) <= 6
    assert np.median(rough_err) <= 1.0 + 1e-9 and np.percentile(rough_err, 99) <= 6
    assert np.array_equal(back.params[:, 3], ds.params[:, 3]) == metal_kept


def test_a_gloss_map_gets_one_minus_the_edited_roughness(tmp_path):
    src, out = tmp_path / "src", tmp_path / "out"
    src.mkdir()
    write_map(src / "p_albedo.png", smooth_codes((6, 9), 3, 2))
    write_map(src / "p_metallic.png", smooth_codes((6, 9), 1, 3)[..., 0])
    write_map(src / "p_glossiness.png", smooth_codes((6, 9), 1, 4)[..., 0])
    fmt = TextureMapFormat()
    ds = fmt.read(src)
    assert "roughness (1 - gloss) <- p_glossiness.png" in ds.metadata["provenance"]
    params = ds.params.copy()
    params[:9, 4] = 0.8
    fmt.write(out, ds.with_params(params))
    gloss = read_codes(out / "p_glossiness.png")
    assert gloss.ndim == 2 and (gloss[0] == round(0.2 * 255)).all()
    assert np.array_equal(gloss[1:], read_codes(src / "p_glossiness.png")[1:])
    for name in ("p_albedo.png", "p_metallic.png"):
        assert (out / name).read_bytes() == (src / name).read_bytes()
