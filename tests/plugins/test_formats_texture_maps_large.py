"""Texture sets at real sizes: what reading and writing cost, and that nothing is lost.

The reader keeps each map as its stored codes and decodes a block of rows at
a time; the writer quantises a block at a time. These tests bound the memory
of reading a generated 2K set, check that the blocks change no bit, and that
an unedited set written back reproduces its input.
"""

from __future__ import annotations

import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest

import appedit_builtins.formats.texture_maps as texture_maps
from appedit_builtins.formats._images import (
    encode_codes,
    linear_to_srgb,
    normalise,
    read_codes,
    srgb_codes16,
    srgb_to_linear,
)
from appedit_builtins.formats.texture_maps import EXACT, TextureMapFormat
from appedit_viz.core.edits import Constraint, EditPlan, parse_edit
from appedit_viz.materials import load_material, save_material

SIZE_2K = 2048


def _smooth_codes(rows: int, cols: int, channels: int, dtype=np.uint8, seed: int = 0):
    """Gradients with noise: many distinct codes, and quick to encode."""
    rng = np.random.default_rng(seed)
    top = np.iinfo(dtype).max
    r = np.linspace(0, 1, rows)[:, None, None]
    c = np.linspace(0, 1, cols)[None, :, None]
    phase = rng.random(channels)[None, None, :]
    v = 0.5 + 0.4 * np.sin(6 * r + 4 * c + 6.28 * phase)
    v = v + rng.normal(0, 0.02, (rows, cols, channels))
    codes = np.clip(np.round(v * top), 0, top).astype(dtype)
    return codes[:, :, 0] if channels == 1 else codes


def _write(path: Path, codes: np.ndarray) -> None:
    path.write_bytes(encode_codes(codes, path.suffix))


@pytest.fixture(scope="module")
def set_2k(tmp_path_factory) -> Path:
    """A 2K wood-like set: 8-bit colour and roughness PNGs (read as cook_torrance here)."""
    folder = tmp_path_factory.mktemp("set2k")
    _write(folder / "wood_color.png", _smooth_codes(SIZE_2K, SIZE_2K, 3))
    _write(folder / "wood_roughness.png", _smooth_codes(SIZE_2K, SIZE_2K, 1, seed=1))
    return folder


def _peak_bytes(fn) -> tuple[object, int]:
    tracemalloc.start()
    try:
        result = fn()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return result, peak


def test_reading_a_2k_set_peaks_near_the_size_of_the_dataset(set_2k):
    """The dataset itself (params, positions, uv: 104 bytes a texel, 436 MB) plus the
    stored codes and small blocks: decoding whole maps into float64 (several at
    once, with their sRGB and assembly temporaries) peaked at more than 2x that."""
    ds, peak = _peak_bytes(lambda: load_material(set_2k, model="cook_torrance")[0])
    dataset_bytes = ds.params.nbytes + ds.positions.nbytes + ds.uv.nbytes
    assert ds.n_samples == SIZE_2K * SIZE_2K and ds.model == "cook_torrance"
    assert dataset_bytes == 104 * ds.n_samples
    assert peak < 1.2 * dataset_bytes, f"peak {peak / 2**20:.0f} MB"


def _whole_image_values(path: Path, srgb: bool) -> np.ndarray:
    values, coded = normalise(read_codes(path))  # pypng: Pillow cuts 16-bit colour
    return srgb_to_linear(values) if coded and srgb else values


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_block_decoding_equals_whole_image_decoding_bit_for_bit(tmp_path, monkeypatch, dtype):
    """Codes through the table of every code, 7 rows at a time (blocks that do not
    divide the map), give the very floats of decoding the whole image."""
    rows, cols = 45, 31
    colour = _smooth_codes(rows, cols, 3, dtype)
    rough = _smooth_codes(rows, cols, 3, dtype, seed=2)  # an RGB map of a scalar: mean
    metal = _smooth_codes(rows, cols, 1, dtype, seed=3)
    for name, codes in (("m_basecolor.png", colour), ("m_roughness.png", rough),
                        ("m_metallic.png", metal)):
        _write(tmp_path / name, codes)
    monkeypatch.setattr(texture_maps, "BLOCK_TEXELS", 7 * cols)
    ds = TextureMapFormat().read(tmp_path)
    base = _whole_image_values(tmp_path / "m_basecolor.png", True)
    rough_v = _whole_image_values(tmp_path / "m_roughness.png", False).mean(axis=2)
    metal_v = _whole_image_values(tmp_path / "m_metallic.png", False)[:, :, 0]
    expected = np.concatenate([base, metal_v[..., None], rough_v[..., None]], axis=-1)
    assert ds.model == "metallic_roughness"
    assert np.array_equal(ds.params, np.clip(expected, 0, 1).reshape(-1, 5))
    whole = TextureMapFormat().read(tmp_path, model="cook_torrance")
    monkeypatch.setattr(texture_maps, "BLOCK_TEXELS", 1 << 20)
    assert np.array_equal(TextureMapFormat().read(tmp_path, model="cook_torrance").params,
                          whole.params)


