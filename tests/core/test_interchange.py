"""The NPZ interchange: round trip, strict reading, atomic writing."""

import zipfile

import numpy as np
import pytest

from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.errors import InputError
from appedit_viz.core.interchange import read_npz, write_arrays_npz, write_npz


def test_round_trip_keeps_every_key_bit_exact(tmp_path, patches_small):
    path = tmp_path / "m.npz"
    write_npz(path, patches_small)
    back = read_npz(path)
    assert back.model == "ward" and back.param_names == patches_small.param_names
    assert back.params.tobytes() == patches_small.params.tobytes()
    assert back.grid_shape == (64, 64)
    assert np.array_equal(back.extras["labels"], patches_small.extras["labels"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.npz"]  # no temporary left


def test_time_varying_keys_round_trip(tmp_path):
    n = 6
    ds = MaterialDataset("ward", ("kd_r", "kd_g", "kd_b", "ks_r", "ks_g", "ks_b", "alpha"),
                         np.full((n, 7), 0.2), np.zeros((n, 3)), frame=np.repeat([0, 1, 2], 2),
                         frame_times=np.array([0.0, 0.5, 2.0]))
    write_npz(tmp_path / "t.npz", ds)
    back = read_npz(tmp_path / "t.npz")
    assert back.n_frames == 3 and np.array_equal(back.frame, ds.frame)
    assert list(back.frame_samples(1)) == [2, 3]


def write_raw(path, **arrays):
    np.savez(path, **arrays)
    return path


def base(n=4):
    return {"model": np.array("ward"),
            "param_names": np.array(["kd_r", "kd_g", "kd_b", "ks_r", "ks_g", "ks_b", "alpha"]),
            "params": np.full((n, 7), 0.2), "positions": np.zeros((n, 3))}


@pytest.mark.parametrize("change, message", [
    (lambda a: a.pop("params"), "missing key"),
    (lambda a: a.update(positions=np.zeros((3, 3))), "positions has shape"),
    (lambda a: a.update(model=np.array(["a", "b"])), "0-d string"),
    (lambda a: a.update(params=np.full((4, 6), 0.2)), "6 columns but 7 param_names"),
    (lambda a: a.update(frame=np.zeros(4, int)), "given together"),
    (lambda a: a.update(faces=np.array([[0, 1, 9]])), "faces index"),
    (lambda a: a.update(grid_shape=np.array([3, 3])), "does not hold"),
    (lambda a: a.update(params=np.array([["a"] * 7] * 4)), "must be numeric"),
])
def test_malformed_files_name_the_file_and_the_problem(tmp_path, change, message):
    arrays = base()
    change(arrays)
    path = write_raw(tmp_path / "bad.npz", **arrays)
    with pytest.raises(InputError, match=message) as err:
        read_npz(path)
    assert str(err.value).startswith(str(path)) and "\n" not in str(err.value)


def test_not_an_npz(tmp_path):
    (tmp_path / "x.npz").write_text("hello")
    with pytest.raises(InputError, match="not an .npz archive"):
        read_npz(tmp_path / "x.npz")
    with pytest.raises(InputError, match="no such file"):
        read_npz(tmp_path / "missing.npz")
    obj = tmp_path / "obj.npz"
    np.savez(obj, model=np.array("ward"), params=np.array([{"a": 1}], dtype=object))
    with pytest.raises(InputError, match="pickles"):
        read_npz(obj)


def test_a_failed_write_leaves_no_file(tmp_path, patches_small, monkeypatch):
    target = tmp_path / "out.npz"

    def boom(fh, array, **options):
        fh.write(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(np.lib.format, "write_array", boom)
    with pytest.raises(OSError):
        write_npz(target, patches_small)
    assert list(tmp_path.iterdir()) == []


def test_outputs_get_the_usual_permissions(tmp_path, patches_small):
    import os

    mask = os.umask(0)
    os.umask(mask)
    write_npz(tmp_path / "p.npz", patches_small)
    assert (tmp_path / "p.npz").stat().st_mode & 0o777 == 0o666 & ~mask


def _methods(path):
    with zipfile.ZipFile(path) as zf:
        return {i.filename[:-4]: i.compress_type for i in zf.infolist()}


def test_only_arrays_that_compress_are_deflated(tmp_path):
    """Random parameters (5 % smaller for 0.4 s of zlib) are stored, the rest deflated."""
    n = 100_000
    rng = np.random.default_rng(0)
    ds = MaterialDataset("ward", ("kd_r", "kd_g", "kd_b", "ks_r", "ks_g", "ks_b", "alpha"),
                         rng.uniform(0.0, 0.5, (n, 7)), np.zeros((n, 3)),
                         extras={"labels": np.repeat(np.arange(10), n // 10)})
    write_npz(tmp_path / "auto.npz", ds)
    methods = _methods(tmp_path / "auto.npz")
    assert methods["params"] == zipfile.ZIP_STORED
    assert methods["positions"] == methods["labels"] == methods["model"] == zipfile.ZIP_DEFLATED
    with np.load(tmp_path / "auto.npz", allow_pickle=False) as data:  # plain numpy reads it
        assert data["params"].tobytes() == ds.params.tobytes()
        assert np.array_equal(data["labels"], ds.extras["labels"])
    for flag, method in ((True, zipfile.ZIP_DEFLATED), (False, zipfile.ZIP_STORED)):
        write_npz(tmp_path / f"{flag}.npz", ds, compressed=flag)
        assert set(_methods(tmp_path / f"{flag}.npz").values()) == {method}
        assert read_npz(tmp_path / f"{flag}.npz").params.tobytes() == ds.params.tobytes()


def test_influence_files_round_trip_compressed(tmp_path):
    values = np.linspace(0, 1, 200_000, dtype=np.float32).reshape(-1, 2)
    write_arrays_npz(tmp_path / "i.npz", influence=values, names=np.array(["a", "b"]))
    with np.load(tmp_path / "i.npz", allow_pickle=False) as data:
        assert np.array_equal(data["influence"], values) and list(data["names"]) == ["a", "b"]
    assert _methods(tmp_path / "i.npz")["influence"] == zipfile.ZIP_DEFLATED


@pytest.fixture
def mapped_file(tmp_path, monkeypatch):
    """A file of ours whose params entry is stored and large enough to be mapped."""
    from appedit_viz.core import interchange

    monkeypatch.setattr(interchange, "MAP_BYTES", 4096)
    arrays = base(6000)  # random and above PROBE_BYTES: stored, not deflated
    arrays["params"] = np.random.default_rng(3).random((6000, 7))
    path = tmp_path / "big.npz"
    write_npz(path, MaterialDataset("ward", tuple(arrays["param_names"]), arrays["params"],
                                    arrays["positions"]))
    return path, arrays


def _entry(path, name):
    with zipfile.ZipFile(path) as zf:
        return zf.getinfo(name + ".npy")


def test_a_large_stored_entry_is_mapped_and_the_input_never_changes(mapped_file):
    path, arrays = mapped_file
    before = path.read_bytes()
    path.chmod(0o444)  # inputs may be read-only
    back = read_npz(path)
    assert isinstance(back.params.base, np.memmap)  # mapped, not copied
    assert back.params.tobytes() == arrays["params"].tobytes()
    back.params[:, 0] = -1.0  # an in-place edit stays in this process
    assert path.read_bytes() == before
    assert np.array_equal(read_npz(path).params, arrays["params"])


def test_a_damaged_mapped_entry_is_refused_by_its_crc(mapped_file):
    path, _ = mapped_file
    info = _entry(path, "params")
    data = bytearray(path.read_bytes())
    data[info.header_offset + 200 + 8 * 1000] ^= 0x10  # one bit of one value
    path.write_bytes(bytes(data))
    with pytest.raises(InputError, match=r"big\.npz.*CRC") as err:
        read_npz(path)
    assert "\n" not in str(err.value)


def test_a_truncated_mapped_entry_is_a_one_line_error(mapped_file):
    path, _ = mapped_file
    info = _entry(path, "params")
    path.write_bytes(path.read_bytes()[: info.header_offset + 4000])
    with pytest.raises(InputError, match=r"big\.npz.*not a readable \.npz"):
        read_npz(path)


def test_stored_arrays_we_write_start_on_64_byte_boundaries(mapped_file):
    from appedit_viz.core.interchange import _data_offset

    path, _ = mapped_file
    with zipfile.ZipFile(path) as zf, open(path, "rb") as fh:
        stored = [i for i in zf.infolist() if i.compress_type == zipfile.ZIP_STORED]
        assert stored and zf.testzip() is None
        for info in stored:
            fh.seek(_data_offset(fh, info))
            version = np.lib.format.read_magic(fh)
            np.lib.format.read_array_header_1_0(fh) if version == (1, 0) else \
                np.lib.format.read_array_header_2_0(fh)
            assert fh.tell() % 64 == 0, info.filename


def test_an_unaligned_stored_array_from_np_savez_is_read_by_copy(tmp_path, monkeypatch):
    from appedit_viz.core import interchange

    monkeypatch.setattr(interchange, "MAP_BYTES", 4096)
    arrays = base(2000)
    arrays["params"] = np.random.default_rng(5).random((2000, 7))
    for pad in range(8):  # some of these place the data off an 8-byte boundary
        arrays["x" * (pad + 1)] = np.zeros(1)
        path = write_raw(tmp_path / f"savez{pad}.npz", **arrays)
        back = read_npz(path)
        assert back.params.flags.aligned and back.params.flags.writeable
        assert np.array_equal(back.params, arrays["params"])
