"""k-nearest-neighbour backends behind one interface.

``exact``: scipy's kd-tree, exact. Queries run in the tree's leaf order, so
consecutive queries touch the same nodes and points: 3-6x faster than
querying in file order (240k x 15-D: 1.8 s instead of 11 s here). Its
pruning still degrades as the intrinsic dimension rises.
``approx``: the same tree with ``(1 + eps)``-approximate pruning
(eps = 0.25; recall 0.998-0.999 on the demos, about 1.5x faster again).
``pynndescent``: approximate nearest-neighbour descent (recall about 0.99),
insensitive to the dimension, but numba compiles it on its first use on a
machine (about a minute, cached afterwards; ``warm_up`` pays it early and
the progress report says so).
``auto``: the exact tree below ``AUTO_EXACT_LIMIT`` samples; above, the
approximate tree, or pynndescent if the estimated intrinsic dimension exceeds
``AUTO_TREE_MAX_DIMENSION`` (the demos measure 4-7; the issue's 15-D
clusters were where the tree collapsed).
"""

from __future__ import annotations

import importlib.util
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from appedit_viz.core.choices import KNN_BACKENDS
from appedit_viz.core.errors import InputError
from appedit_viz.core.progress import Progress, as_progress
from appedit_viz.core.threads import usable_cores

BACKENDS = KNN_BACKENDS
AUTO_EXACT_LIMIT = 60_000
AUTO_TREE_MAX_DIMENSION = 9.0  # intrinsic dimension above which auto uses pynndescent
APPROX_EPS = 0.25
QUERY_BLOCK = 8192  # kd-tree queries per task of the query threads
DESCENT_BUILD_NEIGHBORS = 16  # build a wider graph, keep the nearest k: recall 0.99 -> 0.998


