"""Shared building blocks of the demo generators (not a plugin itself).

Everything two or more generators use lives here, so the demos stay
declarative: value noise and fBm on any point set, Voronoi cells and their
borders (paper colours, cracks), growth rings (wood grain), anti-aliased
shape coverage layered like paint (blended boundaries), measurement-like
noise, ``curves`` materials from a lobe width, the MERL Lafortune fits and
the layout of texture-like and time-varying grids. Parameter names and
ranges always come from the model instance a demo passes in. All of it is
vectorised over samples.
"""

from __future__ import annotations

import csv
from collections.abc import Iterator
from contextlib import contextmanager
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from appedit_builtins.brdf.curves import THETA_D, THETA_H, CurveModel
from appedit_builtins.brdf.lafortune import LafortuneModel
from appedit_viz.core.brdf import BRDFModel
from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.errors import InputError

# -- shipped data ------------------------------------------------------------------


@contextmanager
def demo_data(name: str) -> Iterator[Path]:
    """A file of ``demos/data/`` (package data), as a real path while the block runs.

    Read through ``importlib.resources``, so an installed wheel finds it as a
    checkout does; a file missing from a broken install is a one-line InputError.
    """
    with resources.as_file(resources.files(__package__) / "data" / name) as path:
        if not path.is_file():
            raise InputError("demo data missing from the installation (reinstall appedit-viz)",
                             path)
        yield path


def merl_fits(model: BRDFModel, names: tuple[str, ...]) -> np.ndarray:
    """Rows of MERL materials, in order, in the columns of ``model`` (single-lobe Lafortune)."""
    with demo_data("merl_lafortune_fits.csv") as path, path.open(encoding="utf-8") as fh:
        rows = {r["material"]: r for r in csv.DictReader(line for line in fh
                                                          if not line.startswith("#"))}
    columns = model.param_names
    missing = [n for n in names if n not in rows]
    if missing:
        raise InputError(f"no MERL fit named {', '.join(missing)}", path)
    try:
        return np.array([[float(rows[n][c]) for c in columns] for n in names])
    except (KeyError, ValueError) as err:
        raise InputError(f"malformed MERL fit table ({err})", path) from None


# -- model layouts ------------------------------------------------------------------
# Demos take names, ranges and curve angles from the model classes, so a
# change to a model's schema cannot leave a demo writing a stale layout.
MERL_MODEL = LafortuneModel()  # one lobe: the MERL fits' layout
MERL_NOISY_COLUMNS = [0, 1, 2, 3, 4, 5, 8]  # kd, ks, n: the lobe direction stays a unit vector


def merl_mesh_dataset(weights: np.ndarray, materials: tuple[str, ...], rng: np.random.Generator,
                      noise: float, positions: np.ndarray, faces: np.ndarray,
                      uv: np.ndarray) -> MaterialDataset:
    """A mesh whose samples blend the MERL fits ``materials`` by ``weights``, with
    measurement noise; the weights' ground truth in ``extras``."""
    params = weights @ merl_fits(MERL_MODEL, materials)
    measurement_noise(params, rng, noise, MERL_MODEL, MERL_NOISY_COLUMNS)
    return MaterialDataset(
        model=MERL_MODEL.name, param_names=MERL_MODEL.param_names, params=params,
        positions=positions, faces=faces, uv=uv, extras=ground_truth(weights),
    )


CURVES = CurveModel()


def curve_material(kd, ks, width: float, grazing: float) -> np.ndarray:
    """One ``curves`` row: a Gaussian half-angle lobe of ``width`` rad, unit-energy scaled.

    ``h`` peaks at 1 / (4 pi width^2) (a Ward-like normalisation, so narrow
    lobes are tall); ``d`` is 1 at normal incidence and rises to
    ``1 + grazing`` at grazing angles with a Schlick (1 - cos)^5 shape.
    """
    h = np.exp(-((THETA_H / width) ** 2)) / (4.0 * np.pi * width**2)
    d = 1.0 + grazing * (1.0 - np.cos(THETA_D)) ** 5
    return CURVES.clamp(np.r_[kd, ks, h, d])


# -- noise and patterns --------------------------------------------------------------

LATTICE = 64  # lattice period of value noise, in cells


