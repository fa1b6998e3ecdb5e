"""Solvers for the influence functions: one SPD system, many right-hand sides.

All constraints are solved together: the conjugate-gradient recurrences of
each column run in lockstep and share one sparse matrix-matrix product per
iteration. Preconditioners: ``jacobi`` (the paper's) or ``amg`` (pyamg
smoothed aggregation, the multigrid the paper names as future work).
``direct`` (sparse LU) is for small systems and for checking.

Every iteration can report a preview and honours cancellation; a previous
solution can be passed as the start (warm start after a new stroke).

Interactive use goes through ``LaplacianMultigrid``: only the diagonal of A
depends on the paint, so the reverse Cuthill-McKee ordering, the aggregation
and prolongators and the coarse Laplacians are built once per graph, and a
stroke costs only the Galerkin product of the (sparse) paint diagonal and one
cycle per CG iteration (one SpMM per level for all constraints). The cycle is
float64 like CG: the compiled products were 15-35 % slower on float32 data here
(measured at 240k, fine and level-1 operators), so halving the bytes bought nothing.

The default cycle is *hybrid*: additive at the finest level (damped Jacobi
plus the coarse correction, ``z = w D^-1 r + P V(R r)``) and a V-cycle below.
At 240k samples a fine-level mat-vec is the dominant cost (memory-latency
bound: about 9 ms in scipy, 5-7 ms in the compiled kernel over two threads);
the V-cycle spends two of them per iteration, the hybrid none, so an
iteration costs about 20 instead of 35 ms for a few more iterations, and the
time to a visually converged re-solve drops by about 40 % (measured).

A warm start is first corrected on the coarse grid (``corrected_start``): the
hybrid cycle's first CG step uses its coarse part poorly when the residual
sits on a new dab, which is exactly the situation after a stroke.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.linalg import lapack, pinvh
from scipy.sparse.csgraph import reverse_cuthill_mckee

from appedit_viz.core.kernels import (
    CompiledOperator,
    block_product,
    cg_update,
    column_dots,
    compiled,
    gather_rows,
    jacobi_plus_product,
    jacobi_sweep,
    new_direction,
)
from appedit_viz.core.progress import Progress, as_progress
from appedit_viz.core.threads import one_blas_thread

SOLVERS = ("amg", "jacobi", "direct")
DEFAULT_TOL = 1e-8

PreviewCallback = Callable[[int, np.ndarray, np.ndarray], None]


@dataclass
class SolveResult:
    solution: np.ndarray  # (M, C)
    iterations: np.ndarray  # (C,) iterations each column needed
    residuals: np.ndarray  # (C,) final true relative residual ||b - Ax|| / ||b||
    converged: bool
    seconds: float
    setup_seconds: float = 0.0


def make_preconditioner(matrix: sp.csr_matrix, kind: str) -> Callable[[np.ndarray], np.ndarray]:
    """M^-1 applied to an (M, C) block."""
    if kind == "jacobi":
        inv_diag = 1.0 / matrix.diagonal()
        return lambda r: r * inv_diag[:, None]
    if kind == "amg":
        import pyamg

        hierarchy = pyamg.smoothed_aggregation_solver(matrix, symmetry="hermitian", max_coarse=500)
        cycle = hierarchy.aspreconditioner(cycle="V")
        return lambda r: np.column_stack([cycle @ r[:, c] for c in range(r.shape[1])])
    raise ValueError(f"unknown preconditioner '{kind}'")


def solve(
    matrix: sp.csr_matrix,
    rhs: np.ndarray,
    method: str = "amg",
    tol: float = DEFAULT_TOL,
    maxiter: int | None = None,
    x0: np.ndarray | None = None,
    preview: PreviewCallback | None = None,
    progress: Progress | None = None,
) -> SolveResult:
    """Solve ``matrix @ X = rhs`` to relative residual ``tol`` per column."""
    if method not in SOLVERS:
        raise ValueError(f"unknown solver '{method}', choose from {', '.join(SOLVERS)}")
    prog = as_progress(progress)
    rhs = np.asarray(rhs, dtype=np.float64)
    if rhs.ndim == 1:
        rhs = rhs[:, None]
    t0 = time.perf_counter()
    if method == "direct":
        solution = np.asarray(spla.splu(matrix.tocsc()).solve(rhs))
        res = relative_residuals(matrix, solution, rhs)
        return SolveResult(solution, np.zeros(rhs.shape[1], int), res, True,
                           time.perf_counter() - t0)
    precondition = make_preconditioner(matrix, method)
    setup = time.perf_counter() - t0
    solution, iterations = block_pcg(
        matrix, rhs, precondition, tol, maxiter or max(1000, 10 * int(np.sqrt(len(rhs)))),
        x0, preview, prog,
    )
    res = relative_residuals(matrix, solution, rhs)
    return SolveResult(solution, iterations, res, bool(np.all(res <= tol * 10)),
                       time.perf_counter() - t0, setup)


def rows(x: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``x[index]`` for an (n, C) block, once per preview: compiled over two
    threads (``gather_rows``); ``np.take`` is ~8x faster than fancy indexing."""
    return gather_rows(x, index)


