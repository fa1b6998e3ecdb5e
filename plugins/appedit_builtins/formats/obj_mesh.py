"""Wavefront OBJ meshes with texture coordinates as material datasets.

| option   | type                 | default    | meaning                                      |
|----------|----------------------|------------|----------------------------------------------|
| samples  | "vertices", "texels" | "vertices" | one sample per (split) vertex or per texel   |
| maps     | folder path          | none       | an SVBRDF map set (see texture_maps)         |
| texture  | image path           | none       | one diffuse texture (default specular)       |
| max_size | int                  | none       | downsample the maps/texture to at most this  |

Without ``maps``/``texture`` the reader looks for an ``.mtl`` ``map_Kd`` next
to the OBJ, then for ``<stem>_texture.png`` / ``<stem>.png``; with no image at
all every sample gets the model's defaults. The model is ``cook_torrance``.

OBJ indexes positions and texture coordinates separately; samples need one uv
each, so a position used with two different uvs (a seam) becomes two vertices
(``ObjMesh.position_index`` maps them back). Polygons are fan-triangulated.
Texel samples are the texels whose centre lies inside a uv triangle; their
positions are the barycentric interpolation of that triangle's corners, and
texels no triangle covers are dropped. The reader never writes: edited
results are saved through another format (.vtp keeps the mesh).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from appedit_builtins.formats._images import box_downsample, read_image, srgb_to_linear
from appedit_builtins.formats.texture_maps import (
    MODEL,
    PARAM_NAMES,
    check_max_size,
    read_map_set,
    texel_uv,
)
from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.errors import InputError
from appedit_viz.core.formats import DatasetFormat, check_options


@dataclass(eq=False)
class ObjMesh:
    """Triangle mesh with one uv per vertex (seams split)."""

    vertices: np.ndarray  # (V, 3) float64
    uv: np.ndarray | None  # (V, 2) float64, or None when the file has no vt
    faces: np.ndarray  # (F, 3) int64 into vertices
    position_index: np.ndarray  # (V,) int64: the OBJ 'v' each vertex came from
    mtllib: tuple[str, ...] = ()

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])


# -- parsing -------------------------------------------------------------------

def read_obj(path: str | Path) -> ObjMesh:
    """Parse an OBJ file; InputError naming the file on malformed input."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        raise InputError("no such file", path) from None
    except IsADirectoryError:
        raise InputError("is a folder, not an .obj file", path) from None
    except OSError as err:
        raise InputError(f"cannot read ({err.strerror or err})", path) from None
    try:
        return _parse_obj(text)
    except InputError as err:
        raise err.with_path(path) from None


def _parse_obj(text: str) -> ObjMesh:
    pos: list[list[str]] = []
    tex: list[list[str]] = []
    corners: list[tuple[int, int]] = []  # (position, uv) per triangle corner, 1-based or <0
    lines: list[int] = []  # line number per triangle, for messages
    mtllib: list[str] = []
    for number, raw in enumerate(text.splitlines(), start=1):
        parts = raw.split("#", 1)[0].split()
        if not parts:
            continue
        key = parts[0]
        if key == "v":
            _need(len(parts) >= 4, number, "a vertex needs 3 coordinates")
            pos.append(parts[1:4])
        elif key == "vt":
            _need(len(parts) >= 2, number, "a texture coordinate needs u (and v)")
            tex.append((parts[1:3] + ["0"])[:2])
        elif key == "f":
            _parse_face(parts[1:], number, len(pos), len(tex), corners, lines)
        elif key == "mtllib":
            mtllib.extend(parts[1:])
    return _assemble(pos, tex, corners, lines, tuple(mtllib))


def _need(ok: bool, line: int, problem: str) -> None:
    if not ok:
        raise InputError(f"line {line}: {problem}")


def _parse_face(tokens: list[str], line: int, n_pos: int, n_tex: int,
                corners: list[tuple[int, int]], lines: list[int]) -> None:
    _need(len(tokens) >= 3, line, f"a face needs at least 3 corners, got {len(tokens)}")
    refs = [_parse_corner(t, line, n_pos, n_tex) for t in tokens]
    for i in range(1, len(refs) - 1):  # fan triangulation
        corners.extend((refs[0], refs[i], refs[i + 1]))
        lines.append(line)


