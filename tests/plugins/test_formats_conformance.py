"""The format half of the conformance kit over every built-in format."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from appedit_viz.plugins import dataset_format
from appedit_viz.testing import check_format


def cook_torrance_grid():
    from appedit_builtins.brdf.cook_torrance import CookTorranceModel
    from appedit_builtins.demos._procedural import texture_dataset

    model = CookTorranceModel()
    return texture_dataset(model, model.sample_valid(np.random.default_rng(1), 12 * 10), 12, 10,
                           {})


def writable_cases():
    from appedit_builtins.demos.bird import make_bird
    from appedit_builtins.demos.patches import make_patches
    from appedit_builtins.demos.steel import make_steel

    return {
        "npz": ("a.npz", lambda: make_patches(size=16)),
        "vtk": ("a.vtp", lambda: make_bird(size=20)),
        "texture_maps": ("maps", cook_torrance_grid),
        "sequence": ("frames", lambda: make_steel(size=10, frames=3)),
    }


@pytest.mark.parametrize("name", ["npz", "vtk", "texture_maps", "sequence"])
def test_builtin_writer_round_trips_bit_exactly(name, tmp_path):
    filename, make = writable_cases()[name]
    dataset = make()
    back = check_format(dataset_format(name), tmp_path / filename, dataset)
    np.testing.assert_array_equal(back.params, dataset.params)


def test_obj_reader_conforms_on_the_shipped_spot_mesh(tmp_path):
    from appedit_builtins.demos._procedural import demo_data

    with demo_data("spot.obj") as path:
        shutil.copy(path, tmp_path / "spot.obj")
    mesh = check_format(dataset_format("obj_mesh"), tmp_path / "spot.obj")
    # vertices are split where the texture has seams; every one of Spot's 2,930 is kept
    assert len(np.unique(mesh.extras["position_index"])) == 2930 and len(mesh.faces) == 5856
