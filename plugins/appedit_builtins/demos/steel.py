"""Demo ``steel``: a steel plate rusting over time (Cook-Torrance), after Gu et al. 2006.

Rust starts at random seeds (and a few isolated pits) at random times and
spreads outward with a noisy front; each texel turns from polished steel to
rust over a few frames, so frames hold blended samples along the front. The
steel itself is brushed: its roughness varies smoothly across the plate.
Samples are frame-major; each frame is a row-major 150 x 150 grid; 22 frames
give the paper's 495,000 samples.

| option | default | meaning                                             |
|--------|---------|-----------------------------------------------------|
| size   | 150     | grid side: size x size samples per frame            |
| frames | 22      | number of frames (times 0 .. frames - 1, in hours)  |
| seed   | 0       | random seed                                         |
| noise  | 0.04    | relative measurement noise                          |
| seeds  | 9       | rust seeds                                          |

| label | region                                                   |
|-------|----------------------------------------------------------|
| 0     | steel: grey, glossy (rough ~0.1), high f0, dark diffuse  |
| 1     | rust: orange-brown diffuse, matte (rough ~0.6), low f0   |

Extras (per sample): ``labels``, ``blend`` (1 - weight of the dominant
material), ``rust`` (rust fraction in [0, 1]), ``texel`` (grid index, the
same point in every frame), ``rust_time`` (when the texel is half rusted).
"""

from __future__ import annotations

import numpy as np

from appedit_builtins.brdf.cook_torrance import CookTorranceModel
from appedit_builtins.demos._procedural import (
    fbm,
    noisy_sequence,
    sequence_grid,
    two_state_blend,
)
from appedit_viz.core.dataset import MaterialDataset

MODEL = CookTorranceModel()

# kd rgb, ks rgb, rough (Beckmann m), f0
MATERIALS = np.array([
    [0.04, 0.04, 0.045, 0.75, 0.76, 0.78, 0.10, 0.60],  # 0 steel
    [0.42, 0.17, 0.06, 0.06, 0.05, 0.04, 0.60, 0.05],  # 1 rust
])
PAPER_SIDE, PAPER_FRAMES = 150, 22


def paper_size() -> int:
    """Samples at the default size and frame count."""
    return PAPER_SIDE * PAPER_SIDE * PAPER_FRAMES


def make_steel(size: int | None = None, seed: int = 0, frames: int = PAPER_FRAMES,
               noise: float = 0.04, seeds: int = 9) -> MaterialDataset:
    """The rusting sequence; ground truth in ``extras``."""
    n, frames, rng, u, v = sequence_grid(size, frames, seed, PAPER_SIDE, PAPER_FRAMES)
    rust_time = _rust_time(u, v, rng, seeds, frames)
    times = np.arange(frames, dtype=np.float64)
    # Rust takes about three frames to form: blended samples along the front.
    rust, weights, params = two_state_blend(times, rust_time, 3.0, MATERIALS)
    brushed = 0.7 + 0.6 * fbm(np.column_stack([u * 2.0, v * 40.0]), rng, 1.0, 2)
    params[:, 6] *= np.where(rust < 0.5, np.tile(brushed, frames), 1.0)
    mottled = 0.85 + 0.3 * fbm(np.column_stack([u, v]), rng, 10.0, 3)  # rust colour varies
    params[:, :3] *= np.where(rust >= 0.5, np.tile(mottled, frames), 1.0)[:, None]
    extras = dict(
        rust=rust.astype(np.float32), texel=np.tile(np.arange(n * n), frames),
        rust_time=np.tile(rust_time, frames).astype(np.float32),
    )
    return noisy_sequence(MODEL, params, weights, rng, noise, n, times, extras)


def _rust_time(u: np.ndarray, v: np.ndarray, rng: np.random.Generator, seeds: int,
               frames: int) -> np.ndarray:
    """Frame at which each texel is half rusted: earliest arrival over all seeds.

    A seed starts at a random time and grows at a random speed; noise makes
    the front ragged. Some texels are never reached (time beyond the end).
    """
    pts = np.column_stack([u, v])
    centres = rng.uniform(0.05, 0.95, size=(seeds, 2))
    start = rng.uniform(0.0, 0.6 * frames, size=seeds)
    speed = rng.uniform(0.01, 0.025, size=seeds)  # plate widths per frame
    dist = np.linalg.norm(pts[:, None, :] - centres[None, :, :], axis=2)
    ragged = dist * (1.0 + 1.4 * (fbm(pts, rng, 8.0, 5)[:, None] - 0.5))
    arrival = (start[None, :] + ragged / speed[None, :]).min(axis=1)
    pits = rng.uniform(0.0, 0.9 * frames, size=len(u))  # isolated pits: a few texels
    pitted = rng.random(len(u)) < 0.004
    return np.where(pitted, np.minimum(arrival, pits), arrival)
