"""Flat images of influence functions, for ``appedit-viz compare`` and the docs.

A texture grid is drawn as itself (frame 0 of a sequence); a mesh through
its ``uv`` coordinates; anything else through its x-y positions. Each pixel
holds the mean influence of the samples that fall in it, through the
influence view's colour map; pixels no sample falls in stay black.
"""

from __future__ import annotations

import numpy as np

from appedit_viz.analysis.influence import colormap_lut
from appedit_viz.core.atomic import write_atomic
from appedit_viz.core.dataset import MaterialDataset

RASTER_RANGE = (64, 512)  # pixels per side for meshes and point data


def raster_side(n_samples: int) -> int:
    """About two samples per pixel, so a mesh's uv layout shows few holes."""
    return int(np.clip(np.sqrt(n_samples / 2.0), *RASTER_RANGE))


def influence_image(dataset: MaterialDataset, values: np.ndarray,
                    colormap: str = "viridis") -> np.ndarray:
    """(H, W, 3) uint8 picture of one constraint's influence ``values`` (N,)."""
    lut = colormap_lut(colormap)
    values = np.clip(np.asarray(values, dtype=np.float64), 0.0, 1.0)
    if dataset.grid_shape is not None:
        rows, cols = dataset.grid_shape
        return lut[np.rint(values[: rows * cols] * 255).astype(np.int64)].reshape(rows, cols, 3)
    side = raster_side(dataset.n_samples)
    coords = dataset.uv if dataset.uv is not None else dataset.positions[:, :2]
    lo, hi = coords.min(axis=0), coords.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    pix = np.minimum(((coords - lo) / span * side).astype(np.int64), side - 1)
    flat = (side - 1 - pix[:, 1]) * side + pix[:, 0]  # v up
    total = np.bincount(flat, weights=values, minlength=side * side)
    count = np.bincount(flat, minlength=side * side)
    mean = np.divide(total, count, out=np.zeros_like(total), where=count > 0)
    img = lut[np.rint(mean * 255).astype(np.int64)]
    img[count == 0] = 0
    return img.reshape(side, side, 3)


def write_png(path, image: np.ndarray) -> None:
    """``image`` to ``path`` as PNG, atomically."""
    import imageio.v3 as iio

    write_atomic(path, lambda tmp: iio.imwrite(tmp, image, extension=".png"))
