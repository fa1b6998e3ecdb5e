"""Helpers of the solver tests: paint and right-hand sides, exact influences by LU."""

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla


def paint_of(n, strokes):
    """Paint (N,) and right-hand sides (N, C) of disjoint strokes, one per column."""
    paint, rhs = np.zeros(n), np.zeros((n, len(strokes)))
    for c, s in enumerate(strokes):
        paint[s], rhs[s, c] = 1.0, 1.0
    return paint, rhs


def direct(laplacian, strokes):
    """Exact influences (C, N) by sparse LU, every component painted."""
    paint, rhs = paint_of(laplacian.shape[0], strokes)
    return spla.splu((laplacian + sp.diags(paint)).tocsc()).solve(rhs).T
