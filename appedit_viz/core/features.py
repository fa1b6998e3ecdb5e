"""Appearance features (paper Sec. 4, Eq. 1 and 2).

Each sample's feature vector holds, per RGB channel and for S random
direction pairs, either

* ``rho * sqrt(cos(theta_i))`` (``transform="linear"``, the default): the
  vector whose squared Euclidean distance is exactly the Monte Carlo
  estimate of the paper's distance, sum_s (rho_i - rho_j)^2 cos(theta_i)
  (Sec. 4), so the graph is built on the distance the paper defines, or
* ``sqrt(rho * cos(theta_i))`` (``transform="sqrt"``): a variance-stabilising
  alternative that compresses highlights and spreads dark colours.

PCA keeps the leading components; the result is scaled so the largest
pairwise distance in the dataset is about 1.

Memory stays O(N x dims): the (N, 3S) matrix is never held; it is produced
in chunks for the covariance, and the raw blocks of the covariance rows (at
most ``KEEP_CHUNKS`` chunks) are kept to be projected once the basis is
known. Above ``PCA_SAMPLES`` samples the covariance comes from a fixed random
subset of that size (its leading directions are then accurate to a fraction
of a percent), and only the other rows are evaluated in the projection pass:
every sample's BRDFs are evaluated once. Covariance rows too many to keep are
evaluated again when projecting.

The chunks are evaluated by ``WORKERS`` threads (numpy and the compiled
kernels release the GIL, so two chunks really run at once), each of which also
reduces its chunk (column sums and Gram matrix, or its projection), while the
calling thread adds the results in chunk order: the result is bit-identical
to a serial run, progress and cancellation stay on the calling thread, and at
most ``WORKERS`` raw chunks exist at a time. ``BRDFModel.evaluate`` (and
``feature_rows``) must therefore be safe to call from several threads at once
(pure functions of their arguments, as the built-in models are).

Models with a compiled ``feature_rows`` (curves, Ward) fill the raw chunks
through it (``compiled=True``, the default of ``compute_features``); it equals
the numpy ``evaluate`` path within rounding (bit for bit on the curve model),
which ``raw_features`` keeps as its default and the benchmark's baseline runs.
"""

from __future__ import annotations

import contextlib
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from appedit_viz.core.brdf import BRDFModel
from appedit_viz.core.choices import DEFAULT_TRANSFORM, TRANSFORMS
from appedit_viz.core.progress import Progress, as_progress
from appedit_viz.core.threads import one_blas_thread

DEFAULT_DIRECTIONS = 100
DEFAULT_COMPONENTS = 15
DEFAULT_SEED = 20070805  # fixed so features (and graphs) are reproducible
CHUNK_VALUES = 4_000_000  # floats per chunk of the raw feature matrix (~32 MB)
PCA_SAMPLES = 50_000  # covariance from at most this many samples
KEEP_CHUNKS = 4  # covariance rows' raw blocks kept for projecting: at most 4 chunks (128 MB)
WORKERS = 2  # threads evaluating chunks; 1 evaluates in the calling thread
EVAL_VALUES = 100_000  # samples x directions per model.evaluate call (cache-sized)


def sample_direction_pairs(n: int = DEFAULT_DIRECTIONS, seed: int = DEFAULT_SEED):
    """``n`` (wi, wo) pairs, each uniform by solid angle over the upper hemisphere."""
    rng = np.random.default_rng(seed)

    def hemisphere(m: int) -> np.ndarray:
        cos_t = rng.random(m)
        sin_t = np.sqrt(1.0 - cos_t**2)
        phi = 2.0 * np.pi * rng.random(m)
        return np.stack([sin_t * np.cos(phi), sin_t * np.sin(phi), cos_t], axis=1)

    return hemisphere(n), hemisphere(n)