def nearest_neighbors(
    points: np.ndarray,
    k: int,
    backend: str = "auto",
    seed: int = 0,
    progress: Progress | None = None,
    build_neighbors: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` nearest other samples of every sample: (indices, distances), (N, k).

    ``build_neighbors``: list length pynndescent builds before keeping the
    nearest k (default ``DESCENT_BUILD_NEIGHBORS``); the kd-tree ignores it.
    """
    idx, dist, _ = search(points, k, backend, seed, progress, build_neighbors)
    return idx, dist


def search(points, k: int, backend: str = "auto", seed: int = 0,
           progress: Progress | None = None, build_neighbors: int | None = None):
    """``nearest_neighbors`` plus the name of the backend that ``auto`` picked."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown kNN backend '{backend}', choose from {', '.join(BACKENDS)}")
    points = np.ascontiguousarray(points, dtype=np.float32)
    n = len(points)
    if n < 2:
        raise InputError(f"a graph needs at least 2 samples, the data has {n}")
    k = min(k, n - 1)
    prog = as_progress(progress)
    tree = None
    if backend == "auto":
        backend, tree = choose_backend(points, k)
    if backend in ("exact", "approx"):
        prog.report("graph", 0.0, f"{backend} kd-tree neighbour search")
        dist, idx = _tree_query(points, k, tree, APPROX_EPS if backend == "approx" else 0.0,
                                prog)
    else:
        dist, idx = _descent(points, k, seed, prog, build_neighbors)
    return (*_drop_self(idx, dist, k), backend)


def choose_backend(points: np.ndarray, k: int) -> tuple[str, cKDTree | None]:
    """The backend ``auto`` means for these points, and the probe's tree to reuse.

    Deterministic (never timed, so the graph does not depend on the machine's
    load): below ``AUTO_EXACT_LIMIT`` the exact tree; above it the approximate
    tree, unless the data's intrinsic dimension, estimated on a fixed probe,
    is above ``AUTO_TREE_MAX_DIMENSION``, where kd-tree pruning collapses.
    """
    if len(points) < AUTO_EXACT_LIMIT:
        return "exact", None
    tree = cKDTree(points)
    if intrinsic_dimension(points, k, tree) <= AUTO_TREE_MAX_DIMENSION:
        return "approx", tree
    return "pynndescent", None


def intrinsic_dimension(points: np.ndarray, k: int = 10, tree: cKDTree | None = None,
                        probes: int = 2000) -> float:
    """Levina-Bickel maximum-likelihood estimate over evenly spaced probe samples."""
    tree = cKDTree(points) if tree is None else tree
    probe = np.linspace(0, len(points) - 1, min(probes, len(points))).astype(np.int64)
    dist, _ = tree.query(points[probe], k=k + 1, workers=-1)  # exact: same in any thread
    dist = np.maximum(dist[:, 1:].astype(np.float64), 1e-12)
    log_ratio = np.log(dist[:, -1:] / dist[:, :-1]).mean(axis=1)
    return float(1.0 / max(log_ratio.mean(), 1e-12))


def _tree_query(points: np.ndarray, k: int, tree: cKDTree | None, eps: float,
                progress: Progress | None = None):
    """kd-tree query in leaf order (cache-friendly), results in the points' order.

    The queries go to the threads in blocks of ``QUERY_BLOCK``, not in one
    contiguous share per thread as ``workers=-1`` does: the cost per query
    varies along the leaf order (the two halves of the dove took 0.4 s and
    1.25 s), so one thread sat idle. Each query is answered alone, so the
    result is the same in any split.
    """
    tree = cKDTree(points) if tree is None else tree
    order = tree.indices
    queries = points[order]
    starts = range(0, len(queries), QUERY_BLOCK)

    def block(s: int):
        return tree.query(queries[s : s + QUERY_BLOCK], k=k + 1, eps=eps)

    threads = min(usable_cores(), len(starts))
    prog = as_progress(progress)
    out_dist = np.empty((len(points), k + 1))
    out_idx = np.empty((len(points), k + 1), dtype=np.intp)
    finished = 0

    def done(s: int, part) -> None:
        """On the calling thread, while the pool answers the next blocks: the block's
        rows go to their points' places, and the fraction moves per block."""
        nonlocal finished
        rows = order[s : s + QUERY_BLOCK]
        out_dist[rows] = part[0].reshape(-1, k + 1)
        out_idx[rows] = part[1].reshape(-1, k + 1)
        finished += 1
        prog.report("graph", 0.8 * finished / len(starts), "kd-tree neighbour search")

    if threads > 1:
        with ThreadPoolExecutor(threads, thread_name_prefix="knn") as pool:
            for s, part in zip(starts, pool.map(block, starts), strict=True):
                done(s, part)
    else:
        for s in starts:
            done(s, block(s))
    return out_dist, out_idx


def _descent(points: np.ndarray, k: int, seed: int, prog: Progress,
             build_neighbors: int | None = None):
    warm = descent_compiled()
    prog.report(
        "graph", 0.0,
        "approximate neighbour search" if warm else
        "compiling the neighbour search (first use on this machine, about 2 minutes)",
    )
    from pynndescent import NNDescent  # heavy: imports numba

    build = min(max(k + 1, build_neighbors or DESCENT_BUILD_NEIGHBORS), len(points) - 1)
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
    # The common case, every list led by its own sample and free of invalid entries, is a
    # slice; only the other rows (copies at distance 0, missing entries) need the masks.
    if (idx[:, 0] == np.arange(n)).all() and (idx[:, 1 : k + 1] >= 0).all():
        return np.ascontiguousarray(idx[:, 1 : k + 1]), np.ascontiguousarray(dist[:, 1 : k + 1])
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


def warm_up(progress: Progress | None = None) -> bool:
    """Pay numba's one-off compile of pynndescent now (cached per machine).

    Call it at install time or from a worker when the app opens, so the cost
    never lands inside a user's first graph build. Returns whether it had
    to compile.
    """
    compiled = descent_compiled()
    points = np.random.default_rng(0).random((2000, 8)).astype(np.float32)
    _descent(points, 10, 0, as_progress(progress))
    return not compiled
