"""A folder of SVBRDF texture maps (capture and PBR pipelines) as a material.

| option   | type | default | meaning                                                  |
|----------|------|---------|----------------------------------------------------------|
| max_size | int  | none    | box-filter the maps so that neither side exceeds this    |
| model    | str  | chosen  | ``cook_torrance`` or ``metallic_roughness`` (see below)  |

Maps are found by name, case-insensitively, from the last word of the file
name backwards (``Metal030_1K_Color.jpg``: "color"):

| role      | names                                             | decoded as        |
|-----------|---------------------------------------------------|-------------------|
| base      | color, colour, col, basecolor, albedo, base, ...  | sRGB colour       |
| diffuse   | diffuse, diff                                     | sRGB colour       |
| specular  | specular, spec, reflection, refl                  | sRGB colour (F0)  |
| metal     | metalness, metallic, metal                        | linear            |
| rough     | roughness, rough                                  | linear            |
| gloss     | glossiness, gloss, smoothness (rough = 1 - gloss) | linear            |
| normal    | normal, normals, nrm, nor, normalgl, normaldx (dx, | linear, tangent   |
|           | directx beside them: DirectX)                     |                   |
| packed    | arm, orm, occlusionroughnessmetallic, rma, ...    | linear, channels  |
| ignored   | displacement, height, ambientocclusion, ao, ...   |                   |

PNG, JPEG, TIFF, TGA, BMP, EXR (``_images``: 16-bit PNGs at full precision;
float maps are taken as linear).
A folder with a metalness or packed map and no specular map is
``metallic_roughness`` (base_r base_g base_b metalness roughness: the maps'
values, base sRGB-decoded), written back into its own files by
``_map_writeback``. Any other folder is ``cook_torrance`` (kd_r kd_g kd_b
ks_r ks_g ks_b rough f0). Its metalness workflow: F0 = mix(0.04, base, metal),
kd = base (1 - metal).
Specular workflow: kd = diffuse, F0 = specular (0.04 without a map). Both:
f0 = max(luminance(F0), 0.01), ks = clip(F0 / f0, 0, 1), rough =
clip(roughness^2, 0.01, 1) (0.2 without a map). Samples are texels,
row-major from the top row; positions (u, v, 0) scaled to the aspect; a
normal map becomes ``extras["normals"]`` (OpenGL convention; DX maps flip y).

Packed maps: arm/orm/OcclusionRoughnessMetallic/OcclusionRoughMetal are R
occlusion, G roughness, B metalness; rma is R roughness, G metalness, B
occlusion; Unity's MetallicSmoothness is R metalness, A smoothness, its HDRP
MaskMap R metalness, G occlusion, B detail mask, A smoothness. Colour maps
under two or more name prefixes (``Chair_BaseColor.png``,
``Table_BaseColor.png``) are several materials: their grids sit side by side,
``extras["material"]`` says whose each texel is. ``metadata`` names the file
(and channel) of every parameter and every file that was not used.

Writing makes 16-bit PNGs: ``diffuse.png`` (kd, sRGB), ``specular.png`` (F0,
sRGB, for other tools), ``roughness.png`` (sqrt(rough)), ``ks.png``,
``f0.png`` (linear) and ``normal.png``, then ``appedit_params.npz`` (the
float64 parameters, the normals and other per-texel extras, exactly, with
the sha256 of every map written), then ``appedit_maps.json`` (the commit
point), which tells the reader to take ks and f0 from their own maps.

Cost at real sizes (4K: 16.7 M texels): a map is kept as its stored codes
and decoded a block of rows at a time through a table of every code, into
the parameter array itself, so reading peaks near the dataset's own size;
writing quantises a block of rows at a time, deflates the PNGs and the npz
at zlib level 1 (lossless at any level) and encodes the maps in a helper
thread while the npz compresses.

Reading a folder with ``appedit_maps.json`` takes the exact arrays, so round
trips are bit-exact, when the npz loads, every map it lists still has its
sha256, the shapes agree with the sidecar and ``max_size`` does not shrink
the maps. Otherwise (a map edited in another tool, a truncated or corrupt
npz) the maps are decoded (|error| < 2e-5 from 16-bit quantisation): the
npz is only ever a copy of what the maps hold, so damage to it costs the
last bits, never the material. Positions are regenerated from the grid.
"""

from __future__ import annotations

import hashlib
import json
import re
import zipfile
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from appedit_builtins.formats._images import (
    IMAGE_EXTENSIONS,
    box_downsample,
    code_values,
    encode_png16,
    exif_orientation,
    png16_codes,
    read_stored,
    write_bytes_atomic,
)
from appedit_viz.core.atomic import atomic_path, write_text_atomic
from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.errors import InputError
from appedit_viz.core.formats import DatasetFormat, check_options
from appedit_viz.core.jsonfile import read_json

