"""Demo ``wood``: a wet board drying over time (Cook-Torrance), after Gu et al. 2006.

Wet wood is dark and glossy (a water film: sharp lobe, strong specular);
dry wood is light and matte. A ragged drying front moves in from the
board's edges, each texel drying over about two frames (blended samples
along the front); the centre is still wet in the last frame. Growth rings
(light earlywood, dark latewood) darken the diffuse albedo in both states.
Samples are frame-major; each frame is a row-major 105 x 105 grid; 14
frames give the paper's 154,350 samples.

| option | default | meaning                                                  |
|--------|---------|----------------------------------------------------------|
| size   | 105     | grid side: size x size samples per frame                 |
| frames | 14      | number of frames (times 0, 5, 10 ... minutes)            |
| seed   | 0       | random seed                                              |
| noise  | 0.04    | relative measurement noise                               |

| label | region                                           |
|-------|--------------------------------------------------|
| 0     | wet wood: dark, glossy (rough ~0.06, ks ~0.35)   |
| 1     | dry wood: light, matte (rough ~0.5, ks ~0.04)    |

Extras (per sample): ``labels``, ``blend`` (1 - weight of the dominant
state), ``dry`` (dry fraction), ``grain`` (latewood weight, 0 light .. 1
dark), ``texel`` (grid index, the same point in every frame).
"""

from __future__ import annotations

import numpy as np

from appedit_builtins.brdf.cook_torrance import CookTorranceModel
from appedit_builtins.demos._procedural import (
    fbm,
    growth_rings,
    noisy_sequence,
    sequence_grid,
    two_state_blend,
)
from appedit_viz.core.dataset import MaterialDataset

MODEL = CookTorranceModel()

# kd rgb, ks rgb, rough (Beckmann m), f0
MATERIALS = np.array([
    [0.20, 0.11, 0.05, 0.35, 0.35, 0.34, 0.06, 0.04],  # 0 wet
    [0.58, 0.40, 0.24, 0.04, 0.04, 0.04, 0.50, 0.04],  # 1 dry
])
PAPER_SIDE, PAPER_FRAMES = 105, 14
MINUTES_PER_FRAME = 5.0


def paper_size() -> int:
    """Samples at the default size and frame count."""
    return PAPER_SIDE * PAPER_SIDE * PAPER_FRAMES


def make_wood(size: int | None = None, seed: int = 0, frames: int = PAPER_FRAMES,
              noise: float = 0.04) -> MaterialDataset:
    """The drying sequence; ground truth in ``extras``."""
    n, frames, rng, u, v = sequence_grid(size, frames, seed, PAPER_SIDE, PAPER_FRAMES)
    grain = growth_rings(u, v, rng, 9.0, warp=0.06, late=0.4)
    dry_frame = _dry_frame(u, v, rng, frames)
    steps = np.arange(frames, dtype=np.float64)
    dry, weights, params = two_state_blend(steps, dry_frame, 2.0, MATERIALS)
    params[:, :3] *= (1.0 - 0.4 * np.tile(grain, frames))[:, None]
    extras = dict(dry=dry.astype(np.float32), grain=np.tile(grain, frames).astype(np.float32),
                  texel=np.tile(np.arange(n * n), frames))
    times = steps * MINUTES_PER_FRAME
    return noisy_sequence(MODEL, params, weights, rng, noise, n, times, extras)


def _dry_frame(u: np.ndarray, v: np.ndarray, rng: np.random.Generator,
               frames: int) -> np.ndarray:
    """Frame at which each texel is half dry: edges first, the centre after the end."""
    # Rounded-square distance from the edges: 0 on the border, 1 at the centre.
    edge = np.clip(1.0 - ((2 * u - 1) ** 4 + (2 * v - 1) ** 4) ** 0.25, 0.0, 1.0)
    ragged = 0.6 + 0.8 * fbm(np.column_stack([u, v]), rng, 5.0, 4)
    return -1.0 + 1.15 * frames * edge**0.8 * ragged
