"""The NPZ interchange format (docs/formats.md).

Required: ``model`` (0-d string), ``param_names`` (P strings), ``params``
(N, P float), ``positions`` (N, 3). Optional: ``frame`` (N int),
``frame_times`` (F float), ``grid_shape`` (2 int), ``faces`` (F, 3 int),
``uv`` (N, 2), and any further arrays (kept as extras, e.g. ``labels``).
Read with ``allow_pickle=False``; written atomically.
"""

from __future__ import annotations

import os
import struct
import time
import zipfile
import zlib
from pathlib import Path

import numpy as np

from appedit_viz.core.atomic import atomic_path
from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.errors import InputError

REQUIRED = ("model", "param_names", "params", "positions")
OPTIONAL = ("frame", "frame_times", "grid_shape", "faces", "uv")


def read_npz(path: str | os.PathLike) -> MaterialDataset:
    """Load and check an interchange file; InputError names the file on any problem."""
    path = Path(path)
    arrays = _load_arrays(path)
    try:
        missing = [k for k in REQUIRED if k not in arrays]
        if missing:
            raise InputError(f"missing key(s) {', '.join(missing)}")
        model = arrays["model"]
        if model.ndim != 0 or model.dtype.kind not in "US":
            raise InputError("'model' must be a 0-d string array")
        names = arrays["param_names"]
        if names.ndim != 1 or names.dtype.kind not in "US":
            raise InputError("'param_names' must be a 1-D array of strings")
        for key in ("params", "positions", "frame_times", "uv"):
            if key in arrays and arrays[key].dtype.kind not in "fiu":
                raise InputError(f"'{key}' must be numeric, got dtype {arrays[key].dtype}")
        for key in ("frame", "grid_shape", "faces"):
            if key in arrays and arrays[key].dtype.kind not in "iu":
                raise InputError(f"'{key}' must hold integers, got dtype {arrays[key].dtype}")
        extras = {k: v for k, v in arrays.items() if k not in REQUIRED + OPTIONAL}
        return MaterialDataset(
            model=str(model), param_names=tuple(str(n) for n in names),
            params=arrays["params"], positions=arrays["positions"],
            frame=arrays.get("frame"), frame_times=arrays.get("frame_times"),
            grid_shape=tuple(arrays["grid_shape"]) if "grid_shape" in arrays else None,
            faces=arrays.get("faces"), uv=arrays.get("uv"), extras=extras,
        )
    except InputError as err:
        raise err.with_path(path) from None


def _load_arrays(path: Path) -> dict[str, np.ndarray]:
    if not path.exists():
        raise InputError("no such file", path)
    if path.is_dir():
        raise InputError("is a folder, not an .npz file", path)
    try:
        with open(path, "rb") as fh:
            magic = fh.read(4)
        if magic != b"PK\x03\x04":
            kind = "empty" if not magic else "not a zip archive"
            raise InputError(f"not an .npz archive ({kind})", path)
        with zipfile.ZipFile(path) as archive, open(path, "rb") as fh:
            return {_entry_key(info.filename): _read_entry(path, archive, fh, info)
                    for info in archive.infolist()}
    except InputError:
        raise
    except PermissionError:
        raise InputError("permission denied", path) from None
    except ValueError as err:
        if "pickle" in str(err).lower():
            problem = "contains Python objects (pickles), which are not read"
            raise InputError(problem, path) from None
        raise InputError(f"not a readable .npz archive ({err})", path) from None
    except (zipfile.BadZipFile, OSError, EOFError) as err:
        problem = f"not a readable .npz archive ({type(err).__name__}: {err})"
        raise InputError(problem, path) from None


MAP_BYTES = 8 * 2**20  # stored entries at least this large are mapped, not copied
# POSIX only: Windows cannot replace a file while it is mapped (saving over the input).
MAP_FILES = os.name == "posix"
HEADER_READERS = {(1, 0): np.lib.format.read_array_header_1_0,
                  (2, 0): np.lib.format.read_array_header_2_0}