def _parse_corner(token: str, line: int, n_pos: int, n_tex: int) -> tuple[int, int]:
    fields = token.split("/")
    try:
        v = int(fields[0])
        t = int(fields[1]) if len(fields) > 1 and fields[1] else 0
    except ValueError:
        raise InputError(f"line {line}: bad face corner '{token}'") from None
    return _resolve(v, n_pos, line, "vertex"), _resolve(t, n_tex, line, "texture coordinate", 0)


def _resolve(index: int, count: int, line: int, what: str, missing: int | None = None) -> int:
    """0-based index from OBJ's 1-based / negative-relative index (-1 = missing)."""
    if index == 0:
        if missing is not None:
            return -1
        raise InputError(f"line {line}: {what} index 0 (OBJ indices start at 1)")
    resolved = index - 1 if index > 0 else count + index
    if not 0 <= resolved < count:
        raise InputError(f"line {line}: {what} index {index} is not among the "
                         f"{count} defined before it")
    return resolved


def _floats(rows: list[list[str]], what: str, width: int) -> np.ndarray:
    if not rows:
        return np.zeros((0, width))
    try:
        out = np.array(rows, dtype=np.float64)
    except ValueError:
        raise InputError(f"a {what} has a coordinate that is not a number") from None
    if not np.isfinite(out).all():
        i = int(np.flatnonzero(~np.isfinite(out).all(axis=1))[0])
        raise InputError(f"{what} {i + 1} has a non-finite coordinate")
    return out