MODEL = "cook_torrance"
PARAM_NAMES = ("kd_r", "kd_g", "kd_b", "ks_r", "ks_g", "ks_b", "rough", "f0")
MR_MODEL = "metallic_roughness"
MR_PARAM_NAMES = ("base_r", "base_g", "base_b", "metalness", "roughness")
SIDECAR = "appedit_maps.json"
EXACT = "appedit_params.npz"  # float64 copy of what the maps hold, with their sha256
ROLE_WORDS = {
    "base": ("basecolor", "basecolour", "color", "colour", "col", "albedo", "base",
             "basemap", "albedotransparency"),
    "diffuse": ("diffuse", "diff"),
    "specular": ("specular", "spec", "reflection", "refl"),
    "metal": ("metalness", "metallic", "metal"),
    "rough": ("roughness", "rough"),
    "gloss": ("glossiness", "gloss", "smoothness"),
    "normal": ("normalgl", "normaldx", "normal", "normals", "nrm", "nor"),
    "packed": ("arm", "orm", "occlusionroughnessmetallic", "occlusionroughmetal",
               "occlusionroughnessmetalness", "rma", "roughnessmetallicao",
               "metallicsmoothness", "maskmap"),
    "ignored": ("displacement", "disp", "height", "bump", "ambientocclusion", "occlusion",
                "ao", "opacity", "alpha", "emission", "emissive", "cavity", "preview", "mask"),
}
WORD_ROLE = {w: role for role, words in ROLE_WORDS.items() for w in words}
DX_WORDS = {"dx", "directx"}  # a normal map in the DirectX convention (green down)
# role names spelt as two words (Substance Painter's "Base_color"): the first is no part
# of the material's name
ROLE_PHRASES = {("base", "color"), ("base", "colour"), ("ambient", "occlusion"),
                ("mixed", "ao")}
# the channels of each packed convention: Poly Haven arm, glTF/Unreal ORM (R occlusion,
# G roughness, B metalness); rma (R roughness, G metalness, B occlusion); Unity's
# MetallicSmoothness (R metalness, A smoothness) and HDRP MaskMap (R metalness,
# G occlusion, B detail mask, A smoothness). Channels no parameter owns are kept.
PACKED_CHANNELS = {w: ("occlusion", "rough", "metal") for w in ROLE_WORDS["packed"]}
PACKED_CHANNELS.update({"rma": ("rough", "metal", "occlusion"),
                        "roughnessmetallicao": ("rough", "metal", "occlusion"),
                        "metallicsmoothness": ("metal", "unused", "unused", "gloss"),
                        "maskmap": ("metal", "occlusion", "detail", "gloss")})
CHANNEL_NAMES = "RGBA"
COLOUR_ROLES = ("base", "diffuse", "specular")  # sRGB-coded when stored as integers
SCALAR_ROLES = ("metal", "rough", "gloss", "f0")
LUMA = np.array([0.2126, 0.7152, 0.0722])  # Rec. 709 / sRGB primaries
DEFAULT_F0, DEFAULT_ROUGH = 0.04, 0.2


class TextureMapFormat(DatasetFormat):
    name = "texture_maps"
    description = "folder of SVBRDF maps (base colour/diffuse, metalness/specular, roughness, ...)"
    extensions = ("",)
    priority = 5
    can_write = True

    def identify(self, path: Path) -> bool:
        """A map folder, or a new/empty folder to write (frames go to ``sequence``).

        Any map named by a parameter's role claims the folder, so a set whose colour
        map is named in a way not understood is refused by name (never read as frames).
        """
        path = Path(path)
        if not path.exists():
            return path.suffix == ""
        if not path.is_dir():
            return False
        if (path / SIDECAR).is_file() or not any(path.iterdir()):
            return True
        return any(map_role(p)[0] not in (None, "ignored") for p in image_files(path))

    def read(self, path: Path, **options) -> MaterialDataset:
        _check_options(options, path)
        path = Path(path)
        if not path.is_dir() or (path / SIDECAR).is_file():
            return grid_dataset(*read_map_set_extras(path, options.get("max_size")))
        return read_folder(path, options.get("max_size"), options.get("model"))

    def write(self, path: Path, dataset: MaterialDataset, **options) -> None:
        path = Path(path)
        if dataset.n_frames > 1:  # a new folder was claimed here: frames need a sequence
            from appedit_builtins.formats.sequence import write_sequence

            write_sequence(path, dataset)
            return
        if dataset.model == MR_MODEL:  # the maps of the folder it was read from, edited
            from appedit_builtins.formats._map_writeback import write_back

            write_back(path, dataset)
            return
        write_map_set(path, dataset_grid(dataset, path), _grid_normals(dataset),
                      sample_extras(dataset, np.arange(dataset.n_samples)))


def _check_options(options: dict, path: Path) -> None:
    check_options(options, ("max_size", "model"), path)
    check_max_size(options.get("max_size"), path)


def check_max_size(value, path: Path) -> None:
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise InputError(f"max_size must be a positive integer, not {value!r}", path)


# -- finding maps ---------------------------------------------------------------

def image_files(folder: Path) -> list[Path]:
    """Image files directly in ``folder``, sorted by name."""
    return sorted(p for p in folder.iterdir()
                  if p.is_file() and p.suffix.lower() in IMAGE_EXTENSIONS)


def map_role(path: Path) -> tuple[str | None, str]:
    """(role or None, normal convention "gl"/"dx") from the file name."""
    words = [w for w in re.split(r"[^a-z0-9]+", path.stem.lower()) if w]
    for word in reversed(words):
        role = WORD_ROLE.get(word)
        if role == "packed":
            return role, word
        if role:
            dx = role == "normal" and (word == "normaldx" or not DX_WORDS.isdisjoint(words))
            return role, "dx" if dx else "gl"
    return None, "gl"