def _entry_key(name: str) -> str:
    """The array's name, as ``np.load`` gives it."""
    return name[:-4] if name.endswith(".npy") else name


def _read_entry(path: Path, archive: zipfile.ZipFile, fh, info: zipfile.ZipInfo) -> np.ndarray:
    """One entry: large stored arrays as a private (copy-on-write) map of the file.

    A map costs no copy and no allocation, and its pages come from the page cache
    while the features read them; writes to it stay in this process, so the input
    is never changed. Its CRC is checked here (zlib releases the interpreter lock),
    as zipfile checks a read one. The file must not be truncated in place while
    the map is in use (a replacement by rename, as every writer here does, is safe).
    """
    stored = info.compress_type == zipfile.ZIP_STORED and not info.flag_bits & 0x1
    if not stored or info.file_size < MAP_BYTES or not MAP_FILES:
        return _copied(archive, info)
    start = _data_offset(fh, info)
    fh.seek(start)
    version = np.lib.format.read_magic(fh)
    read_header = HEADER_READERS.get(version)
    if read_header is None:  # a newer header version: numpy reads it
        return _copied(archive, info)
    shape, fortran, dtype = read_header(fh)
    if dtype.hasobject:
        raise ValueError("Object arrays cannot be loaded when allow_pickle=False")
    entry = np.memmap(path, dtype=np.uint8, mode="c", offset=start, shape=(info.file_size,))
    if zlib.crc32(entry) != info.CRC:  # reading maps the pages the array then uses
        raise zipfile.BadZipFile(f"Bad CRC-32 for file {info.filename!r}")
    data = entry[fh.tell() - start:]
    if data.ctypes.data % dtype.alignment:  # compiled kernels take aligned arrays only
        return _copied(archive, info)
    count = int(np.prod(shape)) * dtype.itemsize
    if data.size < count:
        raise zipfile.BadZipFile(f"entry {info.filename!r} is shorter than its array")
    return data[:count].view(dtype).reshape(shape, order="F" if fortran else "C"
                                            ).view(np.ndarray)


def _copied(archive: zipfile.ZipFile, info: zipfile.ZipInfo) -> np.ndarray:
    with archive.open(info) as entry:
        return np.lib.format.read_array(entry, allow_pickle=False)


def _data_offset(fh, info: zipfile.ZipInfo) -> int:
    """Where an entry's bytes start: after its local header, name and extra field."""
    fh.seek(info.header_offset)
    local = fh.read(30)
    if len(local) != 30 or local[:4] != b"PK\x03\x04":
        raise zipfile.BadZipFile(f"bad local header for {info.filename!r}")
    name_len = int.from_bytes(local[26:28], "little")
    extra_len = int.from_bytes(local[28:30], "little")
    return info.header_offset + 30 + name_len + extra_len


def dataset_arrays(dataset: MaterialDataset) -> dict[str, np.ndarray]:
    """The interchange keys of a dataset, extras included."""
    out: dict[str, np.ndarray] = {
        "model": np.array(dataset.model),
        "param_names": np.array(dataset.param_names),
        "params": dataset.params,
        "positions": dataset.positions,
    }
    if dataset.frame is not None:
        out["frame"] = dataset.frame
        out["frame_times"] = dataset.frame_times
    if dataset.grid_shape is not None:
        out["grid_shape"] = np.array(dataset.grid_shape, dtype=np.int64)
    if dataset.faces is not None:
        out["faces"] = dataset.faces
    if dataset.uv is not None:
        out["uv"] = dataset.uv
    out.update(dataset.extras)
    return out


COMPRESS_LIMIT = 64 * 2**20  # zlib is slow: larger files are stored plainly
ZLIB_LEVEL = 1  # numpy's level 6 takes up to twice as long for files 1-3 % smaller
STORE_RATIO = 0.9  # arrays whose probe compresses worse than this are stored plainly
PROBE_BYTES = 4 * 2**16  # bytes of an array compressed to judge it (4 spread slices)


