"""The appearance graph (paper Sec. 5.1 and 5.3).

Every sample is joined to its n nearest neighbours in appearance space (or in
the joint appearance-space-time space of Eq. 5 when alpha > 0); edges are
undirected, so a node has degree >= n. Edge weights are
``z_ij = t(d_ij) / max degree`` with ``t(d) = exp(-d^2 / 2 sigma^2)`` or 1.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from appedit_viz.core.duplicates import copies_hint, copy_counts
from appedit_viz.core.kernels import component_labels
from appedit_viz.core.knn import search
from appedit_viz.core.progress import Progress, as_progress

TRANSFERS = ("gaussian", "constant")


@dataclass(frozen=True)
class GraphSettings:
    """What a graph depends on besides the data; the cache key of a graph."""

    neighbors: int = 10
    alpha: float = 0.0
    transfer: str = "gaussian"
    sigma: float = 1.0
    knn: str = "auto"
    seed: int = 0

    def __post_init__(self) -> None:
        if not 1 <= self.neighbors <= 200:
            raise ValueError(f"neighbors must be in [1, 200], got {self.neighbors}")
        if not 0.0 <= self.alpha <= 1.0:
            raise ValueError(f"alpha must be in [0, 1], got {self.alpha}")
        if self.transfer not in TRANSFERS:
            raise ValueError(f"transfer must be one of {TRANSFERS}, got '{self.transfer}'")
        if not self.sigma > 0:
            raise ValueError(f"sigma must be positive, got {self.sigma}")


@dataclass
class AppearanceGraph:
    """Symmetric weighted kNN graph and its connected components."""

    weights: sp.csr_matrix  # Z, symmetric, zero diagonal, already / max degree
    degree: np.ndarray  # number of neighbours of each node (undirected)
    components: np.ndarray  # component label of each node
    n_components: int
    settings: GraphSettings
    stats: dict = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        return int(self.weights.shape[0])

    def hint(self) -> str:
        """What the user should know about this graph's data, or '' (see ``duplicates``)."""
        st = self.stats
        return copies_hint(self.n_samples, self.n_components, st.get("distinct", self.n_samples),
                           st.get("most_copies", 1), self.settings.neighbors)

    @property
    def nnz_system(self) -> int:
        """Non-zeros of A = diag(w + sum z) - Z: the off-diagonal edges plus N."""
        return int(self.weights.nnz + self.n_samples)

    def laplacian(self) -> sp.csr_matrix:
        """L = diag(sum_j z_ij) - Z; A adds the paint weights to its diagonal."""
        strength = np.asarray(self.weights.sum(axis=1)).ravel()
        lap = (sp.diags(strength) - self.weights).tocsr()
        if not strength.all():  # a node without edges
            with warnings.catch_warnings():  # its diagonal is stored, 0 (solvers write there)
                warnings.simplefilter("ignore", sp.SparseEfficiencyWarning)
                lap.setdiag(strength)
        return lap

    def neighbors_of(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Neighbour indices of sample i and their edge weights."""
        row = self.weights.getrow(i)
        return row.indices.copy(), row.data.copy()


def joint_coordinates(
    features: np.ndarray,
    positions: np.ndarray | None = None,
    times: np.ndarray | None = None,
    alpha: float = 0.0,
) -> np.ndarray:
    """Eq. 5: ``[(1 - alpha) a_i, alpha x_i, alpha t_i]`` with space and time normalised.

    Positions are divided by the bounding-box diagonal (the model's size) and
    times by the sequence's duration, so both span about 1 like the features.
    """
    if alpha == 0.0 or positions is None:
        return np.asarray(features, dtype=np.float32)
    parts = [(1.0 - alpha) * np.asarray(features, dtype=np.float64)]
    pos = np.asarray(positions, dtype=np.float64)
    size = float(np.linalg.norm(pos.max(axis=0) - pos.min(axis=0))) or 1.0
    parts.append(alpha * (pos - pos.min(axis=0)) / size)
    if times is not None:
        t = np.asarray(times, dtype=np.float64)
        duration = float(t.max() - t.min()) or 1.0
        parts.append(alpha * ((t - t.min()) / duration)[:, None])
    return np.hstack(parts).astype(np.float32)


def build_graph(
    features: np.ndarray,
    settings: GraphSettings = GraphSettings(),
    positions: np.ndarray | None = None,
    times: np.ndarray | None = None,
    progress: Progress | None = None,
) -> AppearanceGraph:
    """The appearance graph of Sec. 5.1 (alpha = 0) or 5.3 (alpha > 0)."""
    prog = as_progress(progress)
    t0 = time.perf_counter()
    coords = joint_coordinates(features, positions, times, settings.alpha)
    if len(coords) == 1:  # one appearance (every copy merged into one node): its own
        # list holds itself alone, so the graph has no edges and the solve is the data term
        idx, dist, backend = np.zeros((1, 1), np.int64), np.zeros((1, 1), np.float32), "none"
    else:
        idx, dist, backend = search(coords, settings.neighbors, settings.knn, settings.seed,
                                    prog)
    t_knn = time.perf_counter() - t0
    prog.report("graph", 0.8, "assembling the graph")
    graph = graph_from_neighbors(idx, dist, settings)
    distinct, most = copy_counts(coords)
    graph.stats.update(knn_backend=backend, knn_seconds=t_knn, distinct=distinct,
                       most_copies=most, seconds=time.perf_counter() - t0)
    prog.report("graph", 1.0, "graph ready")
    return graph


def graph_from_neighbors(
    idx: np.ndarray, dist: np.ndarray, settings: GraphSettings
) -> AppearanceGraph:
    """Symmetrise directed kNN lists into the weighted undirected graph."""
    n, k = idx.shape
    keep = idx != np.arange(n)[:, None]
    if keep.all():  # no list names its own sample: the lists are the rows as they are
        cols, d = idx.ravel(), dist.astype(np.float64).ravel()
        row_lengths = np.full(n, k)
    else:
        cols, d = idx[keep], dist[keep].astype(np.float64)
        row_lengths = keep.sum(axis=1)
    if settings.transfer == "gaussian":
        t = np.exp(-(d**2) / (2.0 * settings.sigma**2))
    else:
        t = np.ones_like(d)
    # Guard: a weight of exactly 0 would drop the edge from the sparse pattern.
    t = np.maximum(t, 1e-300)
    # The lists are the rows already: CSR directly, no COO sort (sum_duplicates
    # still sorts each row and merges repeated neighbours, as COO did).
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(row_lengths, out=indptr[1:])
    directed = sp.csr_matrix((t, cols, indptr), shape=(n, n))
    directed.sum_duplicates()
    union = directed.maximum(directed.T).tocsr()
    union.eliminate_zeros()
    degree = np.diff(union.indptr)
    max_degree = int(degree.max()) if n else 1
    union.data /= max(max_degree, 1)
    n_comp, labels = components_of(union)
    stats = graph_health(idx, dist, degree, labels, n_comp)
    stats["max_degree"] = max_degree
    return AppearanceGraph(
        weights=union, degree=degree, components=labels, n_components=int(n_comp),
        settings=settings, stats=stats,
    )


def components_of(symmetric: sp.csr_matrix) -> tuple[int, np.ndarray]:
    """Connected components of a graph with a symmetric pattern, labelled in order of
    each component's first node (as scipy labels undirected components).

    A compiled breadth-first walk that releases the GIL (``kernels.component_labels``):
    scipy's holds it throughout, which stalls the GUI thread behind a rebuild.
    """
    return component_labels(symmetric)


def graph_health(idx, dist, degree, labels, n_comp) -> dict:
    """Numbers that expose a broken neighbour search: hubs, far tails, islands."""
    n = len(idx)
    in_degree = np.bincount(idx.ravel(), minlength=n)
    far = dist[:, -1].astype(np.float64)
    sizes = np.bincount(labels, minlength=n_comp)
    return {
        "samples": int(n),
        "degree_min": int(degree.min()),
        "degree_mean": float(degree.mean()),
        "degree_max": int(degree.max()),
        "in_degree_max": int(in_degree.max()),
        "kth_distance_median": float(np.median(far)),
        "kth_distance_p999": float(np.quantile(far, 0.999)),
        "components": int(n_comp),
        "smallest_component": int(sizes.min()),
        "largest_component": int(sizes.max()),
    }