def material_key(path: Path) -> str:
    """The file name before its role word (``Metal030_1K_Color.jpg``: "Metal030_1K")."""
    words = [w for w in re.split(r"[^A-Za-z0-9]+", path.stem) if w]
    for i in range(len(words) - 1, -1, -1):
        if WORD_ROLE.get(words[i].lower()):
            two_words = i > 0 and (words[i - 1].lower(), words[i].lower()) in ROLE_PHRASES
            return "_".join(words[:i - 1 if two_words else i])
    return path.stem


def material_sets(folder: Path) -> dict[str, list[Path]]:
    """Material name -> its map files, when the folder holds several materials' colour maps.

    One colour map (or none) keeps the folder one material, whatever the prefixes.
    """
    files = image_files(folder)
    keys = {p: material_key(p) for p in files if map_role(p)[0] not in (None, "ignored")}
    colour = {keys[p] for p in keys if map_role(p)[0] in ("base", "diffuse")}
    if len(colour) < 2:
        return {"": files}
    return {k: sorted(p for p in keys if keys[p] == k) for k in sorted(colour)}


def find_maps(folder: Path, files: list[Path] | None = None) -> dict[str, tuple[Path, str]]:
    """Role -> (file, convention); InputError when two files claim one role."""
    found: dict[str, list[tuple[int, Path, str]]] = {}
    for p in image_files(folder) if files is None else files:
        role, conv = map_role(p)
        if role and role != "ignored":
            rank = IMAGE_EXTENSIONS.index(p.suffix.lower()) + (10 if conv == "dx" else 0)
            found.setdefault(role, []).append((rank, p, conv))
    out = {}
    for role, cands in found.items():
        cands.sort(key=lambda c: c[0])
        if len(cands) > 1 and cands[0][0] == cands[1][0]:
            raise InputError(f"two {role} maps: {cands[0][1].name} and {cands[1][1].name}",
                             folder)
        out[role] = (cands[0][1], cands[0][2])
    return out


# -- map set -> parameters -------------------------------------------------------

@dataclass
class MapImage:
    """A map as stored (uint8/uint16 codes, or floats) and how its values decode.

    Decoding goes a block of rows at a time (``rows``), so reading a set never
    holds a float copy of a whole map: codes map to values through a lookup
    table of every code (the same arithmetic on the same inputs as decoding
    the whole image).
    """

    data: np.ndarray  # (H, W, C) as stored, or decoded values when ``lut`` is None
    path: Path
    channel: str = ""  # the channel of a packed map it came from
    lut: np.ndarray | None = None  # code -> linear value
    expand: str = ""  # "rgb": grey to three channels; "mean": channels to one
    stored_shape: tuple[int, int] | None = None  # (rows, cols) of the file, if resampled

    @property
    def shape(self) -> tuple[int, int]:
        return self.data.shape[:2]

    def rows(self, start: int, stop: int) -> np.ndarray:
        """(stop - start, W, C) float64 linear values."""
        block = self.data[start:stop]
        values = self.lut[block] if self.lut is not None else block.astype(np.float64)
        if self.expand == "rgb" and values.shape[2] == 1:
            return np.repeat(values, 3, axis=2)
        if self.expand == "mean":
            return values.mean(axis=2, keepdims=True)
        return values

    @property
    def values(self) -> np.ndarray:
        return self.rows(0, self.shape[0])


def _load_role(path: Path, role: str, max_size: int | None) -> MapImage:
    data, coded = read_stored(path)
    srgb = coded and role in COLOUR_ROLES
    expand = "rgb" if role in COLOUR_ROLES else "mean" if role in SCALAR_ROLES else ""
    return _map_image(data, path, code_values(data.dtype, srgb) if coded else None, expand,
                      max_size)


def _map_image(data: np.ndarray, path: Path, lut: np.ndarray | None, expand: str,
               max_size: int | None, channel: str = "") -> MapImage:
    """The map as stored; decoded and box-filtered when ``max_size`` shrinks it."""
    image = MapImage(data, path, channel, lut, expand)
    if max_size is None or max(image.shape) <= max_size:
        return image
    return MapImage(box_downsample(image.values, max_size), path, channel)


def _check_sizes(images: dict[str, MapImage], folder: Path) -> tuple[int, int]:
    first = next(iter(images.values()))
    shape = first.shape
    for img in images.values():
        if img.shape != shape:
            raise InputError(f"map is {img.shape[1]}x{img.shape[0]} but "
                             f"{first.path.name} is {shape[1]}x{shape[0]}", img.path)
    return shape


