"""Demo ``angel``: per-region MERL materials on the Spot mesh (Lafortune), after Lensch et al.

The paper's angel figurine (178,242 samples after downsampling) is not
public; this stand-in paints its kinds of regions onto Keenan Crane's Spot
(``demos/data/spot.obj``): a gown (body), shoes (hooves), hair
(head), a face (muzzle) and silver parts (horns, ears and small "stars"
scattered over the gown: disjoint regions of one material). Region borders
are ragged (3-D fBm) and blended over about two edge lengths; every sample
has log-normal measurement noise. Each region takes a single-lobe fit from
``demos/data/merl_lafortune_fits.csv``.

Samples are the vertices of Spot refined to exactly the paper's count:
two midpoint subdivisions (3,225 seam-split vertices -> 48,009), then the
longest edges are split until 178,242 vertices (faces split 1-to-2, 1-to-3
or 1-to-4). ``uv`` is interpolated; ``faces`` is set.

| option  | default | meaning                                                |
|---------|---------|--------------------------------------------------------|
| size    | 178242  | number of samples (3,225, the mesh itself, to 16x 178242) |
| seed    | 0       | random seed (borders, stars, noise)                    |
| noise   | 0.04    | relative measurement noise (kd, ks, n)                 |

| label | region              | MERL material            |
|-------|---------------------|--------------------------|
| 0     | gown (body)         | white-acrylic            |
| 1     | shoes (hooves)      | specular-maroon-phenolic |
| 2     | hair (head)         | gold-paint               |
| 3     | face (muzzle)       | pink-plastic             |
| 4     | silver (horns, ears, stars) | silver-metallic-paint |

Spot (public domain) ships with the demos (``demos/data/spot.obj``) and is
read with ``appedit_builtins.formats.obj_mesh.read_obj``. Extras: ``labels``,
``blend``.
"""

from __future__ import annotations

import numpy as np

from appedit_builtins.demos._procedural import (
    MAX_SCALE,
    coverage,
    demo_data,
    fbm,
    layer,
    merl_mesh_dataset,
    side,
    small_blobs,
)
from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.errors import InputError

REGION_MATERIALS = ("white-acrylic", "specular-maroon-phenolic", "gold-paint", "pink-plastic",
                    "silver-metallic-paint")
PAPER_SAMPLES = 178_242


def paper_size() -> int:
    return PAPER_SAMPLES


def make_angel(size: int | None = None, seed: int = 0, noise: float = 0.04) -> MaterialDataset:
    """The angel stand-in; ground truth in ``extras``."""
    from appedit_builtins.formats.obj_mesh import read_obj

    with demo_data("spot.obj") as path:
        mesh = read_obj(path)
    if mesh.uv is None:
        raise InputError("the Spot mesh has no texture coordinates", path)
    # a sample count, so the bound is the square of a side's: the same 16x
    target = side(size, PAPER_SAMPLES, minimum=len(mesh.vertices),
                  maximum=MAX_SCALE**2 * PAPER_SAMPLES)
    vertices, uv, faces = refine_to(mesh.vertices, mesh.uv, mesh.faces, target)
    rng = np.random.default_rng(seed)
    weights = _regions(vertices, rng, _edge_length(vertices, faces))
    return merl_mesh_dataset(weights, REGION_MATERIALS, rng, noise, vertices, faces, uv)


def _regions(x: np.ndarray, rng: np.random.Generator, edge: float) -> np.ndarray:
    """Region weights from the geometry of Spot (y up, head towards -z)."""
    ragged = 0.04 * (fbm(x, rng, 6.0, 3) - 0.5)
    width = 2.0 * edge
    weights = np.zeros((len(x), len(REGION_MATERIALS)))
    weights[:, 0] = 1.0
    weights = layer(weights, 1, coverage(x[:, 1] + 0.56 + ragged, width))
    head = np.maximum(x[:, 2] + 0.08, 0.33 - x[:, 1])
    weights = layer(weights, 2, coverage(head + ragged, width))
    weights = layer(weights, 3, coverage(x[:, 2] + 0.46 + ragged, width))
    horns = 0.76 - x[:, 1]
    ears = np.maximum(0.32 - np.abs(x[:, 0]), 0.5 - x[:, 1])
    weights = layer(weights, 4, coverage(np.minimum(horns, ears) + ragged, width))
    body = np.flatnonzero((x[:, 2] > 0.1) & (x[:, 1] > -0.3))
    stars = small_blobs(x, rng, 24, 0.035, centres=x[body])
    return layer(weights, 4, stars)


