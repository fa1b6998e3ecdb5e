"""glTF 2.0: reading texel samples, writing edits back, bad assets, the two real assets."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from gltf_assets import glb_bytes, quad_document, texture_codes, write_glb, write_gltf

from appedit_builtins.formats._images import read_codes, srgb_to_linear
from appedit_builtins.formats.gltf import GltfFormat, GltfWarning
from appedit_viz.core.errors import InputError
from appedit_viz.materials import load_material, save_material

SHARED = Path(__file__).resolve().parents[2] / ".." / "shared" / "data"
HELMET = SHARED / "gltf_flighthelmet" / "FlightHelmet.gltf"
TEA = SHARED / "polyhaven_tea_set_gltf" / "tea_set_01_1k.gltf"


def digests(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def painted(ds) -> np.ndarray:
    return np.flatnonzero(ds.extras["material"] == ds.metadata["materials"].index("painted"))


# -- reading ---------------------------------------------------------------------------

@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_texels_hold_factor_times_map_channels(tmp_path, dtype):
    codes = texture_codes(8, dtype)
    ds, model = load_material(write_gltf(tmp_path, codes))
    assert model.name == "metallic_roughness"
    assert ds.metadata["materials"] == ["painted", "plain"]
    rows = painted(ds)
    assert len(rows) == 64  # every texel centre of the quad's uv square
    r, c = ds.extras["texel"][rows].T
    top = np.iinfo(dtype).max
    base = srgb_to_linear(codes["base"][r, c, :3] / top) * [0.9, 0.8, 0.7]
    np.testing.assert_allclose(ds.params[rows, :3], base, atol=1e-12)
    np.testing.assert_allclose(ds.params[rows, 3], codes["orm"][r, c, 2] / top * 0.75)
    np.testing.assert_allclose(ds.params[rows, 4], codes["orm"][r, c, 1] / top * 0.5)
    np.testing.assert_allclose(ds.extras["occlusion"][rows], codes["orm"][r, c, 0] / top)
    # texel (r, c) sits at x = (c + 0.5) / 8, y = 1 - (r + 0.5) / 8, z = 2 (node translation)
    np.testing.assert_allclose(ds.positions[rows], np.column_stack(
        [(c + 0.5) / 8, 1 - (r + 0.5) / 8, np.full(len(r), 2.0)]), atol=1e-6)
    plain = np.flatnonzero(ds.extras["material"] == 1)
    assert len(plain) == 4 and np.allclose(ds.params[plain], [0.2, 0.4, 0.6, 0.0, 0.3])
    assert any("orm.png (G)" in line for line in ds.metadata["provenance"])


def test_glb_with_embedded_images_reads_the_same(tmp_path):
    codes = texture_codes(8)
    a, _ = load_material(write_gltf(tmp_path / "a", codes))
    b, _ = load_material(write_glb(tmp_path / "b", codes))
    assert np.array_equal(a.params, b.params)


# -- writing ---------------------------------------------------------------------------

def edit(ds, rows: np.ndarray) -> np.ndarray:
    p = ds.params.copy()
    p[rows, 0] *= 0.5
    p[rows, 4] = np.clip(p[rows, 4] * 0.5 + 0.1, 0, 1)
    return p


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_gltf_round_trip_changes_the_edited_texels_only(tmp_path, dtype):
    codes = texture_codes(8, dtype)
    src = write_gltf(tmp_path / "in", codes)
    before = digests(src.parent)
    ds, _ = load_material(src)
    rows = painted(ds)[::3]
    params = edit(ds, rows)
    out = tmp_path / "out" / "edited.gltf"
    save_material(out, ds.with_params(params))
    assert digests(src.parent) == before  # inputs untouched
    assert (out.parent / "quad.bin").read_bytes() == (src.parent / "quad.bin").read_bytes()
    new_base, new_orm = read_codes(out.parent / "base.png"), read_codes(out.parent / "orm.png")
    assert new_base.dtype == dtype and new_base.shape == (8, 8, 4)  # depth, alpha kept
    r, c = ds.extras["texel"][rows].T
    changed = np.zeros((8, 8), bool)
    changed[r, c] = True
    base_diff = new_base != codes["base"]
    assert base_diff[..., 0].any() and not base_diff[~changed].any()
    assert not base_diff[..., 1:].any()  # only red was edited; alpha untouched
    orm_diff = new_orm != codes["orm"]
    assert not orm_diff[~changed].any() and not orm_diff[..., [0, 2]].any()  # occlusion, metal
    back, _ = load_material(out)
    step = 1.0 / np.iinfo(dtype).max
    assert np.abs(back.params[:, 4] - params[:, 4]).max() < step
    assert np.abs(back.params[:, 0] - params[:, 0]).max() < 13 * step  # sRGB code steps
    doc_in, doc_out = json.loads(src.read_text()), json.loads(out.read_text())
    assert doc_out == doc_in  # nodes, extras, samplers, materials: all as they were


def glb_parts(path: Path) -> tuple[dict, bytes]:
    blob = path.read_bytes()
    n = int.from_bytes(blob[12:16], "little")
    return json.loads(blob[20:20 + n]), blob[28 + n:]


def test_glb_round_trip_keeps_old_views_and_opens_in_trimesh(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    src = write_glb(tmp_path / "in", texture_codes(8))
    ds, _ = load_material(src)
    params = edit(ds, painted(ds)[:10])
    out = tmp_path / "out.glb"
    save_material(out, ds.with_params(params))
    back, _ = load_material(out)
    assert np.abs(back.params - params).max() < 0.03
    scene = trimesh.load(out, force="scene")
    assert sum(len(g.faces) for g in scene.geometry.values()) == 4
    (doc_in, bin_in), (doc_out, bin_out) = glb_parts(src), glb_parts(out)
    assert bin_out[:len(bin_in)] == bin_in  # edited images are appended, old bytes kept
    assert doc_out["bufferViews"][:len(doc_in["bufferViews"])] == doc_in["bufferViews"]
    assert doc_out["nodes"] == doc_in["nodes"] and doc_out["extras"] == doc_in["extras"]
    assert doc_out["materials"] == doc_in["materials"]
    again = tmp_path / "again.glb"  # an unedited save copies the asset as it is
    GltfFormat().write(again, GltfFormat().read(out))
    assert again.read_bytes() == out.read_bytes()


def test_factor_only_material_gets_its_factors(tmp_path):
    src = write_gltf(tmp_path / "in", texture_codes(4))
    ds, _ = load_material(src)
    plain = np.flatnonzero(ds.extras["material"] == 1)
    p = ds.params.copy()
    p[plain] = [0.5, 0.1, 0.1, 1.0, 0.9]
    out = tmp_path / "out" / "q.gltf"
    save_material(out, ds.with_params(p))
    pbr = json.loads(out.read_text())["materials"][1]["pbrMetallicRoughness"]
    assert pbr == {"baseColorFactor": [0.5, 0.1, 0.1, 1.0], "metallicFactor": 1.0,
                   "roughnessFactor": 0.9}
    assert (out.parent / "base.png").read_bytes() == (src.parent / "base.png").read_bytes()


def test_saving_beside_the_input_renames_edited_images(tmp_path):
    src = write_gltf(tmp_path, texture_codes(4))
    before = digests(tmp_path)
    ds, _ = load_material(src)
    out = tmp_path / "edited.gltf"
    save_material(out, ds.with_params(edit(ds, painted(ds))))
    assert {k: v for k, v in digests(tmp_path).items() if k in before} == before
    uris = [i["uri"] for i in json.loads(out.read_text())["images"]]
    assert uris == ["base_edited.png", "orm_edited.png"]
    with pytest.raises(InputError, match="would overwrite the input"):
        save_material(src, ds)


# -- bad input -------------------------------------------------------------------------

def run_info(path: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "appedit_viz.cli", "info", str(path)],
                          capture_output=True, text=True, timeout=120)


def test_broken_glb_header_exits_2_naming_the_file(tmp_path):
    good = write_glb(tmp_path, texture_codes(4)).read_bytes()
    bad = tmp_path / "bad.glb"
    bad.write_bytes(good[:8] + (len(good) + 100).to_bytes(4, "little") + good[12:])
    r = run_info(bad)
    assert r.returncode == 2 and f"{bad}: GLB header says" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    bad.write_bytes(b"PK\x03\x04" + good[4:])
    with pytest.raises(InputError, match="no 'glTF' magic"):
        GltfFormat().read(bad)


@pytest.mark.parametrize("missing, message", [("quad.bin", "buffer 0: missing file quad.bin"),
                                               ("orm.png", "image 1: missing file orm.png")])
def test_missing_bin_or_image(tmp_path, missing, message):
    src = write_gltf(tmp_path, texture_codes(4))
    (tmp_path / missing).unlink()
    before = digests(tmp_path)
    r = run_info(src)
    assert r.returncode == 2 and message in r.stderr and str(src) in r.stderr, r.stderr
    assert digests(tmp_path) == before


def test_out_of_range_accessor(tmp_path):
    doc, data, images = quad_document(texture_codes(4), embed=True)
    doc["accessors"][0]["count"] = 400
    path = tmp_path / "far.glb"
    path.write_bytes(glb_bytes(doc, data))
    with pytest.raises(InputError, match=r"accessor 0 reads bytes 0\.\.4800 beyond bufferView 0"):
        GltfFormat().read(path)
    doc["accessors"][0]["count"] = 4
    doc["meshes"][0]["primitives"][0]["indices"] = 9
    path.write_bytes(glb_bytes(doc, data))
    with pytest.raises(InputError, match="accessor 9 does not exist"):
        GltfFormat().read(path)


def test_textured_material_without_uvs_is_named_and_skipped(tmp_path):
    src = write_gltf(tmp_path / "a", texture_codes(4), uv=False)
    with pytest.warns(GltfWarning, match=r"primitive 0: material painted has textures but the "
                                         r"primitive has no TEXCOORD_0: skipped"):
        ds = GltfFormat().read(src)
    assert ds.metadata["materials"] == ["plain"]
    alone = write_gltf(tmp_path / "b", texture_codes(4), uv=False, factor_triangle=False)
    r = run_info(alone)
    assert r.returncode == 2 and "nothing to read" in r.stderr and "TEXCOORD_0" in r.stderr


def test_texture_transform_on_one_map_only_is_named(tmp_path):
    transform = {"KHR_texture_transform": {"offset": [0.5, 0.0]}}
    src = write_gltf(tmp_path, texture_codes(4), mr_extensions=transform)
    with pytest.warns(GltfWarning, match=r"the mr map \(orm\.png\) uses another TEXCOORD or "
                                         "KHR_texture_transform"):
        GltfFormat().read(src)


# -- the real assets -------------------------------------------------------------------

def real(path: Path) -> Path:
    if not path.is_file():
        pytest.skip(f"{path} is not present")
    return path


def images_of(gltf: Path) -> dict[str, bytes]:
    doc = json.loads(gltf.read_text())
    return {i["uri"]: (gltf.parent / i["uri"]).read_bytes() for i in doc["images"]}


@pytest.mark.slow
@pytest.mark.parametrize("asset, material", [(HELMET, "MetalPartsMat"), (TEA, "tea_set_01")])
def test_real_asset_round_trip(tmp_path, asset, material):
    trimesh = pytest.importorskip("trimesh")
    src = real(asset)
    ds, _ = load_material(src)
    g = ds.metadata["materials"].index(material)
    rows = np.flatnonzero(ds.extras["material"] == g)
    rows = rows[ds.positions[rows, 1] > np.median(ds.positions[rows, 1])]  # the upper half
    params = ds.params.copy()
    params[rows, 0:3] *= [1.0, 0.4, 0.4]
    out = tmp_path / "out" / src.name
    save_material(out, ds.with_params(params))
    back, _ = load_material(out)
    step = 1 / 255
    error = np.abs(back.params[rows, :3] - params[rows, :3])
    others = np.setdiff1d(np.arange(ds.n_samples), rows)
    if asset is HELMET:  # PNG: edited texels to the 8-bit sRGB step, the rest bit-exact
        assert error.max() < 13 * step
        assert np.array_equal(back.params[others], ds.params[others])
    else:  # JPEG is re-encoded: every texel moves by its noise, most at the edit's edge
        assert np.median(error) < 2 * step and np.percentile(error, 99) < 0.15
        moved = np.abs(back.params[others] - ds.params[others])
        assert np.median(moved) < 2 * step and np.percentile(moved, 99) < 0.15
    edited_uri = {line.split("<- ")[1].split(" (")[0] for line in ds.metadata["provenance"]
                  if line.startswith(material + ": base_r")}
    before, after = images_of(src), images_of(out)
    for uri, blob in before.items():
        assert (after[uri] == blob) == (uri not in edited_uri), uri  # unedited: same files
    scene = trimesh.load(out, force="scene")
    reference = trimesh.load(src, force="scene")
    assert len(scene.geometry) == len(reference.geometry)
    assert sum(len(m.faces) for m in scene.geometry.values()) == \
        sum(len(m.faces) for m in reference.geometry.values())


@pytest.mark.slow
def test_packed_map_channels_fill_roughness_and_metalness():
    src = real(TEA)
    ds, _ = load_material(src)
    arm = read_codes(src.parent / "textures" / "tea_set_01_arm_1k.jpg")
    r, c = ds.extras["texel"].T
    np.testing.assert_allclose(ds.params[:, 4], arm[r, c, 1] / 255, atol=1e-12)
    np.testing.assert_allclose(ds.params[:, 3], arm[r, c, 2] / 255, atol=1e-12)
    assert "tea_set_01: roughness <- textures/tea_set_01_arm_1k.jpg (G) x 1" in \
        ds.metadata["provenance"]


def test_info_names_each_parameter_source_and_the_unused_files(tmp_path):
    src = write_gltf(tmp_path, texture_codes(4))
    (tmp_path / "spare_roughness.png").write_bytes((tmp_path / "orm.png").read_bytes())
    r = run_info(src)
    assert r.returncode == 0, r.stderr
    assert "materials   2: painted; plain" in r.stdout
    assert "painted: roughness <- orm.png (G) x 0.5" in r.stdout
    assert "painted: metalness <- orm.png (B) x 0.75" in r.stdout
    assert "plain: base_r/g/b <- baseColorFactor x [0.2, 0.4, 0.6]" in r.stdout
    assert "warning: spare_roughness.png was not used" in r.stdout


def test_propagate_writes_an_edited_glb_through_the_cli(tmp_path):
    src = write_glb(tmp_path / "in", texture_codes(8))
    ds, _ = load_material(src)
    rows = painted(ds)
    edits = tmp_path / "edits.json"
    edits.write_text(json.dumps({"neighbors": 10, "constraints": [
        {"name": "red", "samples": rows[:4].tolist(),
         "edit": {"base_color": {"scale": [1.0, 0.3, 0.3]}}},
        {"name": "keep", "samples": np.flatnonzero(ds.extras["material"] == 1).tolist(),
         "edit": {}}]}))
    outputs = {}
    for name in ("out.glb", "out.npz"):  # the npz holds the propagated parameters exactly
        outputs[name] = tmp_path / name
        r = subprocess.run([sys.executable, "-m", "appedit_viz.cli", "propagate", str(src),
                            "--edits", str(edits), "--out", str(outputs[name])],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
    back, _ = load_material(outputs["out.glb"])
    exact, _ = load_material(outputs["out.npz"])
    assert np.abs(exact.params - ds.params).max() > 0.05  # the edit did something
    assert np.abs(back.params - exact.params).max() < 13 / 255  # 8-bit sRGB codes
    assert glb_parts(outputs["out.glb"])[0]["nodes"] == glb_parts(src)[0]["nodes"]


def test_gltf_and_glb_pass_the_format_conformance_kit(tmp_path):
    from appedit_viz.testing import check_format

    fmt = GltfFormat()
    check_format(fmt, write_gltf(tmp_path / "a", texture_codes(4)))  # .bin, images beside it
    source = GltfFormat().read(write_glb(tmp_path / "b", texture_codes(4)))
    out = tmp_path / "c"
    out.mkdir()
    edited = source.with_params(edit(source, painted(source)))
    back = check_format(fmt, out / "edited.glb", edited, atol=13 / 255)  # 8-bit sRGB codes
    assert np.abs(back.params - edited.params).max() > 0  # quantised, not a copy