def nearest_texels(shape: tuple[int, int], grid: tuple[int, int]
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The row of a map of ``shape`` under each grid row's centre, and the column under
    each grid column's (nearest-neighbour resampling, in integers)."""
    (height, width), (rows, cols) = shape, grid
    return ((2 * np.arange(rows) + 1) * height // (2 * rows),
            (2 * np.arange(cols) + 1) * width // (2 * cols))


def _fit_sizes(images: dict[str, MapImage]) -> None:
    """Maps of another size than the colour map are read at the nearest texel of its grid
    (sets assembled from several sources mix sizes; renderers sample them so too)."""
    grid = (images["base"] if "base" in images else images["diffuse"]).shape
    for role, img in images.items():
        if img.shape != grid:
            rows, cols = nearest_texels(img.shape, grid)
            images[role] = replace(img, data=img.data[rows][:, cols], stored_shape=img.shape)


def _resampled(images: dict[str, MapImage]) -> list[str]:
    """One line per map read at another size than the grid's."""
    grid = (images["base"] if "base" in images else images["diffuse"]).shape
    named = {img.path.name: img.stored_shape for img in images.values() if img.stored_shape}
    return [f"{name} is {shape[1]}x{shape[0]}, the colour map {grid[1]}x{grid[0]}: read at "
            f"the nearest texel (an edit writes it at {grid[1]}x{grid[0]})"
            for name, shape in sorted(named.items())]


BLOCK_TEXELS = 1 << 16  # texels converted at a time: temporaries stay small, in cache


def blockwise(images: dict[str, MapImage], convert, channels: int) -> np.ndarray:
    """(H, W, channels) float64 filled by ``convert(values, out)`` a block of rows at a
    time: ``values`` maps each role to the decoded values of the block, ``out`` is the
    block of the result (convert writes it)."""
    height, width = next(iter(images.values())).shape
    out = np.empty((height, width, channels))
    step = max(1, BLOCK_TEXELS // width)
    for start in range(0, height, step):
        stop = min(start + step, height)
        convert({role: img.rows(start, stop) for role, img in images.items()}, out[start:stop])
    return out


Grids = tuple[np.ndarray, "np.ndarray | None", dict[str, np.ndarray]]


def read_map_set(folder: Path, max_size: int | None = None) -> tuple[np.ndarray,
                                                                      np.ndarray | None]:
    """(rows, cols, 8) cook_torrance parameters and (rows, cols, 3) normals or None."""
    return read_map_set_extras(folder, max_size)[:2]


def read_map_set_extras(folder: Path, max_size: int | None = None) -> Grids:
    """Parameters, normals and per-texel extras (only the exact sidecar keeps extras)."""
    if not folder.is_dir():
        raise InputError("no such folder of texture maps", folder)
    sidecar = folder / SIDECAR
    if sidecar.is_file():
        meta = _load_sidecar(sidecar)
        exact = _exact_map_set(folder, meta, max_size)
        return exact if exact is not None else (*_read_written(folder, meta, max_size), {})
    return (*_read_decoded(folder, max_size), {})


def _decode_images(folder: Path, max_size: int | None, files: list[Path] | None = None
                   ) -> tuple[dict[str, tuple[Path, str]], dict[str, MapImage]]:
    """One material's maps by role and their decoded values (packed channels unpacked)."""
    maps = find_maps(folder, files)
    if "base" not in maps and "diffuse" not in maps:
        raise InputError("no base colour or diffuse map (looked for *color*, *albedo*, "
                         "*basecolor*, *diffuse* images)", folder)
    images = {role: _load_role(p, role, max_size) for role, (p, _) in maps.items()
              if role != "packed"}
    if "packed" in maps:
        _unpack(maps["packed"], images, max_size)
    _fit_sizes(images)
    return maps, images


def _read_decoded(folder: Path, max_size: int | None, files: list[Path] | None = None,
                  sources: list[str] | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """Decode one material's maps into cook_torrance; ``sources`` gets one line per file."""
    maps, images = _decode_images(folder, max_size, files)
    if sources is not None:
        sources.extend(_sources(maps, images))
    return _params(images), _normals(maps, images)


def _normals(maps: dict[str, tuple[Path, str]], images: dict[str, MapImage]
             ) -> np.ndarray | None:
    if "normal" not in images:
        return None
    directx = maps["normal"][1] == "dx"
    def convert(values: dict[str, np.ndarray], out: np.ndarray) -> None:
        out[...] = decode_normals(values["normal"], directx)

    return blockwise({"normal": images["normal"]}, convert, 3)


def folder_model(decoded: list[tuple[dict, dict]], requested: str | None, folder: Path) -> str:
    """``metallic_roughness`` unless a material has a specular map (the specular
    workflow, read as ``cook_torrance``); the ``model`` option overrides.

    Base colour, metalness and roughness are what PBR exports hold (a set without a
    metalness map is a dielectric one), that model writes them back into the folder's
    own files, and a base-colour edit on bare metal changes its reflection."""
    specular = any("specular" in maps for maps, _ in decoded)
    if requested is None:
        return MODEL if specular else MR_MODEL
    if requested not in (MODEL, MR_MODEL):
        raise InputError(f"model must be {MODEL} or {MR_MODEL}, not {requested!r}", folder)
    if requested == MR_MODEL and specular:
        raise InputError(f"a specular map cannot be read as {MR_MODEL}", folder)
    return requested


def read_folder(folder: Path, max_size: int | None, model: str | None = None
                ) -> MaterialDataset:
    """Decode the maps of one or several materials (side by side in one grid), saying
    which file filled which parameter and which files were not used."""
    decoded = decode_folder(folder, max_size, model)
    ds = grid_dataset(decoded.params, decoded.normals, decoded.extras, decoded.model)
    ds.metadata.update(decoded.metadata)
    return ds


@dataclass
class DecodedFolder:
    """A folder's parameters as one (rows, cols, P) grid, before it is a dataset."""

    model: str
    params: np.ndarray
    normals: np.ndarray | None
    extras: dict[str, np.ndarray]
    metadata: dict


def decode_folder(folder: Path, max_size: int | None, model: str | None = None,
                  normals: bool = True) -> DecodedFolder:
    """``read_folder``'s decoding: the parameter grid, normals (unless not asked for),
    the material index and the metadata, without the per-texel positions and uv."""
    sets = material_sets(folder)
    decoded = []
    for name, files in sets.items():
        try:
            decoded.append(_decode_images(folder, max_size, files))
        except InputError as err:
            raise (err if not name else InputError(f"material {name}: {err}")) from None
    shapes = {next(iter(images.values())).shape for _, images in decoded}
    if len(shapes) > 1:
        raise InputError("the materials' maps differ in size (" + ", ".join(
            f"{n}: {next(iter(im.values())).shape[1]}x{next(iter(im.values())).shape[0]}"
            for n, (_, im) in zip(sets, decoded, strict=True)) + "); one grid needs one size",
            folder)
    model = folder_model(decoded, model, folder)
    grids, normal_maps, sources, used, layout = [], [], [], set(), []
    warnings = []
    column = 0
    for name, (maps, images) in zip(sets, decoded, strict=True):
        if model == MR_MODEL:
            params, lines = _mr_params(images), _mr_sources(maps, images)
        else:
            params, lines = _params(images), _sources(maps, images)
        used |= {p.name for p, _ in maps.values()}
        sources += [f"{name}: {line}" if name else line for line in lines]
        warnings += [f"{name}: {line}" if name else line for line in _resampled(images)]
        grids.append(params)
        normal_maps.append(_normals(maps, images) if normals else None)
        width = params.shape[1]
        layout.append({"name": name, "columns": [column, column + width],
                       "maps": {role: [p.name, conv] for role, (p, conv) in maps.items()}})
        column += width
    normal_grid = None
    if any(n is not None for n in normal_maps):
        flat = np.zeros(grids[0].shape[:2] + (3,))
        flat[..., 2] = 1.0
        normal_grid = _side_by_side([flat if n is None else n for n in normal_maps])
    extras = {}
    if len(grids) > 1:
        material = np.concatenate([np.full(g.shape[:2], k) for k, g in enumerate(grids)], axis=1)
        extras["material"] = material.reshape(-1)
    unused = sorted(p.name for p in folder.iterdir() if p.is_file() and p.name not in used)
    turned = {name: exif_orientation(folder / name) for name in sorted(used)}
    warnings += [f"{name}: its EXIF orientation ({how}) is ignored: maps are used as "
                 "stored, as renderers sample them" for name, how in turned.items() if how]
    metadata = {"provenance": sources, "unused_files": unused, "warnings": warnings,
                "maps_source": {"folder": str(folder.resolve()), "model": model,
                                "max_size": max_size, "shape": list(shapes.pop()),
                                "materials": layout}}
    if len(grids) > 1:
        metadata["materials"] = list(sets)
    return DecodedFolder(model, _side_by_side(grids), normal_grid, extras, metadata)


def _side_by_side(grids: list[np.ndarray]) -> np.ndarray:
    """The materials' grids in one, left to right (one grid: itself, not a copy)."""
    return grids[0] if len(grids) == 1 else np.concatenate(grids, axis=1)


def _mr_params(images: dict[str, MapImage]) -> np.ndarray:
    """base (sRGB-decoded), metalness and perceptual roughness, as the maps hold them."""
    return blockwise(images, _mr_block, len(MR_PARAM_NAMES))


def _mr_block(images: dict[str, np.ndarray], out: np.ndarray) -> None:
    shape = out.shape[:2]
    base = images.get("base", images.get("diffuse"))
    metal = images["metal"][:, :, 0] if "metal" in images else np.zeros(shape)
    if "rough" in images:
        rough = images["rough"][:, :, 0]
    elif "gloss" in images:
        rough = 1.0 - images["gloss"][:, :, 0]
    else:
        rough = np.full(shape, np.sqrt(DEFAULT_ROUGH))
    np.clip(base, 0, 1, out=out[..., 0:3])
    np.clip(metal, 0, 1, out=out[..., 3])
    np.clip(rough, 0, 1, out=out[..., 4])


MR_ROLE_PARAMS = {"base": "base_r/g/b (sRGB)", "diffuse": "base_r/g/b (sRGB)",
                  "metal": "metalness", "rough": "roughness", "gloss": "roughness (1 - gloss)",
                  "normal": "normals (tangent space)"}


def _mr_sources(maps: dict[str, tuple[Path, str]], images: dict[str, MapImage]) -> list[str]:
    lines = [f"{MR_ROLE_PARAMS[role]} <- {img.path.name}"
             + (f" ({img.channel})" if img.channel else "") for role, img in images.items()]
    if "packed" in maps:
        path, word = maps["packed"]
        for channel, role in enumerate(PACKED_CHANNELS[word]):
            if images.get(role) is None or images[role].path != path:
                kept = "not used" if role in ("rough", "metal", "gloss") else "kept as it is"
                lines.append(f"{path.name} ({CHANNEL_NAMES[channel]}, {role}): {kept}")
    if "metal" not in images:
        lines.append("no metalness map: metalness 0")
    if "rough" not in images and "gloss" not in images:
        lines.append(f"no roughness map: roughness {np.sqrt(DEFAULT_ROUGH):.4g}")
    return lines


def _unpack(packed: tuple[Path, str], images: dict[str, MapImage],
            max_size: int | None) -> None:
    """Roughness (or smoothness) and metalness from a packed map's channels; separate
    maps win, in the order own roughness, packed roughness, own gloss, packed gloss."""
    path, word = packed
    channels = PACKED_CHANNELS[word]
    data, coded = read_stored(path, keep_alpha=len(channels) == 4)
    if data.shape[2] < len(channels):
        raise InputError(f"a packed '{word}' map needs {len(channels)} channels "
                         f"({CHANNEL_NAMES[:len(channels)]}), it has {data.shape[2]}", path)
    lut = code_values(data.dtype, False) if coded else None
    for channel, role in enumerate(channels):
        wanted = role in ("rough", "metal") or (role == "gloss" and "rough" not in images)
        if wanted and role not in images:
            images[role] = _map_image(data[:, :, channel:channel + 1], path, lut, "",
                                      max_size, CHANNEL_NAMES[channel])


ROLE_PARAMS = {"base": "kd, ks, f0 (base colour, sRGB)", "diffuse": "kd (sRGB)",
               "specular": "ks, f0 (F0 colour, sRGB)", "metal": "kd, ks, f0 (metalness)",
               "rough": "rough (roughness squared)", "gloss": "rough ((1 - gloss) squared)",
               "normal": "normals (tangent space)"}


def _sources(maps: dict[str, tuple[Path, str]], images: dict[str, MapImage]) -> list[str]:
    metal_flow = _metalness_workflow(images)
    lines = [f"{ROLE_PARAMS['base' if role == 'diffuse' and metal_flow else role]} <- "
             f"{img.path.name}" + (f" ({img.channel})" if img.channel else "")
             for role, img in images.items()]
    if "packed" in maps:
        path, word = maps["packed"]
        for channel, role in enumerate(PACKED_CHANNELS[word]):
            if images.get(role) is None or images[role].path != path:
                lines.append(f"{path.name} ({CHANNEL_NAMES[channel]}, {role}): not used")
    if "metal" not in images and metal_flow:
        lines.append("no metalness map: metalness 0 (F0 0.04)")
    if "rough" not in images and "gloss" not in images:
        lines.append(f"no roughness map: rough {DEFAULT_ROUGH}")
    return lines


def _metalness_workflow(images: dict[str, MapImage]) -> bool:
    """Base colour (or a "diff" map beside a metalness map, as Poly Haven names its
    albedo) with metalness; a diffuse or specular map alone is the specular workflow."""
    if "specular" in images:
        return False
    return "metal" in images or "diffuse" not in images


def _params(images: dict[str, MapImage]) -> np.ndarray:
    metal_flow = _metalness_workflow(images)
    return blockwise(images, lambda values, out: _params_block(values, out, metal_flow),
                     len(PARAM_NAMES))


def _params_block(images: dict[str, np.ndarray], out: np.ndarray, metal_flow: bool) -> None:
    shape = out.shape[:2]
    if not metal_flow:
        kd = images.get("diffuse", images.get("base"))
        spec = images.get("specular")
        f0c = np.full(shape + (3,), DEFAULT_F0) if spec is None else spec
    else:
        base = images.get("base", images.get("diffuse"))
        metal = images["metal"] if "metal" in images else np.zeros(shape + (1,))
        f0c = DEFAULT_F0 + (base - DEFAULT_F0) * metal
        kd = base * (1.0 - metal)
    if "rough" in images:
        rough = images["rough"][:, :, 0] ** 2
    elif "gloss" in images:
        rough = (1.0 - images["gloss"][:, :, 0]) ** 2
    else:
        rough = np.full(shape, DEFAULT_ROUGH)
    assemble(kd, f0c, rough, out)


def assemble(kd: np.ndarray, f0c: np.ndarray, rough: np.ndarray,
             out: np.ndarray | None = None) -> np.ndarray:
    """Cook-Torrance parameters from diffuse colour, F0 colour and Beckmann slope
    (into ``out`` if given)."""
    f0 = np.maximum(np.clip(f0c, 0, 1) @ LUMA, 0.01)
    ks = np.clip(f0c / f0[..., None], 0.0, 1.0)
    if out is None:
        out = np.empty(kd.shape[:-1] + (len(PARAM_NAMES),))
    np.clip(kd, 0, 1, out=out[..., 0:3])  # column by column: concatenating
    out[..., 3:6] = ks  # 3 + 3 + 1 + 1 values per texel copies slowly
    np.clip(rough, 0.01, 1, out=out[..., 6])
    np.clip(f0, 0.01, 1, out=out[..., 7])
    return out


def decode_normals(values: np.ndarray, directx: bool) -> np.ndarray:
    n = values[:, :, :3] * 2.0 - 1.0
    if directx:
        n[:, :, 1] *= -1.0
    length = np.linalg.norm(n, axis=2, keepdims=True)
    flat = length[..., 0] < 1e-8
    n[flat] = (0.0, 0.0, 1.0)
    length[flat] = 1.0
    return n / length


def grid_dataset(params: np.ndarray, normals: np.ndarray | None = None,
                 extras: dict[str, np.ndarray] | None = None,
                 model: str = MODEL) -> MaterialDataset:
    """One sample per texel, row-major from the top row."""
    rows, cols = params.shape[:2]
    uv, positions = texel_uv(rows, cols)
    extras = dict(extras or {})
    if normals is not None:
        extras["normals"] = normals.reshape(-1, 3)
    names = MR_PARAM_NAMES if model == MR_MODEL else PARAM_NAMES
    return MaterialDataset(model=model, param_names=names,
                           params=params.reshape(-1, len(names)), positions=positions,
                           grid_shape=(rows, cols), uv=uv, extras=extras)


def texel_uv(rows: int, cols: int) -> tuple[np.ndarray, np.ndarray]:
    """Texel-centre uv (v up, row 0 at the top) and (u, v, 0) scaled to the aspect,
    filled by broadcasting one row and one column (no per-texel index arrays)."""
    u = (np.arange(cols) + 0.5) / cols
    v = 1.0 - (np.arange(rows) + 0.5) / rows
    scale = np.array([cols, rows]) / max(rows, cols)
    uv = np.empty((rows, cols, 2))
    uv[..., 0], uv[..., 1] = u, v[:, None]
    positions = np.zeros((rows, cols, 3))
    positions[..., 0], positions[..., 1] = u * scale[0], (v * scale[1])[:, None]
    return uv.reshape(-1, 2), positions.reshape(-1, 3)


# -- the written layout (16-bit PNG + sidecar) -----------------------------------------

WRITTEN = {"kd": "diffuse.png", "specular": "specular.png", "rough": "roughness.png",
           "ks": "ks.png", "f0": "f0.png", "normal": "normal.png"}


def _load_sidecar(path: Path) -> dict:
    meta = read_json(path, "unreadable sidecar")
    if not isinstance(meta, dict) or not isinstance(meta.get("maps"), dict):
        raise InputError("sidecar has no 'maps' object", path)
    if tuple(meta.get("param_names", ())) != PARAM_NAMES:
        raise InputError(f"sidecar param_names must be {list(PARAM_NAMES)}", path)
    return meta


def _read_written(folder: Path, meta: dict, max_size: int | None):
    maps = meta["maps"]
    missing = [k for k in ("kd", "ks", "rough", "f0") if k not in maps]
    if missing:
        raise InputError(f"sidecar lists no map for {', '.join(missing)}", folder / SIDECAR)
    roles = {"kd": "diffuse", "ks": "ks", "rough": "rough", "f0": "f0", "normal": "normal"}
    images = {k: _load_role(folder / maps[k], roles[k], max_size) for k in roles if k in maps}
    _check_sizes(images, folder)
    ks = images["ks"].values
    ks = np.repeat(ks, 3, axis=2) if ks.shape[2] == 1 else ks
    params = np.concatenate([np.clip(images["kd"].values, 0, 1), np.clip(ks, 0, 1),
                             np.clip(images["rough"].values[..., :1] ** 2, 0.01, 1),
                             np.clip(images["f0"].values[..., :1], 0.01, 1)], axis=-1)
    normals = decode_normals(images["normal"].values, False) if "normal" in images else None
    return params, normals


def dataset_grid(ds: MaterialDataset, path: Path) -> np.ndarray:
    """The (rows, cols, 8) parameter grid of a single-frame cook_torrance texture."""
    if ds.model != MODEL or ds.param_names != PARAM_NAMES:
        raise InputError(f"texture maps hold {MODEL} {list(PARAM_NAMES)}, not {ds.model} "
                         f"{list(ds.param_names)}", path)
    if ds.grid_shape is None or ds.n_frames != 1:
        raise InputError("texture maps need a single-frame grid (grid_shape rows x cols)", path)
    return ds.params.reshape(*ds.grid_shape, len(PARAM_NAMES))


def _grid_normals(ds: MaterialDataset) -> np.ndarray | None:
    n = ds.extras.get("normals")
    if n is None or n.shape != (ds.n_samples, 3) or ds.grid_shape is None:
        return None
    return n.reshape(*ds.grid_shape, 3)


def write_map_set(folder: Path, params: np.ndarray, normals: np.ndarray | None = None,
                  extras: dict[str, np.ndarray] | None = None) -> None:
    """The 16-bit PNG maps, the exact npz, then the sidecar (written last: the commit point).

    A stale npz goes first, so a crash half-way never pairs it with new maps.
    Each map is quantised a block of rows at a time, so no full-size float
    image is ever formed.
    """
    folder.mkdir(parents=True, exist_ok=True)
    (folder / EXACT).unlink(missing_ok=True)
    sources = {key: (params, convert, key in SRGB_MAPS) for key, convert in MAP_VALUES.items()}
    if normals is not None:
        sources["normal"] = (normals, _normal_values, False)
    arrays = {"params": np.asarray(params, dtype=np.float64), **(extras or {})}
    if normals is not None:
        arrays["normals"] = np.asarray(normals)
    with ThreadPoolExecutor(1, thread_name_prefix="write-maps") as pool:
        # zlib, sha256 and numpy release the GIL: the maps encode beside the npz
        maps = pool.submit(lambda: {
            WRITTEN[k]: write_bytes_atomic(folder / WRITTEN[k],
                                           encode_png16(png16_codes(grid, convert, srgb)))
            for k, (grid, convert, srgb) in sources.items()})
        write_exact(folder / EXACT, maps.result, arrays)
    meta = {"written_by": "appedit-viz texture_maps", "version": 1, "model": MODEL,
            "param_names": list(PARAM_NAMES), "shape": list(params.shape[:2]),
            "maps": {k: WRITTEN[k] for k in sources}, "exact": EXACT,
            "encoding": "16-bit PNG; diffuse and specular sRGB; roughness = sqrt(rough); "
                        "ks, f0 linear; normal = (n + 1) / 2, OpenGL convention"}
    write_text_atomic(folder / SIDECAR, json.dumps(meta, indent=2) + "\n")


MAP_VALUES = {  # written map -> its values in [0, 1] from a block of (rows, cols, 8) params
    "kd": lambda p: p[..., 0:3],  # linear; coded as sRGB (SRGB_MAPS)
    "specular": lambda p: p[..., 3:6] * p[..., 7:8],
    "rough": lambda p: np.sqrt(p[..., 6]),
    "ks": lambda p: p[..., 3:6],
    "f0": lambda p: p[..., 7],
}


SRGB_MAPS = ("kd", "specular")


def _normal_values(n: np.ndarray) -> np.ndarray:
    return (n + 1.0) / 2.0


# -- the exact sidecar: float64 arrays + the sha256 of the maps they came with ------

EXTRA_PREFIX = "extra_"


def sample_extras(ds: MaterialDataset, idx: np.ndarray) -> dict[str, np.ndarray]:
    """Per-sample extras (but normals) of samples ``idx``, keyed for the npz.

    Object arrays would need pickle (never loaded) and other-shaped extras
    have no texel to belong to; both are dropped.
    """
    return {EXTRA_PREFIX + k: np.asarray(v)[idx] for k, v in ds.extras.items()
            if k != "normals" and np.ndim(v) >= 1 and len(v) == ds.n_samples
            and np.asarray(v).dtype.kind in "biufcU"}


NPZ_COMPRESSION = 1  # deflate level: the params of a texture set hold many copies, so the
# fastest level already shrinks them most of the way


def write_exact(path: Path, digests: dict[str, str] | Callable[[], dict[str, str]],
                arrays: dict[str, np.ndarray]) -> None:
    """``arrays`` plus ``map_names``/``map_sha256`` as one npz, atomically.

    ``digests`` may be a function, called once the arrays are written (the maps
    can then be encoded while the arrays are compressed).
    """
    with atomic_path(path) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED,
                                                   compresslevel=NPZ_COMPRESSION) as zf:
        for name, value in arrays.items():
            _write_npy(zf, name, value)
        digests = digests() if callable(digests) else digests
        names = sorted(digests)
        _write_npy(zf, "map_names", np.array(names, dtype=str))
        _write_npy(zf, "map_sha256", np.array([digests[n] for n in names], dtype=str))


def _write_npy(zf: zipfile.ZipFile, name: str, value) -> None:
    """One array as np.savez_compressed stores it (at our deflate level)."""
    with zf.open(name + ".npy", "w", force_zip64=True) as fh:
        np.lib.format.write_array(fh, np.asanyarray(value), allow_pickle=False)


def file_sha256(path: Path) -> str | None:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


def load_exact(path: Path) -> tuple[dict[str, np.ndarray], dict[str, bool]] | None:
    """(arrays, map name -> its sha256 still matches), or None if absent or unreadable."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except Exception:  # truncated zip, bad CRC, bad header, pickled data: decode the maps
        return None
    names, digests = arrays.pop("map_names", None), arrays.pop("map_sha256", None)
    if (names is None or digests is None or names.ndim != 1 or names.shape != digests.shape
            or names.dtype.kind != "U" or digests.dtype.kind != "U"):
        return None
    fresh = {str(n): Path(str(n)).name == str(n) and file_sha256(path.parent / str(n)) == str(d)
             for n, d in zip(names, digests, strict=True)}
    return arrays, fresh


def exact_params(arrays: dict[str, np.ndarray], shape: tuple[int, ...]) -> np.ndarray | None:
    """``arrays["params"]`` if it is finite float64 of ``shape``, else None."""
    p = arrays.get("params")
    ok = p is not None and p.dtype == np.float64 and p.shape == shape and np.isfinite(p).all()
    return p if ok else None


def exact_extras(arrays: dict[str, np.ndarray], n: int) -> dict[str, np.ndarray] | None:
    """The per-sample extras (prefix removed) if every one has ``n`` rows, else None."""
    extras = {k[len(EXTRA_PREFIX):]: v for k, v in arrays.items() if k.startswith(EXTRA_PREFIX)}
    return extras if all(v.ndim >= 1 and len(v) == n for v in extras.values()) else None


def fits(shape: tuple[int, int], max_size: int | None) -> bool:
    """True when ``max_size`` leaves a grid of ``shape`` as it is."""
    return max_size is None or max(shape) <= max_size


def _exact_map_set(folder: Path, meta: dict, max_size: int | None) -> Grids | None:
    """The npz's arrays when they are still what the maps hold, else None (decode)."""
    shape = meta.get("shape")
    if not (isinstance(shape, list) and len(shape) == 2
            and all(isinstance(v, int) and v > 0 for v in shape)) or not fits(shape, max_size):
        return None
    loaded = load_exact(folder / EXACT)
    if loaded is None:
        return None
    arrays, fresh = loaded
    if not all(fresh.values()) or not {str(v) for v in meta["maps"].values()} <= set(fresh):
        return None
    rows, cols = shape
    params = exact_params(arrays, (rows, cols, len(PARAM_NAMES)))
    extras = exact_extras(arrays, rows * cols)
    normals = arrays.get("normals")
    good_normals = (normals is None) == ("normal" not in meta["maps"]) and (
        normals is None or (normals.shape == (rows, cols, 3) and normals.dtype.kind == "f"))
    if params is None or extras is None or not good_normals:
        return None
    return params, normals, extras