def _map_bytes(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.suffix == ".png"}


def _npz_arrays(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as npz:
        return {k: npz[k] for k in npz.files}


def test_an_unedited_written_set_written_again_reproduces_every_map_bit_for_bit(tmp_path):
    """Read a folder of 16-bit maps written by us, write it again: the same bytes in
    every map and the same arrays in the npz (the parameters came back exactly)."""
    src = tmp_path / "src"
    src.mkdir()
    _write(src / "t_basecolor.png", _smooth_codes(300, 200, 3))
    _write(src / "t_roughness.png", _smooth_codes(300, 200, 1, seed=5))
    ds, _ = load_material(src, model="cook_torrance")  # the layout cook_torrance writes
    edited = ds.with_params(EditPlan(_model(ds), [_darken(ds)]).apply(
        ds.params, np.linspace(0, 1, ds.n_samples)[None, :]))
    save_material(tmp_path / "a", edited)
    again, _ = load_material(tmp_path / "a")
    assert np.array_equal(again.params, edited.params)
    save_material(tmp_path / "b", again)
    assert _map_bytes(tmp_path / "a") == _map_bytes(tmp_path / "b")
    a, b = _npz_arrays(tmp_path / "a" / EXACT), _npz_arrays(tmp_path / "b" / EXACT)
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    with zipfile.ZipFile(tmp_path / "a" / EXACT) as z:  # deflated, as np.savez_compressed
        assert {i.compress_type for i in z.infolist()} == {zipfile.ZIP_DEFLATED}


def _model(ds):
    from appedit_viz.materials import check_material

    return check_material(ds)


def _darken(ds) -> Constraint:
    return Constraint("paint", np.arange(10), parse_edit(_model(ds), {"kd": {"scale": 0.5}}))


def test_unedited_metallic_roughness_set_writes_back_its_input_files_byte_for_byte(tmp_path):
    """16-bit and 8-bit maps of a metalness set, read and written unedited: every output
    file is its input file (16-bit maps stay 16-bit: they are not even re-encoded)."""
    src = tmp_path / "src"
    src.mkdir()
    _write(src / "m_basecolor.png", _smooth_codes(64, 48, 3, np.uint16))
    _write(src / "m_metallic.png", _smooth_codes(64, 48, 1, np.uint8, seed=1))
    _write(src / "m_roughness.png", _smooth_codes(64, 48, 1, np.uint16, seed=2))
    ds, _ = load_material(src)
    assert ds.model == "metallic_roughness"
    save_material(tmp_path / "out", ds)
    assert _map_bytes(tmp_path / "out") == _map_bytes(src)
    edited = ds.with_params(EditPlan(_model(ds), [
        Constraint("p", np.arange(5), parse_edit(_model(ds), {"base_color": {"scale": 0.5}}))
    ]).apply(ds.params, np.ones((1, ds.n_samples))))
    save_material(tmp_path / "edited", edited)
    out = _map_bytes(tmp_path / "edited")
    assert out["m_roughness.png"] == _map_bytes(src)["m_roughness.png"]
    assert read_codes(tmp_path / "edited" / "m_basecolor.png").dtype == np.uint16


def test_srgb_codes_by_float32_equal_the_float64_formula_on_every_value():
    """A million random linear values, the segment's knee, both ends and the exact
    rounding boundaries of 2,000 codes: the float32 path with its float64 fix-up
    gives each the float64 formula's code."""
    rng = np.random.default_rng(7)
    boundaries = srgb_to_linear((rng.integers(0, 65535, 2000) + 0.5) / 65535)
    v = np.concatenate([rng.random(1_000_000), rng.random(100_000) * 0.004,
                        [0.0, 1.0, 0.0031308, 0.00313, 0.0031316, -0.1, 1.2], boundaries,
                        np.nextafter(boundaries, 0), np.nextafter(boundaries, 1)])
    expected = np.round(np.clip(linear_to_srgb(v), 0.0, 1.0) * 65535)
    assert np.array_equal(srgb_codes16(v), expected)
    assert np.array_equal(srgb_codes16(v.reshape(-1, 1)), expected.reshape(-1, 1))
