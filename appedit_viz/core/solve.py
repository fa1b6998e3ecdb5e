"""Solvers for the influence functions: one SPD system, many right-hand sides.

All constraints are solved together: the conjugate-gradient recurrences of
each column run in lockstep and share one sparse matrix-matrix product per
iteration. Preconditioners: ``jacobi`` (the paper's) or ``amg`` (pyamg
smoothed aggregation, the multigrid the paper names as future work).
``direct`` (sparse LU) is for small systems and for checking.

Every iteration can report a preview and honours cancellation; a previous
solution can be passed as the start (warm start after a new stroke).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from appedit_viz.core.progress import Progress, as_progress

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


def relative_residuals(matrix, solution, rhs) -> np.ndarray:
    norms = np.linalg.norm(rhs, axis=0)
    norms[norms == 0] = 1.0
    return np.linalg.norm(rhs - matrix @ solution, axis=0) / norms


def block_pcg(matrix, rhs, precondition, tol, maxiter, x0, preview, prog):
    """Preconditioned CG, one independent recurrence per column, in lockstep."""
    n, c = rhs.shape
    x = np.zeros((n, c)) if x0 is None else np.array(x0, dtype=np.float64, copy=True)
    r = rhs - matrix @ x
    bnorm = np.linalg.norm(rhs, axis=0)
    bnorm[bnorm == 0] = 1.0
    iterations = np.zeros(c, dtype=np.int64)
    current = np.linalg.norm(r, axis=0) / bnorm
    active = current > tol
    if not active.any():
        return x, iterations
    z = precondition(r)
    p = z.copy()
    rz = np.einsum("ij,ij->j", r, z)
    for it in range(1, maxiter + 1):
        prog.check()
        a = np.flatnonzero(active)
        ap = matrix @ p[:, a]
        step = rz[a] / np.einsum("ij,ij->j", p[:, a], ap)
        x[:, a] += p[:, a] * step
        r[:, a] -= ap * step
        iterations[a] += 1
        rel = np.linalg.norm(r[:, a], axis=0) / bnorm[a]
        current[a] = rel
        if preview is not None:
            preview(it, x, current.copy())
        still = rel > tol
        active[a[~still]] = False
        if not active.any():
            break
        a = np.flatnonzero(active)
        z_a = precondition(r[:, a])
        rz_new = np.einsum("ij,ij->j", r[:, a], z_a)
        p[:, a] = z_a + p[:, a] * (rz_new / rz[a])
        rz[a] = rz_new
    return x, iterations
