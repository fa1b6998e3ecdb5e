"""Demo ``bird``: a painted bird figurine (Lafortune), after Lensch et al.

A procedural mesh: a latitude-longitude sphere around the body axis (x,
beak at +x, y up) pushed out into an ellipsoidal body with a head, a beak,
a tail and two feet. On it: blue metallic body, white belly, gold wings, an
orange beak, two black eyes and two yellow feet (the eyes and the feet are
disjoint regions of one material). Borders are ragged (3-D fBm) and
blended over about two edge lengths (one each side); log-normal measurement noise on every
sample; single-lobe MERL fits from ``demos/data/merl_lafortune_fits.csv``.

Samples are the mesh vertices: ``rings`` x ``segments`` plus two poles. At
the paper's size, 403 x 537 + 2 = 216,413, exactly the paper's count.
``uv`` is (longitude, latitude) in [0, 1] (it wraps at one meridian).

| option | default | meaning                                                  |
|--------|---------|----------------------------------------------------------|
| size   | 403     | rings of latitude; segments = round(size * 537 / 403)    |
| seed   | 0       | random seed (borders, noise)                             |
| noise  | 0.04    | relative measurement noise (kd, ks, n)                   |

| label | region | MERL material         |
|-------|--------|-----------------------|
| 0     | body   | blue-metallic-paint   |
| 1     | belly  | white-paint           |
| 2     | wings  | gold-metallic-paint   |
| 3     | beak   | orange-paint          |
| 4     | eyes   | black-obsidian        |
| 5     | feet   | yellow-phenolic       |

Extras: ``labels``, ``blend``.
"""

from __future__ import annotations

import numpy as np

from appedit_builtins.demos._procedural import (
    coverage,
    fbm,
    layer,
    merl_mesh_dataset,
    side,
)
from appedit_viz.core.dataset import MaterialDataset

REGION_MATERIALS = ("blue-metallic-paint", "white-paint", "gold-metallic-paint",
                    "orange-paint", "black-obsidian", "yellow-phenolic")
PAPER_RINGS, PAPER_SEGMENTS = 403, 537


def _unit(*v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


HEAD = _unit(0.75, 0.55, 0.0)
BEAK = _unit(1.0, 0.28, 0.0)
TAIL = _unit(-1.0, 0.25, 0.0)
FEET = (_unit(0.15, -1.0, 0.32), _unit(0.15, -1.0, -0.32))
EYES = (_unit(0.86, 0.42, 0.29), _unit(0.86, 0.42, -0.29))


def paper_size() -> int:
    return PAPER_RINGS * PAPER_SEGMENTS + 2


def make_bird(size: int | None = None, seed: int = 0, noise: float = 0.04) -> MaterialDataset:
    """The bird; ground truth in ``extras``."""
    rings = side(size, PAPER_RINGS)
    segments = round(rings * PAPER_SEGMENTS / PAPER_RINGS)
    dirs, uv, faces = sphere_grid(rings, segments)
    positions = dirs * _radius(dirs)[:, None]
    rng = np.random.default_rng(seed)
    edge = np.pi * 0.7 / rings  # about one edge length, in radians on the unit sphere
    weights = _regions(dirs, positions, rng, edge)
    return merl_mesh_dataset(weights, REGION_MATERIALS, rng, noise, positions, faces, uv)


def sphere_grid(rings: int, segments: int):
    """Unit directions, uv and outward triangles of a lat-long sphere with poles on +-x."""
    theta = np.pi * (np.arange(rings) + 1) / (rings + 1)
    phi = 2 * np.pi * np.arange(segments) / segments
    t, p = np.meshgrid(theta, phi, indexing="ij")
    body = np.stack([np.cos(t), np.sin(t) * np.cos(p), np.sin(t) * np.sin(p)], -1).reshape(-1, 3)
    dirs = np.vstack([body, [[1.0, 0, 0], [-1.0, 0, 0]]])
    uv = np.vstack([np.column_stack([p.ravel() / (2 * np.pi), t.ravel() / np.pi]),
                    [[0.5, 0.0], [0.5, 1.0]]])
    i, j = np.meshgrid(np.arange(rings - 1), np.arange(segments), indexing="ij")
    a = i * segments + j
    b = i * segments + (j + 1) % segments
    c, d = a + segments, b + segments
    quads = np.vstack([np.column_stack([a.ravel(), c.ravel(), b.ravel()]),
                       np.column_stack([b.ravel(), c.ravel(), d.ravel()])])
    first = np.arange(segments)
    last = (rings - 1) * segments + first
    north, south = rings * segments, rings * segments + 1
    caps = np.vstack([
        np.column_stack([np.full(segments, north), first, (first + 1) % segments]),
        np.column_stack([np.full(segments, south), last[(first + 1) % segments], last]),
    ])
    faces = np.vstack([quads, caps])
    return dirs, uv, _outward(dirs, faces)


def _outward(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Flip every face whose normal points towards the centre (star-shaped surface)."""
    a, b, c = points[faces[:, 0]], points[faces[:, 1]], points[faces[:, 2]]
    inward = (np.cross(b - a, c - a) * (a + b + c)).sum(axis=1) < 0
    out = faces.copy()
    out[inward] = out[inward][:, [0, 2, 1]]
    return out


def _bump(dirs: np.ndarray, centre: np.ndarray, width: float) -> np.ndarray:
    """Gaussian of the angle between each direction and ``centre``."""
    angle = np.arccos(np.clip(dirs @ centre, -1.0, 1.0))
    return np.exp(-((angle / width) ** 2))


def _radius(dirs: np.ndarray) -> np.ndarray:
    """Ellipsoidal body pushed out into head, beak, tail and feet."""
    body = 1.0 / np.sqrt((dirs / [0.5, 0.3, 0.28]) ** 2 @ np.ones(3))
    r = body + 0.3 * _bump(dirs, HEAD, 0.35) + 0.3 * _bump(dirs, BEAK, 0.09)
    r += 0.35 * _bump(dirs, TAIL, 0.16)
    for foot in FEET:
        r += 0.12 * _bump(dirs, foot, 0.09)
    return r


def _angle(dirs: np.ndarray, centre: np.ndarray) -> np.ndarray:
    return np.arccos(np.clip(dirs @ centre, -1.0, 1.0))


def _regions(dirs, positions, rng, width: float) -> np.ndarray:
    """Region weights (N, 6) painted in angles around the body's landmarks."""
    ragged = 0.05 * (fbm(positions, rng, 5.0, 3) - 0.5)
    weights = np.zeros((len(dirs), len(REGION_MATERIALS)))
    weights[:, 0] = 1.0
    belly = -dirs[:, 1] - 0.45 + 0.3 * np.abs(dirs[:, 0])
    weights = layer(weights, 1, coverage(-belly + ragged, width))
    x, y, z = dirs.T
    wing = np.hypot((x + 0.2) / 0.45, (y - 0.25) / 0.45) - 1.0
    weights = layer(weights, 2, coverage(np.maximum(wing, 0.55 - np.abs(z)) + ragged, width))
    weights = layer(weights, 3, coverage(_angle(dirs, BEAK) - 0.16 + ragged, width))
    for eye in EYES:
        weights = layer(weights, 4, coverage(_angle(dirs, eye) - 0.12, width))
    for foot in FEET:
        weights = layer(weights, 5, coverage(_angle(dirs, foot) - 0.13 + ragged, width))
    return weights
