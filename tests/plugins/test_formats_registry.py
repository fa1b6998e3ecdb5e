"""Which format claims which path, and the NPZ interchange round trip."""

from __future__ import annotations

import imageio.v3 as iio
import numpy as np
import pytest

from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.errors import InputError
from appedit_viz.materials import load_material, save_material
from appedit_viz.plugins import format_for

WARD = ("kd_r", "kd_g", "kd_b", "ks_r", "ks_g", "ks_b", "alpha")


def ward(n: int = 20) -> MaterialDataset:
    rng = np.random.default_rng(0)
    return MaterialDataset("ward", WARD, rng.uniform(0.01, 0.5, (n, 7)), rng.random((n, 3)),
                           uv=rng.random((n, 2)), extras={"labels": np.arange(n)})


def test_format_for_every_kind_of_path(tmp_path):
    for suffix in (".npz", ".vtp", ".vtu", ".vtkhdf", ".pvd"):
        save_material(tmp_path / f"m{suffix}", ward())
    maps = tmp_path / "maps"
    maps.mkdir()
    iio.imwrite(maps / "wood_BaseColor.png", np.zeros((2, 2, 3), np.uint8))
    seq = tmp_path / "seq"
    (seq / "frame_000").mkdir(parents=True)
    iio.imwrite(seq / "frame_000" / "diffuse.png", np.zeros((2, 2, 3), np.uint8))
    (tmp_path / "m.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    expected = {"m.npz": "npz", "m.vtp": "vtk", "m.vtu": "vtk", "m.vtkhdf": "vtk", "m.pvd": "vtk",
                "maps": "texture_maps", "seq": "sequence", "m.obj": "obj_mesh"}
    for name, fmt in expected.items():
        assert format_for(tmp_path / name).name == fmt, name
    assert format_for(tmp_path / "new_folder", writing=True).name == "texture_maps"
    with pytest.raises(InputError, match="no installed format can write"):
        format_for(tmp_path / "m.obj", writing=True)


@pytest.mark.parametrize("suffix", [".npz", ".vtp", ".vtu", ".vtkhdf", ".pvd"])
def test_bit_exact_formats(tmp_path, suffix):
    ds = ward()
    save_material(tmp_path / f"m{suffix}", ds)
    back, model = load_material(tmp_path / f"m{suffix}")
    assert model.name == "ward"
    assert np.array_equal(back.params, ds.params) and np.array_equal(back.uv, ds.uv)
    assert np.array_equal(back.extras["labels"], ds.extras["labels"])


def test_load_material_names_the_file_for_out_of_range_values(tmp_path):
    ds = ward()
    ds.params[3, 6] = 5.0  # alpha outside [0.005, 1]
    save_material(tmp_path / "bad.vtp", ds)
    with pytest.raises(InputError, match=r"bad\.vtp: .*alpha"):
        load_material(tmp_path / "bad.vtp")