def value_noise(points: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Smooth value noise in [0, 1] at (N, D) points (D = 2 or 3), one lattice cell = 1."""
    points = np.asarray(points, dtype=np.float64)
    dims = points.shape[1]
    table = rng.random(LATTICE**dims)
    base = np.floor(points).astype(np.int64)
    frac = points - base
    fade = frac**3 * (frac * (frac * 6.0 - 15.0) + 10.0)  # quintic: C2-smooth
    out = np.zeros(len(points))
    for corner in range(2**dims):
        offs = [(corner >> d) & 1 for d in range(dims)]
        index = np.zeros(len(points), dtype=np.int64)
        weight = np.ones(len(points))
        for d, o in enumerate(offs):
            index = index * LATTICE + (base[:, d] + o) % LATTICE
            weight *= fade[:, d] if o else 1.0 - fade[:, d]
        out += weight * table[index]
    return out


def fbm(points: np.ndarray, rng: np.random.Generator, frequency: float,
        octaves: int = 4, gain: float = 0.5) -> np.ndarray:
    """Fractal sum of value noise, normalised to about [0, 1] (mean 0.5)."""
    points = np.asarray(points, dtype=np.float64)
    total = np.zeros(len(points))
    amp, norm = 1.0, 0.0
    for k in range(octaves):
        shift = rng.uniform(0, LATTICE, size=points.shape[1])
        total += amp * value_noise(points * frequency * 2.0**k + shift, rng)
        norm += amp
        amp *= gain
    return total / norm


def smoothstep(edge0: float, edge1: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((np.asarray(x, dtype=np.float64) - edge0) / (edge1 - edge0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def voronoi(points: np.ndarray, sites: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest two sites (N, 2) of each point and its distance (f2 - f1) / 2 to the cell border."""
    dist, idx = cKDTree(sites).query(points, k=2)
    return idx, 0.5 * (dist[:, 1] - dist[:, 0])


def cell_weights(points: np.ndarray, sites: np.ndarray, site_region: np.ndarray,
                 n_regions: int, width: float) -> np.ndarray:
    """Region weights (N, K) of Voronoi cells, blended over ``width`` across cell borders."""
    idx, edge = voronoi(points, sites)
    own = 0.5 + 0.5 * smoothstep(0.0, width, edge)
    weights = np.zeros((len(points), n_regions))
    rows = np.arange(len(points))
    np.add.at(weights, (rows, site_region[idx[:, 0]]), own)
    np.add.at(weights, (rows, site_region[idx[:, 1]]), 1.0 - own)
    return weights


def ellipse_sd(u: np.ndarray, v: np.ndarray, centre, radii, angle: float = 0.0) -> np.ndarray:
    """Approximate signed distance to an ellipse (negative inside), in u/v units."""
    c, s = np.cos(angle), np.sin(angle)
    du, dv = u - centre[0], v - centre[1]
    x, y = (c * du + s * dv) / radii[0], (-s * du + c * dv) / radii[1]
    return (np.hypot(x, y) - 1.0) * min(radii)


def coverage(signed_distance: np.ndarray, width: float) -> np.ndarray:
    """Anti-aliased inside fraction of a shape: 1 inside, 0 outside, ramp of 2 ``width``."""
    return 1.0 - smoothstep(-width, width, signed_distance)


def growth_rings(u: np.ndarray, v: np.ndarray, rng: np.random.Generator, rings: float,
                 warp: float, late: float = 0.35) -> np.ndarray:
    """Latewood weight in [0, 1] of a flat-sawn board: 1 in dark rings, 0 in light ones.

    The rings are iso-lines of distance to a pith outside the board, warped by
    fBm; ``late`` is the fraction of each ring that is dense latewood and the
    edges are smooth over about a tenth of a ring, so boundary samples blend.
    """
    pith = np.array([rng.uniform(-0.6, -0.3), rng.uniform(0.2, 0.8)])
    pts = np.column_stack([u, v])
    radius = np.hypot(pts[:, 0] - pith[0], 0.35 * (pts[:, 1] - pith[1]))
    radius = radius + warp * (fbm(pts, rng, 3.0, 3) - 0.5)
    phase = (radius * rings) % 1.0
    edge = 0.06
    return smoothstep(0.0, edge, phase) * (1.0 - smoothstep(late, late + edge, phase))


def small_blobs(points: np.ndarray, rng: np.random.Generator, count: int, radius: float,
                centres: np.ndarray | None = None) -> np.ndarray:
    """Coverage in [0, 1] of ``count`` small noisy discs (spots, pits, stars).

    Centres are drawn among ``centres`` (default: the points themselves), so
    on a mesh they lie on the surface; the rim is soft over 30 % of the radius.
    """
    pool = points if centres is None else centres
    picks = pool[rng.choice(len(pool), size=count, replace=False)]
    radii = radius * rng.uniform(0.6, 1.4, size=count)
    dist, idx = cKDTree(picks).query(points, k=1)
    rel = dist / radii[idx]
    rel = rel + 0.25 * (fbm(points / radius, rng, 1.0, 2) - 0.5)
    return 1.0 - smoothstep(0.7, 1.0, rel)


# -- regions and materials -------------------------------------------------------------


def layer(weights: np.ndarray, region: int, coverage: np.ndarray) -> np.ndarray:
    """Paint ``coverage`` of ``region`` over the current weights (alpha compositing)."""
    c = np.clip(coverage, 0.0, 1.0)[:, None]
    out = weights * (1.0 - c)
    out[:, region] += c[:, 0]
    return out


def split(weights: np.ndarray, source: int, target: int, fraction: np.ndarray) -> np.ndarray:
    """Move ``fraction`` of region ``source``'s weight to ``target`` (a sub-region)."""
    out = weights.copy()
    moved = out[:, source] * np.clip(fraction, 0.0, 1.0)
    out[:, source] -= moved
    out[:, target] += moved
    return out


def ground_truth(weights: np.ndarray) -> dict[str, np.ndarray]:
    """``labels``: dominant region; ``blend``: 1 - its weight (0 for a pure sample)."""
    return {"labels": weights.argmax(axis=1).astype(np.int64),
            "blend": (1.0 - weights.max(axis=1)).astype(np.float32)}


def measurement_noise(params: np.ndarray, rng: np.random.Generator, level: float,
                      model: BRDFModel, columns=None) -> np.ndarray:
    """Multiplicative log-normal noise (relative ``level``) on ``columns``, then clip to
    ``model``'s ranges, in place."""
    cols = slice(None) if columns is None else columns
    sub = params[:, cols]
    sub *= rng.lognormal(0.0, level, size=sub.shape)
    params[:, cols] = sub
    return np.clip(params, model.lows, model.highs, out=params)


# -- layouts -----------------------------------------------------------------------------


def grid_uv(rows: int, cols: int) -> tuple[np.ndarray, np.ndarray]:
    """Texel-centre coordinates, row-major: u across columns in [0, 1], v down rows.

    ``v`` is scaled by rows / cols so distances are isotropic (square texels).
    """
    yy, xx = np.mgrid[0:rows, 0:cols]
    return (xx.ravel() + 0.5) / cols, (yy.ravel() + 0.5) / cols


def aspect_grid(size: int | None, paper_cols: int, paper_rows: int):
    """(rows, cols, u, v) of a grid ``size`` wide (None: the paper's) with the paper's aspect."""
    cols = side(size, paper_cols)
    rows = round(cols * paper_rows / paper_cols)
    u, v = grid_uv(rows, cols)
    return rows, cols, u, v


MAX_SCALE = 4  # a demo's side (or count) may be at most this many times the paper's


def side(size: int | None, default: int, minimum: int = 8, what: str = "size",
         maximum: int | None = None) -> int:
    """The grid side (or count) a generator uses for ``size`` (None: the paper's).

    Bounded above (``MAX_SCALE`` times the default unless given) so that a
    typo cannot ask for gigabytes: 4x a grid side is 16x the paper's samples.
    """
    value = default if size is None else int(size)
    top = MAX_SCALE * default if maximum is None else maximum
    if not minimum <= value <= top:
        raise InputError(f"{what} must be between {minimum} and {top}, got {value}")
    return value


def texture_dataset(model: BRDFModel, params: np.ndarray, rows: int, cols: int,
                    extras: dict[str, np.ndarray]) -> MaterialDataset:
    """A static texture-like dataset of ``model`` (one sample per texel, row-major)."""
    u, v = grid_uv(rows, cols)
    return MaterialDataset(
        model=model.name, param_names=model.param_names, params=params,
        positions=np.column_stack([u, v, np.zeros_like(u)]), grid_shape=(rows, cols),
        uv=np.column_stack([u, v * cols / rows]), extras=extras,
    )


def sequence_dataset(model: BRDFModel, params: np.ndarray, rows: int, cols: int,
                     times: np.ndarray, extras: dict[str, np.ndarray]) -> MaterialDataset:
    """A time-varying texture of ``model``: frame-major, each frame a row-major grid."""
    u, v = grid_uv(rows, cols)
    frames = len(times)
    pos = np.tile(np.column_stack([u, v, np.zeros_like(u)]), (frames, 1))
    uv = np.tile(np.column_stack([u, v * cols / rows]), (frames, 1))
    return MaterialDataset(
        model=model.name, param_names=model.param_names, params=params, positions=pos,
        frame=np.repeat(np.arange(frames), rows * cols), frame_times=times,
        grid_shape=(rows, cols), uv=uv, extras=extras,
    )


def sequence_grid(size: int | None, frames: int | None, seed: int, paper_side: int,
                  paper_frames: int
                  ) -> tuple[int, int, np.random.Generator, np.ndarray, np.ndarray]:
    """A square sequence's checked grid side and frame count, its generator, and
    the grid's (u, v)."""
    n = side(size, paper_side)
    frames = side(frames, paper_frames, minimum=2, what="frames")
    u, v = grid_uv(n, n)
    return n, frames, np.random.default_rng(seed), u, v


def two_state_blend(steps: np.ndarray, half_frame: np.ndarray, turn_frames: float,
                    materials: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Texels turning from ``materials[0]`` to ``materials[1]`` over ``turn_frames``
    frames, half-way at ``half_frame``, so frames hold blended samples along the
    front: (fraction of the second material, frame-major; the two weights; params)."""
    fraction = np.clip((steps[:, None] - half_frame[None, :]) / turn_frames + 0.5,
                       0.0, 1.0).ravel()
    weights = np.column_stack([1.0 - fraction, fraction])
    return fraction, weights, weights @ materials


def noisy_sequence(model: BRDFModel, params: np.ndarray, weights: np.ndarray,
                   rng: np.random.Generator, noise: float, grid_side: int, times: np.ndarray,
                   extras: dict[str, np.ndarray]) -> MaterialDataset:
    """``sequence_dataset`` of square frames, with measurement noise on ``params``
    and the weights' ground truth ahead of ``extras``."""
    measurement_noise(params, rng, noise, model)
    return sequence_dataset(model, params, grid_side, grid_side, times,
                            ground_truth(weights) | extras)