def _assemble(pos: list[list[str]], tex: list[list[str]], corners: list[tuple[int, int]],
              lines: list[int], mtllib: tuple[str, ...]) -> ObjMesh:
    positions = _floats(pos, "vertex", 3)
    uvs = _floats(tex, "texture coordinate", 2)
    if not corners:
        raise InputError("no faces (the file is empty, truncated or not an OBJ mesh)")
    refs = np.array(corners, dtype=np.int64).reshape(-1, 2)
    has_uv = refs[:, 1] >= 0
    if not has_uv.any():
        faces = refs[:, 0].reshape(-1, 3)
        return ObjMesh(positions, None, faces, np.arange(len(positions)), mtllib)
    if not has_uv.all():
        line = lines[int(np.flatnonzero(~has_uv)[0]) // 3]
        raise InputError(f"line {line}: a face without texture coordinates "
                         "in a mesh whose other faces have them")
    pairs, inverse = np.unique(refs, axis=0, return_inverse=True)
    faces = inverse.reshape(-1, 3).astype(np.int64)
    return ObjMesh(positions[pairs[:, 0]], uvs[pairs[:, 1]], faces, pairs[:, 0].copy(), mtllib)


# -- the format --------------------------------------------------------------------

OPTIONS = ("samples", "maps", "texture", "max_size")


class ObjMeshFormat(DatasetFormat):
    name = "obj_mesh"
    description = "Wavefront OBJ mesh with uv, and its texture or SVBRDF map folder"
    extensions = (".obj",)
    priority = 5

    def read(self, path: Path, **options) -> MaterialDataset:
        path = Path(path)
        check_options(options, OPTIONS, path)
        check_max_size(options.get("max_size"), path)
        samples = options.get("samples") or "vertices"
        if samples not in ("vertices", "texels"):
            raise InputError(f"samples must be 'vertices' or 'texels', not '{samples}'", path)
        mesh = read_obj(path)
        grid, normals = _param_grid(path, mesh, options)
        if samples == "texels":
            return texel_dataset(mesh, grid, normals, path)
        return vertex_dataset(mesh, grid, normals, path)


def _param_grid(path: Path, mesh: ObjMesh, options: dict):
    """(rows, cols, 8) parameters and normals from maps, a texture, or None."""
    max_size = options.get("max_size")
    if options.get("maps"):
        return read_map_set(_beside(path, options["maps"]), max_size=max_size)
    texture = _beside(path, options["texture"]) if options.get("texture") else None
    texture = texture or find_texture(path, mesh)
    if texture is None:
        return None, None
    data, coded = read_image(texture)
    colour = np.repeat(data, 3, axis=2) if data.shape[2] == 1 else data
    kd = box_downsample(srgb_to_linear(colour) if coded else colour, max_size)
    return diffuse_params(kd), None


def _beside(obj: Path, name: str | os.PathLike) -> Path:
    p = Path(name)
    return p if p.is_absolute() else obj.parent / p


def model_defaults() -> np.ndarray:
    """The cook_torrance defaults (imported late: read_obj must not need the model)."""
    from appedit_builtins.brdf.cook_torrance import CookTorranceModel

    return CookTorranceModel().defaults


def diffuse_params(kd: np.ndarray) -> np.ndarray:
    """Cook-Torrance parameters from a diffuse colour: the model's specular defaults."""
    defaults = dict(zip(PARAM_NAMES, model_defaults(), strict=True))
    out = np.empty(kd.shape[:2] + (len(PARAM_NAMES),))
    out[..., 0:3] = np.clip(kd, 0.0, 1.0)
    for j, name in enumerate(PARAM_NAMES[3:], start=3):
        out[..., j] = defaults[name]
    return out


def find_texture(path: Path, mesh: ObjMesh) -> Path | None:
    """The .mtl's first map_Kd, else <stem>_texture.* / <stem>.* images next to the OBJ."""
    for lib in mesh.mtllib:
        mtl = path.parent / lib
        if mtl.is_file():
            for line in mtl.read_text(encoding="utf-8", errors="replace").splitlines():
                parts = line.split("#", 1)[0].split()
                if parts and parts[0] == "map_Kd" and len(parts) > 1:
                    return path.parent / parts[-1]  # options such as -s come first
    for stem in (f"{path.stem}_texture", path.stem):
        for ext in (".png", ".jpg", ".jpeg", ".exr", ".tif", ".tga"):
            if (path.parent / (stem + ext)).is_file():
                return path.parent / (stem + ext)
    return None


def sample_grid(grid: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear lookup of a (rows, cols, K) texture at uv (wrapping, v up)."""
    rows, cols = grid.shape[:2]
    x = np.mod(uv[:, 0], 1.0) * cols - 0.5
    y = np.mod(1.0 - uv[:, 1], 1.0) * rows - 0.5
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    x1, y1 = (x0 + 1) % cols, (y0 + 1) % rows
    x0, y0 = x0 % cols, y0 % rows
    top = grid[y0, x0] * (1 - fx) + grid[y0, x1] * fx
    bottom = grid[y1, x0] * (1 - fx) + grid[y1, x1] * fx
    return top * (1 - fy) + bottom * fy


def vertex_dataset(mesh: ObjMesh, grid, normals, path: Path) -> MaterialDataset:
    if grid is None:
        params = np.tile(model_defaults(), (mesh.n_vertices, 1))
    elif mesh.uv is None:
        raise InputError("has no texture coordinates (vt) to look its texture up", path)
    else:
        params = sample_grid(grid, mesh.uv)
    extras = {"position_index": mesh.position_index}
    if normals is not None and mesh.uv is not None:
        n = sample_grid(normals, mesh.uv)
        extras["normals"] = n / np.linalg.norm(n, axis=1, keepdims=True).clip(1e-12)
    return MaterialDataset(model=MODEL, param_names=PARAM_NAMES, params=params,
                           positions=mesh.vertices, faces=mesh.faces, uv=mesh.uv,
                           extras=extras)


CANDIDATES_PER_CHUNK = 1 << 22  # texel-triangle pairs tested at once (memory bound)


def covering_triangles(mesh: ObjMesh, rows: int, cols: int) -> tuple[np.ndarray, np.ndarray]:
    """Per texel (row-major): the first triangle whose uv covers its centre (-1: none),
    and the barycentric coordinates there.

    Vectorised over (triangle, texel of its uv bounding box) pairs, in chunks of
    triangles; the lowest triangle index wins where uv charts overlap.
    """
    owner = np.full(rows * cols, -1, dtype=np.int64)
    bary = np.zeros((rows * cols, 3))
    tri = mesh.uv[mesh.faces] * (cols, rows)  # texel units, v up
    tri[..., 1] = rows - tri[..., 1]  # row axis points down
    lo = np.maximum(np.floor(tri.min(axis=1) - 0.5), 0).astype(np.int64)
    hi = np.minimum(np.ceil(tri.max(axis=1) - 0.5), (cols - 1, rows - 1)).astype(np.int64)
    size = np.where((hi >= lo).all(axis=1), np.prod(hi - lo + 1, axis=1), 0)
    start = 0
    while start < len(tri):
        stop = start + max(1, int(np.searchsorted(np.cumsum(size[start:]),
                                                  CANDIDATES_PER_CHUNK)))
        _cover_chunk(tri, lo, hi, size, np.arange(start, min(stop, len(tri))), cols,
                     owner, bary)
        start = stop
    return owner, bary


def _cover_chunk(tri, lo, hi, size, ts, cols, owner, bary) -> None:
    ts = ts[size[ts] > 0]
    if not len(ts):
        return
    t = np.repeat(ts, size[ts])
    first = np.cumsum(size[ts]) - size[ts]
    k = np.arange(len(t)) - np.repeat(first, size[ts])
    width = (hi[t, 0] - lo[t, 0] + 1)
    x, y = lo[t, 0] + k % width, lo[t, 1] + k // width
    w = _barycentric(np.column_stack([x + 0.5, y + 0.5]), tri[t])
    inside = np.isfinite(w).all(axis=1) & (w >= -1e-9).all(axis=1)
    idx, t, w = (y * cols + x)[inside], t[inside], w[inside]
    free = owner[idx] < 0  # taken by an earlier chunk: lower triangle index
    idx, t, w = idx[free], t[free], w[free]
    order = np.lexsort((t, idx))
    idx, t, w = idx[order], t[order], w[order]
    head = np.ones(len(idx), dtype=bool)
    head[1:] = idx[1:] != idx[:-1]
    owner[idx[head]] = t[head]
    bary[idx[head]] = w[head]


def _barycentric(p: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Barycentric coordinates of points p (n, 2) in triangles (n, 3, 2); NaN if degenerate."""
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    m00, m01 = b[:, 0] - a[:, 0], c[:, 0] - a[:, 0]
    m10, m11 = b[:, 1] - a[:, 1], c[:, 1] - a[:, 1]
    det = m00 * m11 - m01 * m10
    bad = np.abs(det) < 1e-15  # degenerate in uv: covers no texel centre
    det = np.where(bad, 1.0, det)
    d = p - a
    w1 = (d[:, 0] * m11 - d[:, 1] * m01) / det
    w2 = (d[:, 1] * m00 - d[:, 0] * m10) / det
    out = np.column_stack([1.0 - w1 - w2, w1, w2])
    out[bad] = np.nan
    return out


def texel_dataset(mesh: ObjMesh, grid, normals, path: Path) -> MaterialDataset:
    if grid is None:
        raise InputError("samples='texels' needs a texture or maps (none given or found)", path)
    if mesh.uv is None:
        raise InputError("has no texture coordinates (vt): texel samples need them", path)
    rows, cols = grid.shape[:2]
    owner, bary = covering_triangles(mesh, rows, cols)
    keep = np.flatnonzero(owner >= 0)
    if not len(keep):
        raise InputError("no texel centre lies inside any triangle's uv", path)
    corners = mesh.faces[owner[keep]]
    w = bary[keep][:, :, None]
    positions = (mesh.vertices[corners] * w).sum(axis=1)
    uv, _ = texel_uv(rows, cols)
    extras = {"texel": np.column_stack([keep // cols, keep % cols]), "triangle": owner[keep]}
    if normals is not None:
        extras["normals"] = normals.reshape(-1, 3)[keep]
    return MaterialDataset(model=MODEL, param_names=PARAM_NAMES,
                           params=grid.reshape(-1, len(PARAM_NAMES))[keep],
                           positions=positions, uv=uv[keep], extras=extras)
