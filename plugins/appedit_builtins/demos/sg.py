"""Demo ``sg``: a greeting card of inks and glossy foils (``curves``), after Lawrence et al.

On matte white card: a gold-foil border, a silver-foil star, holly leaves in
green ink with red-ink berries, a title line of gold-foil letters and two
lines of red-ink text (glyph-like strokes, about two texels wide), and gold
glitter flecks. The same ink or foil appears in many disjoint shapes and
thin strokes, most of whose texels blend with the card. 523 x 500 texels as
in the paper.

| option | default | meaning                                         |
|--------|---------|-------------------------------------------------|
| size   | 523     | grid width; height = round(size * 500 / 523)    |
| seed   | 0       | random seed (text, leaves, flecks, noise)       |
| noise  | 0.04    | relative measurement noise (every parameter)    |

| label | region                                   |
|-------|------------------------------------------|
| 0     | white card (matte, broad lobe)           |
| 1     | red ink (berries, text)                  |
| 2     | green ink (leaves)                       |
| 3     | gold foil (border, title, flecks)        |
| 4     | silver foil (star)                       |

Extras: ``labels``, ``blend`` (1 - weight of the dominant region).
"""

from __future__ import annotations

import numpy as np

from appedit_builtins.demos._procedural import (
    CURVES,
    aspect_grid,
    coverage,
    curve_material,
    ellipse_sd,
    ground_truth,
    layer,
    measurement_noise,
    small_blobs,
    texture_dataset,
)
from appedit_viz.core.dataset import MaterialDataset

MATERIALS = np.array([
    curve_material([0.85, 0.84, 0.80], [0.03] * 3, 0.8, 1.5),  # 0 card
    curve_material([0.62, 0.08, 0.10], [0.08] * 3, 0.3, 1.0),  # 1 red ink
    curve_material([0.08, 0.38, 0.15], [0.08] * 3, 0.3, 1.0),  # 2 green ink
    curve_material([0.05, 0.04, 0.02], [0.90, 0.70, 0.30], 0.035, 0.2),  # 3 gold foil
    curve_material([0.04, 0.04, 0.04], [0.80, 0.80, 0.82], 0.05, 0.2),  # 4 silver foil
])
PAPER_COLS, PAPER_ROWS = 523, 500
# Glyph strokes in a unit box (x right, y down): verticals, bars, diagonals.
STROKES = np.array([
    [0, 0, 0, 1], [1, 0, 1, 1], [0, 0, 1, 0], [0, 0.5, 1, 0.5], [0, 1, 1, 1],
    [0, 1, 1, 0], [0.5, 0, 0.5, 1], [0, 0, 1, 1],
], dtype=float)


def paper_size() -> int:
    """Samples at the default size."""
    return PAPER_COLS * PAPER_ROWS


def make_sg(size: int | None = None, seed: int = 0, noise: float = 0.04) -> MaterialDataset:
    """The card; ground truth in ``extras``."""
    rows, cols, u, v = aspect_grid(size, PAPER_COLS, PAPER_ROWS)
    rng = np.random.default_rng(seed)
    texel, height = 1.0 / cols, rows / cols
    weights = np.zeros((len(u), 5))
    weights[:, 0] = 1.0
    weights = layer(weights, 3, _border(u, v, height, texel))
    weights = layer(weights, 4, _star(u, v, (0.5, 0.24 * height), 0.13, texel))
    leaves, berries = _holly(u, v, rng, height, texel)
    weights = layer(layer(weights, 2, leaves), 1, berries)
    weights = layer(weights, 3, _text(u, v, rng, (0.22, 0.46 * height), 0.065, 10, texel))
    for row in (0.60, 0.66):
        weights = layer(weights, 1, _text(u, v, rng, (0.18, row * height), 0.03, 26, texel))
    flecks = small_blobs(np.column_stack([u, v]), rng, 60, 1.5 * texel)
    weights = layer(weights, 3, flecks)
    params = weights @ MATERIALS
    measurement_noise(params, rng, noise, CURVES)
    return texture_dataset(CURVES, params, rows, cols, ground_truth(weights))


def _border(u: np.ndarray, v: np.ndarray, height: float, texel: float) -> np.ndarray:
    """A foil frame 2.5 % of the width wide, inset 3 % from the card's edges."""
    inset = np.minimum(np.minimum(u, 1.0 - u), np.minimum(v, height - v))
    return coverage(np.abs(inset - 0.0425) - 0.0125, texel)


def _star(u, v, centre, radius: float, texel: float) -> np.ndarray:
    """A five-pointed star (polar radius function)."""
    du, dv = u - centre[0], v - centre[1]
    theta = np.arctan2(dv, du) + np.pi / 2
    spikes = ((np.cos(5.0 * theta) + 1.0) / 2.0) ** 3
    edge = radius * (0.42 + 0.58 * spikes)
    return coverage(np.hypot(du, dv) - edge, texel)


def _holly(u, v, rng, height: float, texel: float) -> tuple[np.ndarray, np.ndarray]:
    """Two sprigs (lower corners) of three leaves each, with red berries at their hubs."""
    leaves = np.zeros_like(u)
    berries = np.zeros_like(u)
    for hub in ((0.2, 0.83 * height), (0.8, 0.83 * height)):
        start = rng.uniform(0, 2 * np.pi)
        for angle in start + 2.1 * np.arange(3):
            centre = (hub[0] + 0.07 * np.cos(angle), hub[1] + 0.07 * np.sin(angle))
            leaves = np.maximum(leaves, coverage(
                ellipse_sd(u, v, centre, (0.075, 0.028), angle), texel))
        for _ in range(4):
            c = np.asarray(hub) + rng.normal(0.0, 0.012, size=2)
            berries = np.maximum(berries, coverage(np.hypot(u - c[0], v - c[1]) - 0.012, texel))
    return leaves, berries


def _text(u, v, rng, origin, glyph_height: float, chars: int, texel: float) -> np.ndarray:
    """Coverage of one line of random glyphs built from STROKES (~15 % spaces)."""
    cell = 0.62 * glyph_height
    gw, gh = 0.7 * cell, glyph_height
    x, y = u - origin[0], v - origin[1]
    inside = (x >= -texel) & (x < chars * cell) & (y >= -texel) & (y <= gh + texel)
    idx = np.flatnonzero(inside)
    char = np.clip((x[idx] // cell).astype(np.int64), 0, chars - 1)
    px, py = x[idx] - char * cell, y[idx]
    active = rng.random((chars, len(STROKES))) < 0.35
    active[rng.random(chars) < 0.15] = False  # spaces
    a, b = STROKES[:, :2] * [gw, gh], STROKES[:, 2:] * [gw, gh]
    p = np.stack([px, py], axis=1)[:, None, :]
    ab = b - a
    t = np.clip(((p - a) * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
    dist = np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)
    dist = np.where(active[char], dist, np.inf).min(axis=1)
    half = max(0.06 * glyph_height, 0.75 * texel)
    out = np.zeros_like(u)
    out[idx] = coverage(dist - half, 0.5 * texel)
    return out
