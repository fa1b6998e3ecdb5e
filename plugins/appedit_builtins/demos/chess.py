"""Demo ``chess``: a chess board of translucent stones, as radial scattering profiles.

An 8 x 8 board of marble (light squares, broad warm profile) and jade (dark
squares, tight green profile), with round pieces in the start rows: milk
glass (white pieces, very broad, bright) and smoky quartz (black pieces,
tight, dark, anisotropic). Every sample is a ``radial_profile`` BRDF on a
texture grid, with measurement-like multiplicative noise. The ground truth
is stored with the samples: ``labels`` 0 light square, 1 dark square,
2 white piece, 3 black piece.

| option | default | meaning                          |
|--------|---------|------------------------------------|
| size   | 128     | grid side (size^2), 2 board to 512 |
| seed   | 0       | random seed                        |
| noise  | 0.05    | relative noise of every value      |
| board  | 8       | squares per side                   |
"""

from __future__ import annotations

import numpy as np

from appedit_builtins.brdf.radial_profile import RadialProfileModel, exponential_profile
from appedit_builtins.demos._procedural import side
from appedit_viz.core.dataset import MaterialDataset

MODEL = RadialProfileModel()

# (tint, total reflectance A, mean free path / R_MAX, anisotropy)
MATERIALS = (
    ((0.92, 0.86, 0.76), 0.85, 0.30, 0.0),  # 0 marble
    ((0.20, 0.55, 0.32), 0.45, 0.06, 0.0),  # 1 jade
    ((0.95, 0.95, 0.97), 0.90, 0.55, 0.0),  # 2 milk glass
    ((0.35, 0.28, 0.22), 0.30, 0.04, 0.7),  # 3 smoky quartz
)
PIECE_RADIUS = 0.32  # in squares

DEFAULT_SIDE = 128  # grid side when no size is given


def material_params(index: int) -> np.ndarray:
    tint, total, length, anisotropy = MATERIALS[index]
    return np.concatenate([tint, exponential_profile(total, length, anisotropy)])


def board_labels(size: int, board: int) -> np.ndarray:
    """Label per texel of a size x size grid: squares, then pieces in rows 0-1 and 6-7."""
    yy, xx = np.mgrid[0:size, 0:size]
    sx, sy = (xx + 0.5) / size * board, (yy + 0.5) / size * board
    col, row = np.floor(sx).astype(int), np.floor(sy).astype(int)
    labels = ((col + row) % 2).astype(np.int64)
    inside = np.hypot(sx - col - 0.5, sy - row - 0.5) <= PIECE_RADIUS
    white = inside & (row < 2)
    black = inside & (row >= board - 2)
    labels[white] = 2
    labels[black] = 3
    return labels.ravel()


def make_chess(size: int | None = None, seed: int = 0, noise: float = 0.05, board: int = 8):
    """The dataset, with ``labels`` ground truth in its extras."""
    size = side(size, DEFAULT_SIDE, minimum=2 * board)
    rng = np.random.default_rng(seed)
    labels = board_labels(size, board)
    table = np.stack([material_params(k) for k in range(len(MATERIALS))])
    params = table[labels] * rng.lognormal(0.0, noise, (labels.size, table.shape[1]))
    params[:, :3] = np.clip(params[:, :3], 0.0, 1.0)
    totals = params[:, 3:].sum(axis=1, keepdims=True)
    params[:, 3:] /= np.maximum(totals, 1.0)  # keep A <= 1 (physically valid)
    yy, xx = np.mgrid[0:size, 0:size]
    u, v = (xx.ravel() + 0.5) / size, (yy.ravel() + 0.5) / size
    return MaterialDataset(
        model=MODEL.name, param_names=MODEL.param_names, params=params,
        positions=np.column_stack([u, v, np.zeros_like(u)]), grid_shape=(size, size),
        uv=np.column_stack([u, v]), extras={"labels": labels},
    )
