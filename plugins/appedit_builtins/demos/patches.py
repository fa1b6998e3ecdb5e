"""Demo ``patches``: two Ward materials, one of them in many disjoint patches.

A red glossy paint in round patches on a matte blue-grey background, on a
texture grid, with measurement-like multiplicative noise. The ground truth
(``labels``: 1 paint, 0 background; ``patch``: patch index or -1) is stored
with the samples, so tests and users can score a propagation.

| option | default | meaning                    |
|--------|---------|--------------------------------------|
| size   | 128     | grid side (size^2 samples), 8 to 512 |
| seed   | 0       | random seed                          |
| noise  | 0.03    | relative noise level                 |
| count  | 12      | number of paint patches              |
"""

from __future__ import annotations

import numpy as np

from appedit_builtins.brdf.ward import WardModel
from appedit_builtins.demos._procedural import side
from appedit_viz.core.dataset import MaterialDataset

MODEL = WardModel()
PAINT = np.array([0.55, 0.08, 0.06, 0.25, 0.22, 0.2, 0.08])  # red, glossy
BACKGROUND = np.array([0.18, 0.2, 0.26, 0.02, 0.02, 0.02, 0.35])  # blue-grey, matte

DEFAULT_SIDE = 128  # grid side when no size is given


def make_patches(size: int | None = None, seed: int = 0, noise: float = 0.03, count: int = 12):
    """The dataset, with ``labels`` and ``patch`` ground truth in its extras."""
    size = side(size, DEFAULT_SIDE)
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:size, 0:size]
    u = (xx.ravel() + 0.5) / size
    v = (yy.ravel() + 0.5) / size
    patch = np.full(size * size, -1, dtype=np.int64)
    centres: list[tuple[float, float, float]] = []
    for _ in range(2000):
        if len(centres) == count:
            break
        r = rng.uniform(0.04, 0.08)
        cx, cy = rng.uniform(r + 0.02, 1 - r - 0.02, size=2)
        if all(np.hypot(cx - x, cy - y) > r + q + 0.05 for x, y, q in centres):
            centres.append((cx, cy, r))
    for k, (cx, cy, r) in enumerate(centres):
        patch[np.hypot(u - cx, v - cy) <= r] = k
    labels = (patch >= 0).astype(np.int64)
    params = np.where(labels[:, None] == 1, PAINT, BACKGROUND)
    params = params * rng.lognormal(0.0, noise, size=params.shape)
    params = MODEL.clamp(params)
    positions = np.column_stack([u, v, np.zeros_like(u)])
    return MaterialDataset(
        model=MODEL.name, param_names=MODEL.param_names, params=params,
        positions=positions, grid_shape=(size, size),
        uv=np.column_stack([u, v]), extras={"labels": labels, "patch": patch},
    )
