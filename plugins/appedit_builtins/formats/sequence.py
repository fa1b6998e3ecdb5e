"""A folder of frames: time-varying SVBRDF maps or images as one material.

| option   | type | default | meaning                                              |
|----------|------|---------|------------------------------------------------------|
| max_size | int  | none    | box-filter every frame so no side exceeds this       |

Layouts (frames sorted naturally: ``frame_2`` before ``frame_10``):

* one map-set subfolder per frame (``frame_000/``, ``t0001/``, ...), each
  read as by ``texture_maps``;
* one image per frame (``frame_000.png``, ...): a diffuse-only
  ``cook_torrance`` with kd = the image (sRGB decoded), ks = 0, and the
  model's default rough and f0 (they do not matter while ks = 0).

Frame times come from ``times.json`` (a list, or ``{"times": [...]}``) or
``times.txt`` (one number per line), else 0, 1, ..., F-1. Every frame must
have the same size. Samples are frame-major; ``grid_shape`` is the
per-frame shape. Writing uses the image layout (16-bit PNG) when ks = 0 and
rough, f0 are the defaults everywhere, else map-set subfolders (each with
its own exact ``appedit_params.npz``, see ``texture_maps``); then
``times.json`` (written last).

Bit-exact round trips: the image layout also gets ``appedit_params.npz`` in
the sequence folder: the float64 parameters (F, rows, cols, 8), normals and
per-sample extras, and the sha256 of every frame image. A frame whose image
still has its sha256 takes its exact parameters; an edited frame is decoded.
Normals and extras are kept only when every frame matched. The npz is
ignored (all frames decoded) when it is truncated or corrupt, lists other
frames than the folder holds, has other shapes, or ``max_size`` shrinks the
frames.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from appedit_builtins.formats._images import (
    box_downsample,
    linear_to_srgb,
    read_image,
    srgb_to_linear,
    write_png16,
)
from appedit_builtins.formats.texture_maps import (
    EXACT,
    MODEL,
    PARAM_NAMES,
    Grids,
    TextureMapFormat,
    _check_options,
    exact_extras,
    exact_params,
    fits,
    image_files,
    load_exact,
    map_role,
    read_map_set_extras,
    sample_extras,
    texel_uv,
    write_exact,
    write_map_set,
)
from appedit_viz.core.atomic import write_text_atomic
from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.errors import InputError
from appedit_viz.core.formats import DatasetFormat

DEFAULT_ROUGH, DEFAULT_F0 = 0.2, 0.04  # cook_torrance defaults (see its table)


def natural_key(name: str) -> list:
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name)]


def frame_folders(folder: Path) -> list[Path]:
    maps = TextureMapFormat()
    subs = [p for p in folder.iterdir() if p.is_dir() and not p.name.startswith(".")]
    return sorted((p for p in subs if maps.identify(p)), key=lambda p: natural_key(p.name))


def frame_images(folder: Path) -> list[Path]:
    images = [p for p in image_files(folder) if not p.name.startswith(".")]
    return sorted((p for p in images if map_role(p)[0] is None),
                  key=lambda p: natural_key(p.name))


class SequenceFormat(DatasetFormat):
    name = "sequence"
    description = "folder of frames: map-set subfolders or one image per frame"
    extensions = ("",)
    priority = 4
    can_write = True

    def identify(self, path: Path) -> bool:
        path = Path(path)
        if not path.is_dir() or TextureMapFormat().identify(path):
            return False
        return bool(frame_folders(path) or frame_images(path))

    def read(self, path: Path, **options) -> MaterialDataset:
        path = Path(path)
        if not path.is_dir():
            raise InputError("no such folder of frames", path)
        _check_options(options, path)
        max_size = options.get("max_size")
        folders = frame_folders(path)
        if folders:
            frames = [read_map_set_extras(f, max_size=max_size) for f in folders]
            names = folders
        else:
            names = frame_images(path)
            if not names:
                raise InputError("no frames: neither map-set subfolders nor images", path)
            frames = read_image_frames(path, names, max_size)
        _check_frames([f[0] for f in frames], names)
        return sequence_dataset(frames, read_times(path, len(frames)))

    def write(self, path: Path, dataset: MaterialDataset, **options) -> None:
        write_sequence(Path(path), dataset)


def read_image_frames(folder: Path, names: list[Path], max_size: int | None) -> list[Grids]:
    """Each frame from the exact npz while its image is unchanged, else decoded."""
    loaded = load_exact(folder / EXACT)
    if loaded is None or [p.name for p in names] != list(loaded[1]):
        return [(_image_params(p, max_size), None, {}) for p in names]
    arrays, fresh = loaded
    params = arrays.get("params")
    shape = params.shape[1:3] if params is not None and params.ndim == 4 else (0, 0)
    params = exact_params(arrays, (len(names), *shape, len(PARAM_NAMES)))
    if params is None or not fits(shape, max_size):
        return [(_image_params(p, max_size), None, {}) for p in names]
    frames = [(params[f], None, {}) if fresh[p.name] else (_image_params(p, max_size), None, {})
              for f, p in enumerate(names)]
    return _with_frame_extras(frames, arrays, shape) if all(fresh.values()) else frames


def _with_frame_extras(frames: list[Grids], arrays: dict[str, np.ndarray],
                       shape: tuple[int, int]) -> list[Grids]:
    """Split the npz's normals (F, rows, cols, 3) and extras (F * n, ...) over the frames."""
    n = shape[0] * shape[1]
    normals = arrays.get("normals")
    extras = exact_extras(arrays, len(frames) * n)
    if extras is None or (normals is not None and (normals.shape != (len(frames), *shape, 3)
                                                   or normals.dtype.kind != "f")):
        return frames
    return [(grid, None if normals is None else normals[f],
             {k: v[f * n:(f + 1) * n] for k, v in extras.items()})
            for f, (grid, _, _) in enumerate(frames)]