def relative_residuals(matrix, solution, rhs) -> np.ndarray:
    return _relative(rhs, matrix @ solution)


def _relative(rhs: np.ndarray, product: np.ndarray) -> np.ndarray:
    """``||rhs - product|| / ||rhs||`` per column (1 for a zero column's norm)."""
    norms = column_norms(rhs)
    norms[norms == 0] = 1.0
    return column_norms(rhs - product) / norms


def column_norms(x: np.ndarray) -> np.ndarray:
    """2-norm of each column of an (n, C) block, by the compiled ``column_dots``
    (``np.linalg.norm(x, axis=0)`` and ``einsum`` reduce across the rows' stride)."""
    return np.sqrt(column_dots(x, x))


def block_pcg(matrix, rhs, precondition, tol, maxiter, x0, preview, prog, residual=None,
              overwrite_x0: bool = False):
    """Preconditioned CG, one independent recurrence per column, in lockstep.

    Converged columns drop out; while all columns are active the block is
    updated in place, without the copies that column selection costs.
    ``residual``: ``rhs - matrix @ x0`` if the caller has it; ``overwrite_x0``:
    iterate in ``x0`` itself (a float64 C-ordered block the caller gives up).
    """
    n, c = rhs.shape
    if x0 is None:
        x = np.zeros((n, c))
    elif overwrite_x0 and x0.dtype == np.float64 and x0.flags.c_contiguous:
        x = x0
    else:
        x = np.array(x0, dtype=np.float64, copy=True)
    if residual is not None:
        r = np.array(residual, dtype=np.float64, copy=True)
        current = column_norms(r)
    elif x0 is None:
        r = rhs.copy()
        current = column_norms(r)
    else:
        r, squares = _residual(matrix, x, rhs)
        current = np.sqrt(squares)
    bnorm = column_norms(rhs)
    bnorm[bnorm == 0] = 1.0
    iterations = np.zeros(c, dtype=np.int64)
    current /= bnorm
    active = current > tol
    if not active.any():
        return x, iterations
    z, rz = _precondition_and_dot(precondition, r)
    p = z.copy()
    for it in range(1, maxiter + 1):
        prog.check()
        a = np.flatnonzero(active)
        if len(a) == c:
            rel = _cg_step_all(matrix, x, r, p, rz)
        else:
            rel = _cg_step_some(matrix, x, r, p, rz, a)
        rel /= bnorm[a]
        iterations[a] += 1
        current[a] = rel
        if preview is not None:
            preview(it, x, current.copy())
        active[a[rel <= tol]] = False
        if not active.any():
            break
        a = np.flatnonzero(active)
        z_a, rz_new = _precondition_and_dot(precondition, r if len(a) == c else r[:, a])
        beta = rz_new / rz[a]
        if len(a) == c:
            new_direction(p, z_a, beta)
        else:
            p[:, a] = z_a + p[:, a] * beta
        rz[a] = rz_new
    return x, iterations


