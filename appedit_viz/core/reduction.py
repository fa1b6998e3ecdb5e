"""Appearance reduction: the graph is built over appearances, not samples.

Texture sets hold millions of texels but far fewer appearances (8-bit maps:
a 1K metal set has 659 distinct parameter rows among 1,048,576 texels), and
k nearest neighbours among many copies of one appearance find only each
other. So samples are grouped into *nodes* before the graph is built:

1. exact de-duplication of the parameter rows (a 64-bit row hash, verified
   against the rows, so a collision can never merge two different rows);
2. features (Eq. 1, 2) of the distinct rows only;
3. clustering of the features on a grid of side ``tolerance`` (feature units,
   where the data's diameter is 1): rows whose coordinates fall in one cell
   merge, so members of a node differ by less than ``tolerance`` per
   coordinate. By default the tolerance is capped at a fifth of the rows'
   spacing (``merge_limit``), so a dense continuum of appearances keeps its
   neighbourhoods. ``tolerance = 0`` merges only identical feature vectors;
4. with alpha > 0 (Eq. 5) the nodes are also split by cells of the joint
   space's position and time part, of the same side in joint units, so a
   local edit stays local.

A node carries its member count; the graph, the system and the solve run on
the nodes and the influences are scattered back (splat / solve / slice).
The reduced system is the paper's energy restricted to one value per node,
with counts in both terms (derivation in docs/algorithm.md): the data weight
of a node is its number of painted members, the right-hand side of a
constraint its number of members painted by it, and an edge between nodes
a, b weighs ``t(d_ab) / max degree * min(n_a, n_b)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from appedit_viz.core.choices import DEFAULT_TOLERANCE
from appedit_viz.core.duplicates import _row_hashes
from appedit_viz.core.errors import InputError
from appedit_viz.core.graph import AppearanceGraph
from appedit_viz.core.system import KeptSystem, check_disjoint_painted

MAX_TOLERANCE = 0.05  # well below the graph's k-th neighbour distances (0.007-0.06)


@dataclass(frozen=True)
class ReductionSettings:
    """How samples merge into nodes; ``enabled=False`` is the plain per-sample pipeline.

    ``spacing_cap``: the tolerance is at most ``SPACING_FRACTION`` of the rows'
    spacing (``merge_limit``); the default, and off when a user sets a tolerance.
    """

    tolerance: float = DEFAULT_TOLERANCE
    enabled: bool = True
    spacing_cap: bool = True

    def __post_init__(self) -> None:
        tol = self.tolerance
        if not (isinstance(tol, int | float) and 0.0 <= tol <= MAX_TOLERANCE):
            raise ValueError(f"tolerance must be in [0, {MAX_TOLERANCE}], got {tol}")


@dataclass
class DistinctRows:
    """The distinct parameter rows of a dataset: ``params[first]`` holds them."""

    first: np.ndarray  # (R,) sample index of each row's first occurrence, ascending
    row_of: np.ndarray  # (N,) index into ``first`` of every sample
    counts: np.ndarray  # (R,) samples per row

    @property
    def n_rows(self) -> int:
        return len(self.first)


def distinct_rows(params: np.ndarray) -> DistinctRows:
    """Exact de-duplication of the rows of ``params``, in order of first occurrence.

    Rows are grouped by a 64-bit hash, then every row is compared with its
    group's first row; the rows of a group that differ from its first (a hash
    collision) are grouped again among themselves, exactly. Wide rows are first
    screened by a hash of their leading ``SCREEN_WORDS`` columns: a row alone
    there equals no other row (equal rows agree in every column), so only the
    rows that share a screen hash are hashed and compared in full, and data
    without copies (a measured continuum) costs a fraction of one full pass.
    """
    params = np.ascontiguousarray(params)
    if params.ndim == 1:
        params = params[:, None]
    if params.dtype.itemsize == 8 and params.shape[1] > 2 * SCREEN_WORDS:
        return _screened_rows(params)
    return _full_rows(params)


SCREEN_WORDS = 8  # leading columns hashed first by ``distinct_rows`` on wide rows


def _full_rows(params: np.ndarray) -> DistinctRows:
    first, group = _group(row_hashes(params), exact=False)
    bad = _differing(params, first, group)
    if bad.size:
        first, group = _regroup(params, first, group, bad)
    return _first_occurrence_order(first, group)


def _screened_rows(params: np.ndarray) -> DistinctRows:
    """``distinct_rows`` of rows wider than twice ``SCREEN_WORDS`` (see there)."""
    n = len(params)
    _, group = _group(row_hashes(params, SCREEN_WORDS), exact=False)
    shared = np.flatnonzero(np.bincount(group)[group] > 1)
    if shared.size == 0:  # every row is alone: all distinct, in their order
        every = np.arange(n, dtype=np.int64)
        return DistinctRows(first=every, row_of=every.copy(), counts=np.ones(n, np.int64))
    among = _full_rows(params[shared])
    # each sample's group named by its first member: itself, or the first of its copies
    leader = np.arange(n, dtype=np.int64)
    leader[shared] = shared[among.first[among.row_of]]
    first = np.flatnonzero(leader == np.arange(n))
    rank = np.empty(n, dtype=np.int64)
    rank[first] = np.arange(len(first))
    row_of = rank[leader]
    return DistinctRows(first=first, row_of=row_of,
                        counts=np.bincount(row_of, minlength=len(first)).astype(np.int64))


def _differing(params: np.ndarray, first: np.ndarray, group: np.ndarray) -> np.ndarray:
    """Samples whose row differs from their group's first row, ascending.

    The comparison of a block of rows goes into a bool buffer padded to whole
    8-byte words, so "any column differs" is one test per word, not a reduction
    over each short row.
    """
    n, p = params.shape
    words = -(-p // 8)
    buf = np.zeros((HASH_CHUNK, 8 * words), dtype=bool)
    out = []
    for s in range(0, n, HASH_CHUNK):
        c = slice(s, s + HASH_CHUNK)
        m = len(params[c])
        np.not_equal(params[c], params[first[group[c]]], out=buf[:m, :p])
        flags = buf[:m].view(np.uint64)
        differs = flags[:, 0] != 0
        for k in range(1, words):
            differs |= flags[:, k] != 0
        out.append(s + np.flatnonzero(differs))
    return np.concatenate(out) if out else np.zeros(0, dtype=np.int64)


def _regroup(params, first, group, bad):
    """New groups for ``bad`` samples: equal rows have equal hashes, so a row equal to
    a bad sample is in its group and differs from that group's first row too."""
    _, sub_first, sub_group = np.unique(params[bad], axis=0, return_index=True,
                                        return_inverse=True)
    group = group.copy()
    group[bad] = len(first) + sub_group.ravel()
    first = np.concatenate([first, bad[sub_first]])
    used = np.zeros(len(first), dtype=bool)
    used[group] = True  # a group left with no member (all of it differed) goes
    renumber = np.cumsum(used) - 1
    return first[used], renumber[group]


