"""Frame sequences: map-set subfolders or images per frame, times, odd frames."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from appedit_builtins.brdf.cook_torrance import CookTorranceModel
from appedit_builtins.formats._images import srgb_to_linear
from appedit_builtins.formats.sequence import SequenceFormat, natural_key
from appedit_builtins.formats.texture_maps import EXACT
from appedit_viz.core.edits import Constraint, EditPlan, parse_edit
from appedit_viz.core.errors import InputError
from appedit_viz.materials import load_material, save_material
from appedit_viz.plugins import format_for


def image_frames(folder: Path, names, shape=(3, 4), seed=0) -> list[np.ndarray]:
    folder.mkdir(exist_ok=True)
    rng = np.random.default_rng(seed)
    out = []
    for name in names:
        img = rng.integers(0, 256, shape + (3,)).astype(np.uint8)
        iio.imwrite(folder / name, img)
        out.append(img)
    return out


def map_frames(folder: Path, names, shape=(2, 3)) -> None:
    for k, name in enumerate(names):
        sub = folder / name
        sub.mkdir(parents=True)
        iio.imwrite(sub / "albedo.png", np.full(shape + (3,), 40 * k, np.uint8))
        iio.imwrite(sub / "roughness.png", np.full(shape, 100 + k, np.uint8))
        iio.imwrite(sub / "metallic.png", np.zeros(shape, np.uint8))


def test_natural_order():
    names = ["frame_10", "frame_2", "Frame_1", "t0001"]
    assert sorted(names, key=natural_key) == ["Frame_1", "frame_2", "frame_10", "t0001"]


def test_image_frames_are_frame_major_with_times(tmp_path):
    seq = tmp_path / "seq"
    imgs = image_frames(seq, ["f_10.png", "f_2.png", "f_1.png"])
    (seq / "times.txt").write_text("0.0\n# comment\n0.5\n2.0\n")
    ds, model = load_material(seq)
    assert format_for(seq).name == "sequence" and model.name == "cook_torrance"
    assert ds.grid_shape == (3, 4) and ds.n_samples == 36
    np.testing.assert_array_equal(ds.frame_times, [0.0, 0.5, 2.0])
    np.testing.assert_array_equal(ds.frame, np.repeat([0, 1, 2], 12))
    order = [2, 1, 0]  # f_1, f_2, f_10
    for f, k in enumerate(order):
        np.testing.assert_allclose(ds.params[ds.frame == f, :3],
                                   srgb_to_linear(imgs[k].reshape(-1, 3) / 255.0), atol=1e-12)
    np.testing.assert_allclose(ds.params[:, 3:], [[0, 0, 0, 0.2, 0.04]] * 36)
    np.testing.assert_array_equal(ds.positions[:12], ds.positions[12:24])


def test_map_set_frames_and_times_json(tmp_path):
    seq = tmp_path / "seq"
    map_frames(seq, ["t0002", "t0001"])
    (seq / "times.json").write_text('{"times": [1.0, 3.5]}')
    ds = SequenceFormat().read(seq)
    np.testing.assert_array_equal(ds.frame_times, [1.0, 3.5])
    # frame 0 is t0001 (written second: albedo 40, roughness 101), frame 1 is t0002
    np.testing.assert_allclose(ds.params[ds.frame == 0, 6], (101 / 255) ** 2)
    np.testing.assert_allclose(ds.params[ds.frame == 0, 0], srgb_to_linear(40 / 255))
    np.testing.assert_allclose(ds.params[ds.frame == 1, 6], (100 / 255) ** 2)
    np.testing.assert_allclose(ds.params[ds.frame == 1, 0], 0.0)


@pytest.mark.parametrize("layout", ["images", "maps"])
def test_round_trip_keeps_the_layout(tmp_path, layout):
    seq = tmp_path / "seq"
    if layout == "images":
        image_frames(seq, ["a0.png", "a1.png"])
    else:
        map_frames(seq, ["a0", "a1"])
    ds = SequenceFormat().read(seq)
    save_material(tmp_path / "out", ds)  # a new folder: claimed, then written as frames
    written = sorted(p.name for p in (tmp_path / "out").iterdir())
    frames = ["frame_0000.png", "frame_0001.png"] if layout == "images" else [
        "frame_0000", "frame_0001"]
    exact = ["appedit_params.npz"] if layout == "images" else []  # maps: one per frame
    assert written == exact + frames + ["times.json"]
    back, _ = load_material(tmp_path / "out")
    assert np.array_equal(back.params, ds.params)
    assert np.array_equal(back.frame, ds.frame) and np.array_equal(back.uv, ds.uv)
    np.testing.assert_array_equal(back.frame_times, ds.frame_times)


def test_writing_over_other_frames_is_refused(tmp_path):
    seq = tmp_path / "seq"
    image_frames(seq, ["a0.png", "a1.png"])
    ds = SequenceFormat().read(seq)
    with pytest.raises(InputError, match=r"seq: already holds other frames \(a0\.png"):
        SequenceFormat().write(seq, ds)


def test_odd_frame_size_names_that_frame(tmp_path):
    seq = tmp_path / "seq"
    image_frames(seq, ["f0.png", "f1.png"])
    image_frames(seq, ["f2.png"], shape=(3, 5))
    with pytest.raises(InputError, match=r"f2\.png: frame is 5x3 but f0\.png is 4x3"):
        SequenceFormat().read(seq)


@pytest.mark.parametrize(("name", "text", "problem"), [
    ("times.txt", "0\n1\n", r"times\.txt: lists 2 times for 3 frames"),
    ("times.txt", "0\nx\n2\n", r"times\.txt: times are not a list of numbers"),
    ("times.json", "[0, 2, 1]", r"times\.json: times must be finite and strictly increasing"),
    ("times.json", "[0, NaN, 1]", r"times\.json: times must be finite"),
])
def test_bad_times_name_the_file(tmp_path, name, text, problem):
    seq = tmp_path / "seq"
    image_frames(seq, ["f0.png", "f1.png", "f2.png"])
    (seq / name).write_text(text)
    with pytest.raises(InputError, match=problem):
        SequenceFormat().read(seq)


def test_missing_map_in_one_frame_names_that_frame(tmp_path):
    seq = tmp_path / "seq"
    map_frames(seq, ["f0", "f1"])
    (seq / "f1" / "albedo.png").unlink()  # f1 is no longer a map set: only f0 is a frame
    (seq / "f0" / "roughness.png").write_bytes(b"\x89PNG\r\n\x1a\n broken")
    with pytest.raises(InputError, match=r"f0/roughness\.png: cannot be read as an image"):
        SequenceFormat().read(seq)


def unit_normals(n: int, seed: int = 5) -> np.ndarray:
    v = np.random.default_rng(seed).normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def edited(ds, spec: dict, seed: int = 4):
    """``spec`` propagated with random influences to the first half of the samples."""
    model = CookTorranceModel()
    u = np.zeros((1, ds.n_samples))
    u[0, : ds.n_samples // 2] = np.random.default_rng(seed).uniform(0.1, 1.0, ds.n_samples // 2)
    params = EditPlan(model, [Constraint("c", [0], parse_edit(model, spec))]).apply(ds.params, u)
    extras = {"normals": unit_normals(ds.n_samples), "labels": ds.frame.astype(np.uint8) * 3}
    return replace(ds, params=params, extras=extras)


@pytest.mark.parametrize(("layout", "spec"), [("images", {"kd": {"scale": 0.6}}),
                                              ("maps", {"rough": {"scale": 1.7}})])
def test_edited_round_trip_is_bit_exact(tmp_path, layout, spec):
    seq = tmp_path / "seq"
    if layout == "images":
        image_frames(seq, ["a0.png", "a1.png", "a2.png"])
    else:
        map_frames(seq, ["a0", "a1", "a2"])
    ds = SequenceFormat().read(seq)
    ed = edited(ds, spec)
    assert not np.array_equal(ed.params, ds.params)
    SequenceFormat().write(tmp_path / "out", ed)
    assert (tmp_path / "out" / ("" if layout == "images" else "frame_0002") / EXACT).is_file()
    back = SequenceFormat().read(tmp_path / "out")
    assert np.array_equal(back.params, ed.params)
    n = ds.n_samples // 2
    assert np.array_equal(back.params[n:], ds.params[n:])  # unedited: the source's bits
    assert np.array_equal(back.extras["normals"], ed.extras["normals"])
    assert back.extras["labels"].dtype == np.uint8
    assert np.array_equal(back.extras["labels"], ed.extras["labels"])


def test_a_frame_image_edited_elsewhere_is_decoded(tmp_path):
    seq = tmp_path / "seq"
    image_frames(seq, ["a0.png", "a1.png"])
    ds = edited(SequenceFormat().read(seq), {"kd": {"scale": 0.6}})
    out = tmp_path / "out"
    SequenceFormat().write(out, ds)
    new = image_frames(out, ["frame_0001.png"], seed=9)[0]  # 8-bit, other pixels
    back = SequenceFormat().read(out)
    assert np.array_equal(back.params[back.frame == 0], ds.params[ds.frame == 0])  # exact
    np.testing.assert_allclose(back.params[back.frame == 1, :3],
                               srgb_to_linear(new.reshape(-1, 3) / 255.0), atol=1e-12)
    assert "normals" not in back.extras  # extras only when every frame matched


@pytest.mark.parametrize("damage", ["truncate", "garbage", "rename"])
def test_damaged_or_stale_npz_decodes_every_frame(tmp_path, damage):
    seq = tmp_path / "seq"
    image_frames(seq, ["a0.png", "a1.png"])
    ds = edited(SequenceFormat().read(seq), {"kd": {"scale": 0.6}})
    out = tmp_path / "out"
    SequenceFormat().write(out, ds)
    npz = out / EXACT
    if damage == "truncate":
        npz.write_bytes(npz.read_bytes()[:-40])
    elif damage == "garbage":
        npz.write_bytes(b"PK\x03\x04 not a zip")
    else:  # the npz lists frame_0001.png, which is no longer there
        (out / "frame_0001.png").rename(out / "frame_0002.png")
    back = SequenceFormat().read(out)
    assert not np.array_equal(back.params, ds.params) and "normals" not in back.extras
    assert np.abs(back.params - ds.params).max() < 2e-5  # the 16-bit images