def _precondition_and_dot(precondition, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``z = M^-1 r`` and ``r^T z`` per column, in one pass where the preconditioner can."""
    fused = getattr(precondition, "with_dot", None)
    if fused is not None:
        return fused(r)
    z = precondition(r)
    return z, np.einsum("ij,ij->j", r, z)


def _residual(matrix, x: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``b - A x`` and its squared column norms (one pass for a compiled operator)."""
    if isinstance(matrix, CompiledOperator):
        return matrix.residual(x, b)
    r = b - matrix @ x
    return r, np.einsum("ij,ij->j", r, r)


def _cg_step_all(matrix, x, r, p, rz) -> np.ndarray:
    """x += alpha p, r -= alpha A p for every column, in place; returns ||r||."""
    if isinstance(matrix, CompiledOperator):
        ap, pap = matrix.product_and_dot(p)
    else:
        ap = matrix @ p
        pap = np.einsum("ij,ij->j", p, ap)
    return np.sqrt(cg_update(x, r, p, ap, rz / pap))


def _cg_step_some(matrix, x, r, p, rz, a) -> np.ndarray:
    """The same step on the active columns ``a`` only."""
    ap = matrix @ p[:, a]
    step = rz[a] / np.einsum("ij,ij->j", p[:, a], ap)
    x[:, a] += p[:, a] * step
    r[:, a] -= ap * step
    return column_norms(r[:, a])


# -- multigrid reused across strokes ----------------------------------------------
JACOBI_OMEGA = 2.0 / 3.0  # damping of the smoother (Gershgorin: rho(D^-1 A) <= 2 at level 0)
ADDITIVE_OMEGA = 0.4  # fine-level Jacobi weight of the hybrid cycle (best of 0.3-0.8 at 240k)
CYCLES = ("hybrid", "v")
L1_OMEGA = 4.0 / 3.0  # coarse levels' l1-Jacobi weight (< 2): 2/3 Jacobi where D_l1 = 2 D


@dataclass
class _Level:
    """One level of the V-cycle for the current paint."""

    a: sp.csr_matrix  # the level's operator
    scaled_inv_diag: np.ndarray  # omega / diag(a), (n, 1)
    omega: float
    p: sp.csr_matrix | None = None  # prolongator to this level from the next coarser one
    r: sp.csr_matrix | None = None  # p.T


@dataclass
class _Solved:
    """What a solve leaves for the next one's warm start (rows in the solver's order)."""

    labels: list[str]
    paint: np.ndarray  # w
    solution: np.ndarray  # x (read-only)
    product: np.ndarray  # (L + diag(w)) x


class LaplacianMultigrid:
    """What the solve of ``(L + diag(w)) X = B`` needs that depends only on L.

    Built once per graph (about 0.4 s per 100k samples here): an RCM ordering
    (cache locality of the mat-vecs), smoothed aggregation of L plus a small
    shift and the coarse Laplacians ``P^T L P`` (``smoothed_aggregation``).
    ``prepare(w)`` then forms the exact Galerkin hierarchy of ``L + diag(w)`` cheaply, because
    ``P^T diag(w) P`` only touches the aggregates near painted samples.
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
        self.start = StartSettings()
        prog.report("solver", 0.0, "compiling the solver kernels (once per machine)")
        compiled()
        prog.report("solver", 0.05, "ordering the graph for locality")
        self.perm = (reverse_cuthill_mckee(lap, symmetric_mode=True).astype(np.int64)
                     if reorder else np.arange(n))
        lap = lap[self.perm][:, self.perm].tocsr()
        lap.sort_indices()
        self.laplacian = lap
        self._diag_pos = _diagonal_positions(lap)
        prog.report("solver", 0.2, "aggregating the graph (multigrid set-up)")
        self.prolongators, self.coarse_laplacians = smoothed_aggregation(lap, max_coarse)
        self._restrictors = [p.T.tocsr() for p in self.prolongators]
        self._lap_diag = lap.diagonal()
        self._inverse = np.argsort(self.perm)
        self._coarse = [_CoarseBase(lap) for lap in self.coarse_laplacians]
        self._fine_data: np.ndarray | None = None  # values of the reused fine operator
        self._fine_paint: np.ndarray | None = None  # and the paint they hold
        self._solved: _Solved | None = None  # the last labelled solve
        self._solving = threading.Lock()  # one solve at a time: they share _fine_data
        self.setup_seconds = time.perf_counter() - t0
        prog.report("solver", 1.0, f"multigrid ready ({len(self.prolongators) + 1} levels)")

    @property
    def n(self) -> int:
        return int(self.laplacian.shape[0])

    def operator(self, paint: np.ndarray, reuse: bool = False) -> sp.csr_matrix:
        """``L + diag(w)`` in RCM order: new values on L's (shared) index arrays.

        ``reuse`` rewrites, in values kept by this object, only the diagonal
        entries whose paint changed, instead of copying all of L's (28 MB at
        240k, ~5 ms a stroke): the matrix is then valid until the next such
        call (``solve`` holds a lock).
        """
        return self._operator(np.take(np.asarray(paint, dtype=np.float64), self.perm), reuse)

    def _operator(self, w: np.ndarray, reuse: bool) -> sp.csr_matrix:
        base = self.laplacian
        if reuse:
            if self._fine_data is None:
                self._fine_data, self._fine_paint = base.data.copy(), np.zeros(self.n)
            changed = np.flatnonzero(w != self._fine_paint)
            self._fine_data[self._diag_pos[changed]] = self._lap_diag[changed] + w[changed]
            self._fine_paint[changed] = w[changed]
            data = self._fine_data
        else:
            data = base.data.copy()
            data[self._diag_pos] += w
        return sp.csr_matrix((data, base.indices, base.indptr), shape=base.shape, copy=False)

    def prepare(self, paint: np.ndarray, reuse: bool = False
                ) -> tuple[sp.csr_matrix, list[_Level], np.ndarray]:
        """Fine operator (float64), the V-cycle levels and the coarsest inverse.

        ``P^T diag(w) P`` is formed from the painted rows of P only, so this
        costs one write of the changed diagonal (``reuse``, see ``operator``)
        or a copy of L's values, plus work proportional to the paint.
        """
        return self._prepare(np.take(np.asarray(paint, dtype=np.float64), self.perm), reuse)

    def _prepare(self, w: np.ndarray, reuse: bool, painted: np.ndarray | None = None
                 ) -> tuple[sp.csr_matrix, list[_Level], np.ndarray]:
        fine = self._operator(w, reuse)
        omega = ADDITIVE_OMEGA if self.cycle == "hybrid" else JACOBI_OMEGA
        levels = [_make_level(fine, self._lap_diag + w, omega)]
        rows = np.flatnonzero(w) if painted is None else painted
        p_rows = self.prolongators[0][rows] if self.prolongators else None
        shift = None
        for i in range(len(self.coarse_laplacians)):
            if i == 0:
                shift = (p_rows.T @ sp.diags(w[rows]) @ p_rows).tocsr()
            else:
                shift = (self._restrictors[i] @ shift @ self.prolongators[i]).tocsr()
            levels[-1].p, levels[-1].r = self.prolongators[i], self._restrictors[i]
            levels.append(_l1_level(*self._coarse[i].plus(shift)))
        return fine, levels, coarse_inverse(levels[-1].a.toarray())

    def to_order(self, x: np.ndarray) -> np.ndarray:
        """Rows of ``x`` (samples in the caller's order) in the solver's (RCM) order."""
        return rows(x, self.perm)

    def from_order(self, x: np.ndarray, index: np.ndarray | None = None) -> np.ndarray:
        """Rows of a solver-ordered ``x`` back in the caller's order (``index``: only those
        samples), in one gather."""
        return rows(x, self._inverse if index is None else self._inverse[index])

    def from_order_index(self) -> np.ndarray:
        """Position in the solver's order of each sample (caller's order)."""
        return self._inverse

    def solve(self, paint: np.ndarray, rhs: np.ndarray, tol: float = DEFAULT_TOL,
              maxiter: int | None = None, x0: np.ndarray | None = None,
              preview: PreviewCallback | None = None,
              progress: Progress | None = None, ordered: bool = False,
              labels: Sequence[str] | None = None, warm: bool = False) -> SolveResult:
        """CG on ``(L + diag(paint)) X = rhs`` (rows in the caller's order).

        ``ordered=True``: ``paint``, ``rhs``, ``x0``, the previews and the
        solution are in the solver's order (``to_order``/``from_order``), which
        saves a gather of every block per call and per preview. ``labels``
        name the columns; ``warm`` (instead of ``x0``) starts each column from
        the last labelled solve's column of the same label (0 for a new
        label), and takes the start's residual
        from that solve's ``A x`` and the paint change, without a product.
        Solves on one multigrid run one at a time (a cancelled one ends at its
        next iteration and leaves the last solve in place).
        """
        with self._solving:
            return self._solve(paint, rhs, tol, maxiter, x0, preview, as_progress(progress),
                               ordered, None if labels is None else list(labels), warm)

    def _solve(self, paint, rhs, tol, maxiter, x0, preview, prog, ordered, labels, warm
               ) -> SolveResult:
        t0 = time.perf_counter()
        w = np.asarray(paint, dtype=np.float64)  # kept for the next warm start: a copy
        w = np.array(w) if ordered else np.take(w, self.perm)
        painted = np.flatnonzero(w)
        matrix, levels, coarsest = self._prepare(w, True, painted)
        fine = CompiledOperator(matrix)
        setup = time.perf_counter() - t0
        rhs = np.asarray(rhs, dtype=np.float64).reshape(self.n, -1)
        b = rhs if ordered else self.to_order(rhs)
        start, residual, support = None, None, painted
        if warm and labels is not None:
            start, residual, changed = self._warm_start(labels, w, b)
            if changed is not None:
                support = np.union1d(painted, changed)
        elif x0 is not None:
            start = np.asarray(x0, dtype=np.float64).reshape(rhs.shape)
            start = start if ordered else self.to_order(start)
            support = None  # an arbitrary start's residual can be anywhere
        wrapped = preview
        if preview is not None and not ordered:
            def wrapped(it, x, res):
                preview(it, self.from_order(x), res)
        precondition = _Cycle(levels, coarsest, self.sweeps, self.cycle)
        corrected = self.coarse_start and len(levels) > 1
        if corrected:  # a new block, which CG may iterate in
            how = self.start
            start = corrected_start(fine, levels, coarsest, b, start, self.sweeps, residual,
                                    support, how.cold_steps if start is None else how.steps,
                                    how.sweeps, how.omega)
            residual = None
        x, iterations = block_pcg(
            fine, b, precondition, tol, maxiter or max(1000, 10 * int(np.sqrt(self.n))),
            start, wrapped, prog, residual, overwrite_x0=corrected,
        )
        product = fine @ x  # kept: the next warm start's residual comes from it
        res = _relative(b, product)
        prog.check()  # cancelled at the last moment: the last solve stays the warm start
        if labels is not None:
            x.flags.writeable = False
            self._solved = _Solved(labels, w, x, product)
        return SolveResult(x if ordered else self.from_order(x), iterations, res,
                           bool(np.all(res <= tol * 10)), time.perf_counter() - t0, setup)

    def _warm_start(self, labels: list[str], w: np.ndarray, b: np.ndarray
                    ) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
        """Start, its residual and the rows whose paint changed, from the last
        labelled solve, matched by label (``None`` each if nothing matches).

        ``b - A x0`` with ``A = A_last + diag(w - w_last)`` is
        ``b - (A_last x_last) - (w - w_last) x0``: the last solve's product and
        the rows whose paint changed (a 6 ms product at 240k becomes ~2 ms of
        column copies).
        """
        last = self._solved
        if last is None or not set(labels) & set(last.labels):
            return None, None, None
        known = [c for c, name in enumerate(labels) if name in last.labels]
        source = [last.labels.index(labels[c]) for c in known]
        if known == source and len(known) == last.solution.shape[1] == len(labels):
            x0, ax = last.solution, last.product  # same columns: no selection (nor copy:
            # read-only, and the corrected start or CG copy a start they iterate in)
        else:
            x0, ax = np.zeros_like(b), np.zeros_like(b)
            x0[:, known] = last.solution[:, source]
            ax[:, known] = last.product[:, source]
        residual = b - ax
        changed = np.flatnonzero(w != last.paint)
        residual[changed] -= (w[changed] - last.paint[changed])[:, None] * x0[changed]
        return x0, residual, changed


class _Cycle:
    """The multigrid preconditioner of one solve, with ``with_dot`` (``z`` and
    ``r^T z``), which the hybrid cycle gives in the pass that forms ``z``."""

    def __init__(self, levels: list[_Level], coarsest: np.ndarray, sweeps: int, cycle: str):
        self.levels, self.coarsest, self.sweeps = levels, coarsest, sweeps
        self.hybrid = cycle == "hybrid"

    def __call__(self, r: np.ndarray) -> np.ndarray:
        return self.with_dot(r)[0]

    def with_dot(self, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.hybrid:
            return hybrid_cycle_and_dot(self.levels, self.coarsest, r, self.sweeps)
        z = v_cycle(self.levels, self.coarsest, r, self.sweeps)
        return z, np.einsum("ij,ij->j", r, z)


COARSE_START_STEPS = 2  # CG steps on level 1 after a stroke: 2 got within 0.14 at 240k, exact 0.13
COLD_START_STEPS = 5  # from 0: error after CG iteration 2 at 240k went 0.136 (2 steps) -> 0.037
START_OMEGA = 0.8  # Jacobi weight of the fine sweeps after it (best of 0.6-1.0 at 240k)
START_SWEEPS = 1


@dataclass
class StartSettings:
    """How ``corrected_start`` corrects a solve's start (the bench compares settings)."""

    sweeps: int = START_SWEEPS  # damped Jacobi sweeps on the fine level after the correction
    steps: int = COARSE_START_STEPS  # CG steps on level 1 from a warm start
    cold_steps: int = COLD_START_STEPS  # and from 0
    omega: float = START_OMEGA


