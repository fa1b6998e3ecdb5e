"""Write a ``metallic_roughness`` texture-map folder back in the layout it was read from.

The inverse of ``texture_maps.read_folder`` for that model: every file of the
source folder is copied byte for byte, except the maps holding a texel whose
parameters changed, which are rewritten with the same name, format, bit
depth, channel count and (for packed maps) channel order; only the changed
texels get new codes, so the occlusion channel of a packed map, the alpha of
a base colour and every unedited texel keep their stored values (a JPEG is
re-encoded as a whole, at quality 100, 4:4:4). Each material of a
multi-material folder goes back into its own files. A parameter edited where
no map holds it (metalness without a metalness map) gets a new 16-bit map
named after its material, ``<material>_Metalness.png``.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np

from appedit_builtins.formats._images import (
    encode_codes,
    linear_to_srgb,
    read_codes,
    write_bytes_atomic,
)
from appedit_builtins.formats.texture_maps import (
    MR_MODEL,
    MR_PARAM_NAMES,
    PACKED_CHANNELS,
    DecodedFolder,
    decode_folder,
    material_key,
    nearest_texels,
)
from appedit_viz.core.atomic import atomic_path
from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.errors import InputError

BASE, METAL, ROUGH = slice(0, 3), 3, 4
NEW_MAP_WORD = {"rough": "Roughness", "metal": "Metalness"}


def write_back(out: Path, dataset: MaterialDataset) -> None:
    """The source folder's files into ``out``, the maps of edited texels re-encoded."""
    out = Path(out)
    source = _source_folder(out, dataset)
    layout = dataset.metadata["maps_source"]
    original = decode_folder(source, layout.get("max_size"), MR_MODEL, normals=False)
    _check_unchanged(out, source, layout, original, dataset)
    rows, cols = dataset.grid_shape
    new = dataset.params.reshape(rows, cols, len(MR_PARAM_NAMES))
    old = original.params
    maps = MapCodes(source, tuple(layout["shape"]))  # every material's grid (one size)
    for material in layout["materials"]:
        c0, c1 = material["columns"]
        created = _new_maps(maps, material, new[:, c0:c1], old[:, c0:c1])
        for r0 in range(0, rows, BLOCK_ROWS):  # temporaries of a block, not of the grid
            block = slice(r0, r0 + BLOCK_ROWS)
            _material_edits(maps, material, new[block, c0:c1], old[block, c0:c1], block,
                            created)
    written = {name: _encoded(codes, source / name) for name, codes in maps.changed().items()}
    copied = [p for p in sorted(source.iterdir()) if p.is_file() and p.name not in written]
    _check_target(out, {p.name for p in copied} | set(written))
    out.mkdir(parents=True, exist_ok=True)
    for path in copied:
        with atomic_path(out / path.name) as tmp:
            shutil.copyfile(path, tmp)
    for name, blob in written.items():
        write_bytes_atomic(out / name, blob)


def _encoded(codes: np.ndarray, path: Path) -> bytes:
    """The edited map in its file's format; every map is encoded before any is written."""
    try:
        return encode_codes(codes, path.suffix)
    except InputError as err:
        raise err.with_path(path) from None


def _source_folder(out: Path, dataset: MaterialDataset) -> Path:
    layout = dataset.metadata.get("maps_source")
    folder = Path(str(layout.get("folder", ""))) if isinstance(layout, dict) else None
    if folder is None or not folder.is_dir() or layout.get("model") != MR_MODEL:
        raise InputError(f"{MR_MODEL} texture maps are written in the layout of the folder "
                         "they were read from; this material was not read from one", out)
    if out.resolve() == folder.resolve():
        raise InputError("is the folder the maps were read from: write to a new folder "
                         "(the input is never modified)", out)
    if dataset.grid_shape is None or tuple(dataset.param_names) != MR_PARAM_NAMES:
        raise InputError(f"texture maps hold {MR_MODEL} {list(MR_PARAM_NAMES)} on a grid",
                         out)
    return folder


def _check_unchanged(out: Path, source: Path, layout: dict, original: DecodedFolder,
                     dataset: MaterialDataset) -> None:
    """The source still decodes to the layout and grid the dataset came with, at full size."""
    now = original.metadata["maps_source"]
    same = (now["materials"] == layout["materials"]
            and original.params.shape[:2] == tuple(dataset.grid_shape)
            and np.array_equal(original.extras.get("material", []),
                               dataset.extras.get("material", [])))
    if not same:
        raise InputError(f"the maps in {source} changed since they were read", out)
    first = layout["materials"][0]["maps"]
    colour = first.get("base", first.get("diffuse"))[0]
    if read_codes(source / colour).shape[:2] != tuple(layout["shape"]):
        raise InputError("a folder read with max_size (texels averaged) cannot be written "
                         "into its maps: read it at full size", out)


def _check_target(out: Path, names: set[str]) -> None:
    """Refuse a folder holding other files: a later read would mix them in."""
    if not out.exists():
        return
    if not out.is_dir():
        raise InputError("is not a folder", out)
    other = sorted(p.name for p in out.iterdir() if p.name not in names)
    if other:
        raise InputError(f"holds other files ({', '.join(other[:3])}"
                         f"{', ...' if len(other) > 3 else ''}): write to a new or empty "
                         "folder", out)


