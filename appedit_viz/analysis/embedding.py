"""Coordinates of every sample in appearance space, for the embedding view.

``pca``: the feature vectors are already principal components (largest
variance first, core/features.py), so any three of their columns are PCA axes.
``spectral``: the leading non-trivial eigenvectors of the graph's normalised
Laplacian ``I - D^-1/2 Z D^-1/2`` (Laplacian eigenmaps), which lays the
appearance graph out so that strongly joined samples sit together and
components fall apart, i.e. what propagation "sees". Solved with LOBPCG and a
pyamg preconditioner, which scales to 250k samples where shift-invert LU
would fill in.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import lobpcg

from appedit_viz.core.graph import AppearanceGraph

METHODS = ("pca", "spectral")
DENSE_LIMIT = 1500  # below this, a dense eigendecomposition is faster and exact


def pca_coordinates(vectors: np.ndarray, axes: tuple[int, ...]) -> np.ndarray:
    """Columns ``axes`` of the (N, D) feature vectors; ValueError on a bad axis."""
    v = np.asarray(vectors)
    bad = [a for a in axes if not 0 <= a < v.shape[1]]
    if bad:
        raise ValueError(f"PCA axes {bad} outside [0, {v.shape[1] - 1}]")
    return np.ascontiguousarray(v[:, list(axes)], dtype=np.float32)


def normalised_laplacian(weights: sp.spmatrix) -> tuple[sp.csr_matrix, np.ndarray]:
    """``I - D^-1/2 Z D^-1/2`` and ``d^1/2`` (the trivial eigenvector)."""
    z = sp.csr_matrix(weights, dtype=np.float64)
    d = np.asarray(z.sum(axis=1)).ravel()
    inv_sqrt = 1.0 / np.sqrt(np.maximum(d, 1e-300))
    scaled = sp.diags(inv_sqrt) @ z @ sp.diags(inv_sqrt)
    lap = (sp.identity(z.shape[0], format="csr") - scaled).tocsr()
    return lap, np.sqrt(d)


def spectral_embedding(graph: AppearanceGraph, dims: int = 3, seed: int = 0,
                       tol: float = 1e-4, maxiter: int = 300) -> tuple[np.ndarray, np.ndarray]:
    """(N, dims) coordinates and their eigenvalues (smallest non-trivial first).

    Coordinates are ``D^-1/2 v`` (the random-walk eigenvectors), each scaled to
    unit maximum magnitude so axes are comparable.
    """
    node_of = getattr(graph, "node_of", None)
    if node_of is not None:  # a SampleGraph: embed its nodes, every sample takes its node's
        coords, vals = spectral_embedding(graph.nodes, dims, seed, tol, maxiter)
        return coords[node_of], vals
    n = graph.n_samples
    if n <= dims + 1:
        raise ValueError(f"a spectral embedding in {dims}-D needs more than {dims + 1} samples")
    lap, sqrt_d = normalised_laplacian(graph.weights)
    if n <= DENSE_LIMIT:
        vals, vecs = np.linalg.eigh(lap.toarray())
        vals, vecs = vals[: dims + 1], vecs[:, : dims + 1]
    else:
        vals, vecs = _lobpcg(lap, sqrt_d, dims + 1, seed, tol, maxiter)
    coords = vecs[:, 1:] / np.maximum(sqrt_d, 1e-300)[:, None]
    coords /= np.maximum(np.abs(coords).max(axis=0), 1e-300)
    return coords.astype(np.float32), vals[1:]


def _lobpcg(lap, sqrt_d, k, seed, tol, maxiter):
    import pyamg

    rng = np.random.default_rng(seed)
    x = rng.standard_normal((lap.shape[0], k))
    x[:, 0] = sqrt_d  # the exact trivial eigenvector speeds convergence
    shifted = (lap + 1e-5 * sp.identity(lap.shape[0])).tocsr()
    ml = pyamg.smoothed_aggregation_solver(shifted, symmetry="hermitian", max_coarse=500)
    vals, vecs = lobpcg(lap, x, M=ml.aspreconditioner(), tol=tol, maxiter=maxiter,
                        largest=False)
    order = np.argsort(vals)
    return vals[order], vecs[:, order]


def normalise_coordinates(coords: np.ndarray) -> np.ndarray:
    """Centre on the median and scale each axis to about [-1, 1] (robust to outliers)."""
    c = np.asarray(coords, dtype=np.float64)
    centre = np.median(c, axis=0)
    span = np.quantile(np.abs(c - centre), 0.995, axis=0)
    return ((c - centre) / np.maximum(span, 1e-12)).astype(np.float32)


def rotation(yaw: float, pitch: float) -> np.ndarray:
    """3x3 rotation: ``yaw`` about the vertical axis, then ``pitch`` about the horizontal."""
    cy, sy, cp, sp_ = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    r_yaw = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
    r_pitch = np.array([[1.0, 0.0, 0.0], [0.0, cp, -sp_], [0.0, sp_, cp]])
    return r_pitch @ r_yaw


def project(coords: np.ndarray, yaw: float = 0.0, pitch: float = 0.0) -> tuple[np.ndarray,
                                                                           np.ndarray]:
    """2-D or 3-D normalised coordinates -> (N, 2) view-plane positions and (N,) depth."""
    c = np.asarray(coords, dtype=np.float64)
    if c.shape[1] == 2:
        return c.copy(), np.zeros(len(c))
    r = c @ rotation(yaw, pitch).T
    return r[:, :2], r[:, 2]
