"""Block preconditioned conjugate gradients: one SPD system, many right-hand sides.

All constraints are solved together: the CG recurrences of the columns run
in lockstep and share one sparse matrix-matrix product per iteration.
``solve`` picks a preconditioner by name: ``jacobi`` (the paper's) or
``pyamg`` (pyamg's smoothed aggregation, rebuilt for every matrix); ``direct``
(sparse LU) is for small systems and for checking. The multigrid that is
built once per graph and reused across strokes is ``multigrid.py``.

Every iteration can report a preview and honours cancellation; a previous
solution can be passed as the start.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from appedit_viz.core.choices import DEFAULT_TOL
from appedit_viz.core.kernels import (
    SMALL_BLOCK,
    CompiledOperator,
    cg_update,
    column_dots,
    gather_rows,
    new_direction,
)
from appedit_viz.core.progress import Progress, as_progress
from appedit_viz.core.solvers.convergence import ConvergenceReport

MATRIX_METHODS = ("pyamg", "jacobi", "direct")  # what ``solve`` takes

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
    """M^-1 applied to an (M, C) block: ``jacobi`` or ``pyamg``."""
    if kind == "jacobi":
        inv_diag = 1.0 / matrix.diagonal()
        return lambda r: r * inv_diag[:, None]
    if kind == "pyamg":
        import pyamg

        hierarchy = pyamg.smoothed_aggregation_solver(matrix, symmetry="hermitian", max_coarse=500)
        cycle = hierarchy.aspreconditioner(cycle="V")
        return lambda r: np.column_stack([cycle @ r[:, c] for c in range(r.shape[1])])
    raise ValueError(f"unknown preconditioner '{kind}'")


def default_maxiter(n: int) -> int:
    """Iteration cap when the caller gives none: generous, it only stops a stalled solve."""
    return max(1000, 10 * int(np.sqrt(n)))


def solve(
    matrix: sp.csr_matrix,
    rhs: np.ndarray,
    method: str = "pyamg",
    tol: float = DEFAULT_TOL,
    maxiter: int | None = None,
    x0: np.ndarray | None = None,
    preview: PreviewCallback | None = None,
    progress: Progress | None = None,
    stop: StopRule | None = None,
) -> SolveResult:
    """Solve ``matrix @ X = rhs`` to relative residual ``tol`` per column
    (``stop``: see ``block_pcg``; ``converged`` then says whether it stopped short)."""
    if method not in MATRIX_METHODS:
        raise ValueError(f"unknown method '{method}', choose from {', '.join(MATRIX_METHODS)}")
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
    operator = _compiled_operator(matrix)
    solution, iterations = block_pcg(
        operator, rhs, precondition, tol, maxiter or default_maxiter(len(rhs)), x0, preview, prog,
        stop=stop,
    )
    res = relative_residuals(matrix, solution, rhs)
    return SolveResult(solution, iterations, res, bool(np.all(res <= tol * 10)),
                       time.perf_counter() - t0, setup)


def _compiled_operator(matrix):
    """``matrix`` with the fused compiled products where its type allows (float64 CSR)
    and it is not small (``SMALL_BLOCK`` entries): each CG step is then one pass over
    A's entries and two over the blocks."""
    if (sp.issparse(matrix) and matrix.format == "csr" and matrix.dtype == np.float64
            and matrix.nnz >= SMALL_BLOCK):
        return CompiledOperator(matrix)
    return matrix


def rows(x: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``x[index]`` for an (n, C) block, compiled over two threads (``gather_rows``):
    fancy indexing of a C-ordered block is far slower than a gather."""
    return gather_rows(x, index)


def relative_residuals(matrix, solution, rhs) -> np.ndarray:
    return relative_difference(rhs, matrix @ solution)


def relative_difference(rhs: np.ndarray, product: np.ndarray) -> np.ndarray:
    """``||rhs - product|| / ||rhs||`` per column (1 for a zero column's norm)."""
    norms = column_norms(rhs)
    norms[norms == 0] = 1.0
    return column_norms(rhs - product) / norms


def column_norms(x: np.ndarray) -> np.ndarray:
    """2-norm of each column of an (n, C) block, by the compiled ``column_dots``
    (``np.linalg.norm(x, axis=0)`` and ``einsum`` reduce across the rows' stride)."""
    return np.sqrt(column_dots(x, x))


def residual(matrix, x: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``b - A x`` and its squared column norms (one pass for a compiled operator)."""
    if isinstance(matrix, CompiledOperator):
        return matrix.residual(x, b)
    r = b - matrix @ x
    return r, np.einsum("ij,ij->j", r, r)


StopRule = Callable[[int, np.ndarray], bool]  # (iteration, relative residuals) -> stop now


def block_pcg(matrix, rhs, precondition, tol, maxiter, x0, preview, prog, residual0=None,
              overwrite_x0: bool = False, stop: StopRule | None = None,
              preview_start: bool = False):
    """Preconditioned CG, one independent recurrence per column, in lockstep.

    Converged columns drop out; while all columns are active the block is
    updated in place, without the copies that column selection costs.
    ``residual0``: ``rhs - matrix @ x0`` if the caller has it; ``overwrite_x0``:
    iterate in ``x0`` itself (a float64 C-ordered block the caller gives up).
    A preconditioner with a ``with_dot`` method returns ``z`` and ``r^T z`` in one pass.
    ``stop(it, residuals)`` returning True ends the iteration early (unconverged columns
    then keep their iterate: the caller continues from it with another solver).
    ``preview_start``: preview the start too (iteration 0), for a start that is itself an
    approximation worth showing before the first iteration ends.
    """
    n, c = rhs.shape
    if x0 is None:
        x = np.zeros((n, c))
    elif overwrite_x0 and x0.dtype == np.float64 and x0.flags.c_contiguous:
        x = x0
    else:
        x = np.array(x0, dtype=np.float64, copy=True)
    if residual0 is not None:
        r = np.array(residual0, dtype=np.float64, copy=True)
        current = column_norms(r)
    elif x0 is None:
        r = rhs.copy()
        current = column_norms(r)
    else:
        r, squares = residual(matrix, x, rhs)
        current = np.sqrt(squares)
    bnorm = column_norms(rhs)
    bnorm[bnorm == 0] = 1.0
    iterations = np.zeros(c, dtype=np.int64)
    current /= bnorm
    active = current > tol
    report = ConvergenceReport(prog, tol)
    if preview is not None and preview_start:
        preview(0, x, current.copy())
    if not active.any():
        report(0, float(current.max(initial=0.0)), final=True)
        return x, iterations
    prog.check()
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
        report(it, float(current.max()), final=current.max() <= tol or it == maxiter)
        active[a[rel <= tol]] = False
        if not active.any() or (stop is not None and stop(it, current)):
            break
        prog.check()  # the preconditioner is half an iteration's cost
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
