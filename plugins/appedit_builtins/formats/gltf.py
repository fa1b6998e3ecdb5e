"""glTF 2.0 assets (``.gltf`` + ``.bin`` + images, or one ``.glb``) as metallic-roughness materials.

| option | type | default | meaning |
|--------|------|---------|---------|
| (none) |      |         |         |

The JSON and the GLB container are parsed by ``pygltflib``; accessors are
decoded here with bounds checks. Every triangle primitive of the default
scene is placed in world space (node transforms). Materials are grouped by
their textures and factors (two materials that bind the same maps share
samples). For a textured group the samples are the texels of its grid map
(the base colour texture, else the metallic-roughness one) whose centre a
triangle covers in uv (``obj_mesh.covering_triangles``), so painting on the
mesh selects texels; a group without textures has one sample per vertex
holding its factors. Parameters (model ``metallic_roughness``):

| parameter         | from                                                   |
|-------------------|--------------------------------------------------------|
| base_r/g/b        | baseColorTexture RGB, sRGB -> linear, x baseColorFactor |
| roughness         | metallicRoughnessTexture G x roughnessFactor (linear)   |
| metalness         | metallicRoughnessTexture B x metallicFactor (linear)    |

Extras: ``material`` (group index), ``texel`` (row, col; -1 for vertex
samples), ``surface_normals`` (world-space, what the viewer shades with), ``normal_map``
(tangent-space, x normalTexture.scale), ``occlusion`` (R, with strength).
Emissive maps and every other part of the asset are left as they are.
``KHR_texture_transform`` on the grid map is applied to the uvs; one on
another map that differs from the grid map's is named in a warning, as are
uvs that a non-repeating sampler clamps or mirrors.

Writing (to a new ``.gltf`` or ``.glb``, same container as the input) re-reads
the source, finds the texels whose parameters changed and rewrites only those
codes of the images they came from (same format, bit depth and channel
packing: occlusion in R is kept; alpha is kept); JPEG maps are re-encoded.
Everything else is copied byte for byte (``.bin``, unchanged images; in a
``.glb`` the edited images are appended to the binary chunk as new buffer
views, the old bytes stay). Factor-only groups get their factors updated.
"""

from __future__ import annotations

import base64
import json
import shutil
import struct
import urllib.parse
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from appedit_builtins.formats._images import (
    IMAGE_EXTENSIONS,
    encode_codes,
    linear_to_srgb,
    normalise,
    read_codes,
    srgb_to_linear,
    write_bytes_atomic,
)
from appedit_builtins.formats.obj_mesh import ObjMesh, covering_triangles
from appedit_viz.core.atomic import atomic_path
from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.errors import InputError
from appedit_viz.core.formats import DatasetFormat, check_options

MODEL = "metallic_roughness"
PARAM_NAMES = ("base_r", "base_g", "base_b", "metalness", "roughness")
GLB_MAGIC, JSON_CHUNK, BIN_CHUNK = b"glTF", 0x4E4F534A, 0x004E4942
COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16,
              5125: np.uint32, 5126: np.float32}
WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
REPEAT = 10497
TRIANGLES = 4
SUFFIX_OF_MIME = {"image/png": ".png", "image/jpeg": ".jpg"}


class GltfWarning(UserWarning):
    """Something in an asset that the reader could not honour (named, never dropped)."""


class GltfFormat(DatasetFormat):
    name = "gltf"
    description = "glTF 2.0 asset (.gltf + .bin + images, or .glb), metallic-roughness"
    extensions = (".gltf", ".glb")
    priority = 5
    can_write = True

    def read(self, path: Path, **options) -> MaterialDataset:
        path = Path(path)
        check_options(options, (), path)
        asset = load_asset(path)
        dataset = asset_dataset(asset)
        for message in dataset.metadata.get("warnings", ()):
            warnings.warn(f"{path}: {message}", GltfWarning, stacklevel=2)
        return dataset

    def write(self, path: Path, dataset: MaterialDataset, **options) -> None:
        check_options(options, (), path)
        write_asset(Path(path), dataset)


# -- loading the container -------------------------------------------------------------

@dataclass(eq=False)
class Asset:
    path: Path
    gltf: object  # pygltflib.GLTF2
    doc: dict  # the JSON as parsed, for writing back what was there
    json_bytes: bytes
    buffers: list[bytes]
    glb_bin: bytes | None = None
    warnings: list[str] = field(default_factory=list)


