"""The benchmark's data: datasets (a demo or a clustered stand-in), strokes, constraints."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.edits import Constraint, parse_edit
from appedit_viz.core.errors import InputError

PAPER_SIZES = {"maple": 65_537, "dove": 239_700, "steel": 495_000}
DEFAULT_SIZES = ("maple", "dove")


@dataclass
class Case:
    name: str
    source: str  # which data was used, for the table
    dataset: MaterialDataset
    model: object


def load_case(spec: str, log: Callable[[str], None] = print) -> Case:
    """A demo by name (stand-in if it cannot be built) or a stand-in of N samples."""
    from appedit_viz.materials import check_material
    from appedit_viz.plugins import REGISTRY, demo_generator

    if spec.isdigit():
        return standin_case(spec, int(spec))
    if spec not in REGISTRY.names("demo"):
        raise InputError(f"unknown dataset '{spec}' (a demo name or a sample count)")
    try:
        ds = demo_generator(spec)()
        return Case(spec, f"demo '{spec}' ({ds.model})", ds, check_material(ds))
    except Exception as err:  # a demo still being written must not stop the bench
        size = PAPER_SIZES.get(spec, 65_536)
        log(f"bench: demo '{spec}' unavailable ({type(err).__name__}: {err}); "
            f"using the clustered stand-in with {size} samples")
        case = standin_case(spec, size)
        case.source += f" (demo '{spec}' unavailable)"
        return case


def standin_case(name: str, n: int, seed: int = 0) -> Case:
    """The clustered stand-in of ``n`` samples as a case named ``name``."""
    from appedit_viz.materials import check_material

    ds = clustered_standin(n, seed)
    return Case(name, f"clustered Ward stand-in, {n} samples", ds, check_material(ds))


def clustered_standin(n: int, seed: int = 0) -> MaterialDataset:
    """Ward samples in 8 anisotropic clusters joined by curved tubes, in random order.

    A texture whose Voronoi cells are either one of the clusters or a gradient
    along a tube between two of them; the sample order is random, as in
    scanned data, so mat-vecs start out gather-bound. The Ward model comes
    from the plugin registry, as the application gets it.
    """
    from appedit_viz.plugins import brdf_model

    ward = brdf_model("ward").parameters()
    rng = np.random.default_rng(seed)
    lows, highs = np.array([p.low for p in ward]), np.array([p.high for p in ward])
    centres = _ward_point(rng.random((8, 7)))
    positions = np.column_stack([rng.random(n), rng.random(n), np.zeros(n)])
    sites = rng.random((48, 2))
    cell = cKDTree(sites).query(positions[:, :2])[1]
    kind = rng.integers(0, 15, size=len(sites))  # 0..7 cluster, 8..14 tube c -> c+1
    params = np.empty((n, 7))
    for s in range(len(sites)):
        rows = np.flatnonzero(cell == s)
        params[rows] = _cell_params(rng, centres, int(kind[s]), len(rows))
    params = np.clip(params, lows + 1e-3, highs)
    order = rng.permutation(n)
    return MaterialDataset(
        model="ward", param_names=tuple(p.name for p in ward), params=params[order],
        positions=positions[order], extras={"cell": cell[order]},
    )


def _cell_params(rng, centres: np.ndarray, kind: int, m: int) -> np.ndarray:
    if kind < 8:  # an anisotropic gaussian cluster
        spread = rng.normal(size=(7, 7)) * rng.uniform(0.002, 0.03, size=7)
        return centres[kind] + rng.normal(size=(m, 7)) @ spread
    a, b = centres[kind - 8], centres[kind - 7]  # a curved tube between two clusters
    bend = 0.5 * (a + b) + rng.normal(scale=0.1, size=7)
    t = rng.random(m)[:, None]
    curve = (1 - t) ** 2 * a + 2 * t * (1 - t) * bend + t**2 * b
    return curve + rng.normal(scale=0.005, size=(m, 7))


def _ward_point(u: np.ndarray) -> np.ndarray:
    """Unit-cube samples to plausible Ward parameters (alpha log-uniform)."""
    out = np.empty_like(u)
    out[:, :3] = 0.05 + 0.8 * u[:, :3]
    out[:, 3:6] = 0.02 + 0.3 * u[:, 3:6]
    out[:, 6] = np.exp(np.log(0.03) + u[:, 6] * np.log(0.5 / 0.03))
    return out


def make_strokes(dataset: MaterialDataset, count: int = 3, seed: int = 1) -> list[np.ndarray]:
    """``count`` disjoint brush dabs: the samples nearest in space to random centres."""
    n = dataset.n_samples
    size = max(10, n // 1000)
    tree = cKDTree(dataset.positions)
    rng = np.random.default_rng(seed)
    taken = np.zeros(n, dtype=bool)
    strokes = []
    for i in rng.permutation(n):
        if len(strokes) == count:
            break
        dab = tree.query(dataset.positions[i], k=size)[1]
        if not taken[dab].any():
            taken[dab] = True
            strokes.append(np.sort(dab))
    return strokes


def make_constraints(model, strokes: list[np.ndarray], value: float = 0.8) -> list[Constraint]:
    """First constraint scales the first group, the second the next, the third keeps."""
    groups = list(model.groups)
    edits = [{groups[0]: {"scale": value}}, {groups[min(1, len(groups) - 1)]: {"scale": 1.25}}]
    return [Constraint(f"c{c}", s, parse_edit(model, edits[c] if c < len(edits) else {}))
            for c, s in enumerate(strokes)]


def added_stroke(case: Case, strokes: list[np.ndarray], ref: np.ndarray) -> list[np.ndarray]:
    """Strokes after painting a new dab where constraint 0 already reaches furthest."""
    taken = np.zeros(case.dataset.n_samples, dtype=bool)
    for s in strokes:
        taken[s] = True
    score = np.where(taken, -1.0, ref[0])
    size = len(strokes[0])
    dab = cKDTree(case.dataset.positions).query(case.dataset.positions[np.argmax(score)],
                                                k=3 * size)[1]
    dab = dab[~taken[dab]][:size]
    return [np.union1d(strokes[0], dab), *strokes[1:]]
