"""VTK XML (.vtp/.vtu) and ParaView series (.pvd): bit-exact round trips, bad files."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("vtkmodules")

from appedit_builtins.formats.vtk_xml import VtkFormat  # noqa: E402
from appedit_viz.core.dataset import MaterialDataset  # noqa: E402
from appedit_viz.core.errors import InputError  # noqa: E402
from appedit_viz.materials import load_material, save_material  # noqa: E402

WARD = ("kd_r", "kd_g", "kd_b", "ks_r", "ks_g", "ks_b", "alpha")


def ward_dataset(n: int = 60, seed: int = 0, **kw) -> MaterialDataset:
    rng = np.random.default_rng(seed)
    params = np.column_stack([rng.uniform(0, 0.5, (n, 6)), rng.uniform(0.01, 0.5, n)])
    return MaterialDataset("ward", WARD, params, rng.normal(size=(n, 3)), **kw)


def assert_same(a: MaterialDataset, b: MaterialDataset) -> None:
    assert (a.model, a.param_names) == (b.model, b.param_names)
    assert a.params.dtype == np.float64 and np.array_equal(a.params, b.params)
    assert np.array_equal(a.positions, b.positions)
    for key in ("frame", "frame_times", "faces", "uv"):
        x, y = getattr(a, key), getattr(b, key)
        assert (x is None) == (y is None), key
        assert x is None or np.array_equal(x, y), key
    assert a.grid_shape == b.grid_shape


@pytest.mark.parametrize("suffix", [".vtp", ".vtu", ".vtkhdf", ".pvd"])
def test_mesh_round_trip_is_bit_exact(tmp_path, suffix):
    rng = np.random.default_rng(1)
    ds = ward_dataset(faces=rng.integers(0, 60, (40, 3)), uv=rng.random((60, 2)),
                      extras={"labels": rng.integers(0, 4, 60), "normals": rng.random((60, 3)),
                              "cov": rng.random((60, 2, 2)), "flag": np.array(True),
                              "names": np.array(["gold", "rust"])})
    fmt = VtkFormat()
    fmt.write(tmp_path / f"m{suffix}", ds)
    back = fmt.read(tmp_path / f"m{suffix}")
    assert_same(ds, back)
    for key in ("labels", "normals", "cov"):
        assert back.extras[key].dtype == ds.extras[key].dtype
        assert np.array_equal(back.extras[key], ds.extras[key]), key
    if suffix != ".pvd":  # a .pvd keeps per-point extras only, inside its frames
        assert back.extras["flag"].dtype == bool and back.extras["flag"]
        assert back.extras["names"].tolist() == ["gold", "rust"]


@pytest.mark.parametrize("suffix", [".vtp", ".vtkhdf", ".pvd"])
def test_time_series_round_trip_keeps_order_and_times(tmp_path, suffix):
    rng = np.random.default_rng(2)
    frame = rng.permutation(np.arange(60) % 3)  # not frame-major on purpose
    ds = ward_dataset(frame=frame, frame_times=[0.0, 0.25, 4.0], uv=rng.random((60, 2)))
    VtkFormat().write(tmp_path / f"t{suffix}", ds)
    back = VtkFormat().read(tmp_path / f"t{suffix}")
    assert_same(ds, back)


def test_pvd_is_a_paraview_collection_with_frame_times(tmp_path):
    ds = ward_dataset(frame=np.repeat([0, 1], 30), frame_times=[1.5, 3.0])
    VtkFormat().write(tmp_path / "s.pvd", ds)
    pv = pytest.importorskip("pyvista")
    reader = pv.get_reader(str(tmp_path / "s.pvd"))
    assert reader.time_values == [1.5, 3.0]
    first = reader.read()[0]
    assert first.n_points == 30
    assert np.array_equal(first.point_data["alpha"], ds.params[:30, 6])


def test_grid_and_texture_coordinates_are_visible_to_vtk(tmp_path):
    ds = ward_dataset(n=12, grid_shape=(3, 4), uv=np.random.default_rng(3).random((12, 2)))
    VtkFormat().write(tmp_path / "g.vtp", ds)
    pv = pytest.importorskip("pyvista")
    mesh = pv.read(tmp_path / "g.vtp")
    assert mesh.n_cells == 12  # one vertex cell per sample: ParaView shows the points
    assert np.array_equal(mesh.active_texture_coordinates, ds.uv)
    assert list(mesh.field_data["param_names"]) == list(WARD)
    assert VtkFormat().read(tmp_path / "g.vtp").grid_shape == (3, 4)


def test_quads_written_by_others_are_fan_triangulated(tmp_path):
    pv = pytest.importorskip("pyvista")
    mesh = pv.Plane(i_resolution=2, j_resolution=1)  # 2 quads, 6 points
    for name in WARD:
        mesh.point_data[name] = np.full(mesh.n_points, 0.1)
    mesh.field_data["model"] = np.array(["ward"])
    mesh.field_data["param_names"] = np.array(WARD)
    mesh.save(tmp_path / "quads.vtp")
    ds = VtkFormat().read(tmp_path / "quads.vtp")
    assert ds.faces.shape == (4, 3)
    assert ds.n_samples == 6


def test_unknown_options_and_object_extras_are_input_errors(tmp_path):
    with pytest.raises(InputError, match=r"m\.vtp: unknown option\(s\) max_size"):
        VtkFormat().read(tmp_path / "m.vtp", max_size=3)
    ds = ward_dataset(extras={"obj": np.array([{}], dtype=object)})
    with pytest.raises(InputError, match="extra 'obj' has dtype object"):
        VtkFormat().write(tmp_path / "m.vtp", ds)
    assert not (tmp_path / "m.vtp").exists() and not list(tmp_path.iterdir())


def test_truncated_file_names_the_file(tmp_path):
    VtkFormat().write(tmp_path / "ok.vtp", ward_dataset())
    blob = (tmp_path / "ok.vtp").read_bytes()
    (tmp_path / "cut.vtp").write_bytes(blob[: len(blob) // 2])
    with pytest.raises(InputError, match=r"cut\.vtp: .*truncated or corrupt"):
        VtkFormat().read(tmp_path / "cut.vtp")


def test_truncated_vtkhdf_names_the_file(tmp_path):
    VtkFormat().write(tmp_path / "ok.vtkhdf", ward_dataset())
    blob = (tmp_path / "ok.vtkhdf").read_bytes()
    (tmp_path / "cut.vtkhdf").write_bytes(blob[: len(blob) // 2])
    with pytest.raises(InputError, match=r"cut\.vtkhdf: .*truncated or corrupt"):
        VtkFormat().read(tmp_path / "cut.vtkhdf")
    (tmp_path / "junk.vtkhdf").write_text("hello")
    with pytest.raises(InputError, match=r"junk\.vtkhdf: not an HDF5 file"):
        VtkFormat().read(tmp_path / "junk.vtkhdf")


def test_not_vtk_and_wrong_kind_are_input_errors(tmp_path):
    (tmp_path / "junk.vtp").write_text("hello")
    with pytest.raises(InputError, match=r"junk\.vtp: not a VTK XML file"):
        VtkFormat().read(tmp_path / "junk.vtp")
    VtkFormat().write(tmp_path / "grid.vtu", ward_dataset())
    (tmp_path / "grid.vtp").write_bytes((tmp_path / "grid.vtu").read_bytes())
    with pytest.raises(InputError, match=r"grid\.vtp: holds VTK UnstructuredGrid"):
        VtkFormat().read(tmp_path / "grid.vtp")


def test_nan_parameter_and_missing_array_name_the_file(tmp_path):
    pv = pytest.importorskip("pyvista")
    cloud = pv.PolyData(np.random.default_rng(4).random((5, 3)))
    for name in WARD[:-1]:
        cloud.point_data[name] = np.full(5, 0.2)
    cloud.field_data["model"] = np.array(["ward"])
    cloud.field_data["param_names"] = np.array(WARD)
    cloud.save(tmp_path / "missing.vtp")
    with pytest.raises(InputError, match=r"missing\.vtp: point array for parameter 'alpha'"):
        VtkFormat().read(tmp_path / "missing.vtp")
    cloud.point_data["alpha"] = np.array([0.1, 0.1, np.nan, 0.1, 0.1])
    cloud.save(tmp_path / "nan.vtp")
    with pytest.raises(InputError, match=r"nan\.vtp: non-finite value .*'alpha' at point 2"):
        VtkFormat().read(tmp_path / "nan.vtp")


def test_pvd_with_missing_frame_names_that_frame(tmp_path):
    VtkFormat().write(tmp_path / "s.pvd", ward_dataset(frame=np.repeat([0, 1], 30),
                                                       frame_times=[0.0, 1.0]))
    (tmp_path / "s_frames" / "s_0001.vtp").unlink()
    with pytest.raises(InputError, match=r"s_0001\.vtp: no such file"):
        VtkFormat().read(tmp_path / "s.pvd")
    (tmp_path / "bad.pvd").write_text("<VTKFile type='Collection'><Collection>")
    with pytest.raises(InputError, match=r"bad\.pvd: not a readable \.pvd"):
        VtkFormat().read(tmp_path / "bad.pvd")


def test_cli_propagate_reads_and_writes_vtp(tmp_path):
    n = 400
    rng = np.random.default_rng(5)
    params = np.tile([0.6, 0.3, 0.2, 0.05, 0.05, 0.05, 0.2], (n, 1))
    params[n // 2:, :3] = [0.1, 0.2, 0.7]  # two materials
    params[:, :3] += rng.uniform(0, 0.01, (n, 3))
    ds = MaterialDataset("ward", WARD, params, rng.random((n, 3)), uv=rng.random((n, 2)))
    save_material(tmp_path / "in.vtp", ds)
    edits = {"constraints": [
        {"name": "red", "samples": [0, 1], "edit": {"kd": {"scale": [0.5, 0.5, 0.5]}}},
        {"name": "blue", "samples": [n - 1], "edit": {}},
    ]}
    (tmp_path / "edits.json").write_text(json.dumps(edits))
    exe = Path(sys.executable).with_name("appedit-viz")
    run = subprocess.run([str(exe), "-q", "propagate", str(tmp_path / "in.vtp"), "--edits",
                          str(tmp_path / "edits.json"), "--out", str(tmp_path / "out.vtp")],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    out, _ = load_material(tmp_path / "out.vtp")
    assert np.array_equal(out.uv, ds.uv) and np.array_equal(out.positions, ds.positions)
    np.testing.assert_allclose(out.params[0, :3], 0.5 * ds.params[0, :3], rtol=1e-3)
    red = out.params[: n // 2, 0] / ds.params[: n // 2, 0]
    assert np.median(red) < 0.6  # the edit spread over the first material
    np.testing.assert_allclose(out.params[n // 2:], ds.params[n // 2:], atol=1e-3)