def raw_features(
    model: BRDFModel, params: np.ndarray, wi: np.ndarray, wo: np.ndarray,
    transform: str = DEFAULT_TRANSFORM, out: np.ndarray | None = None,
    compiled: bool = False,
):
    """The unreduced feature matrix (N, 3S) for a chunk of samples (Eq. 1).

    The model is called on ``EVAL_VALUES // S`` samples at a time so that its
    (n, S, 3) temporaries stay in the CPU cache, and each row is the same
    whatever the grouping.
    ``out``, an (N, 3S) float64 array, receives the result if given.
    ``compiled``: use the model's ``feature_rows`` where it has one (equal to this
    numpy path within rounding); the default is the plain path the baseline runs.
    """
    if transform not in TRANSFORMS:
        raise ValueError(f"unknown feature transform '{transform}', choose from {TRANSFORMS}")
    if compiled and len(params) and has_compiled_rows(model):
        block = np.empty((len(params), 3 * len(wi))) if out is None else out
        if model.feature_rows(params, wi, wo, transform == "sqrt", block):
            return block
    step = max(1, EVAL_VALUES // max(len(wi), 1))
    if out is None:
        if len(params) <= step:
            return _raw_rows(model, params, wi, wo, transform)
        out = np.empty((len(params), 3 * len(wi)))
    for s in range(0, len(params), step):
        out[s : s + step] = _raw_rows(model, params[s : s + step], wi, wo, transform)
    return out


def has_compiled_rows(model: BRDFModel) -> bool:
    """Whether ``model.feature_rows`` mirrors the ``evaluate`` in effect: defined by a
    model, and not below a subclass that overrides ``evaluate`` (whose kernel would
    then compute another BRDF)."""
    mro = type(model).__mro__
    rows_owner = next(c for c in mro if "feature_rows" in c.__dict__)
    eval_owner = next(c for c in mro if "evaluate" in c.__dict__)
    return rows_owner is not BRDFModel and issubclass(rows_owner, eval_owner)


def warm_compiled(model: BRDFModel) -> bool:
    """Load (on a machine's first run: compile) the model's ``feature_rows`` kernel for
    the types the features pass; whether the model has one."""
    if not has_compiled_rows(model):
        return False
    wi, wo = sample_direction_pairs(2)
    raw_features(model, model.defaults[None, :], wi, wo, compiled=True)
    return True


def _raw_rows(model: BRDFModel, params: np.ndarray, wi: np.ndarray, wo: np.ndarray,
              transform: str) -> np.ndarray:
    rho = np.maximum(model.evaluate(params, wi, wo), 0.0)  # (N, S, 3)
    cos = wi[None, :, 2, None]
    out = np.sqrt(rho * cos) if transform == "sqrt" else rho * np.sqrt(cos)
    return out.reshape(len(params), -1)


@dataclass
class Features:
    """Reduced, normalised appearance features and how they were made."""

    vectors: np.ndarray  # (N, D) float32
    mean: np.ndarray  # (3S,) of the raw features
    basis: np.ndarray  # (3S, D) principal directions
    scale: float  # raw PCA coordinates are divided by this
    explained: np.ndarray  # (D,) fraction of variance per kept component
    n_directions: int
    seed: int
    transform: str = DEFAULT_TRANSFORM

    @property
    def n_components(self) -> int:
        return int(self.vectors.shape[1])


def compute_features(
    model: BRDFModel,
    params: np.ndarray,
    n_directions: int = DEFAULT_DIRECTIONS,
    n_components: int = DEFAULT_COMPONENTS,
    seed: int = DEFAULT_SEED,
    progress: Progress | None = None,
    transform: str = DEFAULT_TRANSFORM,
    compiled: bool = True,
) -> Features:
    """Features of every sample, reduced by PCA and normalised (Eq. 2).

    ``compiled``: raw rows from the model's compiled ``feature_rows`` where it has
    one (see ``raw_features``); False evaluates every model through ``evaluate``."""
    if transform not in TRANSFORMS:
        raise ValueError(f"unknown feature transform '{transform}', choose from {TRANSFORMS}")
    prog = as_progress(progress)
    params = np.asarray(params, dtype=np.float64)
    n = len(params)
    wi, wo = sample_direction_pairs(n_directions, seed)
    dim = 3 * n_directions
    chunk = max(1, CHUNK_VALUES // dim)
    plan = _RawPlan.of(n, dim, chunk, seed)
    # The workers reduce each raw block themselves (its column sums and Gram matrix, or
    # its projection once the basis is known), so the calling thread only adds them up,
    # in block order: the same sums as a serial run.
    total_rows = sum(_length(rows, n) for rows in plan.pca_blocks + plan.rest_blocks)
    evaluated = 0
    with one_blas_thread():
        total = np.zeros(dim)
        gram = np.zeros((dim, dim))
        kept: list[np.ndarray] = []
        blocks = _raw_blocks(model, params, plan.pca_blocks, wi, wo, transform, compiled,
                             _moments)
        with contextlib.closing(blocks):  # closing drops queued chunks
            for _ in plan.pca_blocks:
                block, column_sums, block_gram = next(blocks)
                total += column_sums
                gram += block_gram
                if plan.keep:
                    kept.append(block)
                evaluated += len(block)
                del block  # before the next one: WORKERS raw blocks at most
                prog.report("features", evaluated / total_rows, "evaluating BRDFs")
        m = plan.pca_rows
        mean = total / m
        cov = gram / m - np.outer(mean, mean)
        basis, explained = _principal_directions(cov, max(1, min(n_components, dim, n)))

        vectors = np.empty((n, basis.shape[1]), dtype=np.float64)
        project = _Projection(basis, mean)
        if plan.keep:
            for rows, block in zip(plan.pca_blocks, kept, strict=True):
                vectors[rows] = project(block)
            kept.clear()
        blocks = _raw_blocks(model, params, plan.rest_blocks, wi, wo, transform, compiled,
                             project)
        with contextlib.closing(blocks):
            for rows in plan.rest_blocks:
                vectors[rows] = next(blocks)
                evaluated += _length(rows, n)
                prog.report("features", evaluated / total_rows, "projecting")
    scale = estimate_diameter(vectors)
    if scale > 0:
        vectors /= scale
    return Features(
        vectors=vectors.astype(np.float32), mean=mean, basis=basis, scale=float(scale or 1.0),
        explained=explained, n_directions=n_directions, seed=seed, transform=transform,
    )


def _moments(block: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A covariance block's share: the block, its column sums and its Gram matrix."""
    return block, block.sum(axis=0), block.T @ block


class _Projection:
    """(block - mean) @ basis, as basis^T block^T - mean @ basis: no centred copy of the
    raw block (its fresh pages cost more than the product), and BLAS is quicker with
    the narrow operand first."""

    def __init__(self, basis: np.ndarray, mean: np.ndarray):
        self.across = np.ascontiguousarray(basis.T)
        self.shift = mean @ basis

    def __call__(self, block: np.ndarray) -> np.ndarray:
        return (self.across @ block.T).T - self.shift


@dataclass
class _RawPlan:
    """Which rows' raw features are evaluated, in which blocks, and which are kept.

    ``pca_blocks`` (row indices or slices) make the covariance: every row, or
    the ``PCA_SAMPLES`` subset. When their raw blocks fit in ``KEEP_CHUNKS``
    chunks they are kept and projected once the basis is known, and
    ``rest_blocks`` cover only the other rows: each row's BRDFs are evaluated
    once. Otherwise ``rest_blocks`` cover every row again (bounded memory).
    """

    pca_blocks: list
    rest_blocks: list
    pca_rows: int
    keep: bool

    @classmethod
    def of(cls, n: int, dim: int, chunk: int, seed: int) -> _RawPlan:
        subset = _pca_subset(n, seed)
        pca_rows = n if subset is None else len(subset)
        keep = pca_rows * dim <= KEEP_CHUNKS * CHUNK_VALUES
        pca_blocks = _slices(n, chunk) if subset is None else _split(subset, chunk)
        if not keep:
            rest_blocks = _slices(n, chunk)
        elif subset is None:
            rest_blocks = []
        else:
            rest_blocks = _split(np.setdiff1d(np.arange(n), subset, assume_unique=True), chunk)
        return cls(pca_blocks, rest_blocks, pca_rows, keep)


def _length(rows, n: int) -> int:
    return len(range(n)[rows]) if isinstance(rows, slice) else len(rows)


def _slices(n: int, chunk: int) -> list[slice]:
    return [slice(s, min(s + chunk, n)) for s in range(0, n, chunk)]


def _split(rows: np.ndarray, chunk: int) -> list[np.ndarray]:
    return [rows[s : s + chunk] for s in range(0, len(rows), chunk)]


def _principal_directions(cov: np.ndarray, d: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``d`` leading eigenvectors of ``cov`` (each with its largest entry positive,
    for reproducible coordinates) and the fraction of variance each explains."""
    evals, evecs = np.linalg.eigh(cov)
    order = np.argsort(evals)[::-1]
    basis = evecs[:, order[:d]]
    basis = basis * np.sign(basis[np.abs(basis).argmax(axis=0), np.arange(d)])
    evals = np.maximum(evals[order], 0.0)
    return basis, evals[:d] / max(evals.sum(), 1e-300)


def _raw_blocks(
    model: BRDFModel, params: np.ndarray, jobs: list, wi: np.ndarray, wo: np.ndarray,
    transform: str, compiled: bool = False, finish: Callable | None = None,
) -> Iterator:
    """``raw_features`` of ``params[rows]`` for each ``rows`` of ``jobs`` (slices or
    index arrays), in order, ``WORKERS`` at a time; a block of parameters is
    gathered only when it is submitted. ``finish``, if given, runs on each raw
    block in its worker, and its result is yielded instead.

    At most ``WORKERS`` blocks are being computed, waiting or held by the
    caller (who drops each before asking for the next), so memory stays
    bounded whatever N is. Closing the generator (on an error or a cancel in
    the caller) cancels the queued blocks and waits for the running ones, at
    most one chunk's time.
    """
    if WORKERS <= 1 or len(jobs) <= 1:
        for rows in jobs:
            yield _finished(model, params[rows], wi, wo, transform, None, compiled, finish)
        return
    with ThreadPoolExecutor(WORKERS, thread_name_prefix="features") as pool:
        queue: deque = deque()
        try:
            for rows in jobs:
                job = params[rows]
                # Allocated here, filled there: a block lives on this thread's heap, which
                # the later stages reuse, not on a worker's (glibc keeps per-thread heaps,
                # which would otherwise each grow to a block's size).
                block = np.empty((len(job), 3 * len(wi)))
                queue.append(pool.submit(_finished, model, job, wi, wo, transform, block,
                                         compiled, finish))
                del block, job
                if len(queue) > WORKERS - 1:
                    yield queue.popleft().result()
            while queue:
                yield queue.popleft().result()
        finally:
            for future in queue:
                future.cancel()


def _finished(model, params, wi, wo, transform, out, compiled, finish):
    """``finish(raw_features(...))``, or the raw block itself without ``finish``."""
    block = raw_features(model, params, wi, wo, transform, out, compiled)
    return block if finish is None else finish(block)


def _pca_subset(n: int, seed: int) -> np.ndarray | None:
    """Sorted random sample indices for the covariance, or None to use all."""
    if n <= PCA_SAMPLES:
        return None
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(n, size=PCA_SAMPLES, replace=False))


def estimate_diameter(points: np.ndarray, sweeps: int = 4) -> float:
    """Largest pairwise distance, estimated by repeated farthest-point sweeps.

    Start at the point farthest from the centroid, jump to the point farthest
    from it, and repeat. The result is a lower bound on the true diameter D
    and at least D / 2 (triangle inequality); in practice it is within a few
    percent, which is all the paper's normalisation ("maximum distance is 1")
    needs. Cost O(N x D x sweeps), no pairwise matrix.
    """
    if len(points) < 2:
        return 0.0
    centre = points.mean(axis=0)
    current = int(np.argmax(((points - centre) ** 2).sum(axis=1)))
    best = 0.0
    for _ in range(sweeps):
        d2 = ((points - points[current]) ** 2).sum(axis=1)
        far = int(np.argmax(d2))
        if d2[far] <= best * best:
            break
        best = float(np.sqrt(d2[far]))
        current = far
    return best
