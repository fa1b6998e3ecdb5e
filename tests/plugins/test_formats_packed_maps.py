"""Texture-map folders: packed occlusion/roughness/metalness maps, several materials, sources."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from appedit_builtins.formats._images import read_codes, srgb_to_linear
from appedit_builtins.formats.texture_maps import PACKED_CHANNELS, map_role
from appedit_viz.core.errors import InputError
from appedit_viz.materials import load_material

TEA_TEXTURES = (Path(__file__).resolve().parents[2] / ".." / "shared" / "data"
                / "polyhaven_tea_set_gltf" / "textures")


def maps(folder: Path, stem: str, packed: str, seed: int = 0, shape=(4, 5)) -> dict:
    folder.mkdir(exist_ok=True)
    rng = np.random.default_rng(seed)
    base = rng.integers(0, 256, shape + (3,)).astype(np.uint8)
    pack = rng.integers(0, 256, shape + (3,)).astype(np.uint8)
    iio.imwrite(folder / f"{stem}_BaseColor.png", base)
    iio.imwrite(folder / f"{stem}_{packed}.png", pack)
    return {"base": base, "packed": pack}


@pytest.mark.parametrize("name, word", [("tea_set_01_arm_1k.jpg", "arm"), ("Rock_ORM.png", "orm"),
                                        ("T_Brick_OcclusionRoughnessMetallic.png",
                                         "occlusionroughnessmetallic"),
                                        ("Helmet_OcclusionRoughMetal.png", "occlusionroughmetal"),
                                        ("wall_rma.png", "rma")])
def test_packed_names_are_recognised(name, word):
    assert map_role(Path(name)) == ("packed", word)


@pytest.mark.parametrize("word", ["arm", "ORM", "OcclusionRoughnessMetallic", "rma"])
def test_packed_channels_are_the_metallic_roughness_parameters(tmp_path, word):
    codes = maps(tmp_path, "rock", word)
    ds, model = load_material(tmp_path)
    assert model.name == "metallic_roughness"
    order = PACKED_CHANNELS[word.lower()]
    rough = codes["packed"][..., order.index("rough")].reshape(-1) / 255
    metal = codes["packed"][..., order.index("metal")].reshape(-1) / 255
    base = srgb_to_linear(codes["base"].reshape(-1, 3) / 255)
    np.testing.assert_allclose(ds.params, np.column_stack([base, metal, rough]), atol=1e-12)
    channel = "RGB"[order.index("rough")]
    assert f"roughness <- rock_{word}.png ({channel})" in ds.metadata["provenance"]
    assert f"rock_{word}.png ({'RGB'[order.index('occlusion')]}, occlusion): kept as it is" \
        in ds.metadata["provenance"]


@pytest.mark.parametrize("word", ["arm", "rma"])
def test_packed_channels_fill_cook_torrance_on_request(tmp_path, word):
    codes = maps(tmp_path, "rock", word)
    ds, model = load_material(tmp_path, model="cook_torrance")
    assert model.name == "cook_torrance"
    order = PACKED_CHANNELS[word.lower()]
    rough = codes["packed"][..., order.index("rough")].reshape(-1) / 255
    metal = codes["packed"][..., order.index("metal")].reshape(-1) / 255
    base = srgb_to_linear(codes["base"].reshape(-1, 3) / 255)
    np.testing.assert_allclose(ds.params[:, 6], np.clip(rough**2, 0.01, 1), atol=1e-12)
    np.testing.assert_allclose(ds.params[:, :3], base * (1 - metal[:, None]), atol=1e-12)
    assert f"rough (roughness squared) <- rock_{word}.png ({'RGB'[order.index('rough')]})" \
        in ds.metadata["provenance"]


def test_several_materials_open_side_by_side_with_their_sources(tmp_path):
    a = maps(tmp_path, "Chair", "arm", seed=1)
    b = maps(tmp_path, "Table", "ORM", seed=2)
    (tmp_path / "Table_Height.png").write_bytes((tmp_path / "Table_ORM.png").read_bytes())
    (tmp_path / "readme.txt").write_text("not a map")
    ds, _ = load_material(tmp_path)
    assert ds.grid_shape == (4, 10) and ds.metadata["materials"] == ["Chair", "Table"]
    material = ds.extras["material"].reshape(4, 10)
    assert (material[:, :5] == 0).all() and (material[:, 5:] == 1).all()
    rough = ds.params[:, 4].reshape(4, 10)
    np.testing.assert_allclose(rough[:, :5], a["packed"][..., 1] / 255)
    np.testing.assert_allclose(rough[:, 5:], b["packed"][..., 1] / 255)
    assert ds.metadata["unused_files"] == ["Table_Height.png", "readme.txt"]
    r = subprocess.run([sys.executable, "-m", "appedit_viz.cli", "info", str(tmp_path)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "materials   2: Chair; Table" in r.stdout
    assert "Table: roughness <- Table_ORM.png (G)" in r.stdout
    assert "warning: Table_Height.png was not used" in r.stdout


def test_materials_of_different_sizes_are_named(tmp_path):
    maps(tmp_path, "Chair", "arm")
    maps(tmp_path, "Table", "arm", shape=(8, 8))
    with pytest.raises(InputError, match=r"differ in size \(Chair: 5x4, Table: 8x8\)"):
        load_material(tmp_path)


@pytest.mark.slow
def test_poly_haven_arm_map_fills_roughness_and_metalness():
    if not TEA_TEXTURES.is_dir():
        pytest.skip(f"{TEA_TEXTURES} is not present")
    ds, _ = load_material(TEA_TEXTURES)
    arm = read_codes(TEA_TEXTURES / "tea_set_01_arm_1k.jpg").reshape(-1, 3) / 255
    np.testing.assert_allclose(ds.params[:, 4], arm[:, 1], atol=1e-12)
    np.testing.assert_allclose(ds.params[:, 3], arm[:, 2], atol=1e-12)
    metal = arm[:, 2] > 0.5
    assert metal.any() and (~metal).any()
