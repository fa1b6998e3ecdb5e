"""The NPZ interchange format (docs/formats.md).

Required: ``model`` (0-d string), ``param_names`` (P strings), ``params``
(N, P float), ``positions`` (N, 3). Optional: ``frame`` (N int),
``frame_times`` (F float), ``grid_shape`` (2 int), ``faces`` (F, 3 int),
``uv`` (N, 2), and any further arrays (kept as extras, e.g. ``labels``).
Read with ``allow_pickle=False``; written atomically.
"""

from __future__ import annotations

import os
import zipfile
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
        with np.load(path, allow_pickle=False) as data:
            if not isinstance(data, np.lib.npyio.NpzFile):
                raise InputError("not an .npz archive (a single .npy array)", path)
            return {k: data[k] for k in data.files}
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


COMPRESS_LIMIT = 64 * 2**20  # zlib runs at ~10 MB/s: larger files are stored plainly


def write_npz(
    path: str | os.PathLike, dataset: MaterialDataset, compressed: bool | None = None
) -> None:
    """Write atomically: a temporary file in the same folder, renamed when complete.

    ``compressed=None`` compresses files below ``COMPRESS_LIMIT`` only, so saving
    a 240 MB curve dataset takes a second rather than half a minute.
    """
    arrays = dataset_arrays(dataset)
    if compressed is None:
        compressed = sum(a.nbytes for a in arrays.values()) < COMPRESS_LIMIT
    save = np.savez_compressed if compressed else np.savez
    with atomic_path(path, suffix=".npz") as tmp, open(tmp, "wb") as fh:
        save(fh, **arrays)


def write_arrays_npz(path: str | os.PathLike, **arrays: np.ndarray) -> None:
    """Write named arrays atomically (influence files and the like)."""
    with atomic_path(path, suffix=".npz") as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)
