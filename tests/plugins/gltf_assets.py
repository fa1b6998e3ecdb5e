"""Small glTF 2.0 assets built in a test's folder: a textured quad, factor-only triangles."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np

from appedit_builtins.formats._images import encode_codes

# a unit quad in the xy plane, uv over the whole texture (glTF v points down the image)
QUAD_POSITIONS = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=np.float32)
QUAD_UV = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], dtype=np.float32)
QUAD_NORMALS = np.tile(np.array([0, 0, 1], dtype=np.float32), (4, 1))
QUAD_INDICES = np.array([0, 1, 2, 0, 2, 3], dtype=np.uint16)


def texture_codes(size: int = 8, dtype=np.uint8, seed: int = 0) -> dict[str, np.ndarray]:
    """Random base colour (RGBA) and packed occlusion-roughness-metalness (RGB) codes."""
    rng = np.random.default_rng(seed)
    top = np.iinfo(dtype).max
    return {"base": rng.integers(0, top + 1, (size, size, 4)).astype(dtype),
            "orm": rng.integers(0, top + 1, (size, size, 3)).astype(dtype)}


def _views(blobs: list[bytes]) -> tuple[bytes, list[dict]]:
    data, views = bytearray(), []
    for blob in blobs:
        data.extend(b"\0" * (-len(data) % 4))
        views.append({"buffer": 0, "byteOffset": len(data), "byteLength": len(blob)})
        data.extend(blob)
    data.extend(b"\0" * (-len(data) % 4))
    return bytes(data), views


def quad_document(codes: dict[str, np.ndarray], embed: bool, *, uv: bool = True,
                  base_factor=(0.9, 0.8, 0.7, 1.0), metallic=0.75, roughness=0.5,
                  mr_extensions: dict | None = None, factor_triangle: bool = True
                  ) -> tuple[dict, bytes, dict[str, bytes]]:
    """(JSON, binary buffer, image files) of a textured quad and a factor-only triangle."""
    images = {"base.png": encode_codes(codes["base"], ".png"),
              "orm.png": encode_codes(codes["orm"], ".png")}
    geometry = [QUAD_POSITIONS.tobytes(), QUAD_NORMALS.tobytes(), QUAD_INDICES.tobytes()]
    if uv:
        geometry.append(QUAD_UV.tobytes())
    blobs = geometry + (list(images.values()) if embed else [])
    data, views = _views(blobs)
    accessors = [
        {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
         "min": [0, 0, 0], "max": [1, 1, 0]},
        {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3"},
        {"bufferView": 2, "componentType": 5123, "count": 6, "type": "SCALAR"},
    ]
    attributes = {"POSITION": 0, "NORMAL": 1}
    if uv:
        accessors.append({"bufferView": 3, "componentType": 5126, "count": 4, "type": "VEC2"})
        attributes["TEXCOORD_0"] = 3
    mr_info = {"index": 1}
    if mr_extensions:
        mr_info["extensions"] = mr_extensions
    materials = [
        {"name": "painted", "pbrMetallicRoughness": {
            "baseColorTexture": {"index": 0}, "baseColorFactor": list(base_factor),
            "metallicRoughnessTexture": mr_info, "metallicFactor": metallic,
            "roughnessFactor": roughness}, "occlusionTexture": {"index": 1}},
        {"name": "plain", "pbrMetallicRoughness": {
            "baseColorFactor": [0.2, 0.4, 0.6, 1.0], "metallicFactor": 0.0,
            "roughnessFactor": 0.3}},
    ]
    prims = [{"attributes": attributes, "indices": 2, "material": 0}]
    if factor_triangle:
        prims.append({"attributes": {"POSITION": 0, "NORMAL": 1}, "indices": 2, "material": 1})
    if embed:
        image_list = [{"bufferView": len(geometry) + k, "mimeType": "image/png"}
                      for k in range(len(images))]
    else:
        image_list = [{"uri": name} for name in images]
    doc = {"asset": {"version": "2.0", "generator": "appedit-viz tests"},
           "scene": 0, "scenes": [{"nodes": [0]}],
           "nodes": [{"mesh": 0, "name": "quad", "translation": [0, 0, 2],
                      "extras": {"kept": True}}],
           "meshes": [{"name": "quad", "primitives": prims}],
           "accessors": accessors, "bufferViews": views,
           "buffers": [{"byteLength": len(data)}],
           "materials": materials,
           "textures": [{"source": 0, "sampler": 0}, {"source": 1, "sampler": 0}],
           "samplers": [{"magFilter": 9729, "minFilter": 9987}],
           "images": image_list,
           "animations": [], "extras": {"note": "kept byte for byte"}}
    if mr_extensions:
        doc["extensionsUsed"] = sorted(mr_extensions)
    return doc, data, ({} if embed else images)


def write_gltf(folder: Path, codes: dict[str, np.ndarray], name: str = "quad.gltf",
               **kw) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    doc, data, images = quad_document(codes, embed=False, **kw)
    doc["buffers"][0]["uri"] = "quad.bin"
    (folder / "quad.bin").write_bytes(data)
    for file, blob in images.items():
        (folder / file).write_bytes(blob)
    path = folder / name
    path.write_text(json.dumps(doc, indent=1))
    return path


def glb_bytes(doc: dict, data: bytes) -> bytes:
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    chunks = struct.pack("<II", len(text), 0x4E4F534A) + text
    chunks += struct.pack("<II", len(data), 0x004E4942) + data
    return b"glTF" + struct.pack("<II", 2, 12 + len(chunks)) + chunks


def write_glb(folder: Path, codes: dict[str, np.ndarray], name: str = "quad.glb", **kw) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    doc, data, _ = quad_document(codes, embed=True, **kw)
    path = folder / name
    path.write_bytes(glb_bytes(doc, data))
    return path
