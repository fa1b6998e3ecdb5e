"""The multigrid reused across strokes: aggregation, levels, cycles, ``LaplacianMultigrid``.

Only the diagonal of ``A = L + diag(w)`` depends on the paint, so the reverse
Cuthill-McKee ordering, the aggregation, the prolongators and the coarse
Laplacians are built once per graph, and a stroke costs the Galerkin product
of the (sparse) paint diagonal and one cycle per CG iteration (one SpMM per
level for all constraints). The cycle is float64 like CG: compiled float32
products were not faster on this data, so halving the bytes bought nothing.

The default cycle is *hybrid*: additive at the finest level (damped Jacobi
plus the coarse correction, ``z = w D^-1 r + P V(R r)``) and a V-cycle below.
A fine-level mat-vec (memory-latency bound) is the dominant cost of an
iteration; the V-cycle spends two per iteration, the hybrid none, so it
reaches a visually converged re-solve sooner despite a few more iterations
(docs/performance.md). Every solve starts from ``interactive.corrected_start``.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack, pinvh

from appedit_viz.core.kernels import (
    CompiledOperator,
    add_in_pattern,
    block_product,
    compiled,
    gather_rows_transposed,
    jacobi_plus_product,
    reverse_cuthill_mckee,
    standard_aggregates,
)
from appedit_viz.core.progress import Progress, as_progress
from appedit_viz.core.solvers.interactive import (
    COARSE_START_CYCLE,
    COARSE_START_STEPS,
    COLD_START_STEPS,
    START_OMEGA,
    START_SWEEPS,
    LabelledSolution,
    corrected_start,
)
from appedit_viz.core.solvers.pcg import (
    DEFAULT_TOL,
    PreviewCallback,
    SolveResult,
    block_pcg,
    default_maxiter,
    relative_difference,
    rows,
)
from appedit_viz.core.threads import one_blas_thread

JACOBI_OMEGA = 2.0 / 3.0  # damping of the smoother (Gershgorin: rho(D^-1 A) <= 2 at level 0)
ADDITIVE_OMEGA = 0.4  # fine-level Jacobi weight of the hybrid cycle (the benchmark's best)
CYCLES = ("hybrid", "v")
L1_OMEGA = 4.0 / 3.0  # coarse levels' l1-Jacobi weight (< 2): 2/3 Jacobi where D_l1 = 2 D
MAX_LEVELS = 10  # as pyamg's default
SMOOTHING_OMEGA = 4.0 / 3.0  # Jacobi weight of the prolongation smoother (pyamg's default)
AGGREGATION_SHIFT = 1e-2  # of the mean diagonal: keeps L + shift definite for aggregation
KEPT_VALUES = 2  # fine-operator value sets kept for reuse: a solve and the one replacing it


# -- set-up: smoothed aggregation of the graph Laplacian -------------------------------
def smoothed_aggregation(lap: sp.csr_matrix, max_coarse: int
                         ) -> tuple[list[sp.csr_matrix], list[sp.csr_matrix]]:
    """Prolongators P_i and coarse Laplacians ``P_i^T L_i P_i`` of smoothed aggregation.

    pyamg's own pieces (symmetric strength, standard aggregation, fitted
    constant candidates, one weighted-Jacobi smoothing step of P), as its
    ``smoothed_aggregation_solver`` with our settings, but assembled here
    (the aggregation by ``aggregation``, without the GIL):
    that solver also forms Galerkin products of the shifted matrix, which are
    not the Laplacians a stroke needs, and estimates rho(D^-1 A) by Arnoldi
    per level, where a few power steps suffice for the smoother's weight.
    """
    from pyamg.aggregation.tentative import fit_candidates

    prolongators: list[sp.csr_matrix] = []
    laplacians: list[sp.csr_matrix] = []
    current = lap
    candidates = np.ones((lap.shape[0], 1))
    while current.shape[0] > max_coarse and len(prolongators) < MAX_LEVELS - 1:
        diag = current.diagonal()
        shift = AGGREGATION_SHIFT * max(float(diag.mean()), 1e-12)
        shifted = (current + sp.diags(np.full(current.shape[0], shift))).tocsr()
        aggregates = aggregation(shifted)
        if aggregates.shape[1] >= current.shape[0]:  # nothing left to aggregate
            break
        tentative, candidates = fit_candidates(aggregates, candidates)
        inv_diag = 1.0 / (diag + shift)
        rho = _jacobi_radius(shifted, diag + shift)
        smoother = sp.diags(SMOOTHING_OMEGA / rho * inv_diag) @ shifted
        p = (tentative - smoother @ tentative).tocsr()
        p.sort_indices()
        current = (p.T @ current @ p).tocsr()
        prolongators.append(p)
        laplacians.append(current)
    return prolongators, laplacians


def aggregation(matrix: sp.csr_matrix) -> sp.csr_array:
    """pyamg's ``standard_aggregation(symmetric_strength_of_connection(matrix, 0.0))``:
    the same aggregation operator (nodes x aggregates, int32 ones; isolated nodes in
    none), its walk compiled without the GIL (``kernels.standard_aggregates``).

    At ``theta = 0`` the strength keeps every stored entry, and the aggregation reads
    only the pattern, so the strength matrix itself is never formed.
    """
    n = matrix.shape[0]
    labels, _roots, count = standard_aggregates(matrix)
    if count == 0:
        return sp.csr_array((n, 1), dtype=np.int32)
    if labels.min() == -1:  # isolated nodes: rows without an entry
        rows_ = np.flatnonzero(labels != -1).astype(labels.dtype)
        return sp.coo_array((np.ones(len(rows_), dtype=np.int32), (rows_, labels[rows_])),
                            shape=(n, count)).tocsr()
    return sp.csr_array((np.ones(n, dtype=np.int32), labels,
                         np.arange(n + 1, dtype=labels.dtype)), shape=(n, count))


def _jacobi_radius(a: sp.csr_matrix, diag: np.ndarray, steps: int = 15) -> float:
    """Power-iteration estimate of the spectral radius of ``D^-1 A`` (set-up only)."""
    v = (np.random.default_rng(0).random(a.shape[0]) + 0.5)[:, None]
    inv_diag = (1.0 / diag)[:, None]
    rho = 0.0
    for _ in range(steps):
        w = block_product(a, v) * inv_diag
        rho = _norm(w.ravel()) / max(_norm(v.ravel()), 1e-300)
        v = w / max(_norm(w.ravel()), 1e-300)
    return rho


def _norm(v: np.ndarray) -> float:
    """2-norm without BLAS: ``np.linalg.norm`` calls a threaded dot, which stalls on a
    loaded machine when other threads hold the cores."""
    return float(np.sqrt(np.einsum("i,i->", v, v)))


# -- levels of one paint ----------------------------------------------------------------
@dataclass
class _FineValues:
    """Values of ``L + diag(w)`` on L's index arrays, kept with the ``w`` they hold and
    the coarse levels' operators of that paint, so the next solve rewrites only the
    diagonal entries whose paint changed and, when paint was only added, adds the
    coarse Galerkin terms of the added paint alone to the kept operators."""

    data: np.ndarray
    paint: np.ndarray
    coarse: list[tuple[sp.csr_matrix, np.ndarray]] | None = None  # (operator, l1) per level


@dataclass
class Level:
    """One level of the cycle for the current paint."""

    a: sp.csr_matrix  # the level's operator
    scaled_inv_diag: np.ndarray  # omega / diag(a), (n, 1)
    omega: float
    p: sp.csr_matrix | None = None  # prolongator to this level from the next coarser one
    r: sp.csr_matrix | None = None  # p.T


def _fine_level(a: sp.csr_matrix, diag: np.ndarray, omega: float) -> Level:
    """The fine level, damped Jacobi: there ``rho(D^-1 A) <= 2`` (Gershgorin), so
    any ``omega < 1`` keeps the cycle positive definite."""
    return Level(a, (omega / np.where(diag > 0, diag, 1.0))[:, None], omega)


def _l1_level(a: sp.csr_matrix, l1: np.ndarray) -> Level:
    """A coarse level smoothed by l1-Jacobi, ``omega / sum_j |a_ij|``.

    Coarse Galerkin operators need not be diagonally dominant, so plain Jacobi
    would need an estimate of rho(D^-1 A) per stroke; for any SPD matrix
    rho(D_l1^-1 A) <= 1, so omega < 2 is safe without one, and the errors per
    CG iteration match those of the estimated damping.
    """
    return Level(a, (L1_OMEGA / np.where(l1 > 0, l1, 1.0))[:, None], L1_OMEGA)


class _CoarseBase:
    """A coarse Laplacian ``P^T L P`` kept with sorted rows and its l1 row sums, so
    that a stroke's ``P^T L P + S`` (S: the paint's Galerkin term, a few
    aggregates) is a copy of the values plus S written at its positions
    (``kernels.add_in_pattern``), instead of a sparse sum and a format conversion."""

    def __init__(self, lap: sp.csr_matrix):
        lap = lap.tocsr()
        lap.sort_indices()
        self.matrix = lap
        self.l1 = np.asarray(abs(lap).sum(axis=1)).ravel()  # sum_j |a_ij| per row

    def plus(self, shift: sp.csr_matrix) -> tuple[sp.csr_matrix, np.ndarray]:
        """``lap + shift`` and a bound of its l1 row sums: the sum of the terms' (a
        larger l1 diagonal still keeps rho(D_l1^-1 A) <= 1)."""
        m = self.matrix
        data = m.data.copy()
        matrix = sp.csr_matrix((data, m.indices, m.indptr), shape=m.shape, copy=False)
        added = self.add_to(matrix, self.l1.copy(), shift)
        return added if added is not None else ((m + shift).tocsr(), self._l1_with(shift))

    def add_to(self, matrix: sp.csr_matrix, l1: np.ndarray, term: sp.csr_matrix
               ) -> tuple[sp.csr_matrix, np.ndarray] | None:
        """``matrix += term`` and ``l1`` += its row sums of ``|term|``, in place, for a
        ``matrix`` on this Laplacian's index arrays: the work grows with the term's
        entries, not with the level. ``None`` (nothing written) when ``matrix`` has
        another pattern or the term has an entry outside this one."""
        if matrix.nnz != self.matrix.nnz or \
                not np.may_share_memory(matrix.indices, self.matrix.indices):
            return None  # a sum of patterns (an entry outside L's): a new index array
        term = sp.csr_matrix(term)
        term.sum_duplicates()  # positions unique and rows sorted (no-op when canonical)
        if matrix.data.dtype != np.float64 or l1.dtype != np.float64 or \
                not add_in_pattern(matrix, l1, term):
            return None
        return matrix, l1

    def _l1_with(self, shift: sp.csr_matrix) -> np.ndarray:
        shift = sp.csr_matrix(shift).tocoo()
        return self.l1 + np.bincount(shift.row, np.abs(shift.data), minlength=len(self.l1))


def coarse_inverse(dense: np.ndarray) -> np.ndarray:
    """Inverse of the coarsest operator, by Cholesky (a few hundred rows).

    A component without paint makes it singular; then Cholesky fails and the
    pseudo-inverse is used, which maps that component's zero residual to 0.
    """
    with one_blas_thread():
        c, info = lapack.dpotrf(dense, lower=1)
        if info == 0:
            inv, info = lapack.dpotri(c, lower=1)
        if info != 0:
            return pinvh(dense)
    return np.tril(inv) + np.tril(inv, -1).T  # potri fills the lower triangle only


def _diagonal_positions(matrix: sp.csr_matrix) -> np.ndarray:
    """Index into ``matrix.data`` of each diagonal entry (all must be stored)."""
    rows_ = np.repeat(np.arange(matrix.shape[0]), np.diff(matrix.indptr))
    pos = np.flatnonzero(rows_ == matrix.indices)
    if len(pos) != matrix.shape[0]:
        raise ValueError("every diagonal entry of the Laplacian must be stored")
    return pos


# -- cycles -----------------------------------------------------------------------------
def v_cycle(levels: list[Level], coarsest: np.ndarray, b: np.ndarray,
            sweeps: int = 1) -> np.ndarray:
    """One symmetric V(sweeps, sweeps) cycle with damped Jacobi on an (n, C) block."""
    dtype = b.dtype
    rhs = [np.ascontiguousarray(b, dtype=levels[0].a.dtype)]
    xs: list[np.ndarray] = []
    for lev in levels[:-1]:
        x = lev.scaled_inv_diag * rhs[-1]  # the first sweep from 0 needs no product
        for _ in range(sweeps - 1):
            x += lev.scaled_inv_diag * (rhs[-1] - block_product(lev.a, x))
        xs.append(x)
        rhs.append(block_product(lev.r, rhs[-1] - block_product(lev.a, x)))
    x = coarsest @ rhs[-1]
    for lev, b_l, x_l in zip(levels[-2::-1], rhs[-2::-1], xs[::-1], strict=True):
        block_product(lev.p, x, out=x_l, accumulate=True)
        for _ in range(sweeps):
            x_l += lev.scaled_inv_diag * (b_l - block_product(lev.a, x_l))
        x = x_l
    return x.astype(dtype, copy=False)


def hybrid_cycle(levels: list[Level], coarsest: np.ndarray, b: np.ndarray,
                 sweeps: int = 1) -> np.ndarray:
    """Additive at the finest level, V-cycle below: ``w D^-1 b + P V(R b)``.

    A sum of two symmetric positive definite operators, so still a valid CG
    preconditioner, and it needs no fine-level mat-vec (see the module notes).
    """
    return hybrid_cycle_and_dot(levels, coarsest, b, sweeps)[0]


def hybrid_cycle_and_dot(levels: list[Level], coarsest: np.ndarray, b: np.ndarray,
                         sweeps: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """``hybrid_cycle`` (in b's type) and ``b^T z`` per column, which CG needs next:
    the Jacobi term, the prolongation and the dot product share one pass."""
    if len(levels) == 1:
        z = (coarsest @ b).astype(b.dtype, copy=False)
        return z, np.einsum("ij,ij->j", b, z)
    fine = levels[0]
    coarse = v_cycle(levels[1:], coarsest,
                     block_product(fine.r, np.ascontiguousarray(b)), sweeps)
    return jacobi_plus_product(fine.p, coarse, fine.scaled_inv_diag, b)


class _Cycle:
    """The multigrid preconditioner of one solve, with ``with_dot`` (``z`` and
    ``r^T z``), which the hybrid cycle gives in the pass that forms ``z``."""

    def __init__(self, levels: list[Level], coarsest: np.ndarray, sweeps: int, cycle: str):
        self.levels, self.coarsest, self.sweeps = levels, coarsest, sweeps
        self.hybrid = cycle == "hybrid"

    def __call__(self, r: np.ndarray) -> np.ndarray:
        return self.with_dot(r)[0]

    def with_dot(self, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.hybrid:
            return hybrid_cycle_and_dot(self.levels, self.coarsest, r, self.sweeps)
        z = v_cycle(self.levels, self.coarsest, r, self.sweeps)
        return z, np.einsum("ij,ij->j", r, z)

    def below_fine(self, r: np.ndarray) -> np.ndarray:
        """The V-cycle on the levels below the finest (the corrected start's)."""
        return v_cycle(self.levels[1:], self.coarsest, r, self.sweeps)

    def below_fine_additive(self, r: np.ndarray) -> np.ndarray:
        """The hybrid cycle on the levels below the finest: no level-1 product."""
        return hybrid_cycle(self.levels[1:], self.coarsest, r, self.sweeps)


# -- the solver ---------------------------------------------------------------------------
class LaplacianMultigrid:
    """What the solve of ``(L + diag(w)) X = B`` needs that depends only on L.

    Built once per graph: an RCM ordering (cache locality of the mat-vecs),
    smoothed aggregation of L plus a small shift and the coarse Laplacians
    ``P^T L P`` (``smoothed_aggregation``). ``prepare(w)`` then forms the exact
    Galerkin hierarchy of ``L + diag(w)`` cheaply, because ``P^T diag(w) P``
    only touches the aggregates near painted samples.

    The start's settings (``start_steps``, ``cold_start_steps``,
    ``start_sweeps``, ``start_omega``, see ``interactive.corrected_start``;
    ``start_cycle``, the warm start's coarse preconditioner; ``early_preview``)
    and ``sweeps`` (of the coarse cycles) may be changed between solves.
    The object keeps no solution: ``solve_labelled`` returns the
    ``LabelledSolution`` the caller passes to the next one.
    """

    def __init__(self, laplacian: sp.csr_matrix, max_coarse: int = 400,
                 reorder: bool = True, sweeps: int = 1, progress: Progress | None = None,
                 cycle: str = "hybrid", coarse_start: bool = True):
        if cycle not in CYCLES:
            raise ValueError(f"unknown cycle '{cycle}', choose from {', '.join(CYCLES)}")
        prog = as_progress(progress)
        t0 = time.perf_counter()
        lap = sp.csr_matrix(laplacian, dtype=np.float64)
        n = lap.shape[0]
        self.sweeps = sweeps
        self.cycle = cycle
        self.coarse_start = coarse_start
        self.start_steps, self.cold_start_steps = COARSE_START_STEPS, COLD_START_STEPS
        self.start_sweeps, self.start_omega = START_SWEEPS, START_OMEGA
        self.start_cycle = COARSE_START_CYCLE  # "hybrid" or "v", from a warm start
        self.early_preview = True  # preview the corrected start before CG's residual
        prog.report("multigrid set-up", 0.0, "compiling the solver kernels (once per machine)")
        compiled()
        prog.report("multigrid set-up", 0.05, "ordering the graph for locality")
        self.perm = (reverse_cuthill_mckee(lap).astype(np.int64)
                     if reorder else np.arange(n))
        lap = lap[self.perm][:, self.perm].tocsr()
        lap.sort_indices()
        self.laplacian = lap
        self._diag_pos = _diagonal_positions(lap)
        prog.report("multigrid set-up", 0.2, "aggregating the graph")
        self.prolongators, self.coarse_laplacians = smoothed_aggregation(lap, max_coarse)
        self._restrictors = [p.T.tocsr() for p in self.prolongators]
        self._lap_diag = lap.diagonal()
        self._inverse = np.argsort(self.perm)
        self._coarse = [_CoarseBase(lap) for lap in self.coarse_laplacians]
        self._free_values: list[_FineValues] = []  # reusable fine values no solve holds
        self._values_lock = threading.Lock()  # guards the list only, never a solve
        self.setup_seconds = time.perf_counter() - t0
        prog.report("multigrid set-up", 1.0,
                    f"multigrid ready ({len(self.prolongators) + 1} levels)")

    @property
    def n(self) -> int:
        return int(self.laplacian.shape[0])

    @property
    def levels(self) -> int:
        """Number of levels of the hierarchy (the fine one included)."""
        return len(self.prolongators) + 1

    def operator(self, paint: np.ndarray, reuse: bool = False) -> sp.csr_matrix:
        """``L + diag(w)`` in RCM order: new values on L's (shared) index arrays.

        ``reuse`` rewrites, in values kept by this object, only the diagonal
        entries whose paint changed, instead of copying all of L's: the matrix
        is then valid until the next such call or solve.
        """
        w = np.take(np.asarray(paint, dtype=np.float64), self.perm)
        if not reuse:
            return self._operator(w, None)
        with self._fine_values() as values:
            return self._operator(w, values)

    @contextlib.contextmanager
    def _fine_values(self):
        """Values of the fine operator for one solve: a kept set no other solve holds
        (its paint rewritten where it changed), else a new copy of L's. So a solve never
        waits for another, e.g. for a cancelled one to reach its next check."""
        with self._values_lock:
            values = self._free_values.pop() if self._free_values else None
        if values is None:
            values = _FineValues(self.laplacian.data.copy(), np.zeros(self.n))
        try:
            yield values
        finally:
            with self._values_lock:
                if len(self._free_values) < KEPT_VALUES:
                    self._free_values.append(values)

    def _operator(self, w: np.ndarray, values: _FineValues | None) -> sp.csr_matrix:
        base = self.laplacian
        if values is not None:
            values.coarse = None  # they hold the paint written before, until recomputed
            changed = np.flatnonzero(w != values.paint)
            values.data[self._diag_pos[changed]] = self._lap_diag[changed] + w[changed]
            values.paint[changed] = w[changed]
            data = values.data
        else:
            data = base.data.copy()
            data[self._diag_pos] += w
        return sp.csr_matrix((data, base.indices, base.indptr), shape=base.shape, copy=False)

    def prepare(self, paint: np.ndarray, reuse: bool = False
                ) -> tuple[sp.csr_matrix, list[Level], np.ndarray]:
        """Fine operator (float64), the cycle's levels and the coarsest inverse.

        ``P^T diag(w) P`` is formed from the painted rows of P only, so this
        costs one write of the changed diagonal (``reuse``, see ``operator``)
        or a copy of L's values, plus work proportional to the paint.
        """
        w = np.take(np.asarray(paint, dtype=np.float64), self.perm)
        if not reuse:
            return self._prepare(w, None)
        with self._fine_values() as values:
            return self._prepare(w, values)

    def _prepare(self, w: np.ndarray, values: _FineValues | None,
                 painted: np.ndarray | None = None
                 ) -> tuple[sp.csr_matrix, list[Level], np.ndarray]:
        added = None
        if values is not None and values.coarse is not None:
            changed = np.flatnonzero(w != values.paint)
            grown = w[changed] - values.paint[changed]
            if np.all(grown > 0):  # paint only added: the kept operators plus its terms
                added = (values.coarse, changed, grown)
        fine = self._operator(w, values)
        omega = ADDITIVE_OMEGA if self.cycle == "hybrid" else JACOBI_OMEGA
        levels = [_fine_level(fine, self._lap_diag + w, omega)]
        coarse = None if added is None else self._added(*added)
        if coarse is None:
            rows_ = np.flatnonzero(w) if painted is None else painted
            coarse = [base.plus(shift) for base, shift in
                      zip(self._coarse, self._galerkin_terms(rows_, w[rows_]), strict=True)]
        if values is not None:
            values.coarse = coarse
        for i, (matrix, l1) in enumerate(coarse):
            levels[-1].p, levels[-1].r = self.prolongators[i], self._restrictors[i]
            levels.append(_l1_level(matrix, l1))
        return fine, levels, coarse_inverse(levels[-1].a.toarray())

    def _added(self, kept: list[tuple[sp.csr_matrix, np.ndarray]], rows_: np.ndarray,
               weights: np.ndarray) -> list[tuple[sp.csr_matrix, np.ndarray]] | None:
        """The kept coarse operators plus the Galerkin terms of paint ``weights`` added on
        ``rows_``, written in place; ``None`` if one cannot be (then all are rebuilt)."""
        terms = self._galerkin_terms(rows_, weights)
        out = []
        for base, (matrix, l1), term in zip(self._coarse, kept, terms, strict=True):
            added = base.add_to(matrix, l1, term)
            if added is None:
                return None
            out.append(added)
        return out

    def _galerkin_terms(self, rows_: np.ndarray, weights: np.ndarray) -> list[sp.csr_matrix]:
        """``P^T diag(w) P`` on every coarse level for paint ``weights`` on fine ``rows_``
        only (linear in w: the terms of added paint are added to the kept ones)."""
        terms: list[sp.csr_matrix] = []
        for i in range(len(self.coarse_laplacians)):
            if i == 0:
                p_rows = self.prolongators[0][rows_]
                terms.append((p_rows.T @ sp.diags(weights, shape=(len(rows_),) * 2)
                              @ p_rows).tocsr())
            else:
                terms.append((self._restrictors[i] @ terms[-1] @ self.prolongators[i]).tocsr())
        return terms

    def preconditioner(self, levels: list[Level], coarsest: np.ndarray) -> _Cycle:
        """The configured cycle over ``prepare``'s levels, as CG's preconditioner."""
        return _Cycle(levels, coarsest, self.sweeps, self.cycle)

    def to_order(self, x: np.ndarray) -> np.ndarray:
        """Rows of ``x`` (samples in the caller's order) in the solver's (RCM) order."""
        return rows(x, self.perm)

    def from_order(self, x: np.ndarray, index: np.ndarray | None = None) -> np.ndarray:
        """Rows of a solver-ordered ``x`` back in the caller's order (``index``: only those
        samples), in one gather."""
        return rows(x, self._inverse if index is None else self._inverse[index])

    def from_order_transposed(self, x: np.ndarray) -> np.ndarray:
        """``from_order(x).T``, C-ordered (columns of ``x`` as rows), in one pass."""
        return gather_rows_transposed(x, self._inverse)

    def from_order_index(self) -> np.ndarray:
        """Position in the solver's order of each sample (caller's order)."""
        return self._inverse

    def solve(self, paint: np.ndarray, rhs: np.ndarray, tol: float = DEFAULT_TOL,
              maxiter: int | None = None, x0: np.ndarray | None = None,
              preview: PreviewCallback | None = None,
              progress: Progress | None = None, ordered: bool = False) -> SolveResult:
        """CG on ``(L + diag(paint)) X = rhs`` from ``x0`` (or 0).

        ``ordered=True``: ``paint``, ``rhs``, ``x0``, the previews and the
        solution are in the solver's order (``to_order``/``from_order``), which
        saves a gather of every block per call and per preview; otherwise in
        the caller's. Solves on one multigrid may run at once (in separate values).
        """
        with self._fine_values() as values:
            w, b = self._paint_and_rhs(paint, rhs, ordered)
            start = None
            if x0 is not None:
                start = np.asarray(x0, dtype=np.float64).reshape(b.shape)
                start = start if ordered else self.to_order(start)
            result, _ = self._solve(values, w, b, start, None, None, tol, maxiter, preview,
                                    as_progress(progress), ordered)
            return result

    def solve_labelled(self, paint: np.ndarray, rhs: np.ndarray, labels: Sequence[str],
                       last: LabelledSolution | None = None, tol: float = DEFAULT_TOL,
                       maxiter: int | None = None, preview: PreviewCallback | None = None,
                       progress: Progress | None = None, ordered: bool = False
                       ) -> tuple[SolveResult, LabelledSolution]:
        """``solve`` with columns named ``labels``, warm-started from ``last``.

        Each column starts from ``last``'s column of the same label (0 for a
        new label; ``last=None``: a cold start), and the start's residual comes
        from ``last``'s ``A x`` and the paint change, without a product.
        Returns the result and the ``LabelledSolution`` for the next call; a
        solve cancelled before its end raises and leaves ``last`` as it was.
        """
        with self._fine_values() as values:
            w, b = self._paint_and_rhs(paint, rhs, ordered)
            start = residual = changed = support = None
            if last is not None and self._corrects():
                # the corrected start reads the start's residual on the rows where it
                # is not at the last solve's tolerance only: those rows alone are formed
                start, changed = last.start(labels, w)
                if start is not None:
                    support = _new_residual_rows(last, labels, b, changed)
                    residual = last.residual_rows(labels, w, b, start, support)
            elif last is not None:
                start, residual, changed = last.start_for(labels, w, b)
            return self._solve(values, w, b, start, residual, changed, tol, maxiter, preview,
                               as_progress(progress), ordered, tuple(labels), support)

    def _start_cycle(self, precondition: _Cycle, cold: bool):
        """The corrected start's coarse preconditioner: the V-cycle below the finest
        level from 0 (where the coarse problem is the whole solve), else
        ``start_cycle``'s ("hybrid": additive on level 1, no level-1 product)."""
        return (precondition.below_fine_additive if self.start_cycle == "hybrid" and not cold
                else precondition.below_fine)

    def _corrects(self) -> bool:
        """Whether solves start from ``interactive.corrected_start``."""
        return self.coarse_start and self.levels > 1

    def _paint_and_rhs(self, paint, rhs, ordered: bool) -> tuple[np.ndarray, np.ndarray]:
        w = np.asarray(paint, dtype=np.float64)  # kept for the next warm start: a copy
        w = np.array(w) if ordered else np.take(w, self.perm)
        b = np.asarray(rhs, dtype=np.float64).reshape(self.n, -1)
        return w, b if ordered else self.to_order(b)

    def _solve(self, values, w, b, start, residual, changed, tol, maxiter, preview, prog,
               ordered, labels: tuple[str, ...] | None = None,
               support: np.ndarray | None = None
               ) -> tuple[SolveResult, LabelledSolution | None]:
        """The solve in the solver's order. ``changed``: rows whose paint changed since
        ``start`` was exact (``None``: an arbitrary start, whose residual can be anywhere).
        ``support`` with ``residual``: the only rows where the start's residual is not
        negligible, and the residual there (``solve_labelled``'s warm start).
        A cancel is honoured between the set-up's steps, not only between iterations.
        The coarse-corrected start is previewed (iteration 0) as soon as it is made
        (``early_preview``; else once CG formed its residual), as it already holds the
        coarse solution near new paint."""
        t0 = time.perf_counter()
        painted = np.flatnonzero(w)
        prog.check()
        matrix, levels, coarsest = self._prepare(w, values, painted)
        fine = CompiledOperator(matrix)
        setup = time.perf_counter() - t0
        if start is None:
            support = painted  # b vanishes outside the paint
        elif support is None and changed is not None:
            support = np.flatnonzero(_mask(len(w), painted) | _mask(len(w), changed))
        wrapped = preview
        if preview is not None and not ordered:
            def wrapped(it, x, res):
                preview(it, self.from_order(x), res)
        precondition = self.preconditioner(levels, coarsest)
        corrected = self.coarse_start and len(levels) > 1
        early = corrected and self.early_preview and wrapped is not None
        if corrected:  # a new block, which CG may iterate in
            # a labelled solve's start is the kept solution (read-only) or a new block;
            # a start ``solve`` was given is the caller's and never written
            fresh = labels is not None and start is not None and start.flags.writeable
            start = corrected_start(
                fine, levels, self._start_cycle(precondition, start is None), b, start,
                residual, support,
                self.cold_start_steps if start is None else self.start_steps,
                self.start_sweeps, self.start_omega, overwrite_x0=fresh,
                on_corrected=_unmeasured_preview(wrapped, b.shape[1]) if early else None)
            residual = None
            prog.check()
        x, iterations = block_pcg(
            fine, b, precondition, tol, maxiter or default_maxiter(self.n),
            start, wrapped, prog, residual, overwrite_x0=corrected,
            preview_start=corrected and not early,
        )
        product = fine @ x  # kept: the next warm start's residual comes from it
        res = relative_difference(b, product)
        prog.check()  # cancelled at the last moment: the caller keeps its last solution
        solved = None
        if labels is not None:
            x.flags.writeable = False
            solved = LabelledSolution(labels, w, x, product)
        result = SolveResult(x if ordered else self.from_order(x), iterations, res,
                             bool(np.all(res <= tol * 10)), time.perf_counter() - t0, setup)
        return result, solved


def _mask(n: int, index: np.ndarray) -> np.ndarray:
    mask = np.zeros(n, dtype=bool)
    mask[index] = True
    return mask


def _new_residual_rows(last: LabelledSolution, labels: Sequence[str], b: np.ndarray,
                       changed: np.ndarray) -> np.ndarray:
    """Rows where a warm start's residual exceeds the last solve's: those whose paint
    changed and those a new column (a label ``last`` lacks, which starts at 0) paints.
    Elsewhere it is ``b - A_last x_last``, the last solve's own residual."""
    new = [c for c, name in enumerate(labels) if name not in last.labels]
    if not new:
        return changed
    rows_ = _mask(len(b), changed)
    rows_ |= (b[:, new] != 0).any(axis=1)
    return np.flatnonzero(rows_)


def _unmeasured_preview(preview: PreviewCallback, n_columns: int):
    """``preview`` of iteration 0 for a block whose residual was not formed (NaN)."""
    def on_corrected(x: np.ndarray) -> None:
        preview(0, x, np.full(n_columns, np.nan))
    return on_corrected
