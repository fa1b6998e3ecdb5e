"""k-nearest-neighbour backends behind one interface.

``exact``: scipy's kd-tree, exact, fast at low dimension and small N, but its
pruning degrades as the intrinsic dimension rises (11 s at 240k x 15-D here).
``pynndescent``: approximate nearest-neighbour descent, about 5x faster at
240k (recall about 0.99), but numba compiles it on its first use on a
machine (about 2 minutes, cached afterwards); the progress report says so.
``auto`` picks the exact tree below ``AUTO_EXACT_LIMIT`` samples.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from appedit_viz.core.progress import Progress, as_progress

BACKENDS = ("auto", "exact", "pynndescent")
AUTO_EXACT_LIMIT = 60_000
DESCENT_BUILD_NEIGHBORS = 16  # build a wider graph, keep the nearest k: recall 0.99 -> 0.998


def nearest_neighbors(
    points: np.ndarray,
    k: int,
    backend: str = "auto",
    seed: int = 0,
    progress: Progress | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` nearest other samples of every sample: (indices, distances), (N, k)."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown kNN backend '{backend}', choose from {', '.join(BACKENDS)}")
    points = np.ascontiguousarray(points, dtype=np.float32)
    n = len(points)
    if n < 2:
        raise ValueError("a graph needs at least 2 samples")
    k = min(k, n - 1)
    if backend == "auto":
        backend = "exact" if n < AUTO_EXACT_LIMIT else "pynndescent"
    prog = as_progress(progress)
    if backend == "exact":
        prog.report("graph", 0.0, "exact kd-tree neighbour search")
        tree = cKDTree(points)
        dist, idx = tree.query(points, k=k + 1, workers=-1)
    else:
        dist, idx = _descent(points, k, seed, prog)
    return _drop_self(idx, dist, k)


def _descent(points: np.ndarray, k: int, seed: int, prog: Progress):
    warm = descent_compiled()
    prog.report(
        "graph", 0.0,
        "approximate neighbour search" if warm else
        "compiling the neighbour search (first use on this machine, about 2 minutes)",
    )
    from pynndescent import NNDescent  # heavy: imports numba

    build = min(max(k + 1, DESCENT_BUILD_NEIGHBORS), len(points) - 1)
    index = NNDescent(
        points, n_neighbors=build, random_state=seed, low_memory=True, compressed=False,
        n_jobs=-1, verbose=False,
    )
    idx, dist = index.neighbor_graph
    order = np.argsort(dist, axis=1, kind="stable")[:, : k + 1]
    return np.take_along_axis(dist, order, 1), np.take_along_axis(idx, order, 1)


def descent_compiled() -> bool:
    """Whether numba has cached pynndescent's compiled code on this machine."""
    spec = importlib.util.find_spec("pynndescent")
    if spec is None or not spec.submodule_search_locations:
        return False
    cache = Path(next(iter(spec.submodule_search_locations))) / "__pycache__"
    return any(cache.glob("*.nbi"))


def _drop_self(idx: np.ndarray, dist: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Remove each sample from its own list (it need not come first with duplicates)."""
    idx = np.asarray(idx, dtype=np.int64)
    dist = np.asarray(dist, dtype=np.float32)
    n = len(idx)
    is_self = idx == np.arange(n)[:, None]
    is_self |= idx < 0  # pynndescent marks missing neighbours with -1
    # Where self is absent, drop the farthest entry instead.
    no_self = ~is_self.any(axis=1)
    is_self[no_self, -1] = True
    first_self = np.argmax(is_self, axis=1)
    keep = np.ones_like(is_self)
    keep[np.arange(n), first_self] = False
    out_idx = idx[keep].reshape(n, -1)[:, :k]
    out_dist = dist[keep].reshape(n, -1)[:, :k]
    # Any remaining invalid entry (fewer than k found) points to self with
    # distance 0, which adds no edge.
    bad = out_idx < 0
    if bad.any():
        out_idx[bad] = np.nonzero(bad)[0]
        out_dist[bad] = 0.0
    return out_idx, out_dist


def recall(approx: np.ndarray, exact: np.ndarray) -> float:
    """Fraction of the exact neighbours that the approximate lists contain."""
    hits = sum(len(np.intersect1d(a, e)) for a, e in zip(approx, exact, strict=True))
    return hits / exact.size
