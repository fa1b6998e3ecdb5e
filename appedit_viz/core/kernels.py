"""Compiled kernels of the solver: fused CG updates and sparse products on blocks.

numba, compiled on first use and cached on disk (``compiled()`` is called
from the multigrid set-up, so the compile is never inside a stroke). The
products walk a row's entries once for up to 4 columns (scipy walks the
columns of a block one at a time) and large ones run over two row halves,
the second in a helper thread: the kernels release the GIL, and at 240k the
products are bound by gather latency, which a second core does hide.
"""

from __future__ import annotations

import functools
import os

import numpy as np
import scipy.sparse as sp

_KERNELS = None


def compiled():
    """The kernels (``_jit``), loaded from numba's disk cache (compiled on a
    machine's first run) for the types the solver uses, before any stroke.

    For the CG updates numpy needs ~10 passes over the (n, C) blocks per
    iteration (16 ms at 240k x 3, as much as the mat-vec); these need two
    (about 2 ms).
    """
    global _KERNELS
    if _KERNELS is None:
        from appedit_viz.core import _jit

        for dtype in (np.float32, np.float64):
            tiny = sp.identity(2, dtype=dtype, format="csr")
            _jit.spmm(tiny.indptr, tiny.indices, tiny.data, np.ones((2, 1), dtype),
                      np.zeros((2, 1), dtype), False)
        block, column = np.zeros((2, 1)), np.zeros(1)
        _jit.cg_update(block, block.copy(), block.copy(), block.copy(), column)
        _jit.new_direction(block, block.copy(), column)
        _KERNELS = _jit
    return _KERNELS


SPLIT_NNZ = 200_000  # products with more entries run over two row halves, one in a helper
_HELPER = None


def _helper():
    """The one helper thread of the split products (a pool of one, started once)."""
    global _HELPER
    if _HELPER is None:
        from concurrent.futures import ThreadPoolExecutor

        _HELPER = ThreadPoolExecutor(1, thread_name_prefix="spmm")
    return _HELPER


def block_product(matrix: sp.csr_matrix, x: np.ndarray, out: np.ndarray | None = None,
                  accumulate: bool = False) -> np.ndarray:
    """``matrix @ x`` for an (n, C) block by the compiled kernel, into ``out`` if given
    (``accumulate``: ``out += matrix @ x``).

    scipy's SpMM walks the columns of x one at a time; the kernel walks a
    row's entries once for up to 4 columns, and large products run over two
    row halves (split at half the entries), the second in a helper thread
    (the kernel releases the GIL). At 240k x 3 the fine operator took 9.0 ms
    in scipy, 7.6 ms in the kernel and 5.1 ms split (medians, measured); the
    products are gather-latency bound, so a second core helps.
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
    kernel = compiled().spmm
    ptr, idx, val = matrix.indptr, matrix.indices, matrix.data
    if matrix.nnz < SPLIT_NNZ or (_cores() < 2):
        kernel(ptr, idx, val, x, out, accumulate)
        return out
    mid = int(np.searchsorted(ptr, matrix.nnz // 2))
    job = _helper().submit(kernel, ptr[mid:], idx, val, x, out[mid:], accumulate)
    kernel(ptr[:mid + 1], idx, val, x, out[:mid], accumulate)
    job.result()
    return out


@functools.cache
def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
        os.cpu_count() or 1)


class CompiledOperator:
    """A CSR matrix whose ``@`` on (n, C) blocks is ``block_product`` (see there)."""

    def __init__(self, matrix: sp.csr_matrix):
        self.matrix = matrix
        self.shape = matrix.shape

    def __matmul__(self, x: np.ndarray) -> np.ndarray:
        return self.matrix @ x if x.ndim != 2 else block_product(self.matrix, x)

    def diagonal(self) -> np.ndarray:
        return self.matrix.diagonal()
