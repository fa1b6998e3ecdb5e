"""Demo ``dove``: a metallic-foil dove on multi-coloured paper (``curves``), after Lawrence et al.

A gold-foil dove (sharp, coloured half-angle lobe) with worn patches (a
broader, weaker lobe) lies on paper of three colours (matte, broad lobe) in
irregular cells whose borders blend. Around the beak a network of fine
metallic cracks (one to two texels wide) runs through the paper, and
metallic flecks speckle it: disjoint regions of one material, mixed with the
paper in most of their texels. 470 x 510 texels as in the paper.

| option | default | meaning                                                |
|--------|---------|--------------------------------------------------------|
| size   | 470     | grid width; height = round(size * 510 / 470)           |
| seed   | 0       | random seed                                            |
| noise  | 0.04    | relative measurement noise (every parameter)           |

| label | region                                        |
|-------|-----------------------------------------------|
| 0     | cream paper                                   |
| 1     | rose paper                                    |
| 2     | blue paper                                    |
| 3     | gold metal (dove, cracks, flecks)             |
| 4     | worn metal (patches inside the dove)          |

Extras: ``labels``, ``blend`` (1 - weight of the dominant region),
``crack`` (crack coverage; cracks are label 3 where it exceeds 0.5).
"""

from __future__ import annotations

import numpy as np

from appedit_builtins.demos._procedural import (
    CURVES,
    aspect_grid,
    cell_weights,
    coverage,
    curve_material,
    ellipse_sd,
    fbm,
    ground_truth,
    layer,
    measurement_noise,
    small_blobs,
    smoothstep,
    split,
    texture_dataset,
    voronoi,
)
from appedit_viz.core.dataset import MaterialDataset

MATERIALS = np.array([
    curve_material([0.74, 0.70, 0.58], [0.04] * 3, 0.7, 1.5),  # 0 cream paper
    curve_material([0.72, 0.46, 0.48], [0.04] * 3, 0.7, 1.5),  # 1 rose paper
    curve_material([0.40, 0.50, 0.68], [0.04] * 3, 0.7, 1.5),  # 2 blue paper
    curve_material([0.03, 0.03, 0.02], [0.85, 0.66, 0.32], 0.05, 0.2),  # 3 gold metal
    curve_material([0.12, 0.10, 0.07], [0.40, 0.33, 0.20], 0.16, 0.5),  # 4 worn metal
])
PAPER_COLS, PAPER_ROWS = 470, 510
BEAK = np.array([0.84, 0.36])


def paper_size() -> int:
    """Samples at the default size."""
    return PAPER_COLS * PAPER_ROWS


def make_dove(size: int | None = None, seed: int = 0, noise: float = 0.04) -> MaterialDataset:
    """The dove; ground truth in ``extras``."""
    rows, cols, u, v = aspect_grid(size, PAPER_COLS, PAPER_ROWS)
    rng = np.random.default_rng(seed)
    pts = np.column_stack([u, v])
    texel = 1.0 / cols
    sites = rng.uniform(0.0, [1.0, rows / cols], size=(14, 2))
    weights = cell_weights(pts, sites, rng.integers(0, 3, 14), 5, 2.0 * texel)
    dove = _dove_coverage(u, v, rng, texel)
    worn = smoothstep(0.58, 0.64, fbm(pts, rng, 5.0, 4))
    weights = split(layer(weights, 3, dove), 3, 4, worn)
    crack = _cracks(pts, rng, texel)
    weights = layer(weights, 3, np.maximum(crack, small_blobs(pts, rng, 40, 2.5 * texel)))
    params = weights @ MATERIALS
    measurement_noise(params, rng, noise, CURVES)
    extras = ground_truth(weights)
    extras["crack"] = crack.astype(np.float32)
    return texture_dataset(CURVES, params, rows, cols, extras)


def _dove_coverage(u: np.ndarray, v: np.ndarray, rng: np.random.Generator,
                   texel: float) -> np.ndarray:
    """A dove silhouette: union of body, head, wing, tail and beak, with a ragged edge."""
    parts = [
        ellipse_sd(u, v, (0.50, 0.58), (0.27, 0.15), -0.25),  # body
        ellipse_sd(u, v, (0.73, 0.38), (0.085, 0.08)),  # head
        ellipse_sd(u, v, (0.64, 0.47), (0.10, 0.06), -0.9),  # neck
        ellipse_sd(u, v, (0.36, 0.40), (0.25, 0.07), 0.75),  # raised wing
        ellipse_sd(u, v, (0.20, 0.80), (0.16, 0.05), -0.5),  # tail
        ellipse_sd(u, v, (0.81, 0.37), (0.05, 0.014), 0.1),  # beak
    ]
    sd = np.min(parts, axis=0)
    sd = sd + 2.0 * texel * (fbm(np.column_stack([u, v]), rng, 40.0, 2) - 0.5)
    return coverage(sd, texel)


def _cracks(pts: np.ndarray, rng: np.random.Generator, texel: float) -> np.ndarray:
    """Coverage of a fine crack network (Voronoi cell borders) in a disc around the beak."""
    centre = BEAK + np.array([0.03, 0.02])
    sites = centre + rng.normal(0.0, 0.08, size=(90, 2))
    _, edge = voronoi(pts, sites)
    width = 0.6 * texel * (0.6 + 0.8 * fbm(pts, rng, 30.0, 2))
    lines = 1.0 - smoothstep(width, width + texel, edge)
    reach = 1.0 - smoothstep(0.08, 0.14, np.linalg.norm(pts - centre, axis=1))
    return lines * reach
