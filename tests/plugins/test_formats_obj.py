"""OBJ meshes: the geometry reader, vertex and texel samples, bad files, the Spot mesh."""

from __future__ import annotations

from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from appedit_builtins.formats._images import srgb_to_linear
from appedit_builtins.formats.obj_mesh import ObjMeshFormat, read_obj, sample_grid
from appedit_viz.core.errors import InputError
from appedit_viz.materials import load_material
from appedit_viz.plugins import format_for

SHARED = Path(__file__).resolve().parents[2] / ".." / "shared"
SPOT = SHARED / "data" / "spot"

QUAD = """# unit square, one quad
mtllib quad.mtl
v 0 0 0
v 2 0 0
v 2 3 0
v 0 3 0
vt 0 0
vt 1 0
vt 1 1
vt 0 1
f 1/1 2/2 3/3 4/4
"""


def obj(tmp_path: Path, text: str, name: str = "m.obj") -> Path:
    (tmp_path / name).write_text(text)
    return tmp_path / name


def test_quad_is_fan_triangulated(tmp_path):
    mesh = read_obj(obj(tmp_path, QUAD))
    assert mesh.faces.tolist() == [[0, 1, 2], [0, 2, 3]]
    assert mesh.vertices.dtype == np.float64 and mesh.faces.dtype == np.int64
    np.testing.assert_array_equal(mesh.uv, [[0, 0], [1, 0], [1, 1], [0, 1]])
    assert mesh.mtllib == ("quad.mtl",)


def test_seams_split_vertices_and_keep_the_mapping(tmp_path):
    text = ("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 0.5 0\nvt 0.5 1\nvt 0 1\n"
            "vt 1 0\nvt 1 1\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\nf 2/5 3/6 -4/-2\n")
    mesh = read_obj(obj(tmp_path, text))
    assert mesh.n_vertices == 7  # positions 1, 2 and 3 carry two uvs each
    assert sorted(mesh.position_index.tolist()) == [0, 0, 1, 1, 2, 2, 3]
    pos = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    np.testing.assert_array_equal(mesh.vertices, pos[mesh.position_index])
    uv = np.array([[0, 0], [0.5, 0], [0.5, 1], [0, 1], [1, 0], [1, 1]])
    raw = [[(0, 0), (1, 1), (2, 2)], [(0, 0), (2, 2), (3, 3)], [(1, 4), (2, 5), (0, 4)]]
    for face, corners in zip(mesh.faces, raw, strict=True):
        for v, (p, t) in zip(face, corners, strict=True):
            assert mesh.position_index[v] == p and np.array_equal(mesh.uv[v], uv[t])


def test_missing_vt_gives_no_uv_and_keeps_all_positions(tmp_path):
    mesh = read_obj(obj(tmp_path, "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 5 5 5\nf 1//1 2//1 3//1\n"))
    assert mesh.uv is None and mesh.n_vertices == 4 and mesh.faces.tolist() == [[0, 1, 2]]
    ds = ObjMeshFormat().read(tmp_path / "m.obj")  # no texture: the model's defaults
    from appedit_builtins.brdf.cook_torrance import CookTorranceModel

    np.testing.assert_array_equal(ds.params, np.tile(CookTorranceModel().defaults, (4, 1)))


@pytest.mark.parametrize(("text", "problem"), [
    ("v 0 0 0\nv 1 0 0\nf 1 2 3\n", r"line 3: vertex index 3 is not among the 2"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", r"line 4: vertex index 0"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n", r"line 4: a face needs at least 3 corners"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/1\nf 1 2 3\n",
     r"line 6: a face without texture coordinates"),
    ("v 0 0 0\nv 1 nan 0\nv 0 1 0\nf 1 2 3\n", r"vertex 2 has a non-finite coordinate"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/a 2 3\n", r"line 4: bad face corner '1/a'"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nv 0.5 0.", r"line 5: a vertex needs 3"),
    ("v 0 0 0\nv 1 0 0\n", r"no faces"),
])
def test_malformed_obj_names_the_file(tmp_path, text, problem):
    with pytest.raises(InputError, match=rf"bad\.obj: {problem}"):
        read_obj(obj(tmp_path, text, "bad.obj"))


def test_truncated_copy_of_a_real_file(tmp_path):
    text = QUAD.replace("f 1/1 2/2 3/3 4/4\n", "f 1/1 2/2 3/3 4/4\nf 1/1 2/2 3/")
    with pytest.raises(InputError, match=r"cut\.obj: line 12: a face without texture"):
        read_obj(obj(tmp_path, text, "cut.obj"))
    with pytest.raises(InputError, match=r"none\.obj: no such file"):
        read_obj(tmp_path / "none.obj")


def checker(tmp_path: Path, rows: int = 4, cols: int = 6) -> np.ndarray:
    img = np.random.default_rng(0).integers(0, 256, (rows, cols, 3)).astype(np.uint8)
    iio.imwrite(tmp_path / "tex.png", img)
    return srgb_to_linear(img / 255.0)