def _image_params(path: Path, max_size: int | None) -> np.ndarray:
    data, coded = read_image(path)
    colour = np.repeat(data, 3, axis=2) if data.shape[2] == 1 else data
    kd = np.clip(box_downsample(srgb_to_linear(colour) if coded else colour, max_size), 0, 1)
    rest = np.broadcast_to([0.0, 0.0, 0.0, DEFAULT_ROUGH, DEFAULT_F0], kd.shape[:2] + (5,))
    return np.concatenate([kd, rest], axis=-1)


def _check_frames(grids: list[np.ndarray], names: list[Path]) -> None:
    shape = grids[0].shape[:2]
    for grid, name in zip(grids, names, strict=True):
        if grid.shape[:2] != shape:
            raise InputError(f"frame is {grid.shape[1]}x{grid.shape[0]} but "
                             f"{names[0].name} is {shape[1]}x{shape[0]}", name)


def read_times(folder: Path, n_frames: int) -> np.ndarray:
    """Frame times from times.json / times.txt, else 0..F-1; InputError names the file."""
    for name in ("times.json", "times.txt"):
        path = folder / name
        if path.is_file():
            try:
                times = _parse_times(path)
            except InputError as err:
                raise err.with_path(path) from None
            if len(times) != n_frames:
                raise InputError(f"lists {len(times)} times for {n_frames} frames", path)
            if not np.isfinite(times).all() or np.any(np.diff(times) <= 0):
                raise InputError("times must be finite and strictly increasing", path)
            return times
    return np.arange(n_frames, dtype=np.float64)


def _parse_times(path: Path) -> np.ndarray:
    text = path.read_text(encoding="utf-8", errors="replace")
    try:
        if path.suffix == ".json":
            doc = json.loads(text)
            values = doc.get("times") if isinstance(doc, dict) else doc
        else:
            values = [line.split("#", 1)[0] for line in text.splitlines()]
            values = [float(v) for v in values if v.strip()]
        return np.asarray(values, dtype=np.float64).reshape(-1)
    except (ValueError, TypeError, json.JSONDecodeError) as err:
        raise InputError(f"times are not a list of numbers ({err})") from None


def sequence_dataset(frames: list[Grids], times: np.ndarray) -> MaterialDataset:
    """Frames (params, normals, extras) stacked frame-major; extras all frames share."""
    rows, cols = frames[0][0].shape[:2]
    uv, positions = texel_uv(rows, cols)
    n = rows * cols
    shared = set.intersection(*(set(extras) for _, _, extras in frames))
    extras = {k: np.concatenate([e[k] for _, _, e in frames]) for k in sorted(shared)}
    if all(normals is not None for _, normals, _ in frames):
        extras["normals"] = np.concatenate([normals.reshape(-1, 3) for _, normals, _ in frames])
    return MaterialDataset(
        model=MODEL, param_names=PARAM_NAMES,
        params=np.concatenate([g.reshape(-1, len(PARAM_NAMES)) for g, _, _ in frames]),
        positions=np.tile(positions, (len(frames), 1)),
        frame=np.repeat(np.arange(len(frames)), n), frame_times=times,
        grid_shape=(rows, cols), uv=np.tile(uv, (len(frames), 1)), extras=extras,
    )