def corrected_start(fine: sp.csr_matrix, levels: list[_Level], coarsest: np.ndarray,
                    b: np.ndarray, x0: np.ndarray | None, sweeps: int = 1,
                    residual: np.ndarray | None = None, support: np.ndarray | None = None,
                    steps: int = COARSE_START_STEPS, smoothing: int = START_SWEEPS,
                    omega: float = START_OMEGA) -> np.ndarray:
    """A start corrected on level 1, then smoothed once: ``x0 + P y`` with
    ``P^T A P y ~= P^T r0`` (``steps`` CG steps), then one damped Jacobi sweep.

    After a stroke the residual of the last solution sits on the new dab, and
    the change it causes can reach a whole region of the graph. The hybrid
    preconditioner's first CG step weighs its coarse and its (dab-local) Jacobi
    parts with one scalar, which uses the coarse part poorly; solving for the
    coarse correction first does not. Measured at 240k (bench stroke): error
    after CG iterations 1..5 went 0.44/0.27/0.17/0.11/0.05 -> start 0.14, then
    0.065/0.047, for two fine products and two coarse V-cycles. From 0 (a cold
    start) the coarse problem is the whole solve, so it gets more steps:
    5 steps took the error after 2 CG iterations from 0.14 to 0.04 at 240k.
    ``residual``: ``b - A x0`` if the caller has it. ``support``: rows outside
    which it is negligible (the painted rows and those whose paint changed,
    where b vanishes outside the paint): the coarse right-hand side then
    comes from those rows of P instead of a pass over all of P. ``sweeps``: of
    the coarse V-cycles; ``smoothing`` fine Jacobi sweeps of weight ``omega``.
    """
    if residual is None:
        residual = b if x0 is None else _residual(fine, x0, b)[0]
    top = levels[0]
    coarse_rhs = (block_product(top.r, residual) if support is None
                  else np.ascontiguousarray(top.p[support].T @ residual[support]))
    y = _coarse_cg(levels[1:], coarsest, coarse_rhs, steps, sweeps)
    x = np.zeros(b.shape) if x0 is None else np.array(x0, dtype=np.float64, order="C")
    block_product(top.p, y, out=x, accumulate=True)
    weight = top.scaled_inv_diag * (omega / top.omega)
    for _ in range(smoothing):
        x = (jacobi_sweep(fine.matrix, x, b, weight) if isinstance(fine, CompiledOperator)
             else x + (b - fine @ x) * weight)
    return x