class MapCodes:
    """The stored codes of the maps being edited, read once each."""

    def __init__(self, source: Path, grid: tuple[int, int]) -> None:
        self.source, self.grid = source, grid
        self.codes: dict[str, np.ndarray] = {}
        self.originals: dict[str, np.ndarray] = {}

    def get(self, name: str, colour: bool = False) -> np.ndarray:
        if name not in self.codes:
            codes = read_codes(self.source / name)
            if codes.dtype.kind not in "u":
                raise InputError("edited float (EXR) maps cannot be written back yet; "
                                 "save as .npz or .vtp", self.source / name)
            self.originals[name] = codes
            codes = codes[:, :, None] if codes.ndim == 2 else codes
            if codes.shape[:2] != self.grid:  # read at the nearest texel: written at the grid's
                rows, cols = nearest_texels(codes.shape[:2], self.grid)
                codes = codes[rows][:, cols]
            self.codes[name] = codes.copy()
        if colour and self.codes[name].shape[2] < 3:  # a grey colour map turns RGB
            grey = self.codes[name]
            self.codes[name] = np.concatenate([np.repeat(grey[:, :, :1], 3, axis=2),
                                               grey[:, :, 1:]], axis=2)
        return self.codes[name]

    def new(self, name: str, shape: tuple[int, int]) -> None:
        """A 16-bit grey map no file held yet (``get`` then returns its codes)."""
        self.codes[name] = np.zeros(shape + (1,), dtype=np.uint16)

    def changed(self) -> dict[str, np.ndarray]:
        """Name -> codes (2-D where the file was grey) of maps whose codes differ."""
        out = {}
        for name, codes in self.codes.items():
            codes = codes[:, :, 0] if codes.shape[2] == 1 else codes
            old = self.originals.get(name)
            if old is None or old.shape != codes.shape or not np.array_equal(old, codes):
                out[name] = codes
        return out


BLOCK_ROWS = 256  # rows of the grid compared and re-coded at a time
SCALAR_ROLES = (("rough", ROUGH), ("metal", METAL))


def _new_maps(maps: MapCodes, material: dict, new: np.ndarray, old: np.ndarray
              ) -> dict[str, str]:
    """Role -> new map name, for each parameter edited where no map holds it: a new
    16-bit map then gets every texel of the material."""
    files = {role: tuple(v) for role, v in material["maps"].items()}
    packed = PACKED_CHANNELS[files["packed"][1]] if "packed" in files else ()
    held = set(files) | set(packed) | ({"rough"} if "gloss" in files or "gloss" in packed
                                       else set())
    colour = files.get("base", files.get("diffuse"))[0]
    created = {}
    for role, column in SCALAR_ROLES:
        if role not in held and (new[..., column] != old[..., column]).any():
            stem = material_key(Path(colour))
            created[role] = f"{stem + '_' if stem else ''}{NEW_MAP_WORD[role]}.png"
            maps.new(created[role], new.shape[:2])
    return created


def _material_edits(maps: MapCodes, material: dict, new: np.ndarray, old: np.ndarray,
                    rows: slice, created: dict[str, str]) -> None:
    """The edits of one block of ``rows`` of a material into its maps' codes."""
    files = {role: tuple(v) for role, v in material["maps"].items()}
    colour = files.get("base", files.get("diffuse"))[0]
    _store(maps.get, colour, new[..., BASE], old[..., BASE], linear_to_srgb, None, rows, True)
    packed = PACKED_CHANNELS[files["packed"][1]] if "packed" in files else ()
    for role, column in SCALAR_ROLES:
        n, o = new[..., column:column + 1], old[..., column:column + 1]
        # the reader's order: own map, packed channel, own gloss map, packed gloss channel
        if role in files:
            _store(maps.get, files[role][0], n, o, _same, None, rows)
        elif role in packed:
            _store(maps.get, files["packed"][0], n, o, _same, packed.index(role), rows)
        elif role == "rough" and "gloss" in files:
            _store(maps.get, files["gloss"][0], n, o, _one_minus, None, rows)
        elif role == "rough" and "gloss" in packed:
            _store(maps.get, files["packed"][0], n, o, _one_minus, packed.index("gloss"), rows)
        elif role in created:  # every texel of the new map
            _store(maps.get, created[role], n, np.full_like(o, np.nan), _same, None, rows)


def _same(v: np.ndarray) -> np.ndarray:
    return v


def _one_minus(v: np.ndarray) -> np.ndarray:
    """Roughness as gloss (smoothness)."""
    return 1.0 - v


def _store(get: Callable[..., np.ndarray], name: str, new: np.ndarray, old: np.ndarray,
           to_stored: Callable[[np.ndarray], np.ndarray], channel: int | None,
           rows: slice, colour: bool = False) -> None:
    """New codes for the texels whose values changed; every other code stays as stored.

    ``channel`` is a packed map's channel; else a scalar goes into every colour
    channel of its map (the reader averages them) and a colour into R, G, B.
    ``rows``: the block of the map's rows that ``new`` and ``old`` hold.
    """
    changed = (new != old).any(axis=-1)
    if not changed.any():
        return
    codes = get(name, colour)[rows]  # a view: the block's codes are written in place
    top = np.iinfo(codes.dtype).max
    values = np.round(np.clip(to_stored(new[changed]), 0.0, 1.0) * top).astype(codes.dtype)
    n_colour = 3 if codes.shape[2] >= 3 else 1
    if channel is not None:
        targets = [channel]
    elif colour:
        targets = [0, 1, 2]
    else:
        targets = list(range(n_colour))
    block = codes[changed]
    block[:, targets] = values if values.shape[1] == len(targets) else values[:, :1]
    codes[changed] = block
