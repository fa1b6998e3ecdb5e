"""Demo ``maple``: polished maple (Ward), a stand-in for the paper's Marschner et al. crop.

Flat-sawn growth rings warped by noise give two grain densities (light
earlywood, dark latewood) whose boundaries blend; a dark vein crosses the
upper right corner; the diffuse albedo follows a smooth gradient across the
board (so one grain is a continuum, not a cluster), a few small mineral
spots of the vein's material lie elsewhere (so a local edit of the vein
needs the spatial term, as in the paper's Fig. 6), and every parameter has
log-normal measurement noise. The paper's crop has 65,537 samples; a grid
holds 256 x 256 = 65,536 (65,537 is prime), one fewer.

| option | default | meaning                                          |
|--------|---------|--------------------------------------------------|
| size   | 256     | grid side: size x size samples                   |
| seed   | 0       | random seed                                      |
| noise  | 0.04    | relative measurement noise                       |
| rings  | 14      | growth rings across the board                    |

| label | region                                               |
|-------|------------------------------------------------------|
| 0     | light grain (earlywood): pale, glossy                |
| 1     | dark grain (latewood): darker, slightly broader lobe |
| 2     | dark vein (upper right) and mineral spots: dull      |

Extras: ``labels`` (above), ``blend`` (1 - weight of the dominant region,
0 for a pure sample), ``gradient`` (the albedo factor of the smooth trend).
"""

from __future__ import annotations

import numpy as np

from appedit_builtins.brdf.ward import WardModel
from appedit_builtins.demos._procedural import (
    fbm,
    grid_uv,
    ground_truth,
    growth_rings,
    layer,
    measurement_noise,
    side,
    small_blobs,
    smoothstep,
    texture_dataset,
)
from appedit_viz.core.dataset import MaterialDataset

MODEL = WardModel()
# kd rgb, ks rgb, alpha: clear-coated wood, the coat dominates the highlight.
MATERIALS = np.array([
    [0.66, 0.48, 0.30, 0.07, 0.07, 0.065, 0.06],  # 0 light grain
    [0.42, 0.25, 0.12, 0.05, 0.05, 0.045, 0.10],  # 1 dark grain
    [0.17, 0.08, 0.04, 0.025, 0.022, 0.02, 0.22],  # 2 dark vein
])
PAPER_SIDE = 256


def paper_size() -> int:
    """Samples at the default size."""
    return PAPER_SIDE * PAPER_SIDE


def make_maple(size: int | None = None, seed: int = 0, noise: float = 0.04,
               rings: float = 14.0) -> MaterialDataset:
    """The maple board; ground truth in ``extras``."""
    n = side(size, PAPER_SIDE)
    rng = np.random.default_rng(seed)
    u, v = grid_uv(n, n)
    late = growth_rings(u, v, rng, rings, warp=0.08)
    weights = np.column_stack([1.0 - late, late, np.zeros_like(u)])
    weights = layer(weights, 2, _vein(u, v, rng))
    weights = layer(weights, 2, small_blobs(np.column_stack([u, v]), rng, 8, 0.012))
    params = weights @ MATERIALS
    gradient = 0.8 + 0.4 * smoothstep(0.0, 1.0, 0.7 * u + 0.3 * v)
    params[:, :3] *= gradient[:, None]
    measurement_noise(params, rng, noise, MODEL)
    extras = ground_truth(weights)
    extras["gradient"] = gradient.astype(np.float32)
    return texture_dataset(MODEL, params, n, n, extras)


def _vein(u: np.ndarray, v: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Coverage of a wavy dark vein in the upper right corner, soft-edged."""
    pts = np.column_stack([u, v])
    centre = 0.2 + 0.08 * np.sin(7.0 * u + rng.uniform(0, 6.3)) + 0.5 * (u - 0.65) ** 2
    offset = np.abs(v - centre) + 0.02 * (fbm(pts, rng, 12.0, 3) - 0.5)
    width = 0.018 + 0.012 * smoothstep(0.55, 1.0, u)
    inside = smoothstep(0.5, 0.62, u)  # only on the right
    return inside * (1.0 - smoothstep(width * 0.6, width, offset))
