"""The strokes of the paper's Sec. 7 figures, painted on the demo stand-ins.

A stroke is a patch of spatially nearest samples around a random pure
sample of one region (``blend`` 0, as a user paints inside a region, away
from its border). Seeded, so a set-up is the same on every run.

* ``fig12`` (angel): constraint ``region1`` strokes on the gown, shoes,
  face and hair (labels 0-3), ``silver`` strokes on the silver parts
  (label 4: horns, ears, stars) -- the paper's two constraints that change
  region #1 but not region #2.
* ``fig13`` (dove): ``cracks`` strokes on a few of the fine metallic cracks
  around the beak (``crack`` coverage > 0.5), ``paper`` strokes on the
  paper cells around them (labels 0-2).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.edits import Constraint


def strokes(dataset: MaterialDataset, candidates: np.ndarray, count: int, length: int,
            rng: np.random.Generator) -> np.ndarray:
    """``count`` strokes of ``length`` samples each, within ``candidates`` (indices)."""
    tree = cKDTree(dataset.positions[candidates])
    chosen = []
    for start in rng.choice(len(candidates), size=count, replace=False):
        k = min(length, len(candidates))
        _, near = tree.query(dataset.positions[candidates[start]], k=k)
        chosen.append(candidates[np.atleast_1d(near)])
    return np.unique(np.concatenate(chosen))


def _pure(dataset: MaterialDataset, labels: tuple[int, ...]) -> np.ndarray:
    lab = dataset.extras["labels"]
    blend = dataset.extras.get("blend", np.zeros(len(lab)))
    return np.flatnonzero(np.isin(lab, labels) & (blend <= 0.0))


def fig12(dataset: MaterialDataset, seed: int = 0) -> list[Constraint]:
    """Angel: gown, shoes, face and hair (two strokes each) against the silver regions."""
    rng = np.random.default_rng(seed)
    region1 = np.concatenate([strokes(dataset, _pure(dataset, (label,)), 2, 12, rng)
                              for label in (0, 1, 2, 3)])
    silver = strokes(dataset, _pure(dataset, (4,)), 4, 12, rng)
    return [Constraint("region1", region1), Constraint("silver", silver)]


def fig13(dataset: MaterialDataset, seed: int = 0) -> list[Constraint]:
    """Dove: a few strokes amid the beak's cracks against the paper around them."""
    rng = np.random.default_rng(seed)
    crack = dataset.extras["crack"] > 0.5
    lab = dataset.extras["labels"]
    on_cracks = np.flatnonzero(crack & (lab == 3))
    cracks = strokes(dataset, on_cracks, 4, 3, rng)
    near = cKDTree(dataset.positions[on_cracks]).query(dataset.positions, k=1)[0]
    reach = 10 * _texel(dataset)  # paper cells within ten texels of a crack
    paper = np.flatnonzero(np.isin(lab, (0, 1, 2)) & (dataset.extras["blend"] <= 0.0)
                           & (near < reach))
    return [Constraint("cracks", cracks), Constraint("paper", strokes(dataset, paper, 4, 12, rng))]


def _texel(dataset: MaterialDataset) -> float:
    if dataset.grid_shape is None:
        return 0.0
    span = dataset.positions[:, 0].max() - dataset.positions[:, 0].min()
    return float(span / max(dataset.grid_shape[1] - 1, 1))


SETUPS = {"fig12": ("angel", fig12, 0.02), "fig13": ("dove", fig13, 0.5)}  # demo, strokes, blend