def load_asset(path: Path) -> Asset:
    """Parse the container and its buffers; InputError naming the file on damage."""
    if not path.is_file():
        raise InputError("no such file", path)
    blob = path.read_bytes()
    if path.suffix.lower() == ".glb":
        json_bytes, glb_bin = split_glb(blob, path)
    else:
        json_bytes, glb_bin = blob, None
    try:
        doc = json.loads(json_bytes.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(f"the glTF JSON cannot be parsed ({err})", path) from None
    if not isinstance(doc, dict) or str(doc.get("asset", {}).get("version", ""))[:1] != "2":
        raise InputError("not a glTF 2.0 asset (asset.version must be 2.x)", path)
    import pygltflib

    try:
        gltf = pygltflib.GLTF2.from_json(json_bytes.decode("utf-8"))
    except Exception as err:  # dataclasses-json raises many types on ill-typed members
        raise InputError(f"invalid glTF JSON ({type(err).__name__}: {err})", path) from None
    buffers = [_buffer(path, i, b, glb_bin) for i, b in enumerate(gltf.buffers)]
    return Asset(path, gltf, doc, json_bytes, buffers, glb_bin)


def split_glb(blob: bytes, path: Path) -> tuple[bytes, bytes | None]:
    """(JSON chunk, BIN chunk or None) of a GLB, checking the header and chunk lengths."""
    if len(blob) < 20 or blob[:4] != GLB_MAGIC:
        raise InputError("not a GLB file (no 'glTF' magic in the 12-byte header)", path)
    version, length = struct.unpack_from("<II", blob, 4)
    if version != 2:
        raise InputError(f"GLB version {version}, only 2 is supported", path)
    if length != len(blob):
        raise InputError(f"GLB header says {length} bytes, the file has {len(blob)}", path)
    chunks, pos = [], 12
    while pos < len(blob):
        if pos + 8 > len(blob):
            raise InputError(f"truncated GLB chunk header at byte {pos}", path)
        size, kind = struct.unpack_from("<II", blob, pos)
        if pos + 8 + size > len(blob):
            raise InputError(f"GLB chunk at byte {pos} holds {size} bytes past the end", path)
        chunks.append((kind, blob[pos + 8:pos + 8 + size]))
        pos += 8 + size
    if not chunks or chunks[0][0] != JSON_CHUNK:
        raise InputError("the first GLB chunk is not JSON", path)
    binary = next((data for kind, data in chunks[1:] if kind == BIN_CHUNK), None)
    return chunks[0][1], binary


def _buffer(path: Path, index: int, buffer, glb_bin: bytes | None) -> bytes:
    uri = buffer.uri
    if uri is None:
        if glb_bin is None:
            raise InputError(f"buffer {index} has no uri and there is no GLB binary chunk", path)
        data = glb_bin
    else:
        data = _uri_bytes(path, uri, f"buffer {index}")
    if buffer.byteLength is not None and len(data) < buffer.byteLength:
        raise InputError(f"buffer {index} ({uri or 'GLB BIN'}) holds {len(data)} bytes, "
                         f"byteLength says {buffer.byteLength}", path)
    return data


def _uri_bytes(path: Path, uri: str, what: str) -> bytes:
    if uri.startswith("data:"):
        head, _, payload = uri.partition(",")
        try:
            return base64.b64decode(payload) if head.endswith(";base64") else \
                urllib.parse.unquote_to_bytes(payload)
        except ValueError as err:
            raise InputError(f"{what}: bad data uri ({err})", path) from None
    target = path.parent / urllib.parse.unquote(uri)
    if not target.is_file():
        raise InputError(f"{what}: missing file {uri}", path)
    return target.read_bytes()


# -- accessors and geometry ---------------------------------------------------------------

def accessor(asset: Asset, index: int) -> np.ndarray:
    """(count, width) array of accessor ``index``, bounds-checked, normalised ints as floats."""
    g = asset.gltf
    if not 0 <= index < len(g.accessors):
        raise InputError(f"accessor {index} does not exist ({len(g.accessors)} accessors)",
                         asset.path)
    acc = g.accessors[index]
    dtype = COMPONENTS.get(acc.componentType)
    width = WIDTHS.get(acc.type)
    if dtype is None or width is None:
        raise InputError(f"accessor {index}: unknown componentType/type "
                         f"{acc.componentType}/{acc.type}", asset.path)
    if acc.sparse is not None:
        raise InputError(f"accessor {index}: sparse accessors are not supported", asset.path)
    count = int(acc.count)
    if acc.bufferView is None:
        return np.zeros((count, width), dtype=np.float64)
    view = g.bufferViews[acc.bufferView]
    data = asset.buffers[view.buffer]
    item = np.dtype(dtype).itemsize * width
    stride = view.byteStride or item
    start = (view.byteOffset or 0) + (acc.byteOffset or 0)
    view_end = (view.byteOffset or 0) + view.byteLength
    need = start + stride * (count - 1) + item if count else start
    if view_end > len(data) or need > view_end:
        raise InputError(f"accessor {index} reads bytes {start}..{need} beyond bufferView "
                         f"{acc.bufferView} (ends at {min(view_end, len(data))})", asset.path)
    raw = np.lib.stride_tricks.as_strided(
        np.frombuffer(data, dtype=np.uint8, count=need - start, offset=start),
        shape=(count, item), strides=(stride, 1)) if count else np.zeros((0, item), np.uint8)
    out = np.ascontiguousarray(raw).view(np.dtype(dtype).newbyteorder("<")).reshape(count, width)
    if acc.normalized and np.dtype(dtype).kind in "iu":
        return np.maximum(out / np.iinfo(dtype).max, -1.0)
    return out.astype(np.float64) if np.dtype(dtype).kind == "f" else out


def node_matrix(node) -> np.ndarray:
    if node.matrix is not None:
        return np.asarray(node.matrix, dtype=np.float64).reshape(4, 4).T  # column-major
    t = np.eye(4)
    t[:3, 3] = node.translation or (0.0, 0.0, 0.0)
    x, y, z, w = node.rotation or (0.0, 0.0, 0.0, 1.0)
    r = np.eye(4)
    r[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    s = np.diag([*(node.scale or (1.0, 1.0, 1.0)), 1.0])
    return t @ r @ s


def mesh_instances(asset: Asset) -> list[tuple[int, np.ndarray]]:
    """(mesh index, world matrix) for every node of the default scene that holds a mesh."""
    g = asset.gltf
    if g.scenes:
        roots = g.scenes[g.scene or 0].nodes or []
    else:
        children = {c for n in g.nodes for c in (n.children or [])}
        roots = [i for i in range(len(g.nodes)) if i not in children]
    out, stack = [], [(i, np.eye(4), 0) for i in roots]
    while stack:
        i, parent, depth = stack.pop()
        if not 0 <= i < len(g.nodes) or depth > len(g.nodes):
            raise InputError(f"node {i} is not a node of the asset, or in a cycle", asset.path)
        node = g.nodes[i]
        world = parent @ node_matrix(node)
        if node.mesh is not None:
            out.append((node.mesh, world))
        stack.extend((c, world, depth + 1) for c in (node.children or []))
    return sorted(out, key=lambda item: item[0])


@dataclass
class Part:
    """One triangle primitive in world space."""

    positions: np.ndarray
    normals: np.ndarray
    faces: np.ndarray
    uvs: dict[int, np.ndarray]  # TEXCOORD_n
    label: str


def primitive_parts(asset: Asset, warn: list[str]) -> dict[int, list[Part]]:
    """Material index (-1 for none) -> its world-space triangle primitives."""
    g = asset.gltf
    out: dict[int, list[Part]] = {}
    for mesh_index, world in mesh_instances(asset):
        mesh = g.meshes[mesh_index]
        for p, prim in enumerate(mesh.primitives):
            label = f"mesh '{mesh.name or mesh_index}' primitive {p}"
            if (prim.mode if prim.mode is not None else TRIANGLES) != TRIANGLES:
                warn.append(f"{label}: mode {prim.mode} is not triangles: skipped")
                continue
            part = _part(asset, prim, world, label)
            out.setdefault(-1 if prim.material is None else prim.material, []).append(part)
    return out


def _part(asset: Asset, prim, world: np.ndarray, label: str) -> Part:
    attrs = prim.attributes
    if attrs.POSITION is None:
        raise InputError(f"{label} has no POSITION", asset.path)
    local = accessor(asset, attrs.POSITION)[:, :3].astype(np.float64)
    n = len(local)
    if prim.indices is not None:
        idx = accessor(asset, prim.indices).ravel().astype(np.int64)
    else:
        idx = np.arange(n - n % 3)
    if len(idx) % 3:
        raise InputError(f"{label}: {len(idx)} indices do not make triangles", asset.path)
    if len(idx) and (idx.min() < 0 or idx.max() >= n):
        raise InputError(f"{label}: an index ({idx.max()}) is beyond its {n} vertices",
                         asset.path)
    positions = local @ world[:3, :3].T + world[:3, 3]
    if not np.isfinite(positions).all():
        raise InputError(f"{label}: non-finite vertex positions", asset.path)
    faces = idx.reshape(-1, 3)
    if attrs.NORMAL is not None:
        normal_matrix = np.linalg.inv(world[:3, :3]).T
        normals = accessor(asset, attrs.NORMAL)[:, :3].astype(np.float64) @ normal_matrix.T
    else:
        from appedit_viz.render.geometry import vertex_normals

        normals = vertex_normals(positions, faces)
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    uvs = {}
    for k in range(8):
        index = getattr(attrs, f"TEXCOORD_{k}", None)
        if index is not None:
            uvs[k] = accessor(asset, index)[:, :2].astype(np.float64)
    return Part(positions, normals, faces, uvs, label)


# -- materials -> samples ----------------------------------------------------------------

ROLES = ("base", "mr", "normal", "occlusion")
CHANNELS = {"base": "RGB, sRGB", "mr": "G roughness, B metalness", "normal": "RGB tangent",
            "occlusion": "R"}


@dataclass
class MapRef:
    role: str
    texture: int
    image: int
    tex_coord: int
    transform: dict | None
    sampler: int | None


@dataclass
class Group:
    """Materials that bind the same maps and factors: one set of samples."""

    materials: list[int]
    names: list[str]
    base_factor: np.ndarray
    metallic: float
    roughness: float
    maps: dict[str, MapRef]
    normal_scale: float = 1.0
    occlusion_strength: float = 1.0

    @property
    def grid(self) -> MapRef | None:
        return self.maps.get("base") or self.maps.get("mr")


def material_groups(asset: Asset, used: set[int]) -> list[Group]:
    doc_materials = asset.doc.get("materials", [])
    groups: dict[str, Group] = {}
    for i in sorted(used):
        if i < 0:
            key = "none"
        else:
            if i >= len(doc_materials):
                raise InputError(f"a primitive uses material {i}, which does not exist",
                                 asset.path)
            m = doc_materials[i]
            key = json.dumps({k: m.get(k) for k in ("pbrMetallicRoughness", "normalTexture",
                                                    "occlusionTexture")}, sort_keys=True)
        if key in groups:
            groups[key].materials.append(i)
            groups[key].names.append(_material_name(asset, i))
            continue
        groups[key] = _group(asset, i)
    return list(groups.values())


def _material_name(asset: Asset, i: int) -> str:
    if i < 0:
        return "(default material)"
    return asset.gltf.materials[i].name or f"material {i}"


def _group(asset: Asset, i: int) -> Group:
    if i < 0:
        return Group([i], [_material_name(asset, i)], np.ones(4), 1.0, 1.0, {})
    m = asset.doc["materials"][i]
    pbr = m.get("pbrMetallicRoughness", {})
    infos = {"base": pbr.get("baseColorTexture"), "mr": pbr.get("metallicRoughnessTexture"),
             "normal": m.get("normalTexture"), "occlusion": m.get("occlusionTexture")}
    maps = {role: _map_ref(asset, role, info) for role, info in infos.items() if info}
    return Group([i], [_material_name(asset, i)],
                 np.asarray(pbr.get("baseColorFactor", [1.0, 1.0, 1.0, 1.0]), dtype=float),
                 float(pbr.get("metallicFactor", 1.0)), float(pbr.get("roughnessFactor", 1.0)),
                 maps, float((infos["normal"] or {}).get("scale", 1.0)),
                 float((infos["occlusion"] or {}).get("strength", 1.0)))


def _map_ref(asset: Asset, role: str, info: dict) -> MapRef:
    textures = asset.doc.get("textures", [])
    t = info.get("index")
    if not isinstance(t, int) or not 0 <= t < len(textures):
        raise InputError(f"a material's {role} texture {t} does not exist", asset.path)
    source = textures[t].get("source")
    if not isinstance(source, int) or not 0 <= source < len(asset.doc.get("images", [])):
        only = sorted(textures[t].get("extensions") or {})
        raise InputError(f"texture {t} has no PNG or JPEG image source" + (
            f" (only {', '.join(only)}: KTX2, WebP and DDS textures are not read)"
            if only else ""), asset.path)
    transform = (info.get("extensions") or {}).get("KHR_texture_transform")
    return MapRef(role, t, source, int(info.get("texCoord", 0)), transform,
                  textures[t].get("sampler"))


def _encoded_image(asset: Asset, image: int, codes: np.ndarray, path: Path) -> bytes:
    """An edited image in its own format; a format that cannot be written names it."""
    try:
        return encode_codes(codes, _image_suffix(asset, image))
    except InputError as err:
        raise InputError(f"image {image_name(asset, image)}: {err.problem}", path) from None


def image_name(asset: Asset, image: int) -> str:
    img = asset.doc["images"][image]
    if img.get("uri") and not img["uri"].startswith("data:"):
        return urllib.parse.unquote(img["uri"])
    return img.get("name") or f"image {image} (embedded)"


def image_bytes(asset: Asset, image: int) -> bytes:
    img = asset.doc["images"][image]
    if img.get("uri") is not None:
        return _uri_bytes(asset.path, img["uri"], f"image {image}")
    view_index = img.get("bufferView")
    if not isinstance(view_index, int) or view_index >= len(asset.gltf.bufferViews):
        raise InputError(f"image {image} has neither a uri nor a bufferView", asset.path)
    view = asset.gltf.bufferViews[view_index]
    data = asset.buffers[view.buffer]
    start, end = view.byteOffset or 0, (view.byteOffset or 0) + view.byteLength
    if end > len(data):
        raise InputError(f"image {image}: bufferView {view_index} ends past its buffer",
                         asset.path)
    return data[start:end]


def image_codes(asset: Asset, image: int, cache: dict) -> np.ndarray:
    if image not in cache:
        codes = read_codes(image_bytes(asset, image), asset.path.parent / image_name(asset, image))
        cache[image] = codes[:, :, None] if codes.ndim == 2 else codes
    return cache[image]


def uv_transform(transform: dict | None) -> np.ndarray:
    """KHR_texture_transform as a 3x3 matrix on (u, v, 1): T R S."""
    if not transform:
        return np.eye(3)
    ox, oy = transform.get("offset", (0.0, 0.0))
    r = float(transform.get("rotation", 0.0))
    sx, sy = transform.get("scale", (1.0, 1.0))
    t = np.array([[1, 0, ox], [0, 1, oy], [0, 0, 1]], dtype=float)
    rot = np.array([[np.cos(r), np.sin(r), 0], [-np.sin(r), np.cos(r), 0], [0, 0, 1]])
    return t @ rot @ np.diag([sx, sy, 1.0])


@dataclass
class Samples:
    params: np.ndarray
    positions: np.ndarray
    normals: np.ndarray
    uv: np.ndarray
    texel: np.ndarray
    normal_map: np.ndarray
    occlusion: np.ndarray


def texel_samples(asset: Asset, group: Group, parts: list[Part], cache: dict,
                  warn: list[str]) -> Samples | None:
    grid = group.grid
    codes = image_codes(asset, grid.image, cache)
    rows, cols = codes.shape[:2]
    soup = _uv_soup(asset, group, parts, warn)
    if soup is None:
        return None
    positions, normals, uv = soup
    n_tri = len(positions) // 3
    mesh = ObjMesh(positions, np.column_stack([uv[:, 0], 1.0 - uv[:, 1]]),
                   np.arange(3 * n_tri).reshape(-1, 3), np.arange(3 * n_tri))
    owner, bary = covering_triangles(mesh, rows, cols)
    keep = np.flatnonzero(owner >= 0)
    if not len(keep):
        warn.append(f"{', '.join(group.names)}: no texel centre lies inside a triangle's uv")
        return None
    corners = mesh.faces[owner[keep]]
    w = bary[keep][:, :, None]
    texel = np.column_stack([keep // cols, keep % cols])
    values = {role: _values_at(asset, group, role, texel, (rows, cols), cache, warn)
              for role in group.maps}
    params = np.empty((len(keep), len(PARAM_NAMES)))
    base = srgb_to_linear(values["base"][:, :3]) if "base" in values else np.ones((len(keep), 3))
    params[:, 0:3] = base * group.base_factor[:3]
    mr = values.get("mr")
    params[:, 3] = (mr[:, 2] if mr is not None else 1.0) * group.metallic
    params[:, 4] = (mr[:, 1] if mr is not None else 1.0) * group.roughness
    normal_map = np.tile([0.0, 0.0, 1.0], (len(keep), 1))
    if "normal" in values:
        nm = (values["normal"][:, :3] * 2.0 - 1.0) * [group.normal_scale, group.normal_scale, 1]
        normal_map = nm / np.maximum(np.linalg.norm(nm, axis=1, keepdims=True), 1e-12)
    occlusion = np.ones(len(keep))
    if "occlusion" in values:
        occlusion = 1.0 + group.occlusion_strength * (values["occlusion"][:, 0] - 1.0)
    surface = (normals[corners] * w).sum(axis=1)
    surface /= np.maximum(np.linalg.norm(surface, axis=1, keepdims=True), 1e-12)
    texel_centre = np.column_stack([(texel[:, 1] + 0.5) / cols, 1.0 - (texel[:, 0] + 0.5) / rows])
    return Samples(np.clip(params, 0.0, 1.0), (positions[corners] * w).sum(axis=1), surface,
                   texel_centre, texel, normal_map, occlusion)


def _uv_soup(asset: Asset, group: Group, parts: list[Part], warn: list[str]):
    """Per-corner positions, normals and grid-map uvs of every triangle (repeat unwrapped)."""
    grid = group.grid
    matrix = uv_transform(grid.transform)
    for ref in group.maps.values():
        if ref.tex_coord != grid.tex_coord or (ref.transform or None) != (grid.transform or None):
            warn.append(f"{', '.join(group.names)}: the {ref.role} map "
                        f"({image_name(asset, ref.image)}) uses another TEXCOORD or "
                        "KHR_texture_transform than the grid map: it is read at the grid "
                        "map's uvs")
    pos, nor, uvs = [], [], []
    for part in parts:
        uv = part.uvs.get(grid.tex_coord)
        if uv is None:
            warn.append(f"{part.label}: material {', '.join(group.names)} has textures but the "
                        f"primitive has no TEXCOORD_{grid.tex_coord}: skipped")
            continue
        uv = np.column_stack([uv, np.ones(len(uv))]) @ matrix.T
        pos.append(part.positions[part.faces].reshape(-1, 3))
        nor.append(part.normals[part.faces].reshape(-1, 3))
        uvs.append(uv[part.faces, :2])
    if not pos:
        return None
    uv = np.concatenate(uvs)  # (T, 3, 2)
    if _repeats(asset, grid):
        uv = uv - np.floor(uv.min(axis=1, keepdims=True))
    elif (uv < 0).any() or (uv > 1).any():
        warn.append(f"{', '.join(group.names)}: uvs outside [0, 1] under a clamping or "
                    "mirroring sampler: those texels are not sampled")
    return np.concatenate(pos), np.concatenate(nor), uv.reshape(-1, 2)


def _repeats(asset: Asset, ref: MapRef) -> bool:
    if ref.sampler is None:
        return True
    sampler = asset.doc.get("samplers", [])[ref.sampler]
    return sampler.get("wrapS", REPEAT) == REPEAT and sampler.get("wrapT", REPEAT) == REPEAT


def _values_at(asset: Asset, group: Group, role: str, texel: np.ndarray,
               shape: tuple[int, int], cache: dict, warn: list[str]) -> np.ndarray:
    """(n, C) values in [0, 1] of ``role``'s map at the grid texels (nearest if sized apart)."""
    ref = group.maps[role]
    codes = image_codes(asset, ref.image, cache)
    values, _ = normalise(codes, image_name(asset, ref.image), keep_alpha=True)
    if values.shape[:2] != shape:
        warn.append(f"{', '.join(group.names)}: the {role} map {image_name(asset, ref.image)} "
                    f"is {values.shape[1]}x{values.shape[0]}, the grid {shape[1]}x{shape[0]}: "
                    "read at the nearest texel, and never written back")
        r = (texel[:, 0] + 0.5) * values.shape[0] // shape[0]
        c = (texel[:, 1] + 0.5) * values.shape[1] // shape[1]
        return values[r.astype(int), c.astype(int)]
    if values.shape[2] < 3 and role != "occlusion":
        values = np.repeat(values[:, :, :1], 3, axis=2)
    return values[texel[:, 0], texel[:, 1]]


def vertex_samples(group: Group, parts: list[Part]) -> Samples:
    positions = np.concatenate([p.positions for p in parts])
    n = len(positions)
    params = np.tile([*group.base_factor[:3], group.metallic, group.roughness], (n, 1))
    uv = np.concatenate([p.uvs.get(0, np.zeros((len(p.positions), 2))) for p in parts])
    return Samples(np.clip(params, 0.0, 1.0), positions,
                   np.concatenate([p.normals for p in parts]),
                   np.column_stack([uv[:, 0], 1.0 - uv[:, 1]]), np.full((n, 2), -1),
                   np.tile([0.0, 0.0, 1.0], (n, 1)), np.ones(n))


# -- the dataset ---------------------------------------------------------------------------

def asset_dataset(asset: Asset) -> MaterialDataset:
    return read_groups(asset)[0]


def read_groups(asset: Asset) -> tuple[MaterialDataset, list[Group]]:
    """The dataset and the material group of each value of ``extras["material"]``."""
    warn = list(asset.warnings)
    _warn_unhandled(asset, warn)
    parts = primitive_parts(asset, warn)
    groups = material_groups(asset, set(parts))
    cache: dict[int, np.ndarray] = {}
    chunks, kept_groups = [], []
    for group in groups:
        group_parts = [p for i in group.materials for p in parts.get(i, [])]
        samples = (texel_samples(asset, group, group_parts, cache, warn) if group.grid
                   else vertex_samples(group, group_parts))
        if samples is not None:
            chunks.append(samples)
            kept_groups.append(group)
    if not chunks:
        problem = "; ".join(warn) if warn else "no triangle primitives in the default scene"
        raise InputError(f"nothing to read: {problem}", asset.path)
    cat = {f: np.concatenate([getattr(s, f) for s in chunks]) for f in Samples.__annotations__}
    material = np.concatenate([np.full(len(s.params), g) for g, s in enumerate(chunks)])
    faces = None
    if not any(g.grid for g in kept_groups):  # all vertex samples: keep the triangles
        faces = _vertex_faces(kept_groups, parts)
    dataset = MaterialDataset(
        model=MODEL, param_names=PARAM_NAMES, params=cat["params"], positions=cat["positions"],
        uv=cat["uv"], faces=faces,
        extras={"material": material, "texel": cat["texel"], "surface_normals": cat["normals"],
                "normal_map": cat["normal_map"], "occlusion": cat["occlusion"]},
        metadata={"materials": [", ".join(g.names) for g in kept_groups],
                  "provenance": provenance(asset, kept_groups),
                  "unused_files": unused_files(asset), "warnings": warn,
                  "gltf_source": str(asset.path.resolve())})
    return dataset, kept_groups


def _vertex_faces(groups: list[Group], parts: dict[int, list[Part]]) -> np.ndarray:
    faces, offset = [], 0
    for group in groups:
        for i in group.materials:
            for part in parts.get(i, []):
                faces.append(part.faces + offset)
                offset += len(part.positions)
    return np.concatenate(faces)


def _warn_unhandled(asset: Asset, warn: list[str]) -> None:
    required = set(asset.doc.get("extensionsRequired", []))
    for ext in sorted(required - {"KHR_texture_transform"}):
        warn.append(f"required extension {ext} is not understood: its effect is ignored "
                    "(the file is written back with it)")
    for i, m in enumerate(asset.doc.get("materials", [])):
        for ext in sorted(set(m.get("extensions", {})) - {"KHR_materials_emissive_strength"}):
            warn.append(f"material '{m.get('name', i)}': extension {ext} is kept but not "
                        "edited")


def provenance(asset: Asset, groups: list[Group]) -> list[str]:
    """One line per material group and parameter: which file and channel filled it."""
    lines = []
    for group in groups:
        name = ", ".join(group.names)
        f = group.base_factor
        if "base" in group.maps:
            src = f"{image_name(asset, group.maps['base'].image)} (RGB, sRGB)"
        else:
            src = "baseColorFactor"
        lines.append(f"{name}: base_r/g/b <- {src} x [{f[0]:g}, {f[1]:g}, {f[2]:g}]")
        mr = group.maps.get("mr")
        for param, channel, factor in (("roughness", "G", group.roughness),
                                       ("metalness", "B", group.metallic)):
            src = f"{image_name(asset, mr.image)} ({channel})" if mr else "factor"
            lines.append(f"{name}: {param} <- {src} x {factor:g}")
        for role, extra in (("normal", "normal_map"), ("occlusion", "occlusion")):
            if role in group.maps:
                lines.append(f"{name}: {extra} <- {image_name(asset, group.maps[role].image)} "
                             f"({CHANNELS[role]})")
    return lines


def referenced_files(asset: Asset) -> set[str]:
    names = {urllib.parse.unquote(b.get("uri")) for b in asset.doc.get("buffers", [])
             if b.get("uri") and not b["uri"].startswith("data:")}
    names |= {urllib.parse.unquote(i["uri"]) for i in asset.doc.get("images", [])
              if i.get("uri") and not i["uri"].startswith("data:")}
    return names


def unused_files(asset: Asset) -> list[str]:
    """Images and buffers in the folders of the files the asset names that it never names
    (a map it was meant to use). A self-contained ``.glb`` names none: the other files of
    a downloads folder are no part of it."""
    used = {asset.path.name} | referenced_files(asset)
    folders = {Path(n).parent for n in used - {asset.path.name}}
    out = []
    for folder in sorted(folders):
        where = asset.path.parent / folder
        if where.is_dir():
            out += [str(folder / p.name) if str(folder) != "." else p.name
                    for p in sorted(where.iterdir())
                    if p.is_file() and p.suffix.lower() in ASSET_FILE_SUFFIXES]
    return sorted(n for n in set(out) if n not in used)


ASSET_FILE_SUFFIXES = (*IMAGE_EXTENSIONS, ".bin", ".webp", ".ktx2")


# -- writing back ------------------------------------------------------------------------------

def write_asset(path: Path, dataset: MaterialDataset) -> None:
    """A new asset beside ``path``: edited texels and factors, everything else as it was."""
    source = dataset.metadata.get("gltf_source")
    if not source or not Path(str(source)).is_file():
        raise InputError("only a material read from a glTF asset can be saved as glTF "
                         "(its meshes and images come from that asset)", path)
    source = Path(str(source))
    if path.suffix.lower() != source.suffix.lower():
        raise InputError(f"save as {source.suffix} like the input {source.name} "
                         "(the layout is kept)", path)
    if path.resolve() == source.resolve():
        raise InputError("would overwrite the input asset: save to a new file", path)
    asset = load_asset(source)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GltfWarning)
        original, groups = read_groups(asset)
    if (original.n_samples != dataset.n_samples
            or not np.array_equal(original.extras["material"], dataset.extras.get("material"))
            or not np.array_equal(original.extras["texel"], dataset.extras.get("texel"))):
        raise InputError(f"the samples no longer match {source.name} (was it changed "
                         "since it was read?)", path)
    doc = json.loads(asset.json_bytes.decode("utf-8"))
    edits = Edits(asset, {}, [])
    for g, group in enumerate(groups):
        rows = np.flatnonzero(original.extras["material"] == g)
        new, old = dataset.params[rows], original.params[rows]
        if np.array_equal(new, old):
            continue
        if group.grid:
            edits.texels(group, original.extras["texel"][rows], new, old)
        else:
            _set_factors(doc, group, new, edits.notes)
    for note in edits.notes:
        warnings.warn(f"{path}: {note}", GltfWarning, stacklevel=3)
    encoded = {i: _encoded_image(asset, i, codes, path) for i, codes in edits.codes.items()}
    if path.suffix.lower() == ".glb":
        _write_glb(path, asset, doc, encoded)
    else:
        _write_gltf(path, asset, doc, encoded)


@dataclass
class Edits:
    asset: Asset
    codes: dict[int, np.ndarray]  # image index -> its edited codes
    notes: list[str]

    def image(self, image: int) -> np.ndarray:
        if image not in self.codes:
            self.codes[image] = image_codes(self.asset, image, {}).copy()
        return self.codes[image]

    def texels(self, group: Group, texel: np.ndarray, new: np.ndarray, old: np.ndarray) -> None:
        name = ", ".join(group.names)
        grid = image_codes(self.asset, group.grid.image, {}).shape[:2]
        base_changed = (new[:, :3] != old[:, :3]).any(axis=1)
        if base_changed.any():
            values = new[base_changed, :3] / np.maximum(group.base_factor[:3], 1e-12)
            self._store(group, "base", texel[base_changed], linear_to_srgb(values),
                        [0, 1, 2], grid, name)
        for column, channel in ((4, 1), (3, 2)):  # roughness in G, metalness in B
            changed = new[:, column] != old[:, column]
            if changed.any():
                factor = group.roughness if column == 4 else group.metallic
                values = new[changed, column:column + 1] / max(factor, 1e-12)
                self._store(group, "mr", texel[changed], values, [channel], grid, name)

    def _store(self, group: Group, role: str, texel: np.ndarray, values: np.ndarray,
               channels: list[int], grid: tuple[int, int], name: str) -> None:
        ref = group.maps.get(role)
        label = PARAM_LABEL[role]
        if ref is None:
            self.notes.append(f"{name}: {label} edits are not written: the material has no "
                              f"{role} texture to hold them")
            return
        codes = self.image(ref.image)
        if codes.shape[:2] != grid or codes.shape[2] <= max(channels):
            self.notes.append(f"{name}: {label} edits are not written: "
                              f"{image_name(self.asset, ref.image)} is not the grid's size "
                              "or lacks the channel")
            return
        over = int((values > 1.0 + 1e-9).sum())
        if over:
            self.notes.append(f"{name}: {over} {label} values exceed what "
                              f"{image_name(self.asset, ref.image)} can hold with its factor: "
                              "clipped")
        top = np.iinfo(codes.dtype).max if codes.dtype.kind in "ui" else 1.0
        stored = np.clip(values, 0.0, 1.0) * top
        if codes.dtype.kind in "ui":
            stored = np.rint(stored)
        rows, cols = texel[:, 0], texel[:, 1]
        for k, channel in enumerate(channels):
            codes[rows, cols, channel] = stored[:, k].astype(codes.dtype)


PARAM_LABEL = {"base": "base colour", "mr": "roughness/metalness"}


def _set_factors(doc: dict, group: Group, new: np.ndarray, notes: list[str]) -> None:
    mean = new.mean(axis=0)
    if np.ptp(new, axis=0).max() > 1e-9:
        notes.append(f"{', '.join(group.names)}: one factor per material holds the mean of "
                     "its edited vertices (they differ)")
    for i in group.materials:
        if i < 0:
            notes.append("edits of primitives without a material are not written")
            continue
        pbr = doc["materials"][i].setdefault("pbrMetallicRoughness", {})
        alpha = pbr.get("baseColorFactor", [1.0, 1.0, 1.0, 1.0])[3]
        pbr["baseColorFactor"] = [float(v) for v in mean[:3]] + [alpha]
        pbr["metallicFactor"], pbr["roughnessFactor"] = float(mean[3]), float(mean[4])


def _image_suffix(asset: Asset, image: int) -> str:
    img = asset.doc["images"][image]
    if img.get("mimeType") in SUFFIX_OF_MIME:
        return SUFFIX_OF_MIME[img["mimeType"]]
    blob = image_bytes(asset, image)
    return ".png" if blob[:4] == b"\x89PNG" else ".jpg" if blob[:2] == b"\xff\xd8" else \
        Path(image_name(asset, image)).suffix.lower()


def _copy_file(source: Path, dest: Path) -> None:
    if dest.resolve() == source.resolve():
        return  # saving beside the input: the unchanged file is already there
    with atomic_path(dest) as tmp:
        shutil.copyfile(source, tmp)


def _new_name(rel: str, out_stem: str, taken: set[str]) -> str:
    p = Path(rel)
    name, k = str(p.with_name(f"{p.stem}_{out_stem}{p.suffix}")), 1
    while name in taken:
        k += 1
        name = str(p.with_name(f"{p.stem}_{out_stem}_{k}{p.suffix}"))
    return name


def _write_external(path: Path, asset: Asset, doc: dict, encoded: dict[int, bytes]) -> bool:
    """Copy buffers and images that live in files, writing edited ones; True if doc changed."""
    src_dir, out_dir = asset.path.parent, path.parent
    changed = False
    taken = referenced_files(asset)
    for b in doc.get("buffers", []):
        if b.get("uri") and not b["uri"].startswith("data:"):
            rel = urllib.parse.unquote(b["uri"])
            (out_dir / rel).parent.mkdir(parents=True, exist_ok=True)
            _copy_file(src_dir / rel, out_dir / rel)
    for i, img in enumerate(doc.get("images", [])):
        uri = img.get("uri")
        if i in encoded and uri is not None and uri.startswith("data:"):
            mime = "image/png" if encoded[i][:4] == b"\x89PNG" else "image/jpeg"
            img["uri"] = f"data:{mime};base64," + base64.b64encode(encoded[i]).decode("ascii")
            changed = True
        elif uri is not None and not uri.startswith("data:"):
            rel = urllib.parse.unquote(uri)
            dest = out_dir / rel
            dest.parent.mkdir(parents=True, exist_ok=True)
            if i not in encoded:
                _copy_file(src_dir / rel, dest)
                continue
            if dest.resolve() == (src_dir / rel).resolve():  # inputs stay untouched
                rel = _new_name(rel, path.stem, taken)
                taken.add(rel)
                img["uri"] = urllib.parse.quote(Path(rel).as_posix())
                dest, changed = out_dir / rel, True
            write_bytes_atomic(dest, encoded[i])
    return changed


def _write_gltf(path: Path, asset: Asset, doc: dict, encoded: dict[int, bytes]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    in_views = [i for i in encoded if doc["images"][i].get("bufferView") is not None]
    if in_views:
        _append_views(doc, asset, encoded, in_views, None)
    changed = _write_external(path, asset, doc, encoded) or bool(in_views)
    factors_changed = doc.get("materials") != asset.doc.get("materials")
    text = asset.json_bytes if not (changed or factors_changed) else \
        (json.dumps(doc, indent=2, ensure_ascii=False) + "\n").encode("utf-8")
    write_bytes_atomic(path, text)  # last: the commit point


def _append_views(doc: dict, asset: Asset, encoded: dict[int, bytes], images: list[int],
                  binary: bytearray | None) -> bytearray:
    """Edited embedded images as new buffer views at the end of buffer 0 (old bytes kept)."""
    if binary is None:  # .gltf with images in a buffer: a new .bin would be needed
        raise InputError("edited images held in buffer views of a .gltf are not supported "
                         "(save the asset as .glb)", asset.path)
    for i in images:
        binary.extend(b"\0" * (-len(binary) % 4))
        doc.setdefault("bufferViews", []).append(
            {"buffer": 0, "byteOffset": len(binary), "byteLength": len(encoded[i])})
        binary.extend(encoded[i])
        doc["images"][i]["bufferView"] = len(doc["bufferViews"]) - 1
    binary.extend(b"\0" * (-len(binary) % 4))
    doc["buffers"][0]["byteLength"] = len(binary)
    return binary


def _write_glb(path: Path, asset: Asset, doc: dict, encoded: dict[int, bytes]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    in_views = [i for i in encoded if doc["images"][i].get("bufferView") is not None]
    binary = bytearray(asset.glb_bin or b"")
    if in_views:
        binary = _append_views(doc, asset, encoded, in_views, binary)
    external = _write_external(path, asset, doc, encoded)
    if not in_views and not external and doc.get("materials") == asset.doc.get("materials"):
        write_bytes_atomic(path, asset.path.read_bytes())  # nothing inside changed
        return
    text = json.dumps(doc, separators=(",", ":"), ensure_ascii=False).encode("utf-8")
    text += b" " * (-len(text) % 4)
    chunks = struct.pack("<II", len(text), JSON_CHUNK) + text
    if asset.glb_bin is not None or binary:
        chunks += struct.pack("<II", len(binary), BIN_CHUNK) + bytes(binary)
    header = GLB_MAGIC + struct.pack("<II", 2, 12 + len(chunks))
    write_bytes_atomic(path, header + chunks)