def write_sequence(folder: Path, ds: MaterialDataset) -> None:
    """Frames as images (diffuse-only data) or map-set subfolders, then times.json."""
    if ds.grid_shape is None or ds.frame is None:
        raise InputError("a frame sequence needs time-varying grid data "
                         "(grid_shape and frame)", folder)
    _check_model(ds, folder)
    p = ds.params
    diffuse_only = bool(np.all(p[:, 3:6] == 0) and np.all(p[:, 6] == DEFAULT_ROUGH)
                        and np.all(p[:, 7] == DEFAULT_F0))
    _check_target(folder, diffuse_only, ds.n_frames)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / EXACT).unlink(missing_ok=True)  # never paired with new frames after a crash
    if diffuse_only:
        _write_image_frames(folder, ds)
    else:
        _write_map_frames(folder, ds)
    times = {"times": [float(t) for t in ds.frame_times]}
    write_text_atomic(folder / "times.json", json.dumps(times, indent=2) + "\n")


def _frame_order(ds: MaterialDataset) -> np.ndarray:
    """Sample indices frame by frame, the order a read gives back."""
    return np.concatenate([ds.frame_samples(f) for f in range(ds.n_frames)])


def _write_image_frames(folder: Path, ds: MaterialDataset) -> None:
    """16-bit sRGB images, then the exact npz with every image's sha256."""
    order = _frame_order(ds)
    grids = ds.params[order].reshape(ds.n_frames, *ds.grid_shape, len(PARAM_NAMES))
    digests = {f"frame_{f:04d}.png": write_png16(folder / f"frame_{f:04d}.png",
                                                 linear_to_srgb(grid[..., :3]))
               for f, grid in enumerate(grids)}
    arrays = {"params": grids, **sample_extras(ds, order)}
    normals = ds.extras.get("normals")
    if normals is not None and normals.shape == (ds.n_samples, 3):
        arrays["normals"] = np.asarray(normals)[order].reshape(ds.n_frames, *ds.grid_shape, 3)
    write_exact(folder / EXACT, digests, arrays)


def _write_map_frames(folder: Path, ds: MaterialDataset) -> None:
    normals = ds.extras.get("normals")
    if normals is not None and normals.shape != (ds.n_samples, 3):
        normals = None
    for f in range(ds.n_frames):
        idx = ds.frame_samples(f)
        grid = ds.params[idx].reshape(*ds.grid_shape, len(PARAM_NAMES))
        n = None if normals is None else normals[idx].reshape(*ds.grid_shape, 3)
        write_map_set(folder / f"frame_{f:04d}", grid, n, sample_extras(ds, idx))


def _check_model(ds: MaterialDataset, folder: Path) -> None:
    if ds.model != MODEL or ds.param_names != PARAM_NAMES:
        raise InputError(f"frame sequences hold {MODEL} {list(PARAM_NAMES)}, not {ds.model} "
                         f"{list(ds.param_names)}", folder)
    counts = np.bincount(ds.frame, minlength=ds.n_frames)
    rows, cols = ds.grid_shape
    if np.any(counts != rows * cols):
        raise InputError(f"every frame needs {rows * cols} samples, got {counts.tolist()}",
                         folder)


def _check_target(folder: Path, images: bool, n_frames: int) -> None:
    """Refuse to mix layouts or leave stale frames that a later read would pick up."""
    if not folder.exists():
        return
    if not folder.is_dir():
        raise InputError("exists and is not a folder", folder)
    expected = {f"frame_{f:04d}" + (".png" if images else "") for f in range(n_frames)}
    found = {p.name for p in frame_folders(folder) + frame_images(folder)}
    if found - expected:
        raise InputError(f"already holds other frames ({', '.join(sorted(found - expected)[:3])}"
                         "); write to a new or empty folder", folder)