def _coarse_cg(levels: list[_Level], coarsest: np.ndarray, rhs: np.ndarray, steps: int,
               sweeps: int) -> np.ndarray:
    """``steps`` CG iterations from 0 on ``levels[0].a y = rhs``, V-cycle preconditioned."""
    a = levels[0].a
    y = np.zeros_like(rhs)
    r = rhs.copy()
    z = v_cycle(levels, coarsest, r, sweeps)
    p = z.copy()
    rz = np.einsum("ij,ij->j", r, z)
    for step in range(steps):
        ap = block_product(a, p)
        pap = np.einsum("ij,ij->j", p, ap)
        alpha = np.divide(rz, pap, out=np.zeros_like(rz), where=pap > 0)
        y += p * alpha
        if step == steps - 1:
            break
        r -= ap * alpha
        z = v_cycle(levels, coarsest, r, sweeps)
        rz_new = np.einsum("ij,ij->j", r, z)
        beta = np.divide(rz_new, rz, out=np.zeros_like(rz), where=rz > 0)
        p = z + p * beta
        rz = rz_new
    return y


def coarse_inverse(dense: np.ndarray) -> np.ndarray:
    """Inverse of the coarsest operator, by Cholesky: a few ms at 400 x 400.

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


class _CoarseBase:
    """A coarse Laplacian ``P^T L P`` kept with its sorted positions and l1 row sums,
    so that a stroke's ``P^T L P + S`` (S: the paint's Galerkin term, a few
    aggregates) is a copy of the values plus S written at its positions, instead
    of a sparse sum and a conversion (~4 ms at 240k)."""

    def __init__(self, lap: sp.csr_matrix):
        lap = lap.tocsr()
        lap.sort_indices()
        self.matrix = lap
        self.l1 = np.asarray(abs(lap).sum(axis=1)).ravel()  # sum_j |a_ij| per row
        rows = np.repeat(np.arange(lap.shape[0], dtype=np.int64), np.diff(lap.indptr))
        self.keys = rows * lap.shape[1] + lap.indices  # sorted: rows, then sorted columns

    def plus(self, shift: sp.csr_matrix) -> tuple[sp.csr_matrix, np.ndarray]:
        """``lap + shift`` and a bound of its l1 row sums: the sum of the terms' (a
        larger l1 diagonal still keeps rho(D_l1^-1 A) <= 1)."""
        shift = sp.csr_matrix(shift)
        shift.sum_duplicates()  # (a no-op on a product's result) so positions are unique
        shift = shift.tocoo()
        keys = shift.row.astype(np.int64) * self.matrix.shape[1] + shift.col
        pos = np.minimum(np.searchsorted(self.keys, keys), len(self.keys) - 1)
        l1 = self.l1 + np.bincount(shift.row, np.abs(shift.data), minlength=len(self.l1))
        if not np.array_equal(self.keys[pos], keys):  # an entry outside L's pattern
            return (self.matrix + shift).tocsr(), l1
        data = self.matrix.data.copy()
        data[pos] += shift.data
        m = self.matrix
        return sp.csr_matrix((data, m.indices, m.indptr), shape=m.shape, copy=False), l1


def _diagonal_positions(matrix: sp.csr_matrix) -> np.ndarray:
    """Index into ``matrix.data`` of each diagonal entry (all must be stored)."""
    rows = np.repeat(np.arange(matrix.shape[0]), np.diff(matrix.indptr))
    pos = np.flatnonzero(rows == matrix.indices)
    if len(pos) != matrix.shape[0]:
        raise ValueError("every diagonal entry of the Laplacian must be stored")
    return pos


MAX_LEVELS = 10  # as pyamg's default
SMOOTHING_OMEGA = 4.0 / 3.0  # Jacobi weight of the prolongation smoother (pyamg's default)
AGGREGATION_SHIFT = 1e-2  # of the mean diagonal: keeps L + shift definite for aggregation


def smoothed_aggregation(lap: sp.csr_matrix, max_coarse: int
                         ) -> tuple[list[sp.csr_matrix], list[sp.csr_matrix]]:
    """Prolongators P_i and coarse Laplacians ``P_i^T L_i P_i`` of smoothed aggregation.

    pyamg's own pieces (symmetric strength, standard aggregation, fitted
    constant candidates, one weighted-Jacobi smoothing step of P), as its
    ``smoothed_aggregation_solver`` with our settings, but assembled here:
    that solver also forms Galerkin products of the shifted matrix, which
    are not the Laplacians a stroke needs (so they were formed twice), and
    estimates rho(D^-1 A) by Arnoldi per level; a few power steps do here.
    At 240k that halves the set-up (1.4 s before, measured).
    """
    from pyamg.aggregation.aggregate import standard_aggregation
    from pyamg.aggregation.tentative import fit_candidates
    from pyamg.strength import symmetric_strength_of_connection

    prolongators: list[sp.csr_matrix] = []
    laplacians: list[sp.csr_matrix] = []
    current = lap
    candidates = np.ones((lap.shape[0], 1))
    while current.shape[0] > max_coarse and len(prolongators) < MAX_LEVELS - 1:
        diag = current.diagonal()
        shift = AGGREGATION_SHIFT * max(float(diag.mean()), 1e-12)
        shifted = (current + sp.diags(np.full(current.shape[0], shift))).tocsr()
        strength = symmetric_strength_of_connection(shifted, theta=0.0)
        aggregates, _ = standard_aggregation(strength)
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


def _make_level(a: sp.csr_matrix, diag: np.ndarray, omega: float) -> _Level:
    """The fine level, damped Jacobi: there ``rho(D^-1 A) <= 2`` (Gershgorin), so
    any ``omega < 1`` keeps the cycle positive definite."""
    return _Level(a, (omega / np.where(diag > 0, diag, 1.0))[:, None], omega)


def _l1_level(a: sp.csr_matrix, l1: np.ndarray) -> _Level:
    """A coarse level smoothed by l1-Jacobi, ``omega / sum_j |a_ij|``.

    Coarse Galerkin operators need not be diagonally dominant, so plain Jacobi
    needs an estimate of rho(D^-1 A) (a power iteration per stroke, ~10 ms at
    240k); for any SPD matrix rho(D_l1^-1 A) <= 1, so omega < 2 is safe without
    one. Errors after each CG iteration matched the power-iteration damping
    within 0.005 at 65k, 240k (dove and the stand-in), for 1.33 <= omega <= 1.8.
    """
    return _Level(a, (L1_OMEGA / np.where(l1 > 0, l1, 1.0))[:, None], L1_OMEGA)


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
    """2-norm without BLAS: ``np.linalg.norm`` calls a threaded dot that stalled
    for ~4 ms a call on the shared machine (200 ms of a 280 ms ``prepare``)."""
    return float(np.sqrt(np.einsum("i,i->", v, v)))


def v_cycle(levels: list[_Level], coarsest: np.ndarray, b: np.ndarray,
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


def hybrid_cycle(levels: list[_Level], coarsest: np.ndarray, b: np.ndarray,
                 sweeps: int = 1) -> np.ndarray:
    """Additive at the finest level, V-cycle below: ``w D^-1 b + P V(R b)``.

    A sum of two symmetric positive definite operators, so still a valid CG
    preconditioner, and it needs no fine-level mat-vec (see the module notes).
    """
    return hybrid_cycle_and_dot(levels, coarsest, b, sweeps)[0]


def hybrid_cycle_and_dot(levels: list[_Level], coarsest: np.ndarray, b: np.ndarray,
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
