"""Compiled kernels of the solver: fused CG updates and sparse products on blocks.

numba, compiled on first use and cached on disk. Each kernel loads on its
first call (``jit()``), so a one-shot run loads only those it uses;
``compiled()`` loads them all and is called from the multigrid set-up, so no
load or compile is ever inside a stroke. The
products walk a row's entries once for up to 4 columns (scipy walks the
columns of a block one at a time) and large ones run over two row halves,
the second in a helper thread: the kernels release the GIL, and the products
are bound by the core's instructions rather than by gathers, so a second
core helps (docs/performance.md, "Measurements behind design choices").
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np
import scipy.sparse as sp

from appedit_viz.core.threads import helper_thread, usable_cores

_KERNELS = None
_WARMED = False


def jit():
    """The kernel module (``_jit``), imported on first use without touching a kernel:
    each kernel then loads from numba's disk cache on its first call, for the types
    of that call, so a run loads only the kernels it uses (a one-shot Jacobi solve
    never loads the multigrid's)."""
    global _KERNELS
    if _KERNELS is None:
        from appedit_viz.core import _jit

        _KERNELS = _jit
    return _KERNELS


def compiled():
    """The kernels, every one loaded from numba's disk cache (compiled on a
    machine's first run) for the types the solver uses: the multigrid set-up
    calls it, so no load or compile ever lands inside a stroke.

    For the CG updates numpy needs about ten passes over the (n, C) blocks per
    iteration, together as costly as the mat-vec; these need two.
    """
    global _WARMED
    kernels = jit()
    if not _WARMED:
        block, column = np.zeros((2, 1)), np.zeros(1)
        kernels.cg_update(block, block.copy(), block.copy(), block.copy(), column)
        kernels.new_direction(block, block.copy(), column)
        kernels.column_dots(block, block, column.copy())
        at = np.zeros(1, np.int64)
        kernels.scale_offset_clamp(block, block, at, block, at, column, column, at,
                                   block.copy())
        _warm_fused(kernels, sp.identity(2, format="csr"), block, column)
        _WARMED = True
    return kernels


def _warm_fused(_jit, eye: sp.csr_matrix, block: np.ndarray, column: np.ndarray) -> None:
    """Load the fused products for the types the solver passes (float64 throughout)."""
    ptr, idx = eye.indptr, eye.indices
    _jit.spmm_dot(ptr, idx, eye.data, block, block.copy(), block, column.copy())
    _jit.spmm_residual(ptr, idx, eye.data, block, block, block.copy(), column.copy())
    _jit.spmm_sweep(ptr, idx, eye.data, block, block, block, block, block.copy())
    _jit.gather_rows(block, np.zeros(2, np.int64), block.copy())
    for out in (np.zeros((2, 2)), np.zeros((2, 4))[:, :2]):  # a whole block, a half's columns
        _jit.gather_rows_transposed(block, np.zeros(2, np.int64), out)
        _jit.mark_moved(out, out, 0.0, np.zeros(2, dtype=np.bool_))
        _jit.copy_columns(out, out.copy(), np.zeros(1, dtype=np.int64))
    _jit.spmm(ptr, idx, eye.data, block, block.copy(), True)
    _jit.spmm_jacobi_dot(ptr, idx, eye.data, block, block.copy(), block, block, column.copy())
    add_in_pattern(eye.copy(), column.copy(), eye)  # a stroke's coarse terms (32-bit pattern)
    reverse_cuthill_mckee(eye)  # the set-up's walks (32-bit patterns)
    standard_aggregates(eye)
    component_labels(eye)


def add_in_pattern(matrix: sp.csr_matrix, l1: np.ndarray, term: sp.csr_matrix) -> bool:
    """``matrix.data += term`` and ``l1 += term``'s row sums of ``|entries|``, in place, if
    every entry of ``term`` (CSR, no duplicates) is in ``matrix``'s pattern (sorted
    rows); False, nothing written, otherwise. Entries are found by one walk along
    each row (for a term with sorted rows): no key array of the whole pattern is
    searched, nor one of the term made."""
    kernels = jit()
    t_ptr, t_idx = term.indptr.astype(np.int64), term.indices.astype(np.int64)
    pos = np.empty(term.nnz, dtype=np.int64)
    if not kernels.pattern_positions(matrix.indptr, matrix.indices, t_ptr, t_idx, pos):
        return False
    kernels.add_at_positions(matrix.data, l1, t_ptr, np.asarray(term.data, np.float64), pos)
    return True


SPLIT_NNZ = 200_000  # products with more entries run over two row halves, one in a helper


def _helper():
    """The split products' helper thread for the calling thread's priority."""
    return helper_thread("spmm")


def block_product(matrix: sp.csr_matrix, x: np.ndarray, out: np.ndarray | None = None,
                  accumulate: bool = False) -> np.ndarray:
    """``matrix @ x`` for an (n, C) block by the compiled kernel, into ``out`` if given
    (``accumulate``: ``out += matrix @ x``).

    scipy's SpMM walks the columns of x one at a time; the kernel walks a
    row's entries once for up to 4 columns, and large products run over two
    row halves (split at half the entries), the second in a helper thread
    (the kernel releases the GIL). The products are bound by instructions,
    not gathers, so the split gains more than the fused walk alone.
    """
    if x.dtype != matrix.dtype:  # the kernel is compiled for matching types only
        product = matrix @ x
        if out is None:
            return product
        if accumulate:
            out += product
        else:
            out[...] = product
        return out
    x = np.ascontiguousarray(x)
    if out is None:
        out, accumulate = np.empty((matrix.shape[0], x.shape[1]), dtype=x.dtype), False
    spmm = jit().spmm
    ptr, idx, val = matrix.indptr, matrix.indices, matrix.data

    def rows(lo: int, hi: int) -> None:
        spmm(ptr[lo:hi + 1], idx, val, x, out[lo:hi], accumulate)

    _in_halves(_entry_split(matrix), matrix.shape[0], rows)
    return out


def product_and_dot(matrix: sp.csr_matrix, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(M x, sum_i x_i * (M x)_i per column)`` for a square M: CG's ``A p`` and
    ``p^T A p`` in one pass, instead of a separate einsum over both blocks."""
    x = np.ascontiguousarray(x, dtype=matrix.dtype)
    out = np.empty_like(x)
    return out, _fused_with_dots(matrix, jit().spmm_dot, x, out, (out, x))


def jacobi_plus_product(matrix: sp.csr_matrix, y: np.ndarray, scale: np.ndarray,
                        r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(z, r^T z per column)`` with ``z = scale * r + M y`` in r's type: the
    hybrid cycle's last step (Jacobi term plus prolongated coarse correction)
    and CG's ``r^T z`` in one pass instead of four."""
    r = np.ascontiguousarray(r)
    y = np.ascontiguousarray(y, dtype=matrix.dtype)
    out = np.empty_like(r)
    return out, _fused_with_dots(matrix, jit().spmm_jacobi_dot, y, out, (out, scale, r))


def residual(matrix: sp.csr_matrix, x: np.ndarray, b: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """``(b - M x, its squared column norms)`` in one pass."""
    x = np.ascontiguousarray(x, dtype=matrix.dtype)
    b = np.ascontiguousarray(b, dtype=matrix.dtype)
    out = np.empty_like(b)
    return out, _fused_with_dots(matrix, jit().spmm_residual, x, out, (b, out))


def _fused_with_dots(matrix: sp.csr_matrix, kernel: Callable, x: np.ndarray, out: np.ndarray,
                     row_blocks: tuple[np.ndarray, ...]) -> np.ndarray:
    """Per-column dots of the fused ``kernel(M's rows, x, *row_blocks' rows, dots)``,
    run over the row halves of ``matrix`` (``row_blocks`` in the kernel's order)."""
    ptr, idx, val = matrix.indptr, matrix.indices, matrix.data
    return _halves_with_dots(matrix, out, lambda lo, hi, dots: kernel(
        ptr[lo:hi + 1], idx, val, x, *[block[lo:hi] for block in row_blocks], dots))


def _halves_with_dots(matrix: sp.csr_matrix, out: np.ndarray,
                      rows: Callable[[int, int, np.ndarray], None]) -> np.ndarray:
    """Run a fused kernel ``rows(lo, hi, dots)`` over the row halves of ``matrix``,
    each half summing its per-column dots into its own array; their sum."""
    def half(lo: int, hi: int) -> np.ndarray:
        dots = np.zeros(out.shape[1])
        rows(lo, hi, dots)
        return dots

    return sum(_in_halves(_entry_split(matrix), len(out), half))


def jacobi_sweep(matrix: sp.csr_matrix, x: np.ndarray, b: np.ndarray,
                 weight: np.ndarray) -> np.ndarray:
    """``x + weight * (b - M x)`` (weight: (n, 1)) as a new block, in one pass."""
    x = np.ascontiguousarray(x, dtype=matrix.dtype)
    b = np.ascontiguousarray(b, dtype=matrix.dtype)
    weight = np.ascontiguousarray(weight, dtype=matrix.dtype)
    out = np.empty_like(x)
    kernel = jit().spmm_sweep
    ptr, idx, val = matrix.indptr, matrix.indices, matrix.data

    def rows(lo: int, hi: int) -> None:
        kernel(ptr[lo:hi + 1], idx, val, x, x[lo:hi], b[lo:hi], weight[lo:hi], out[lo:hi])

    _in_halves(_entry_split(matrix), len(out), rows)
    return out


def gather_rows(x: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``x[index]`` for an (n, C) float64 block, over two halves of ``index``
    (what every preview pays to show the solver's iterate)."""
    if x.ndim != 2 or x.dtype != np.float64 or index.dtype != np.int64:
        return np.take(x, index, axis=0)
    x = np.ascontiguousarray(x)
    out = np.empty((len(index), x.shape[1]))
    kernel = jit().gather_rows

    def rows(lo: int, hi: int) -> None:
        kernel(x, index[lo:hi], out[lo:hi])

    _in_halves(_element_split(out), len(out), rows)
    return out


def gather_rows_transposed(x: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``x[index].T`` as a C-ordered (C, len(index)) array, in one pass over two halves
    of ``index`` (a preview's (C, N) influences from the solver's (n, C) iterate):
    a gather and then a transposing copy read and write the block twice, the second
    time across its rows' stride."""
    if x.ndim != 2 or x.dtype != np.float64 or index.dtype != np.int64:
        return np.ascontiguousarray(np.take(x, index, axis=0).T)
    x = np.ascontiguousarray(x)
    out = np.empty((x.shape[1], len(index)))
    kernel = jit().gather_rows_transposed

    def columns(lo: int, hi: int) -> None:
        kernel(x, index[lo:hi], out[:, lo:hi])

    _in_halves(_element_split(out.T), len(index), columns)
    return out


def moved_columns(values: np.ndarray, shown: np.ndarray, tolerance: float) -> np.ndarray:
    """Indices of the columns of two (C, N) float64 blocks that differ somewhere by more
    than ``tolerance``, in one pass over two halves of the columns (a preview's moved
    entries: numpy's differences, magnitudes and comparisons are four passes)."""
    if values.dtype != np.float64 or shown.dtype != np.float64 or values.ndim != 2:
        return np.flatnonzero((np.abs(values - shown) > tolerance).any(axis=0))
    moved = np.zeros(values.shape[1], dtype=np.bool_)
    kernel = jit().mark_moved

    def columns(lo: int, hi: int) -> None:
        kernel(values[:, lo:hi], shown[:, lo:hi], tolerance, moved[lo:hi])

    _in_halves(_element_split(values.T), values.shape[1], columns)
    return np.flatnonzero(moved)


def copy_columns(values: np.ndarray, shown: np.ndarray, columns: np.ndarray) -> None:
    """``shown[:, columns] = values[:, columns]`` for two (C, N) blocks, in one compiled
    pass (numpy gathers the (C, k) columns into a new array, then scatters it)."""
    if values.dtype != np.float64 or shown.dtype != np.float64 or values.ndim != 2 \
            or columns.dtype != np.int64:
        shown[:, columns] = values[:, columns]
        return
    jit().copy_columns(values, shown, columns)


# Blocks below this many elements are updated by numpy: its passes over them cost
# microseconds, less than loading a kernel from the cache in a short-lived process.
SMALL_BLOCK = 30_000


def cg_update(x: np.ndarray, r: np.ndarray, p: np.ndarray, ap: np.ndarray,
              step: np.ndarray) -> np.ndarray:
    """``x += step p; r -= step ap`` in place, over two row halves; returns ``|r|^2``."""
    if x.size < SMALL_BLOCK:
        x += step * p
        r -= step * ap
        return np.einsum("ij,ij->j", r, r)
    kernel = jit().cg_update

    def rows(lo: int, hi: int) -> np.ndarray:
        return kernel(x[lo:hi], r[lo:hi], p[lo:hi], ap[lo:hi], step)

    return sum(_in_halves(_element_split(x), len(x), rows))


def column_dots(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``sum_i a_iq b_iq`` for each column q of two (n, C) float64 blocks, over two
    row halves (``np.einsum`` reduces across the rows' stride, several times slower)."""
    if a.ndim != 2 or a.dtype != np.float64 or b.dtype != np.float64 or a.size < SMALL_BLOCK:
        return np.einsum("ij,ij->j", a, b)
    a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
    kernel = jit().column_dots

    def rows(lo: int, hi: int) -> np.ndarray:
        out = np.zeros(a.shape[1])
        kernel(a[lo:hi], b[lo:hi], out)
        return out

    return sum(_in_halves(_element_split(a), len(a), rows))


def scale_offset_clamp(old: np.ndarray, factors: np.ndarray, factor_of: np.ndarray,
                       offsets: np.ndarray, offset_of: np.ndarray, lows: np.ndarray,
                       highs: np.ndarray, cols: np.ndarray, out: np.ndarray) -> None:
    """``out[:, cols] = clip(old * factors[:, factor_of] + offsets[:, offset_of])`` where
    changed (index -1: no such term), in one pass over two row halves: numpy needed
    a fresh (N, T) array per step (exp, product, sum, comparison, clip, where) and
    their page faults (see ``EditPlan``)."""
    kernel = jit().scale_offset_clamp

    def rows(lo: int, hi: int) -> None:
        kernel(old[lo:hi], factors[lo:hi], factor_of, offsets[lo:hi], offset_of, lows, highs,
               cols, out[lo:hi])

    _in_halves(_element_split(old), len(old), rows)


def new_direction(p: np.ndarray, z: np.ndarray, beta: np.ndarray) -> None:
    """``p = z + beta p`` in place, over two row halves."""
    if p.size < SMALL_BLOCK:
        p *= beta
        p += z
        return
    kernel = jit().new_direction

    def rows(lo: int, hi: int) -> None:
        kernel(p[lo:hi], z[lo:hi], beta)

    _in_halves(_element_split(p), len(p), rows)


SPLIT_ELEMENTS = 200_000  # elementwise kernels on larger blocks run over two halves


def _entry_split(matrix: sp.csr_matrix) -> int:
    """Row at which a product splits into halves of equal entries; 0: no split."""
    if matrix.nnz < SPLIT_NNZ or _cores() < 2:
        return 0
    ptr = matrix.indptr  # the half in its own type: a Python int would convert all of ptr
    return int(np.searchsorted(ptr, ptr.dtype.type(matrix.nnz // 2)))


def _element_split(block: np.ndarray) -> int:
    return len(block) // 2 if block.size >= SPLIT_ELEMENTS and _cores() >= 2 else 0


def _in_halves(mid: int, n: int, rows: Callable[[int, int], object]) -> list:
    """``rows(0, mid)`` here and ``rows(mid, n)`` in the helper thread (all rows
    here when ``mid`` is 0); the results of both."""
    if mid <= 0 or mid >= n:
        return [rows(0, n)]
    job = _helper().submit(rows, mid, n)
    try:
        first = rows(0, mid)
    finally:
        second = job.result()
    return [first, second]


@functools.cache
def _cores() -> int:
    return usable_cores()


class CompiledOperator:
    """A CSR matrix whose ``@`` on (n, C) blocks is ``block_product`` (see there)."""

    def __init__(self, matrix: sp.csr_matrix):
        self.matrix = matrix
        self.shape = matrix.shape

    def __matmul__(self, x: np.ndarray) -> np.ndarray:
        return self.matrix @ x if x.ndim != 2 else block_product(self.matrix, x)

    def product_and_dot(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return product_and_dot(self.matrix, x)

    def residual(self, x: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return residual(self.matrix, x, b)

    def diagonal(self) -> np.ndarray:
        return self.matrix.diagonal()


# -- graph set-up without the GIL ---------------------------------------------------------
# scipy's reverse Cuthill-McKee and connected components and pyamg's aggregation are
# compiled too, but hold the GIL for their whole walk (tens of ms at 240k nodes), so
# the GUI thread stalls behind a rebuild's worker; these make the same walks without it.
def reverse_cuthill_mckee(matrix: sp.csr_matrix) -> np.ndarray:
    """scipy's ``reverse_cuthill_mckee(matrix, symmetric_mode=True)``, the same
    permutation (its seeds: nodes by ``np.argsort`` of the same degrees), GIL released
    for the walk. ``matrix``: CSR with a symmetric pattern."""
    indptr, indices = matrix.indptr, matrix.indices
    degree = np.empty(matrix.shape[0], dtype=indices.dtype)
    kernels = jit()
    kernels.row_degrees(indptr, indices, degree)
    order = np.zeros(matrix.shape[0], dtype=indices.dtype)
    kernels.cuthill_mckee(indptr, indices, degree, np.argsort(degree), order)
    return order[::-1]


def component_labels(matrix: sp.csr_matrix) -> tuple[int, np.ndarray]:
    """Connected components of a symmetric pattern: their number and each node's label
    (int32), numbered in order of each component's first node."""
    labels = np.empty(matrix.shape[0], dtype=np.int32)
    count = jit().component_labels(matrix.indptr, matrix.indices, labels)
    return int(count), labels


def standard_aggregates(matrix: sp.csr_matrix) -> tuple[np.ndarray, np.ndarray, int]:
    """pyamg's standard aggregation of a symmetric pattern (its ``amg_core`` walk):
    each node's aggregate (-1: isolated), the node that started each aggregate, and
    their number. Index arrays in the type of ``matrix.indptr``, as pyamg's."""
    n = matrix.shape[0]
    labels = np.empty(n, dtype=matrix.indptr.dtype)
    roots = np.empty(n, dtype=matrix.indptr.dtype)
    count = jit().standard_aggregates(matrix.indptr, matrix.indices, labels, roots)
    return labels, roots[:count], int(count)