def _edge_length(vertices: np.ndarray, faces: np.ndarray) -> float:
    return float(np.linalg.norm(vertices[faces[:, 0]] - vertices[faces[:, 1]], axis=1).mean())


# -- refinement ---------------------------------------------------------------------


def refine_to(vertices: np.ndarray, uv: np.ndarray, faces: np.ndarray, target: int):
    """Midpoint-subdivide while that stays <= target, then split the longest edges to it."""
    while True:
        keys = _edges(faces)[0]
        if len(vertices) + len(keys) > target:
            break
        vertices, uv, faces = split_edges(vertices, uv, faces, np.ones(len(keys), bool))
    keys = _edges(faces)[0]
    need = target - len(vertices)
    if need:
        length = np.linalg.norm(vertices[keys[:, 0]] - vertices[keys[:, 1]], axis=1)
        chosen = np.zeros(len(keys), dtype=bool)
        chosen[np.argsort(-length, kind="stable")[:need]] = True
        vertices, uv, faces = split_edges(vertices, uv, faces, chosen)
    return vertices, uv, faces


def _edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique edges (E, 2) and each face slot's edge id (F, 3); slot j is (v_j, v_j+1)."""
    pairs = np.stack([faces, np.roll(faces, -1, axis=1)], axis=2).reshape(-1, 2)
    keys, inverse = np.unique(np.sort(pairs, axis=1), axis=0, return_inverse=True)
    return keys, inverse.reshape(-1, 3)


def split_edges(vertices, uv, faces, chosen):
    """Insert the midpoint of every chosen edge and re-triangulate (red-green refinement)."""
    keys, slot_edge = _edges(faces)
    new_id = np.full(len(keys), -1, dtype=np.int64)
    new_id[chosen] = len(vertices) + np.arange(int(chosen.sum()))
    a, b = keys[chosen, 0], keys[chosen, 1]
    vertices = np.vstack([vertices, 0.5 * (vertices[a] + vertices[b])])
    uv = np.vstack([uv, 0.5 * (uv[a] + uv[b])])
    mid = new_id[slot_edge]  # (F, 3), -1 where the slot's edge is kept
    count = (mid >= 0).sum(axis=1)
    parts = [faces[count == 0]]
    for k, rotate in ((1, np.argmax), (2, lambda m, axis: (np.argmin(m, axis=axis) + 1) % 3)):
        sel = np.flatnonzero(count == k)
        r = rotate(mid[sel] >= 0, axis=1)
        order = (r[:, None] + np.arange(3)) % 3
        f = np.take_along_axis(faces[sel], order, axis=1)
        m = np.take_along_axis(mid[sel], order, axis=1)
        parts += _one_split(f, m) if k == 1 else _two_splits(f, m)
    f, m = faces[count == 3], mid[count == 3]
    parts += [np.column_stack([f[:, 0], m[:, 0], m[:, 2]]),
              np.column_stack([m[:, 0], f[:, 1], m[:, 1]]),
              np.column_stack([m[:, 2], m[:, 1], f[:, 2]]),
              m.copy()]
    return vertices, uv, np.vstack(parts)


def _one_split(f: np.ndarray, m: np.ndarray) -> list[np.ndarray]:
    """Edge (a, b) split at m: (a, m, c) and (m, b, c)."""
    return [np.column_stack([f[:, 0], m[:, 0], f[:, 2]]),
            np.column_stack([m[:, 0], f[:, 1], f[:, 2]])]


def _two_splits(f: np.ndarray, m: np.ndarray) -> list[np.ndarray]:
    """Edges (a, b) and (b, c) split: (m_ab, b, m_bc), (a, m_ab, m_bc), (a, m_bc, c)."""
    return [np.column_stack([m[:, 0], f[:, 1], m[:, 1]]),
            np.column_stack([f[:, 0], m[:, 0], m[:, 1]]),
            np.column_stack([f[:, 0], m[:, 1], f[:, 2]])]