def write_npz(
    path: str | os.PathLike, dataset: MaterialDataset, compressed: bool | None = None
) -> None:
    """Write atomically: a temporary file in the same folder, renamed when complete.

    ``compressed=None`` compresses, in files below ``COMPRESS_LIMIT`` only, the
    arrays that compress (``worth_compressing``): measured parameters are
    mostly random mantissa bits that barely deflate, so they are stored, and
    saving costs what writing costs.
    ``True`` and ``False`` compress every array (zlib's default level, as
    ``np.savez_compressed``) or none. Any of these loads with plain ``np.load``.
    """
    arrays = dataset_arrays(dataset)
    if compressed is None and sum(a.nbytes for a in arrays.values()) >= COMPRESS_LIMIT:
        compressed = False
    with atomic_path(path, suffix=".npz") as tmp, open(tmp, "wb") as fh:
        _write_zip(fh, arrays, compressed)


def write_arrays_npz(path: str | os.PathLike, **arrays: np.ndarray) -> None:
    """Write named arrays atomically (influence files and the like).

    Arrays are deflated if they compress (``worth_compressing``), as in ``write_npz``.
    """
    with atomic_path(path, suffix=".npz") as tmp, open(tmp, "wb") as fh:
        _write_zip(fh, arrays, None)


def worth_compressing(array: np.ndarray) -> bool:
    """Whether deflating ``array`` pays: a level-1 probe of a few slices shrinks it.

    Small arrays are always deflated (it costs nothing), and so are object
    arrays (pickled, as ``np.savez`` does; ``read_npz`` refuses them anyway).
    """
    if array.nbytes <= PROBE_BYTES or array.dtype.hasobject:
        return True
    data = np.ascontiguousarray(array).reshape(-1).view(np.uint8)
    part = PROBE_BYTES // 4
    starts = np.linspace(0, data.size - part, 4).astype(np.int64)
    probe = b"".join(data[o : o + part].tobytes() for o in starts)
    return len(zlib.compress(probe, ZLIB_LEVEL)) < STORE_RATIO * len(probe)


def _write_zip(fh, arrays: dict[str, np.ndarray], compressed: bool | None) -> None:
    """``np.savez`` with a choice per array: deflate (``True``), store (``False``)
    or ``worth_compressing`` at ``ZLIB_LEVEL`` (``None``)."""
    level = None if compressed else ZLIB_LEVEL
    with zipfile.ZipFile(fh, mode="w", allowZip64=True, compresslevel=level) as zf:
        for name, value in arrays.items():
            value = np.asanyarray(value)
            deflate = worth_compressing(value) if compressed is None else compressed
            entry = _entry_info(name + ".npy", fh.tell(), deflate)
            entry._compresslevel = level  # as ZipFile.open(name, "w") sets it
            with zf.open(entry, "w", force_zip64=True) as out:  # as np.savez
                np.lib.format.write_array(out, value)


ALIGN = 64  # a stored array's data starts at a multiple of this in the file (as .npy pads)
ALIGN_EXTRA_ID = 0xD935  # the padding extra field of Android's zipalign; readers skip it


def _entry_info(name: str, offset: int, deflate: bool) -> zipfile.ZipInfo:
    """An entry at ``offset``; a stored one padded (an extra field) so that its array's
    data lands on an ``ALIGN`` boundary: a read can then map it (``_read_entry``)."""
    info = zipfile.ZipInfo(name, date_time=time.localtime(time.time())[:6])
    info.compress_type = zipfile.ZIP_DEFLATED if deflate else zipfile.ZIP_STORED
    if not deflate:
        name_bytes = len(name.encode("ascii" if name.isascii() else "utf-8"))
        # local header (30) + name + this field's own 4 + the zip64 field (20), then
        # the .npy header, whose length numpy pads to a multiple of 64
        pad = -(offset + 30 + name_bytes + 4 + 20) % ALIGN
        info.extra = struct.pack("<HH", ALIGN_EXTRA_ID, pad) + bytes(pad)
    return info