def _group(keys: np.ndarray, exact: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(first index of each distinct key, group of every key).

    One sort of uint64 words holding the key's high bits above the sample
    index (a plain sort is several times faster than an argsort): exact when
    the keys fit above the index; otherwise hashes (``exact=False``) keep
    their high bits, the caller resolves collisions, and exact keys take
    one argsort.
    """
    n = len(keys)
    bits = max(1, int(n - 1).bit_length())
    if n == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    packed = None
    if not exact:
        packed = np.asarray(keys, dtype=np.uint64) >> np.uint64(bits)
    elif keys.dtype.kind in "iu" and keys.min() >= 0 and int(keys.max()) < 2 ** (64 - bits):
        packed = keys.astype(np.uint64)
    if packed is None or bits > 40:
        return _group_argsort(keys)
    packed <<= np.uint64(bits)
    packed |= np.arange(n, dtype=np.uint64)
    packed.sort()
    order = (packed & np.uint64((1 << bits) - 1)).astype(np.int64)
    packed >>= np.uint64(bits)
    return _groups_of_sorted(packed, order)


def _group_argsort(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    order = np.argsort(keys, kind="stable")
    return _groups_of_sorted(keys[order], order)


def _groups_of_sorted(ordered: np.ndarray, order: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Groups of keys ``ordered`` (sorted, ties in ascending index ``order``)."""
    n = len(order)
    new = np.empty(n, dtype=bool)
    new[:1] = True
    np.not_equal(ordered[1:], ordered[:-1], out=new[1:])
    starts = np.flatnonzero(new)
    group = np.empty(n, dtype=np.int64)
    group[order] = np.cumsum(new, dtype=np.int64) - 1
    return order[starts], group


HASH_CHUNK = 1 << 14  # rows verified at a time (a block that stays in cache)
HASH_MULTIPLIER = np.uint64(0x9E3779B97F4A7C15)  # odd: multiplication is a bijection mod 2^64


def row_hashes(rows: np.ndarray, columns: int | None = None) -> np.ndarray:
    """A 64-bit hash of each row's bytes, one column of 8-byte words at a time
    (xor, multiply, xor-shift: elementwise passes, no (N, words) temporary), over
    blocks of rows small enough that the passes read from cache. ``columns``: of
    the leading columns only (8-byte rows; others hash in full)."""
    rows = np.ascontiguousarray(rows)
    if rows.dtype.itemsize != 8 or rows.ndim != 2:
        return _row_hashes(rows)
    words = rows.view(np.uint64)
    h = np.full(len(rows), 0x243F6A8885A308D3, dtype=np.uint64)
    step = max(1, HASH_BLOCK_BYTES // max(rows.strides[0], 1))
    shift = np.uint64(29)
    with np.errstate(over="ignore"):
        for start in range(0, len(rows), step):
            block, out = words[start:start + step], h[start:start + step]
            for j in range(min(words.shape[1], columns or words.shape[1])):
                out ^= block[:, j]
                out *= HASH_MULTIPLIER
                out ^= out >> shift
    return h


HASH_BLOCK_BYTES = 1 << 19


def _first_occurrence_order(first: np.ndarray, inverse: np.ndarray) -> DistinctRows:
    """Renumber groups by their first member, so data without copies keeps its order.

    The firsts are distinct sample indices: with many groups they are ranked by a
    pass over a mark per sample (no sort); with few, by sorting them."""
    first = np.asarray(first, dtype=np.int64)
    n = len(inverse)
    if 16 * len(first) >= n:
        marked = np.zeros(n, dtype=bool)
        marked[first] = True
        rank = (np.cumsum(marked, dtype=np.int64) - 1)[first]
        ordered = np.flatnonzero(marked)
    else:
        order = np.argsort(first, kind="stable")
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        ordered = first[order]
    row_of = rank[inverse].astype(np.int64)
    counts = np.bincount(row_of, minlength=len(ordered)).astype(np.int64)
    return DistinctRows(ordered, row_of, counts)


@dataclass
class Reduction:
    """Samples grouped into nodes; what the graph and the solve see."""

    node_of: np.ndarray  # (N,) node of every sample
    counts: np.ndarray  # (M,) float64, members per node
    vectors: np.ndarray  # (M, D) float32, count-weighted mean features of the members
    positions: np.ndarray | None  # (M, 3) mean member positions (alpha > 0), else None
    times: np.ndarray | None  # (M,) mean member times (alpha > 0, time-varying), else None
    rows: DistinctRows
    tolerance: float  # used: the requested one, capped by ``merge_limit``
    alpha: float
    requested_tolerance: float | None = None  # the setting (None: as ``tolerance``)

    @property
    def n_samples(self) -> int:
        return len(self.node_of)

    @property
    def n_nodes(self) -> int:
        return len(self.counts)

    @property
    def ratio(self) -> float:
        """Nodes per sample (1 = no reduction)."""
        return self.n_nodes / max(self.n_samples, 1)

    def stats(self) -> dict:
        return {"samples": self.n_samples, "distinct_appearances": self.rows.n_rows,
                "nodes": self.n_nodes, "reduction_ratio": self.ratio,
                "tolerance": self.tolerance,
                "requested_tolerance": (self.tolerance if self.requested_tolerance is None
                                        else self.requested_tolerance),
                "largest_node": int(self.counts.max())}

    @cached_property
    def members(self) -> sp.csr_matrix:
        """(M, N) membership matrix P^T (1 where a sample belongs to a node)."""
        n = self.n_samples
        return sp.csr_matrix((np.ones(n), (self.node_of, np.arange(n))),
                             shape=(self.n_nodes, n))

    def scatter(self, values: np.ndarray) -> np.ndarray:
        """(C, M) node values -> (C, N) sample values (every member gets its node's)."""
        return np.take(np.asarray(values), self.node_of, axis=1)

    def node_counts(self, samples: np.ndarray) -> np.ndarray:
        """(M,) number of the given samples in each node."""
        return np.bincount(self.node_of[samples], minlength=self.n_nodes).astype(np.float64)

    def weight_graph(self, graph: AppearanceGraph) -> AppearanceGraph:
        """Multiply each edge (a, b) by min(n_a, n_b): the member pairs it stands for."""
        heavy = np.flatnonzero(self.counts > 1)  # min(n_a, n_b) > 1 needs both heavy
        if heavy.size == 0:  # every node one sample: the weights as they are
            w = graph.weights
        else:  # only the heavy rows' entries
            w = graph.weights.tocsr(copy=True)
            lengths = w.indptr[heavy + 1] - w.indptr[heavy]
            first = np.repeat(w.indptr[heavy] - np.cumsum(lengths) + lengths, lengths)
            entries = first + np.arange(int(lengths.sum()))
            rows = np.repeat(heavy, lengths)
            w.data[entries] *= np.minimum(self.counts[rows], self.counts[w.indices[entries]])
        stats = {**graph.stats, **self.stats()}
        return AppearanceGraph(weights=w, degree=graph.degree, components=graph.components,
                               n_components=graph.n_components, settings=graph.settings,
                               stats=stats)


def reduce_samples(
    rows: DistinctRows, row_vectors: np.ndarray, tolerance: float,
    positions: np.ndarray | None = None, times: np.ndarray | None = None, alpha: float = 0.0,
    spacing_cap: bool = True,
) -> Reduction:
    """Nodes from distinct rows and their features (see the module docstring)."""
    vectors = np.asarray(row_vectors, dtype=np.float32)
    requested = float(tolerance)
    cluster = _grid_clusters(vectors, tolerance)
    if spacing_cap and tolerance > 0 and cluster.n_clusters < rows.n_rows:  # it merged
        tolerance = min(tolerance, merge_limit(vectors, _grid_clusters(vectors, 0.0)))
        if tolerance < requested:
            cluster = _grid_clusters(vectors, tolerance)
    local = alpha > 0.0 and positions is not None
    if local:
        cells = _joint_cells(positions, times, alpha, max(tolerance, LOCAL_CELL_MIN))
        key = cluster.labels[rows.row_of] * np.int64(cells.max() + 1) + cells
        node_of = _first_occurrence_order(*_group(key)).row_of
    else:
        node_of = cluster.labels[rows.row_of]
    m = int(node_of.max()) + 1
    counts = np.bincount(node_of, minlength=m).astype(np.float64)
    if local:  # nodes split rows: average over samples
        node_vectors = _node_means(node_of, rows.row_of, vectors, counts)
    else:  # nodes are unions of rows: average over rows, weighted by their counts
        node_vectors = _node_means(cluster.labels, None, vectors, counts,
                                   rows.counts.astype(np.float64))
    node_pos = node_times = None
    if local:
        node_pos = np.stack([np.bincount(node_of, positions[:, d], m) for d in range(3)],
                            axis=1) / counts[:, None]
        if times is not None:
            node_times = np.bincount(node_of, times, m) / counts
    return Reduction(node_of=node_of, counts=counts, vectors=node_vectors, positions=node_pos,
                     times=node_times, rows=rows, tolerance=float(tolerance), alpha=alpha,
                     requested_tolerance=requested)


LOCAL_CELL_MIN = 0.002  # joint-space side of a position/time cell when tolerance is 0
SPACING_FRACTION = 0.2  # a merging cell's side is at most this fraction of the row spacing
SPACING_NEIGHBOR = 10  # the row spacing: median distance to this many-th nearest other row
SPACING_PROBES = 2000  # rows (evenly spaced, fixed) the median is taken over


def merge_limit(vectors: np.ndarray, exact: _Clusters) -> float:
    """The largest merging tolerance for these rows' features: ``SPACING_FRACTION`` of
    the median distance from a fixed probe of distinct feature vectors to their
    ``SPACING_NEIGHBOR``-th nearest other one (``exact``: the rows grouped by identical
    vectors). Merging then stays well below what the graph resolves on data whose
    appearances lie densely (a measured material's continuum), where cells as wide as
    the neighbour distances would replace the per-sample graph's neighbourhoods."""
    distinct = vectors[exact.first]
    k = min(SPACING_NEIGHBOR, len(distinct) - 1)
    if k < 1:
        return np.inf
    probe = np.linspace(0, len(distinct) - 1, min(SPACING_PROBES, len(distinct)))
    tree = cKDTree(distinct, balanced_tree=False, compact_nodes=False)  # exact, quicker built
    dist, _ = tree.query(distinct[probe.astype(np.int64)], k=k + 1, workers=-1)
    return SPACING_FRACTION * float(np.median(dist[:, k]))


@dataclass
class _Clusters:
    labels: np.ndarray  # (R,) cluster of each distinct row, in first-occurrence order
    first: np.ndarray  # (K,) a row of each cluster (its first)

    @property
    def n_clusters(self) -> int:
        return len(self.first)


def _grid_clusters(vectors: np.ndarray, tolerance: float) -> _Clusters:
    """Rows in one grid cell of side ``tolerance`` share a label; 0: identical rows only."""
    if tolerance > 0:
        keys = np.floor(vectors.astype(np.float64) / tolerance).astype(np.int64)
    else:
        keys = np.ascontiguousarray(vectors)
    groups = distinct_rows(keys)
    return _Clusters(groups.row_of, groups.first)


def _joint_cells(positions, times, alpha: float, side: float) -> np.ndarray:
    """One int64 cell index per sample for the space-time part of Eq. 5's coordinates."""
    pos = np.asarray(positions, dtype=np.float64)
    size = float(np.linalg.norm(pos.max(axis=0) - pos.min(axis=0))) or 1.0
    parts = [alpha * (pos - pos.min(axis=0)) / size]
    if times is not None:
        t = np.asarray(times, dtype=np.float64)
        parts.append(alpha * ((t - t.min()) / (float(t.max() - t.min()) or 1.0))[:, None])
    grid = np.floor(np.hstack(parts) / side).astype(np.int64)
    span = grid.max(axis=0) + 1
    cell = np.zeros(len(grid), dtype=np.int64)
    for d in range(grid.shape[1]):
        cell = cell * span[d] + grid[:, d]
    return cell


def _node_means(node_of, row_of, row_vectors, counts, weights=None) -> np.ndarray:
    """Mean feature vector of each node's members: ``node_of[k]`` is the node of item
    k, ``row_of[k]`` its distinct row (None: item k is row k), ``weights[k]`` how many
    samples it stands for. A node of one unweighted row is that row's vector."""
    m = len(counts)
    if row_of is None and m == len(node_of) and np.array_equal(node_of, np.arange(m)) and (
            weights is None or np.array_equal(weights, counts)):
        return np.asarray(row_vectors, dtype=np.float32)  # every node is one row
    # A node of one item is that item's vector (its weight is the node's count, and
    # v * w / w is v exactly), so only the items of shared nodes are summed.
    row_vectors = np.asarray(row_vectors, dtype=np.float32)
    alone = np.bincount(node_of, minlength=m)[node_of] == 1
    out = np.empty((m, row_vectors.shape[1]), dtype=np.float32)
    single = np.flatnonzero(alone)
    out[node_of[single]] = row_vectors[single if row_of is None else row_of[single]]
    shared = np.flatnonzero(~alone)
    if shared.size == 0:
        return out
    nodes = node_of[shared]
    # Feature columns contiguous: bincount then reads each in order, not at a stride.
    columns = np.array(row_vectors.T, dtype=np.float64, order="C")
    columns = np.take(columns, shared if row_of is None else row_of[shared], axis=1)
    sums = np.empty((m, len(columns)), dtype=np.float64)
    for d in range(len(columns)):
        values = columns[d] if weights is None else columns[d] * weights[shared]
        sums[:, d] = np.bincount(nodes, values, m)
    merged = np.unique(nodes)
    out[merged] = (sums[merged] / counts[merged, None]).astype(np.float32)
    return out


# -- memory ---------------------------------------------------------------------
BYTES_PER_SAMPLE_FIXED = 64  # row hash, sort keys, row and node maps, positions (float64)


def required_bytes(n_samples: int, n_params: int, n_constraints: int = 1) -> int:
    """Peak bytes of a reduced propagate beyond the loaded dataset, per sample count.

    The per-sample arrays: hash and sort work (24 B), row and node indices (16 B),
    the edited parameters (8 P B), the influences (8 C B) and the sample-level
    scatter of one column (8 B); the node graph is small next to them.
    """
    per = BYTES_PER_SAMPLE_FIXED + 8 * n_params + 8 * max(n_constraints, 1)
    return int(n_samples) * per


def available_bytes() -> int | None:
    """MemAvailable of this machine (Linux), or None where unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def check_memory(n_samples: int, n_params: int, n_constraints: int = 1,
                 available: int | None = None) -> None:
    """InputError, before any work, if the run cannot fit in the available memory."""
    need = required_bytes(n_samples, n_params, n_constraints)
    have = available_bytes() if available is None else available
    if have is not None and need > have:
        raise InputError(f"{n_samples} samples need about {need / 2**30:.1f} GB of memory "
                         f"beyond the loaded data, {have / 2**30:.1f} GB are available")


# -- the reduced system -----------------------------------------------------------
@dataclass
class ReducedSystem(KeptSystem):
    """(L + diag(W)) U_c = B_c on the nodes of the painted components.

    ``paint[a]`` = painted members of node a (W), ``node_rhs[a, c]`` = members
    painted by constraint c (B). A node holding members of two constraints, or
    painted and unpainted members, gets one value: the minimiser of the energy
    restricted to one value per node, so the influences of all constraints
    still sum to 1 where every component is painted.
    """

    laplacian: sp.csr_matrix  # (M, M) L of the node graph (count-weighted edges)
    paint: np.ndarray  # (M,) W
    node_rhs: np.ndarray  # (M, C) B
    constraint_samples: tuple[np.ndarray, ...]  # sample indices of each constraint
    kept: np.ndarray  # node indices in the system, ascending
    n_samples: int  # nodes (the system's "samples")
    unconstrained_components: np.ndarray
    unconstrained_samples: int  # samples (not nodes) in components without paint

    @property
    def painted(self) -> np.ndarray:
        return self.paint > 0

    @cached_property
    def rhs(self) -> np.ndarray:
        return np.ascontiguousarray(self.node_rhs[self.kept])

    @cached_property
    def matrix(self) -> sp.csr_matrix:
        return self.kept_matrix(self.paint)


def build_reduced_system(graph: AppearanceGraph, reduction: Reduction,
                         constraint_samples, laplacian: sp.csr_matrix) -> ReducedSystem:
    """The node system for these constraints (sample indices, checked and disjoint)."""
    if not constraint_samples:
        raise ValueError("at least one constraint is needed")
    samples = tuple(np.asarray(s, dtype=np.int64) for s in constraint_samples)
    check_disjoint_painted(samples, reduction.n_samples)
    m, n_c = reduction.n_nodes, len(samples)
    # one bincount over (node, constraint) cells fills the (M, C) block in its own order
    cells = np.concatenate([reduction.node_of[s].astype(np.int64) * n_c + c
                            for c, s in enumerate(samples)])
    node_rhs = np.bincount(cells, np.ones(len(cells)), minlength=m * n_c).reshape(m, n_c)
    paint = np.bincount(cells // n_c, minlength=m).astype(np.float64)  # not a row sum
    touched = np.bincount(graph.components[paint > 0], minlength=graph.n_components) > 0
    unconstrained = np.flatnonzero(~touched)
    if len(unconstrained):
        kept_mask = ~np.isin(graph.components, unconstrained)
        kept = np.flatnonzero(kept_mask)
        left = int(reduction.counts[~kept_mask].sum())
    else:
        kept, left = np.arange(m), 0
    return ReducedSystem(laplacian=laplacian, paint=paint, node_rhs=node_rhs,
                         constraint_samples=samples, kept=kept, n_samples=m,
                         unconstrained_components=unconstrained, unconstrained_samples=left)


# -- the graph as views see it ---------------------------------------------------------
class SampleGraph:
    """The node graph seen per sample, for views that index samples.

    Components and degrees are each sample's node's; a sample's neighbours are
    the first members of its node's neighbour nodes (with the node edge
    weights); ``nodes`` and ``reduction`` give the graph the solve runs on.
    """

    def __init__(self, nodes: AppearanceGraph, reduction: Reduction):
        self.nodes = nodes
        self.reduction = reduction
        self.settings = nodes.settings
        self.stats = nodes.stats
        self.n_components = nodes.n_components

    @property
    def n_samples(self) -> int:
        return self.reduction.n_samples

    @property
    def node_of(self) -> np.ndarray:
        return self.reduction.node_of

    @cached_property
    def components(self) -> np.ndarray:
        return self.nodes.components[self.node_of]

    @cached_property
    def degree(self) -> np.ndarray:
        return self.nodes.degree[self.node_of]

    @cached_property
    def first_member(self) -> np.ndarray:
        """(M,) the first sample of every node."""
        _, first = np.unique(self.node_of, return_index=True)
        return first.astype(np.int64)

    @property
    def nnz_system(self) -> int:
        return self.nodes.nnz_system

    @property
    def weights(self) -> sp.csr_matrix:
        """The node graph's weights (M, M): per-sample weights are never formed."""
        return self.nodes.weights

    def hint(self) -> str:
        return self.nodes.hint()

    def laplacian(self) -> sp.csr_matrix:
        return self.nodes.laplacian()

    def neighbors_of(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        idx, w = self.nodes.neighbors_of(int(self.node_of[i]))
        return self.first_member[idx], w