def test_vertex_samples_look_the_texture_up(tmp_path):
    lin = checker(tmp_path)
    text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0.25 0.875\nvt 0.75 0.125\nvt 0.5 0.5\nf 1/1 2/2 3/3\n"
    ds = ObjMeshFormat().read(obj(tmp_path, text), texture="tex.png")
    # (0.25, 0.875) is the centre of texel row 0, col 1 (v up, row 0 at the top) ...
    np.testing.assert_allclose(ds.params[0, :3], lin[0, 1], atol=1e-12)
    np.testing.assert_allclose(ds.params[1, :3], lin[3, 4], atol=1e-12)
    # ... and (0.5, 0.5) is the corner of 4 texels: their mean
    np.testing.assert_allclose(ds.params[2, :3], lin[1:3, 2:4].mean(axis=(0, 1)), atol=1e-12)
    np.testing.assert_allclose(ds.params[:, 3:], [[0.1, 0.1, 0.1, 0.2, 0.04]] * 3)


def test_texel_samples_interpolate_surface_points(tmp_path):
    lin = checker(tmp_path)
    ds = ObjMeshFormat().read(obj(tmp_path, QUAD), samples="texels", texture="tex.png")
    assert ds.n_samples == 24  # the quad covers every texel
    np.testing.assert_allclose(ds.positions[:, :2], ds.uv * [2, 3], atol=1e-12)
    np.testing.assert_allclose(ds.params[:, :3], lin.reshape(-1, 3), atol=1e-12)
    assert ds.extras["texel"][7].tolist() == [1, 1]


def test_texels_outside_the_uv_triangles_are_dropped(tmp_path):
    checker(tmp_path, 10, 10)
    half = QUAD.replace("f 1/1 2/2 3/3 4/4", "f 1/1 2/2 3/3")  # lower-right half of uv space
    ds = ObjMeshFormat().read(obj(tmp_path, half), samples="texels", texture="tex.png")
    assert ds.n_samples == 55  # 10 * 11 / 2 centres with u >= v (diagonal included)
    assert np.all(ds.uv[:, 0] >= ds.uv[:, 1] - 1e-12)


def test_mtl_map_kd_and_map_folder(tmp_path):
    lin = checker(tmp_path)
    (tmp_path / "quad.mtl").write_text("newmtl a\nKd 1 1 1\nmap_Kd -s 1 1 1 tex.png\n")
    ds = ObjMeshFormat().read(obj(tmp_path, QUAD), samples="texels")
    np.testing.assert_allclose(ds.params[:, :3], lin.reshape(-1, 3), atol=1e-12)
    maps = tmp_path / "maps"
    maps.mkdir()
    iio.imwrite(maps / "x_basecolor.png", np.full((2, 2, 3), 255, np.uint8))
    iio.imwrite(maps / "x_metalness.png", np.full((2, 2), 255, np.uint8))
    ds = ObjMeshFormat().read(tmp_path / "m.obj", maps="maps")
    np.testing.assert_allclose(ds.params, [[0, 0, 0, 1, 1, 1, 0.2, 1.0]] * 4)


def test_bad_options_are_input_errors(tmp_path):
    path = obj(tmp_path, QUAD)
    with pytest.raises(InputError, match=r"m\.obj: unknown option\(s\) sample"):
        ObjMeshFormat().read(path, sample="texels")
    with pytest.raises(InputError, match=r"m\.obj: samples='texels' needs a texture"):
        ObjMeshFormat().read(path, samples="texels")
    with pytest.raises(InputError, match=r"nope\.png: no such image"):
        ObjMeshFormat().read(path, texture="nope.png")


def test_bilinear_lookup_wraps_around():
    grid = np.arange(4.0).reshape(1, 4, 1)
    np.testing.assert_allclose(sample_grid(grid, np.array([[0.0, 0.5], [0.125, 0.5]]))[:, 0],
                               [1.5, 0.0])


@pytest.mark.skipif(not (SPOT / "spot.obj").is_file(), reason="shared Spot mesh not available")
def test_spot_through_the_real_reader():
    mesh = read_obj(SPOT / "spot.obj")
    assert len(np.unique(mesh.position_index)) == 2930 and mesh.faces.shape == (5856, 3)
    assert mesh.n_vertices == 3225  # seams split
    assert format_for(SPOT / "spot.obj").name == "obj_mesh"
    ds, model = load_material(SPOT / "spot.obj")  # finds spot_texture.png by itself
    assert model.name == "cook_torrance" and ds.n_samples == 3225
    assert np.array_equal(ds.faces, mesh.faces) and np.array_equal(ds.uv, mesh.uv)
    assert ds.params[:, :3].std(axis=0).min() > 0.05  # the texture varies over the cow
    texels, _ = load_material(SPOT / "spot.obj", samples="texels", max_size=128)
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    assert 1000 < texels.n_samples < 128 * 128
    assert np.all((texels.positions >= lo - 1e-9) & (texels.positions <= hi + 1e-9))
